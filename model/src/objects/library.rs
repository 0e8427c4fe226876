//! Object library files (contract §11):
//!
//! ```toml
//! [[kind]]
//! name = "soup_can"           # [a-z0-9_]{1,64}: the label perception reports
//! category = "food"           # what goals' assign keys name
//! mesh = "meshes/can.stl"     # STL, OBJ or PLY, metres, relative to this file
//! scale = 1.0                 # optional
//! color = [190, 40, 30]       # optional: rendering colour
//! symmetry = "cylinder"       # optional: none | cylinder | sphere | box
//! ```
//!
//! A kind's object frame is its mesh's bounding-box centre (where a file's
//! origin is does not matter). An inside-out mesh is turned right side out.
//! Without `symmetry` it is inferred from the mesh: a ball (every vertex at
//! one distance from the centre), a can (round in plan, filling its
//! cylinder), a box (filling its bounding box), else none. Without `color`
//! one is derived from the name.
//!
//! A library that cannot be used is refused naming the file, the line and
//! the field ([`FileError`]): an unknown key, a missing, unreadable, empty
//! or degenerate mesh, a side under 3 mm or over 1 m (a mesh in millimetres
//! read as metres), a duplicate name.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde::Deserialize;
use toml::Spanned;

use super::{ObjectKind, Symmetry, registry};
use crate::mesh::Mesh;
use crate::meshfile;
use crate::workcell::{FileError, TomlCtx};

/// Why a library file was refused (file, line, field).
pub type LibraryError = FileError;

/// The smallest and largest side a kind may have, metres: a grasped object
/// between a pea and a chair; outside it the mesh's units are wrong.
const SIDE: (f64, f64) = (0.003, 1.0);

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLibrary {
    #[serde(default)]
    kind: Vec<Spanned<RawKind>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKind {
    name: Spanned<String>,
    category: Spanned<String>,
    mesh: Spanned<String>,
    #[serde(default)]
    scale: Option<Spanned<f64>>,
    #[serde(default)]
    color: Option<Spanned<[u8; 3]>>,
    #[serde(default)]
    symmetry: Option<Spanned<String>>,
}

/// A kind as read, before it joins the registry.
struct Parsed {
    name: String,
    category: String,
    mesh: Mesh,
    color: [u8; 3],
    symmetry: Option<Symmetry>,
}

fn valid_name(s: &str) -> bool {
    (1..=64).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
}

/// Parses the library `text` (the file `path`); `mesh` reads the mesh a
/// kind names, relative to the library.
fn parse(
    text: &str,
    path: &Path,
    mesh: &dyn Fn(&str) -> Result<Mesh, String>,
) -> Result<Vec<(Parsed, usize)>, FileError> {
    let cx = TomlCtx { file: path, text };
    let raw: RawLibrary = toml::from_str(text).map_err(|e| cx.toml_error(&e))?;
    if raw.kind.is_empty() {
        return Err(FileError {
            file: path.to_owned(),
            line: None,
            field: "kind".into(),
            message: "a library needs at least one [[kind]]".into(),
        });
    }
    let mut out: Vec<(Parsed, usize)> = Vec::new();
    for (i, k) in raw.kind.iter().enumerate() {
        let f = |key: &str| format!("kind[{}].{key}", i + 1);
        let line = cx.line(k.span());
        let k = k.get_ref();
        let name = k.name.get_ref();
        if !valid_name(name) {
            return Err(cx.err(
                k.name.span(),
                f("name"),
                format!("{name:?}: a name is 1 to 64 of a-z, 0-9 and _"),
            ));
        }
        if out.iter().any(|(p, _)| &p.name == name) {
            return Err(cx.err(
                k.name.span(),
                f("name"),
                format!("{name:?} is named twice in this library"),
            ));
        }
        let category = k.category.get_ref();
        if !valid_name(category) {
            return Err(cx.err(
                k.category.span(),
                f("category"),
                format!("{category:?}: a category is 1 to 64 of a-z, 0-9 and _"),
            ));
        }
        let scale = match &k.scale {
            None => 1.0,
            Some(s) if s.get_ref().is_finite() && *s.get_ref() > 0.0 => *s.get_ref(),
            Some(s) => {
                return Err(cx.err(
                    s.span(),
                    f("scale"),
                    format!("{}: a scale is a positive number", s.get_ref()),
                ));
            }
        };
        let symmetry = match &k.symmetry {
            None => None,
            Some(s) => Some(match s.get_ref().as_str() {
                "none" => Symmetry::None,
                "cylinder" => Symmetry::Cylinder,
                "sphere" => Symmetry::Sphere,
                "box" => Symmetry::Box,
                other => {
                    return Err(cx.err(
                        s.span(),
                        f("symmetry"),
                        format!("{other:?} is not none, cylinder, sphere or box"),
                    ));
                }
            }),
        };
        let mesh_err = |m: String| cx.err(k.mesh.span(), f("mesh"), m);
        let mut m = mesh(k.mesh.get_ref()).map_err(mesh_err)?;
        if m.triangles.is_empty() {
            return Err(mesh_err(format!("{}: has no triangles", k.mesh.get_ref())));
        }
        for v in &mut m.vertices {
            v.coords *= scale;
        }
        let (lo, hi) = m.bounds();
        let size = hi - lo;
        if let Some(s) = size.iter().find(|s| !(SIDE.0..=SIDE.1).contains(*s)) {
            return Err(mesh_err(format!(
                "{}: {:.4} × {:.4} × {:.4} m ({s:.4} m is not within {} to {} m; meshes are in metres, scale = 0.001 reads millimetres)",
                k.mesh.get_ref(),
                size.x,
                size.y,
                size.z,
                SIDE.0,
                SIDE.1
            )));
        }
        if m.volume() < 0.0 {
            // Inside out: every triangle turned.
            for t in &mut m.triangles {
                t.swap(1, 2);
            }
        }
        let color = k
            .color
            .as_ref()
            .map_or_else(|| color_of(name), |c| *c.get_ref());
        out.push((
            Parsed {
                name: name.clone(),
                category: category.clone(),
                mesh: m,
                color,
                symmetry,
            },
            line,
        ));
    }
    Ok(out)
}

/// A colour from a name: a hue from its bytes, saturated and mid-bright
/// (so that shaded renders keep it apart from the grey baskets and table).
fn color_of(name: &str) -> [u8; 3] {
    let h = name.bytes().fold(2_166_136_261u32, |h, b| {
        (h ^ u32::from(b)).wrapping_mul(16_777_619)
    });
    let hue = f64::from(h % 360) / 60.0;
    let x = 1.0 - (hue % 2.0 - 1.0).abs();
    let (r, g, b) = match hue as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    let c = |v: f64| (40.0 + 180.0 * v).round() as u8;
    [c(r), c(g), c(b)]
}

/// The symmetry a mesh (centred on its bounding box) shows, from its
/// vertices and how much of its bounding box it fills.
pub(super) fn infer_symmetry(mesh: &Mesh, size: [f64; 3], fill: f64) -> Symmetry {
    const TOL: f64 = 0.03;
    let close = |a: f64, b: f64| (a - b).abs() <= TOL * a.max(b);
    let r = size[0].max(size[1]) / 2.0;
    if close(size[0], size[1]) && close(size[0], size[2]) {
        let on_sphere = mesh
            .vertices
            .iter()
            .all(|v| close(v.coords.norm(), size[2] / 2.0));
        if on_sphere {
            return Symmetry::Sphere;
        }
    }
    if fill > super::BOXY_FILL {
        return Symmetry::Box;
    }
    // A can fills π/4 of its box; every vertex within its radius.
    let can_fill = std::f64::consts::FRAC_PI_4;
    if close(size[0], size[1])
        && (fill - can_fill).abs() <= 2.0 * TOL
        && mesh
            .vertices
            .iter()
            .all(|v| v.x.hypot(v.y) <= r * (1.0 + TOL))
    {
        return Symmetry::Cylinder;
    }
    Symmetry::None
}

fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

fn kind_of(p: Parsed, source: &'static str) -> &'static ObjectKind {
    Box::leak(Box::new(ObjectKind::new(
        leak(p.name),
        leak(p.category),
        p.mesh,
        p.color,
        p.symmetry,
        source,
    )))
}

const BUILTIN_TOML: &str = include_str!("../../objects/builtin.toml");
const BUILTIN_MESHES: &[(&str, &[u8])] = &[
    (
        "meshes/cube.obj",
        include_bytes!("../../objects/meshes/cube.obj"),
    ),
    (
        "meshes/tennis_ball.obj",
        include_bytes!("../../objects/meshes/tennis_ball.obj"),
    ),
    (
        "meshes/baseball.obj",
        include_bytes!("../../objects/meshes/baseball.obj"),
    ),
    (
        "meshes/banana.obj",
        include_bytes!("../../objects/meshes/banana.obj"),
    ),
    (
        "meshes/mustard_bottle.obj",
        include_bytes!("../../objects/meshes/mustard_bottle.obj"),
    ),
    (
        "meshes/sugar_box.obj",
        include_bytes!("../../objects/meshes/sugar_box.obj"),
    ),
    (
        "meshes/apple.obj",
        include_bytes!("../../objects/meshes/apple.obj"),
    ),
    (
        "meshes/mug.obj",
        include_bytes!("../../objects/meshes/mug.obj"),
    ),
];

/// The name the built-in library's errors and kinds give as their file.
pub const BUILTIN: &str = "builtin";

fn parse_builtin() -> Result<Vec<&'static ObjectKind>, FileError> {
    let read = |name: &str| {
        let bytes = BUILTIN_MESHES
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| *b)
            .ok_or_else(|| format!("{name}: not embedded"))?;
        meshfile::parse(bytes, Path::new(name)).map_err(|e| e.to_string())
    };
    let parsed = parse(BUILTIN_TOML, Path::new(BUILTIN), &read)?;
    Ok(parsed
        .into_iter()
        .map(|(p, _)| kind_of(p, BUILTIN))
        .collect())
}

/// The built-in kinds (`model/objects/builtin.toml`, embedded).
pub(super) fn builtin() -> &'static [&'static ObjectKind] {
    static BUILTIN_KINDS: OnceLock<Vec<&'static ObjectKind>> = OnceLock::new();
    BUILTIN_KINDS.get_or_init(|| match parse_builtin() {
        Ok(k) => k,
        // The embedded library is tested; failing here is a broken build.
        Err(e) => panic!("the built-in object library is broken: {e}"),
    })
}

/// Reads the library at `path` and adds its kinds to this process's
/// registry; returns them. Reading a file already read adds nothing and
/// returns its kinds again. A kind named like one already known (from
/// another library or the built-in one) is refused.
pub fn load_library(path: &Path) -> Result<Vec<&'static ObjectKind>, FileError> {
    let text = TomlCtx::read(path)?;
    let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_owned());
    let source: String = canonical.display().to_string();
    {
        let reg = registry().read().unwrap_or_else(|e| e.into_inner());
        if reg.files.contains(&canonical) {
            return Ok(reg.kinds_from(&source));
        }
    }
    let dir: PathBuf = path.parent().map(Path::to_owned).unwrap_or_default();
    let read = |name: &str| meshfile::load(&dir.join(name)).map_err(|e| e.to_string());
    let parsed = parse(&text, path, &read)?;
    let mut reg = registry().write().unwrap_or_else(|e| e.into_inner());
    if reg.files.contains(&canonical) {
        // Read by another thread meanwhile.
        return Ok(reg.kinds_from(&source));
    }
    for (p, line) in &parsed {
        if let Some(known) = reg.kinds.iter().find(|k| k.label == p.name) {
            return Err(FileError {
                file: path.to_owned(),
                line: Some(*line),
                field: "name".into(),
                message: format!(
                    "{:?} is already a kind (from {}): names are unique across libraries",
                    p.name, known.source
                ),
            });
        }
    }
    let source = leak(source);
    let added: Vec<&'static ObjectKind> = parsed
        .into_iter()
        .map(|(p, _)| kind_of(p, source))
        .collect();
    reg.kinds.extend(added.iter().copied());
    reg.files.push(canonical);
    Ok(added)
}

/// Reads the libraries a scenario or workcell file lists (`libraries =
/// [...]`, relative to that file) into the registry; returns their paths.
pub fn load_listed(
    cx: &TomlCtx<'_>,
    listed: &[Spanned<String>],
) -> Result<Vec<PathBuf>, FileError> {
    let dir = cx.file.parent().map(Path::to_owned).unwrap_or_default();
    let mut out = Vec::new();
    for (i, l) in listed.iter().enumerate() {
        let path = dir.join(l.get_ref());
        if !path.is_file() {
            return Err(cx.err(
                l.span(),
                format!("libraries[{}]", i + 1),
                format!("{}: no such library file", path.display()),
            ));
        }
        load_library(&path)?;
        out.push(path);
    }
    Ok(out)
}

/// Reads every library of `paths` (see [`load_library`]).
pub fn load_libraries(paths: &[PathBuf]) -> Result<Vec<&'static ObjectKind>, FileError> {
    let mut out = Vec::new();
    for p in paths {
        out.extend(load_library(p)?);
    }
    Ok(out)
}

#[cfg(test)]
pub(super) fn parse_for_test(
    text: &str,
    mesh: &dyn Fn(&str) -> Result<Mesh, String>,
) -> Result<usize, FileError> {
    parse(text, Path::new("lib.toml"), mesh).map(|k| k.len())
}
