//! A site's own objects from files (contract §11): three kinds whose meshes
//! the test writes — a can as binary STL, a hex nut as OBJ, a brick as
//! ascii PLY — in a library the scenario names. Each is rendered, perceived
//! within 2 cm of the truth from its mesh, and sorted by its category.
mod rig;
#[path = "agent/support.rs"]
#[allow(dead_code)]
mod support;

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Point3, Vector3};
use proact_edge::monitor::MonitorMode;
use proact_edge::perception::estimator::EstimatorParams;
use proact_edge::perception::pose::{self, Model};
use proact_edge::perception::segment::ErrorModel;
use proact_model::mesh::{self, Mesh};
use proact_sim::scenario::Scenario;

fn stl_binary(m: &Mesh, path: &Path) {
    let mut b = vec![0u8; 80];
    b.extend((m.triangles.len() as u32).to_le_bytes());
    for t in &m.triangles {
        let [p, q, r] = t.map(|i| m.vertices[i as usize]);
        let n = (q - p).cross(&(r - p)).normalize();
        for v in [n, p.coords, q.coords, r.coords] {
            for c in [v.x, v.y, v.z] {
                b.extend((c as f32).to_le_bytes());
            }
        }
        b.extend([0u8; 2]);
    }
    std::fs::write(path, b).expect("stl");
}

fn obj(m: &Mesh, path: &Path) {
    let mut s = String::from("# a hex nut\n");
    for v in &m.vertices {
        let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
    }
    for t in &m.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    std::fs::write(path, s).expect("obj");
}

fn ply_ascii(m: &Mesh, path: &Path) {
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        m.vertices.len(),
        m.triangles.len()
    );
    for v in &m.vertices {
        let _ = writeln!(s, "{} {} {}", v.x, v.y, v.z);
    }
    for t in &m.triangles {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    std::fs::write(path, s).expect("ply");
}

/// A hexagonal prism `across` corners, `h` high, base on z = 0.
fn hex_prism(across: f64, h: f64) -> Mesh {
    let r = across / 2.0;
    let ring = |z: f64| -> Vec<Point3<f64>> {
        (0..6)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_3 * f64::from(k);
                Point3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    };
    let mut m = Mesh::empty();
    m.vertices.extend(ring(0.0));
    m.vertices.extend(ring(h));
    m.vertices.push(Point3::new(0.0, 0.0, 0.0));
    m.vertices.push(Point3::new(0.0, 0.0, h));
    for j in 0..6u32 {
        let k = (j + 1) % 6;
        m.triangles.push([j, k, 6 + k]);
        m.triangles.push([j, 6 + k, 6 + j]);
        m.triangles.push([12, k, j]);
        m.triangles.push([13, 6 + j, 6 + k]);
    }
    m
}

/// The library and a scenario naming it, in `dir`.
fn site(dir: &Path) -> Scenario {
    let base = |m: Mesh| {
        let (lo, _) = m.bounds();
        m.translated(Vector3::new(0.0, 0.0, -lo.z))
    };
    stl_binary(&base(mesh::cylinder(0.033, 0.11, 32)), &dir.join("can.stl"));
    obj(&hex_prism(0.06, 0.035), &dir.join("nut.obj"));
    // In millimetres: the library scales it.
    let mut brick = base(mesh::cuboid([0.07, 0.045, 0.035]));
    for v in &mut brick.vertices {
        v.coords *= 1000.0;
    }
    ply_ascii(&brick, &dir.join("brick.ply"));
    std::fs::create_dir_all(dir.join("cell")).expect("dir");
    std::fs::write(
        dir.join("objects.toml"),
        r#"
[[kind]]
name = "lab_can"
category = "food"
mesh = "can.stl"
color = [190, 40, 30]

[[kind]]
name = "lab_nut"
category = "lab_parts"
mesh = "nut.obj"
color = [120, 120, 130]

[[kind]]
name = "lab_brick"
category = "lab_parts"
mesh = "brick.ply"
scale = 0.001
color = [30, 140, 60]
"#,
    )
    .expect("library");
    let scenario = r#"
name = "site-objects"
libraries = ["../objects.toml"]
goal = { text = "Food into the red_basket, lab parts into the white_basket.",
         assign = { food = "red_basket", lab_parts = "white_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.45, 0.40]

[[container]]
id = "white_basket"
kind = "basket"
color = [235, 235, 235]
center = [0.45, -0.40]

[[object]]
kind = "lab_can"
at = [0.36, -0.10]

[[object]]
kind = "lab_nut"
at = [0.50, 0.05]
yaw_deg = 20

[[object]]
kind = "lab_brick"
at = [0.35, 0.14]
yaw_deg = 35

[[object]]
kind = "cube"
at = [0.56, -0.15]
"#;
    let path = dir.join("cell/site.toml");
    std::fs::write(&path, scenario).expect("scenario");
    Scenario::load(&path).expect("a valid scenario with its library")
}

#[test]
fn objects_from_stl_obj_and_ply_files_are_perceived_and_sorted() {
    let dir = tempfile::tempdir().expect("dir");
    let s = site(dir.path());
    assert_eq!(s.libraries.len(), 1);
    let can = proact_model::objects::object("lab_can").expect("registered");
    assert_eq!(can.symmetry, proact_model::objects::Symmetry::Cylinder);
    let brick = proact_model::objects::object("lab_brick").expect("registered");
    assert!((brick.size()[0] - 0.07).abs() < 1e-6, "{:?}", brick.size());

    // Perceived from the rendered frames, poses fitted to the meshes.
    let mut rig = rig::Rig::new(&s, EstimatorParams::default(), ErrorModel::default());
    rig.idle(2);
    let tracks = rig.est.tracks();
    assert_eq!(tracks.len(), 4, "every object tracked");
    for t in tracks {
        let truth = rig.world.object(rig.ids[&t.id]).expect("present");
        assert_eq!(t.label(), truth.kind.label);
        let model = Model::of(truth.kind);
        let (dp, _) = pose::pose_error(&model, &t.pose, &truth.pose);
        assert!(dp <= 0.02, "{}: off by {dp:.4} m", truth.kind.label);
    }
    // The state carries the categories the catalog does not know.
    let state = rig.est.state(&rig.robot, 0);
    let nut = state
        .objects
        .iter()
        .find(|o| o.label == "lab_nut")
        .expect("nut");
    assert_eq!(nut.category.as_deref(), Some("lab_parts"));
    let cube = state
        .objects
        .iter()
        .find(|o| o.label == "cube")
        .expect("cube");
    assert_eq!(cube.category, None, "the catalog's kinds as before");

    // Sorted by category, the real hand modelled, nothing touched.
    let mut cfg = support::config(MonitorMode::Continuous);
    cfg.motion.hand = proact_edge::collision::HandModel::Described;
    let out = support::rig(cfg, &s).run(&mut support::Instant::default());
    assert!(out.success, "{out:?}");
    // The cube (a shape) is in no category the goal assigns: it stays.
    assert_eq!(out.steps, 6, "three picks, three places: {out:?}");
    assert_eq!(out.contacts, 0, "{:?}", out.contact_pairs);
}
