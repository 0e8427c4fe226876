//! The `[zenoh]` section every ProAct process shares, and the Zenoh session
//! it opens.
//!
//! ```toml
//! [zenoh]
//! mode = "peer"                        # peer | client | router
//! listen = ["tcp/127.0.0.1:0"]
//! connect = []
//! config_file = "zenoh/client.json5"   # optional; the keys above override it
//! multicast_scouting = false
//! shared_memory = true                 # same-host peers pass large payloads in /dev/shm
//! ```

use std::path::PathBuf;
use std::str::FromStr;

use proact_protocol::KeySpace;
use serde::{Deserialize, Serialize};
use zenoh::config::EndPoint;

use crate::error::ConfigError;
use crate::layers::ConfigDoc;

/// The Zenoh role of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ZenohMode {
    Peer,
    Client,
    Router,
}

impl ZenohMode {
    pub fn as_str(self) -> &'static str {
        match self {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
            ZenohMode::Router => "router",
        }
    }
}

/// Where a process listens when nothing says otherwise: loopback, any free
/// port. A ProAct process never listens on every interface by surprise.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:0";

/// Stage one of `[zenoh]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohRaw {
    pub mode: Option<ZenohMode>,
    pub listen: Option<Vec<String>>,
    pub connect: Option<Vec<String>>,
    pub config_file: Option<String>,
    pub multicast_scouting: Option<bool>,
    pub shared_memory: Option<bool>,
}

/// Stage two: validated `[zenoh]`. `None` means "not set here": the json5
/// file's value if there is a file, else ProAct's default.
#[derive(Debug, Clone, PartialEq)]
pub struct ZenohSettings {
    pub mode: Option<ZenohMode>,
    pub listen: Option<Vec<EndPoint>>,
    pub connect: Option<Vec<EndPoint>>,
    pub config_file: Option<PathBuf>,
    pub multicast_scouting: Option<bool>,
    pub shared_memory: Option<bool>,
}

impl ZenohRaw {
    /// Validates the section. Relative `config_file` paths resolve against
    /// the directory of the config file that set them.
    pub fn validate(self, doc: &ConfigDoc) -> Result<ZenohSettings, ConfigError> {
        let endpoints = |key: &str, list: Option<Vec<String>>| {
            list.map(|list| {
                list.iter()
                    .enumerate()
                    .map(|(i, s)| {
                        EndPoint::from_str(s).map_err(|e| {
                            ConfigError::key(
                                doc.origin(key),
                                format!("{key}[{i}]"),
                                format!(
                                    "{s:?} is not a Zenoh endpoint like \"tcp/127.0.0.1:7447\": {e}"
                                ),
                            )
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()
            })
            .transpose()
        };
        let config_file = match self.config_file.filter(|s| !s.is_empty()) {
            None => None,
            Some(p) => {
                let key = "zenoh.config_file";
                let path = doc.base_dir(key).join(&p);
                zenoh::Config::from_file(&path).map_err(|e| {
                    ConfigError::key(
                        doc.origin(key),
                        key,
                        format!("{} is not a usable Zenoh json5 config: {e}", path.display()),
                    )
                })?;
                Some(path)
            }
        };
        Ok(ZenohSettings {
            mode: self.mode,
            listen: endpoints("zenoh.listen", self.listen)?,
            connect: endpoints("zenoh.connect", self.connect)?,
            config_file,
            multicast_scouting: self.multicast_scouting,
            shared_memory: self.shared_memory,
        })
    }
}

impl ZenohSettings {
    /// The Zenoh config: the json5 file, or ProAct's defaults (peer,
    /// listening on loopback only, multicast scouting off); then the keys of
    /// this section on top.
    pub fn to_zenoh_config(&self) -> Result<zenoh::Config, zenoh::Error> {
        let (mut cfg, defaults) = match &self.config_file {
            Some(path) => (zenoh::Config::from_file(path)?, false),
            None => (zenoh::Config::default(), true),
        };
        let list = |eps: &[EndPoint]| {
            let v: Vec<String> = eps.iter().map(ToString::to_string).collect();
            serde_json::to_string(&v).unwrap_or_else(|_| "[]".into())
        };
        let mode = self.mode.or(defaults.then_some(ZenohMode::Peer));
        if let Some(mode) = mode {
            cfg.insert_json5("mode", &format!("{:?}", mode.as_str()))?;
        }
        let default_listen = vec![EndPoint::from_str(DEFAULT_LISTEN)?];
        let listen = self.listen.as_ref().or(defaults.then_some(&default_listen));
        if let Some(eps) = listen {
            cfg.insert_json5("listen/endpoints", &list(eps))?;
        }
        if let Some(eps) = &self.connect {
            cfg.insert_json5("connect/endpoints", &list(eps))?;
        }
        let multicast = self.multicast_scouting.or(defaults.then_some(false));
        if let Some(on) = multicast {
            cfg.insert_json5(
                "scouting/multicast/enabled",
                if on { "true" } else { "false" },
            )?;
        }
        // Shared memory: peers on one host that both enable it exchange
        // payloads of 3 KB and more through /dev/shm instead of the socket
        // (camera images: one copy instead of a TCP round of 1.5 MB); others
        // fall back to the network by themselves. ProAct's default applies
        // it to publications only: queries and replies stay on the socket
        // (zenoh's advice against an in-transit invalidation race under high
        // CPU load, eclipse-zenoh/zenoh#2628).
        let shm = self.shared_memory.or(defaults.then_some(true));
        if let Some(on) = shm {
            cfg.insert_json5(
                "transport/shared_memory/enabled",
                if on { "true" } else { "false" },
            )?;
        }
        if defaults {
            cfg.insert_json5(
                "transport/shared_memory/transport_optimization/messages",
                "[\"put\"]",
            )?;
        }
        Ok(cfg)
    }

    /// Opens a Zenoh session with this configuration.
    pub async fn open(&self) -> Result<zenoh::Session, zenoh::Error> {
        zenoh::open(self.to_zenoh_config()?).await
    }
}

/// The validated `prefix` key.
pub fn key_space(doc: &ConfigDoc, prefix: Option<String>) -> Result<KeySpace, ConfigError> {
    match prefix {
        None => Ok(KeySpace::default()),
        Some(p) => KeySpace::new(p)
            .map_err(|e| ConfigError::key(doc.origin("prefix"), "prefix", e.to_string())),
    }
}
