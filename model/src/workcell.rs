//! Workcell files (`../shared/CONTRACT.md` §9): the fixtures of a site —
//! its containers, the camera and the table — without a scenario. The same
//! `[[container]]` tables as a scenario file; a scenario file is accepted
//! wherever a workcell file is (its containers are used, the rest of it is
//! not read here).
//!
//! ```toml
//! name = "lab-cell-2"                      # optional
//!
//! [[container]]
//! id = "red_basket"
//! kind = "basket"
//! center = [0.45, 0.40]
//! size = [0.26, 0.22, 0.10]                # optional: the kind's default
//!
//! [camera]                                 # optional, every key too
//! width = 640                              # intrinsics: used until a CameraInfo arrives
//! height = 480
//! fx = 615.0
//! fy = 615.0
//! cx = 320.0
//! cy = 240.0
//! pose = { p = [1.2, 0.0, 0.95], q = [x, y, z, w] }   # camera → base, or:
//! # eye = [1.2, 0.0, 0.95]
//! # target = [0.45, 0.0, 0.0]
//!
//! [table]                                  # optional
//! height = 0.0                             # table top in the base frame (only 0 for now)
//! min = [0.20, -0.60]                      # usable top, base frame
//! max = [0.80, 0.60]
//! ```
//!
//! Every error names the file, the line and the field ([`FileError`]).

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use proact_protocol::{Container, ContainerId};
use serde::Deserialize;
use toml::Spanned;

use crate::camera::{Camera, look_at};
use crate::objects::{self, ContainerKind};
use crate::table;

/// Why a workcell or scenario file was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{}: {field}: {message}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct FileError {
    pub file: PathBuf,
    /// 1-based line of the offending value, when known.
    pub line: Option<usize>,
    /// The field, e.g. `container[2].center`.
    pub field: String,
    pub message: String,
}

/// A TOML file being validated: turns spans into lines for [`FileError`].
#[derive(Debug, Clone, Copy)]
pub struct TomlCtx<'a> {
    pub file: &'a Path,
    pub text: &'a str,
}

impl TomlCtx<'_> {
    /// The 1-based line a span starts on.
    pub fn line(&self, span: Range<usize>) -> usize {
        self.text[..span.start.min(self.text.len())]
            .matches('\n')
            .count()
            + 1
    }

    /// An error at `span`.
    pub fn err(
        &self,
        span: Range<usize>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> FileError {
        FileError {
            file: self.file.to_owned(),
            line: Some(self.line(span)),
            field: field.into(),
            message: message.into(),
        }
    }

    /// A TOML syntax or shape error.
    pub fn toml_error(&self, e: &toml::de::Error) -> FileError {
        FileError {
            file: self.file.to_owned(),
            line: e.span().map(|s| self.line(s)),
            field: "toml".into(),
            message: e.message().trim().to_owned(),
        }
    }

    /// Reads `path`, or says why it cannot.
    pub fn read(path: &Path) -> Result<String, FileError> {
        std::fs::read_to_string(path).map_err(|e| FileError {
            file: path.to_owned(),
            line: None,
            field: "file".into(),
            message: format!("cannot read it: {e}"),
        })
    }
}

/// A container of the work cell.
#[derive(Debug, Clone, PartialEq)]
pub struct ContainerSpec {
    pub id: ContainerId,
    pub kind: &'static ContainerKind,
    pub color: [u8; 3],
    /// Footprint centre `(x, y)` on the table.
    pub center: [f64; 2],
    /// Outer size x, y, z.
    pub size: [f64; 3],
}

impl ContainerSpec {
    /// As the wire describes it: its id, kind and axis-aligned bounds.
    pub fn to_protocol(&self) -> Container {
        Container {
            id: self.id.clone(),
            label: self.kind.kind.to_owned(),
            min: [
                self.center[0] - self.size[0] / 2.0,
                self.center[1] - self.size[1] / 2.0,
                0.0,
            ],
            max: [
                self.center[0] + self.size[0] / 2.0,
                self.center[1] + self.size[1] / 2.0,
                self.size[2],
            ],
        }
    }
}

/// `[[container]]` as written (shared with scenario files).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawContainer {
    id: Spanned<String>,
    kind: Spanned<String>,
    #[serde(default)]
    color: Option<[u8; 3]>,
    center: Spanned<[f64; 2]>,
    #[serde(default)]
    size: Option<Spanned<[f64; 3]>>,
}

impl RawContainer {
    /// Where the file gives the centre (for errors found later).
    pub fn center_span(&self) -> Range<usize> {
        self.center.span()
    }
}

/// The default basket colours when a file gives none.
fn default_color(id: &str, kind: &ContainerKind) -> [u8; 3] {
    if id.contains("red") {
        [200, 40, 40]
    } else if id.contains("white") {
        [235, 235, 235]
    } else if id.contains("blue") {
        [40, 80, 200]
    } else {
        kind.default_color
    }
}

/// Whether two axis-aligned rectangles (centre, size) overlap.
pub fn rects_overlap(a: [f64; 2], sa: [f64; 2], b: [f64; 2], sb: [f64; 2]) -> bool {
    (a[0] - b[0]).abs() < (sa[0] + sb[0]) / 2.0 && (a[1] - b[1]).abs() < (sa[1] + sb[1]) / 2.0
}

/// The message for a position off the usable table top.
pub fn off_table(p: [f64; 2]) -> String {
    format!(
        "[{}, {}] is off the table (x {}..{}, y {}..{} m, with the whole footprint on it)",
        p[0],
        p[1],
        table::X_RANGE.0,
        table::X_RANGE.1,
        table::Y_RANGE.0,
        table::Y_RANGE.1
    )
}

/// Validates `[[container]]` tables: ids valid and unique, kinds known,
/// sizes sane, footprints on the table and apart.
pub fn parse_containers(
    cx: &TomlCtx<'_>,
    raw: &[Spanned<RawContainer>],
) -> Result<Vec<ContainerSpec>, FileError> {
    let mut containers: Vec<ContainerSpec> = Vec::new();
    for (i, c) in raw.iter().enumerate() {
        let f = |k: &str| format!("container[{}].{k}", i + 1);
        let c = c.get_ref();
        let id = ContainerId::new(c.id.get_ref().as_str())
            .map_err(|e| cx.err(c.id.span(), f("id"), format!("{:?} {e}", c.id.get_ref())))?;
        if containers.iter().any(|o| o.id == id) {
            return Err(cx.err(c.id.span(), f("id"), format!("{id} is used twice")));
        }
        let kind = objects::container(c.kind.get_ref()).ok_or_else(|| {
            cx.err(
                c.kind.span(),
                f("kind"),
                format!(
                    "unknown container kind {:?} (known: {})",
                    c.kind.get_ref(),
                    objects::container_kinds().join(", ")
                ),
            )
        })?;
        let size = match &c.size {
            Some(s) => {
                let v = *s.get_ref();
                if v.iter().any(|d| !(0.05..=1.0).contains(d)) {
                    return Err(cx.err(
                        s.span(),
                        f("size"),
                        format!("{v:?}: every side must be 0.05 to 1.0 m"),
                    ));
                }
                v
            }
            None => kind.default_size,
        };
        let center = *c.center.get_ref();
        if !(center.iter().all(|v| v.is_finite())
            && table::holds_rect(center[0], center[1], [size[0], size[1]]))
        {
            return Err(cx.err(c.center.span(), f("center"), off_table(center)));
        }
        for o in &containers {
            if rects_overlap(center, [size[0], size[1]], o.center, [o.size[0], o.size[1]]) {
                return Err(cx.err(
                    c.center.span(),
                    f("center"),
                    format!("overlaps container {}", o.id),
                ));
            }
        }
        containers.push(ContainerSpec {
            color: c.color.unwrap_or_else(|| default_color(id.as_str(), kind)),
            id,
            kind,
            center,
            size,
        });
    }
    Ok(containers)
}

/// `[camera]`: what the file says; what it leaves out comes from the
/// configured camera ([`CameraSpec::camera`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CameraSpec {
    /// `width, height, fx, fy, cx, cy`, when given (all together).
    pub intrinsics: Option<(u32, u32, f64, f64, f64, f64)>,
    /// Camera frame → base frame, when given.
    pub base_from_camera: Option<Isometry3<f64>>,
}

impl CameraSpec {
    /// The camera: this spec over `default`.
    pub fn camera(&self, default: Camera) -> Camera {
        let mut c = default;
        if let Some((w, h, fx, fy, cx, cy)) = self.intrinsics {
            (c.width, c.height, c.fx, c.fy, c.cx, c.cy) = (w, h, fx, fy, cx, cy);
        }
        if let Some(p) = self.base_from_camera {
            c.base_from_camera = p;
        }
        c
    }
}

/// `[table]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableSpec {
    /// Table top height in the base frame, metres.
    pub height: f64,
    /// Usable top, base frame `(x, y)`.
    pub min: [f64; 2],
    pub max: [f64; 2],
}

impl Default for TableSpec {
    fn default() -> Self {
        Self {
            height: 0.0,
            min: [table::X_RANGE.0, table::Y_RANGE.0],
            max: [table::X_RANGE.1, table::Y_RANGE.1],
        }
    }
}

/// The fixtures the edge agent is given.
#[derive(Debug, Clone, PartialEq)]
pub struct Workcell {
    /// The file's `name`, or its stem.
    pub name: String,
    pub containers: Vec<ContainerSpec>,
    pub camera: CameraSpec,
    pub table: TableSpec,
}

impl Workcell {
    /// A work cell of these containers, the configured camera and the
    /// standard table.
    pub fn new(name: impl Into<String>, containers: Vec<ContainerSpec>) -> Self {
        Self {
            name: name.into(),
            containers,
            camera: CameraSpec::default(),
            table: TableSpec::default(),
        }
    }

    /// The containers as the wire describes them.
    pub fn container_states(&self) -> Vec<Container> {
        self.containers
            .iter()
            .map(ContainerSpec::to_protocol)
            .collect()
    }

    /// Reads and validates a workcell (or scenario) file.
    pub fn load(path: &Path) -> Result<Self, FileError> {
        let text = TomlCtx::read(path)?;
        Self::parse(&text, path)
    }

    /// Parses `text` as the workcell (or scenario) file `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, FileError> {
        let cx = TomlCtx { file: path, text };
        let raw: RawWorkcell = toml::from_str(text).map_err(|e| cx.toml_error(&e))?;
        objects::library::load_listed(&cx, &raw.libraries)?;
        let containers = parse_containers(&cx, &raw.container)?;
        if containers.is_empty() {
            return Err(FileError {
                file: path.to_owned(),
                line: None,
                field: "container".into(),
                message: "a work cell needs at least one [[container]]".into(),
            });
        }
        let camera = match &raw.camera {
            Some(c) => parse_camera(&cx, c)?,
            None => CameraSpec::default(),
        };
        let table = match &raw.table {
            Some(t) => parse_table(&cx, t, &containers)?,
            None => TableSpec::default(),
        };
        let name = match raw.name {
            Some(n) if !n.get_ref().trim().is_empty() => n.into_inner(),
            Some(n) => return Err(cx.err(n.span(), "name", "is empty")),
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "workcell".into()),
        };
        Ok(Self {
            name,
            containers,
            camera,
            table,
        })
    }
}

// ---- stage one ----

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWorkcell {
    #[serde(default)]
    name: Option<Spanned<String>>,
    #[serde(default)]
    container: Vec<Spanned<RawContainer>>,
    #[serde(default)]
    camera: Option<Spanned<RawCamera>>,
    #[serde(default)]
    table: Option<Spanned<RawTable>>,
    #[serde(default)]
    libraries: Vec<Spanned<String>>,
    // A scenario file's other keys: accepted, not read here.
    #[serde(default, rename = "description")]
    _description: Option<toml::Value>,
    #[serde(default, rename = "goal")]
    _goal: Option<toml::Value>,
    #[serde(default, rename = "object")]
    _object: Option<toml::Value>,
    #[serde(default, rename = "disturbance")]
    _disturbance: Option<toml::Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    width: Option<Spanned<u32>>,
    height: Option<u32>,
    fx: Option<f64>,
    fy: Option<f64>,
    cx: Option<f64>,
    cy: Option<f64>,
    pose: Option<Spanned<RawPose>>,
    eye: Option<Spanned<[f64; 3]>>,
    target: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPose {
    p: [f64; 3],
    q: [f64; 4],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTable {
    #[serde(default)]
    height: Option<Spanned<f64>>,
    #[serde(default)]
    min: Option<Spanned<[f64; 2]>>,
    #[serde(default)]
    max: Option<Spanned<[f64; 2]>>,
}

fn parse_camera(cx: &TomlCtx<'_>, c: &Spanned<RawCamera>) -> Result<CameraSpec, FileError> {
    let span = c.span();
    let r = c.get_ref();
    let parts = (r.width.as_ref(), r.height, r.fx, r.fy, r.cx, r.cy);
    let intrinsics = match parts {
        (None, None, None, None, None, None) => None,
        (Some(w), Some(h), Some(fx), Some(fy), Some(ccx), Some(ccy)) => {
            let width = *w.get_ref();
            if !(16..=8192).contains(&width) || !(16..=8192).contains(&h) {
                return Err(cx.err(
                    w.span(),
                    "camera.width",
                    format!("{width}×{h}: width and height must be 16 to 8192 pixels"),
                ));
            }
            let sane = |v: f64| v.is_finite() && v > 0.0;
            if !(sane(fx) && sane(fy)) {
                return Err(cx.err(span, "camera.fx", "fx and fy must be positive (pixels)"));
            }
            let inside =
                (0.0..=f64::from(width)).contains(&ccx) && (0.0..=f64::from(h)).contains(&ccy);
            if !inside {
                return Err(cx.err(
                    span,
                    "camera.cx",
                    format!("the principal point ({ccx}, {ccy}) is outside the {width}×{h} image"),
                ));
            }
            Some((width, h, fx, fy, ccx, ccy))
        }
        _ => {
            return Err(cx.err(
                span,
                "camera",
                "give all of width, height, fx, fy, cx, cy, or none of them",
            ));
        }
    };
    let base_from_camera = match (&r.pose, &r.eye, r.target) {
        (None, None, None) => None,
        (Some(p), None, None) => {
            let RawPose { p: t, q } = *p.get_ref();
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !t.iter().chain(&q).all(|v| v.is_finite()) || (n - 1.0).abs() > 1e-3 {
                return Err(cx.err(
                    p.span(),
                    "camera.pose",
                    format!(
                        "q = {q:?} must be a unit quaternion [x, y, z, w] (its norm is {n:.4})"
                    ),
                ));
            }
            Some(Isometry3::from_parts(
                Translation3::new(t[0], t[1], t[2]),
                UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
            ))
        }
        (None, Some(eye), Some(target)) => {
            let e = *eye.get_ref();
            let d = ((e[0] - target[0]).powi(2)
                + (e[1] - target[1]).powi(2)
                + (e[2] - target[2]).powi(2))
            .sqrt();
            if !e.iter().chain(&target).all(|v| v.is_finite()) || d < 0.05 {
                return Err(cx.err(
                    eye.span(),
                    "camera.eye",
                    "eye and target must be finite and at least 5 cm apart",
                ));
            }
            Some(look_at(Point3::from(e), Point3::from(target)))
        }
        _ => {
            return Err(cx.err(
                span,
                "camera.pose",
                "give either pose = { p, q } or eye and target",
            ));
        }
    };
    Ok(CameraSpec {
        intrinsics,
        base_from_camera,
    })
}

fn parse_table(
    cx: &TomlCtx<'_>,
    t: &Spanned<RawTable>,
    containers: &[ContainerSpec],
) -> Result<TableSpec, FileError> {
    let r = t.get_ref();
    let mut spec = TableSpec::default();
    if let Some(h) = &r.height {
        let v = *h.get_ref();
        if v != 0.0 {
            return Err(cx.err(
                h.span(),
                "table.height",
                format!(
                    "{v}: ProAct takes the robot base frame at table-top height (z = 0); \
                     give the camera pose and containers in that frame and set 0"
                ),
            ));
        }
    }
    let standard = TableSpec::default();
    for (name, given, slot) in [
        ("min", &r.min, &mut spec.min),
        ("max", &r.max, &mut spec.max),
    ] {
        if let Some(v) = given {
            let p = *v.get_ref();
            let inside = p.iter().all(|c| c.is_finite())
                && (standard.min[0]..=standard.max[0]).contains(&p[0])
                && (standard.min[1]..=standard.max[1]).contains(&p[1]);
            if !inside {
                return Err(cx.err(
                    v.span(),
                    format!("table.{name}"),
                    format!(
                        "{p:?} is outside the arm's workspace on the table (x {}..{}, y {}..{} m)",
                        standard.min[0], standard.max[0], standard.min[1], standard.max[1]
                    ),
                ));
            }
            *slot = p;
        }
    }
    if spec.min[0] >= spec.max[0] || spec.min[1] >= spec.max[1] {
        return Err(cx.err(
            t.span(),
            "table",
            format!("min {:?} must be below max {:?}", spec.min, spec.max),
        ));
    }
    for (i, c) in containers.iter().enumerate() {
        let inside = c.center[0] - c.size[0] / 2.0 >= spec.min[0]
            && c.center[0] + c.size[0] / 2.0 <= spec.max[0]
            && c.center[1] - c.size[1] / 2.0 >= spec.min[1]
            && c.center[1] + c.size[1] / 2.0 <= spec.max[1];
        if !inside {
            return Err(cx.err(
                t.span(),
                format!("container[{}].center", i + 1),
                format!("{} is not on the usable table top given in [table]", c.id),
            ));
        }
    }
    Ok(spec)
}

impl fmt::Display for Workcell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ids: Vec<&str> = self.containers.iter().map(|c| c.id.as_str()).collect();
        write!(f, "{} ({})", self.name, ids.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Workcell, FileError> {
        Workcell::parse(text, Path::new("cell.toml"))
    }

    const TWO: &str = r#"
[[container]]
id = "red_basket"
kind = "basket"
center = [0.45, 0.40]

[[container]]
id = "white_basket"
kind = "basket"
center = [0.45, -0.40]
"#;

    #[test]
    fn a_minimal_cell_has_its_containers_and_the_defaults() {
        let w = parse(TWO).expect("valid");
        assert_eq!(w.name, "cell");
        assert_eq!(w.containers.len(), 2);
        assert_eq!(w.camera, CameraSpec::default());
        assert_eq!(w.table, TableSpec::default());
        let c = w.container_states();
        assert_eq!(c[0].id.as_str(), "red_basket");
        assert!(c[0].max[2] > 0.0);
    }

    #[test]
    fn camera_pose_and_intrinsics_override_the_default() {
        let text = format!(
            "{TWO}\n[camera]\nwidth = 320\nheight = 240\nfx = 300.0\nfy = 300.0\ncx = 160.0\ncy = 120.0\n\
             pose = {{ p = [1.0, 0.1, 0.9], q = [0.0, 0.0, 0.0, 1.0] }}\n"
        );
        let w = parse(&text).expect("valid");
        let c = w.camera.camera(Camera::default_tabletop());
        assert_eq!((c.width, c.height, c.fx), (320, 240, 300.0));
        assert!((c.base_from_camera.translation.vector.y - 0.1).abs() < 1e-12);
    }

    #[test]
    fn bad_files_name_line_and_field() {
        let cases: [(&str, &str, usize); 6] = [
            (
                "[[container]]\nid = \"a\"\nkind = \"bucket\"\ncenter = [0.4, 0.0]\n",
                "container[1].kind",
                3,
            ),
            (
                "[[container]]\nid = \"a\"\nkind = \"basket\"\ncenter = [2.0, 0.0]\n",
                "container[1].center",
                4,
            ),
            (
                "[[container]]\nid = \"a\"\nkind = \"basket\"\ncenter = [0.4, 0.0]\n[camera]\nwidth = 640\n",
                "camera",
                5,
            ),
            (
                "[[container]]\nid = \"a\"\nkind = \"basket\"\ncenter = [0.4, 0.0]\n[camera]\npose = { p = [1.0, 0.0, 1.0], q = [0.0, 0.0, 0.0, 2.0] }\n",
                "camera.pose",
                6,
            ),
            (
                "[[container]]\nid = \"a\"\nkind = \"basket\"\ncenter = [0.4, 0.0]\n[table]\nheight = 0.7\n",
                "table.height",
                6,
            ),
            (
                "[[container]]\nid = \"a\"\nkind = \"basket\"\ncentre = [0.4, 0.0]\n",
                "toml",
                4,
            ),
        ];
        for (text, field, line) in cases {
            let e = parse(text).expect_err(text);
            assert_eq!(e.field, field, "{e}");
            assert_eq!(e.line, Some(line), "{e}");
            assert!(e.to_string().starts_with("cell.toml:"), "{e}");
        }
        let e = parse("name = \"x\"\n").expect_err("no containers");
        assert_eq!(e.field, "container");
    }

    #[test]
    fn the_shipped_example_parses_and_states_the_defaults() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/workcell.toml");
        let w = Workcell::load(&p).expect("config/workcell.toml is valid");
        assert_eq!(w.name, "tabletop");
        assert_eq!(w.table, TableSpec::default());
        let c = w.camera.camera(Camera::default_tabletop());
        assert_eq!(
            c,
            Camera::default_tabletop(),
            "the example's camera is the default one"
        );
    }

    #[test]
    fn a_scenario_file_is_a_workcell() {
        let text = format!(
            "name = \"S9\"\ndescription = \"d\"\ngoal = {{ text = \"sort\" }}\n{TWO}\n[[object]]\nkind = \"cube\"\nat = [0.3, 0.0]\n"
        );
        let w = parse(&text).expect("scenario accepted");
        assert_eq!(w.name, "S9");
        assert_eq!(w.containers.len(), 2);
    }
}
