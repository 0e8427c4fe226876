//! Geometry tests of the renderer, not pixel hashes.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proact_model::arm;
use proact_model::camera::Camera;
use proact_model::ik;
use proact_sim::render::{Frame, Instance, Renderer};
use proact_sim::scenario::Scenario;
use proact_sim::world::World;

fn one_cube() -> World {
    let text = r#"name = "cube"
goal = { text = "t", assign = { "*" = "red_basket" } }
[[container]]
id = "red_basket"
kind = "basket"
center = [0.45, 0.40]
[[object]]
kind = "cube"
at = [0.45, 0.0]
"#;
    let s = Scenario::parse(text, Path::new("cube.toml")).expect("valid");
    let mut w = World::new(&s, 30.0);
    // Swing the arm to the side, out of the top-down view of the cube.
    w.set_joints([1.4, -0.6, 0.0, -2.4, 0.0, 1.8, 0.8]);
    w
}

fn top_down(height_above_top: f64) -> Camera {
    // The cube's top face is at z = 0.05.
    Camera::d435_looking_at(
        Point3::new(0.45, 0.0, 0.05 + height_above_top),
        Point3::new(0.45, 0.0, 0.0),
    )
}

fn render(w: &World, cam: Camera) -> Frame {
    let mut r = Renderer::new(cam, 0.0, 0);
    let mut f = Frame::new(cam.width, cam.height);
    r.render(w, &mut f);
    f
}

#[test]
fn depth_at_the_projected_centre_is_the_camera_distance() {
    let w = one_cube();
    for h in [0.5, 0.8, 1.1] {
        let cam = top_down(h);
        let f = render(&w, cam);
        let top = cam.to_camera(&Point3::new(0.45, 0.0, 0.05));
        let (u, v) = cam.project(&top).expect("in front");
        let d = f.depth[f.index(u as u32, v as u32)];
        assert!((f64::from(d) - h).abs() < 0.002, "at {h} m: depth {d}");
        assert_eq!(f.instance_at(u as u32, v as u32), Instance::Object(1));
    }
    // And from the default, oblique camera: the depth at the cube's centre
    // pixel back-projects onto the cube's surface.
    let cam = Camera::default_tabletop();
    let f = render(&w, cam);
    let c = cam.to_camera(&Point3::new(0.45, 0.0, 0.025));
    let (u, v) = cam.project(&c).expect("in front");
    let d = f64::from(f.depth[f.index(u as u32, v as u32)]);
    let p = cam.back_project(u.floor() + 0.5, v.floor() + 0.5, d);
    let inside =
        (p.x - 0.45).abs() <= 0.0252 && p.y.abs() <= 0.0252 && (-0.001..=0.0502).contains(&p.z);
    assert!(inside, "{p:?} is not on the cube");
}

#[test]
fn a_5cm_cube_at_08m_covers_its_analytic_area() {
    let cam = top_down(0.8);
    let f = render(&one_cube(), cam);
    let pixels = f
        .instance
        .iter()
        .filter(|&&i| Instance::decode(i) == Instance::Object(1))
        .count() as f64;
    let analytic = (cam.fx * 0.05 / 0.8) * (cam.fy * 0.05 / 0.8);
    assert!(
        (pixels - analytic).abs() / analytic < 0.10,
        "{pixels} px vs {analytic:.0}"
    );
}

#[test]
fn an_object_under_the_gripper_is_occluded() {
    let mut w = one_cube();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let above = Isometry3::from_parts(Translation3::new(0.45, 0.0, 0.12), down);
    let q = ik::solve(&above, &arm::ready()).expect("reachable");
    w.set_joints(q);
    let cam = top_down(0.8);
    let f = render(&w, cam);
    let centre = cam
        .project(&cam.to_camera(&Point3::new(0.45, 0.0, 0.05)))
        .expect("front");
    let seen = f.instance_at(centre.0 as u32, centre.1 as u32);
    assert!(
        matches!(seen, Instance::Gripper | Instance::ArmLink(_)),
        "{seen:?}"
    );
    // Without the arm there, the cube is what the pixel shows.
    let f = render(&one_cube(), cam);
    assert_eq!(
        f.instance_at(centre.0 as u32, centre.1 as u32),
        Instance::Object(1)
    );
}

#[test]
fn the_default_camera_sees_the_whole_workspace() {
    let s = Scenario::load(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1");
    let w = World::new(&s, 30.0);
    let f = render(&w, Camera::default_tabletop());
    for o in &w.objects {
        let n = f
            .instance
            .iter()
            .filter(|&&i| Instance::decode(i) == Instance::Object(o.uid))
            .count();
        assert!(n > 200, "{} shows only {n} pixels", o.kind.label);
    }
    for i in 0..w.containers.len() {
        assert!(
            f.instance
                .iter()
                .any(|&v| Instance::decode(v) == Instance::Container(i))
        );
    }
    // Colours stay recognisable: the red basket's pixels are red-dominant.
    let (mut r, mut g, mut n) = (0u64, 0u64, 0u64);
    for (k, &v) in f.instance.iter().enumerate() {
        if Instance::decode(v) == Instance::Container(0) {
            r += u64::from(f.rgb[3 * k]);
            g += u64::from(f.rgb[3 * k + 1]);
            n += 1;
        }
    }
    assert!(
        n > 0 && r > 2 * g,
        "red basket mean r {} g {}",
        r / n.max(1),
        g / n.max(1)
    );
}

#[test]
fn rendering_is_deterministic_and_noise_is_seeded() {
    let w = one_cube();
    let cam = Camera::default_tabletop();
    assert_eq!(render(&w, cam), render(&w, cam));
    let noisy = |seed| {
        let mut r = Renderer::new(cam, 0.002, seed);
        let mut f = Frame::new(cam.width, cam.height);
        r.render(&w, &mut f);
        f
    };
    let (a, b, c) = (noisy(7), noisy(7), noisy(8));
    assert_eq!(a.depth, b.depth);
    assert_ne!(a.depth, c.depth);
    let clean = render(&w, cam);
    let err: f64 = clean
        .depth
        .iter()
        .zip(&a.depth)
        .filter(|(d, _)| **d > 0.0)
        .map(|(d, n)| f64::from(n - d).abs())
        .sum::<f64>()
        / clean.depth.iter().filter(|d| **d > 0.0).count() as f64;
    assert!(err > 0.0005 && err < 0.01, "mean |noise| {err}");
}

#[test]
fn frames_drawn_over_the_cached_table_equal_fresh_ones() {
    // The table and containers are drawn once and only what moved is
    // restored from that cache: every frame of a moving arm carrying
    // nothing, then a removed basket, must equal a render from scratch.
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml"),
    )
    .expect("S1")
        + "\n[[disturbance]]\nwhen = { time_s = 0.2 }\nremove = { container = \"red_basket\" }\n";
    let s = Scenario::parse(&text, Path::new("S1-red.toml")).expect("valid");
    let mut w = World::new(&s, 30.0);
    let cam = Camera::default_tabletop();
    let mut r = Renderer::new(cam, 0.0, 0);
    let mut f = Frame::new(cam.width, cam.height);
    let q0 = w.q;
    for k in 0..12 {
        let mut q = q0;
        q[0] += 0.15 * f64::from(k);
        q[3] += 0.05 * f64::from(k);
        w.set_joints(q);
        w.tick();
        r.render(&w, &mut f);
        assert!(
            f == render(&w, cam),
            "frame {k} differs from a fresh render"
        );
    }
    assert!(!w.present[0], "the red basket went at 0.2 s");
}
