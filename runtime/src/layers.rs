//! Layered configuration: built-in defaults ← file ← environment ← `--set`.
//!
//! The layers are merged as TOML tables into one [`ConfigDoc`], which
//! remembers where each key came from so that errors can point at the file,
//! the variable or the `--set` that is wrong. Turning the merged document into
//! a typed config is the first of the two stages (raw serde struct with
//! `deny_unknown_fields` and defaults); each crate's `validate` is the second.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use toml::{Table, Value};

use crate::error::{ConfigError, Origin};

/// Environment variables that start with this set config keys:
/// `PROACT__EDGE__MONITOR=pre-action` sets `edge.monitor`.
pub const ENV_PREFIX: &str = "PROACT__";

/// A merged configuration document.
#[derive(Debug, Clone, Default)]
pub struct ConfigDoc {
    table: Table,
    /// Dotted key → where its value came from (absent: the file or default).
    origins: BTreeMap<String, Origin>,
    file: Option<PathBuf>,
}

impl ConfigDoc {
    /// Loads `file` (if any), then `PROACT__*` environment variables, then
    /// each `--set KEY=VALUE` in order.
    pub fn load(file: Option<&Path>, set: &[String]) -> Result<Self, ConfigError> {
        let mut doc = match file {
            Some(path) => Self::from_file(path)?,
            None => Self::default(),
        };
        doc.apply_env(std::env::vars())?;
        for arg in set {
            doc.apply_set(arg)?;
        }
        Ok(doc)
    }

    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            path: path.to_owned(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text, path)
    }

    /// Parses `text` as if it were the file at `path`.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let table: Table = text
            .parse()
            .map_err(|e: toml::de::Error| ConfigError::Syntax {
                path: path.to_owned(),
                reason: e.to_string().trim_end().to_owned(),
            })?;
        Ok(Self {
            table,
            origins: BTreeMap::new(),
            file: Some(path.to_owned()),
        })
    }

    /// The config file this document was read from.
    pub fn file(&self) -> Option<&Path> {
        self.file.as_deref()
    }

    /// Where relative paths in the config are resolved from: the config
    /// file's directory for keys from the file, the working directory for
    /// keys from the environment or `--set`.
    pub fn base_dir(&self, key: &str) -> PathBuf {
        match (self.origins.get(key), &self.file) {
            (None, Some(file)) => file.parent().map(Path::to_path_buf).unwrap_or_default(),
            _ => PathBuf::new(),
        }
    }

    /// Where `key` (dotted) came from.
    pub fn origin(&self, key: &str) -> Origin {
        if let Some(o) = self.origins.get(key) {
            return o.clone();
        }
        // A key below an overridden table came with it.
        let mut k = key;
        while let Some((parent, _)) = k.rsplit_once('.') {
            if let Some(o) = self.origins.get(parent) {
                return o.clone();
            }
            k = parent;
        }
        match &self.file {
            Some(f) if self.get(key).is_some() => Origin::File(f.clone()),
            _ => Origin::Default,
        }
    }

    /// The value at a dotted key, if set.
    pub fn get(&self, key: &str) -> Option<&Value> {
        let mut parts = key.split('.');
        let first = parts.next()?;
        let mut v = self.table.get(first)?;
        for p in parts {
            v = v.as_table()?.get(p)?;
        }
        Some(v)
    }

    /// Applies one `KEY=VALUE`. VALUE is parsed as a TOML value (`3`,
    /// `true`, `["a", "b"]`, `"quoted"`) and falls back to a plain string.
    pub fn apply_set(&mut self, arg: &str) -> Result<(), ConfigError> {
        let bad = |reason: &str| ConfigError::BadOverride {
            arg: arg.to_owned(),
            reason: reason.to_owned(),
        };
        let (key, value) = arg
            .split_once('=')
            .ok_or_else(|| bad("expected KEY=VALUE, e.g. --set edge.monitor=pre-action"))?;
        let key = key.trim();
        check_key(key).map_err(|r| bad(&r))?;
        self.insert(key, parse_value(value.trim()), Origin::Set)
            .map_err(|r| bad(&r))
    }

    /// Applies `PROACT__A__B=value` variables from `vars` as `a.b = value`.
    pub fn apply_env(
        &mut self,
        vars: impl IntoIterator<Item = (String, String)>,
    ) -> Result<(), ConfigError> {
        let mut vars: Vec<_> = vars
            .into_iter()
            .filter(|(k, _)| k.starts_with(ENV_PREFIX))
            .collect();
        vars.sort();
        for (var, value) in vars {
            let key = var[ENV_PREFIX.len()..]
                .to_ascii_lowercase()
                .replace("__", ".");
            let origin = Origin::Env(var.clone());
            check_key(&key).map_err(|r| ConfigError::key(origin.clone(), &key, r))?;
            self.insert(&key, parse_value(value.trim()), origin.clone())
                .map_err(|r| ConfigError::key(origin, &key, r))?;
        }
        Ok(())
    }

    fn insert(&mut self, key: &str, value: Value, origin: Origin) -> Result<(), String> {
        let parts: Vec<&str> = key.split('.').collect();
        let (last, parents) = parts.split_last().ok_or("empty key")?;
        let mut table = &mut self.table;
        for (i, p) in parents.iter().enumerate() {
            let entry = table
                .entry((*p).to_owned())
                .or_insert_with(|| Value::Table(Table::new()));
            table = entry.as_table_mut().ok_or_else(|| {
                format!(
                    "`{}` is a value, not a table, so `{key}` cannot be set",
                    parts[..=i].join(".")
                )
            })?;
        }
        table.insert((*last).to_owned(), value);
        self.origins.insert(key.to_owned(), origin);
        Ok(())
    }

    /// Stage one: the merged document as a raw serde struct. Unknown keys,
    /// wrong types and bad enum values come back as [`ConfigError::Key`]
    /// naming the origin and the dotted key.
    pub fn deserialize<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        let value = Value::Table(self.table.clone());
        serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner().to_string();
            // toml appends "\nin `table`"; the key says that already.
            let inner = inner.lines().next().unwrap_or_default().trim_end();
            // Name an unknown field by its full dotted key.
            let key = match unknown_field(inner) {
                Some(field) if path == "." => field.to_owned(),
                Some(field) if !path.ends_with(&format!(".{field}")) && path != field => {
                    format!("{path}.{field}")
                }
                _ => path,
            };
            let message = if unknown_field(inner).is_some() {
                format!("unknown key ({inner})")
            } else {
                inner.to_owned()
            };
            ConfigError::key(self.origin(&key), key, message)
        })
    }

    /// The merged document as TOML text (for `--print-config`).
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.table).unwrap_or_default()
    }
}

fn unknown_field(msg: &str) -> Option<&str> {
    let rest = msg.strip_prefix("unknown field `")?;
    rest.split('`').next()
}

fn check_key(key: &str) -> Result<(), String> {
    if key.is_empty() {
        return Err("empty key".into());
    }
    for part in key.split('.') {
        if part.is_empty()
            || !part
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(format!(
                "`{key}` is not a dotted key like `planner.openai.base_url`"
            ));
        }
    }
    Ok(())
}

/// `--set` values: TOML if they parse as one value, else the plain string.
fn parse_value(text: &str) -> Value {
    let doc = format!("value = {text}");
    match doc.parse::<Table>() {
        Ok(mut t) => t
            .remove("value")
            .unwrap_or_else(|| Value::String(text.to_owned())),
        Err(_) => Value::String(text.to_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Raw {
        #[serde(default)]
        name: String,
        #[serde(default)]
        inner: Inner,
    }

    #[derive(Debug, Default, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        #[serde(default)]
        n: u32,
        #[serde(default)]
        list: Vec<String>,
        #[serde(default)]
        flag: bool,
    }

    fn doc(text: &str) -> ConfigDoc {
        ConfigDoc::from_toml(text, Path::new("conf/test.toml")).expect("valid toml")
    }

    #[test]
    fn set_parses_toml_and_falls_back_to_strings() {
        let mut d = doc("name = \"a\"\n[inner]\nn = 1\n");
        d.apply_set("inner.n=7").expect("set");
        d.apply_set("inner.list=[\"x\", \"y\"]").expect("set");
        d.apply_set("inner.flag = true").expect("set");
        d.apply_set("name=http://127.0.0.1:4000/v1").expect("set");
        let raw: Raw = d.deserialize().expect("deserializes");
        assert_eq!(
            raw,
            Raw {
                name: "http://127.0.0.1:4000/v1".into(),
                inner: Inner {
                    n: 7,
                    list: vec!["x".into(), "y".into()],
                    flag: true
                }
            }
        );
        assert_eq!(d.origin("inner.n"), Origin::Set);
        assert_eq!(d.origin("inner"), Origin::File("conf/test.toml".into()));
    }

    #[test]
    fn later_layers_win() {
        let mut d = doc("[inner]\nn = 1\n");
        d.apply_env([("PROACT__INNER__N".to_owned(), "2".to_owned())])
            .expect("env");
        assert_eq!(d.get("inner.n"), Some(&Value::Integer(2)));
        assert_eq!(d.origin("inner.n"), Origin::Env("PROACT__INNER__N".into()));
        d.apply_set("inner.n=3").expect("set");
        assert_eq!(d.get("inner.n"), Some(&Value::Integer(3)));
    }

    #[test]
    fn errors_name_origin_key_and_expectation() {
        let d = doc("[inner]\nn = \"many\"\n");
        let e = d.deserialize::<Raw>().expect_err("wrong type");
        let s = e.to_string();
        assert!(
            s.starts_with(
                "conf/test.toml: key `inner.n`: invalid type: string \"many\", expected u32"
            ),
            "{s}"
        );

        let d = doc("[inner]\ncount = 1\n");
        let s = d.deserialize::<Raw>().expect_err("unknown").to_string();
        assert!(
            s.starts_with("conf/test.toml: key `inner.count`: unknown key"),
            "{s}"
        );
        assert!(s.contains("expected one of `n`, `list`, `flag`"), "{s}");

        let mut d = doc("");
        d.apply_set("inner.nn=1").expect("set parses");
        let s = d.deserialize::<Raw>().expect_err("unknown").to_string();
        assert!(s.starts_with("--set: key `inner.nn`: unknown key"), "{s}");

        let d = doc("colour = 1\n");
        let s = d.deserialize::<Raw>().expect_err("unknown").to_string();
        assert!(
            s.starts_with("conf/test.toml: key `colour`: unknown key"),
            "{s}"
        );
    }

    #[test]
    fn bad_overrides_are_refused() {
        let mut d = doc("name = \"x\"\n");
        for bad in ["novalue", "=3", "a..b=1", "a b=1", "name.sub=1"] {
            let e = d.apply_set(bad).expect_err(bad);
            assert!(matches!(e, ConfigError::BadOverride { .. }), "{bad}: {e}");
        }
        let e = d.apply_set("name.sub=1").expect_err("through a value");
        assert!(
            e.to_string().contains("`name` is a value, not a table"),
            "{e}"
        );
    }

    #[test]
    fn syntax_errors_name_the_file_and_line() {
        let e = ConfigDoc::from_toml("[inner\nn = 1", Path::new("x.toml")).expect_err("bad toml");
        let s = e.to_string();
        assert!(s.starts_with("x.toml: invalid TOML"), "{s}");
        assert!(s.contains("line 1"), "{s}");
        let e = ConfigDoc::from_file(Path::new("/nonexistent/proact.toml")).expect_err("missing");
        assert!(e.to_string().contains("cannot read config file"), "{e}");
    }

    #[test]
    fn relative_paths_resolve_against_their_origin() {
        let mut d = doc("name = \"a\"\n");
        assert_eq!(d.base_dir("name"), PathBuf::from("conf"));
        d.apply_set("name=b").expect("set");
        assert_eq!(d.base_dir("name"), PathBuf::new());
    }
}
