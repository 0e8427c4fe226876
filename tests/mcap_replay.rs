//! `proact perceive --mcap`: a rosbag2 bag written by an outside writer
//! (Python `rosbags`, MCAP storage — what `ros2 bag record -s mcap` makes)
//! from frames the simulator rendered is replayed through the state
//! estimator, which finds the scene's objects where they are.
//!
//! Needs `.venv` with `rosbags` (scripts/setup-onnx.sh installs it; CI's
//! scripts/test.sh sets PROACT_REQUIRE_ROSBAGS=1 so that a missing one
//! fails instead of skipping).

use std::path::{Path, PathBuf};
use std::process::Command;

use proact_model::camera::Camera;
use proact_protocol::EnvState;
use proact_sim::render::{Frame, OBJECT_BASE, Renderer};
use proact_sim::world::World;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The project's Python with `rosbags`, if set up.
fn python() -> Option<PathBuf> {
    let py = root().join(".venv/bin/python");
    let ok = py.exists()
        && Command::new(&py)
            .args(["-c", "import rosbags.rosbag2"])
            .status()
            .is_ok_and(|s| s.success());
    if ok {
        return Some(py);
    }
    assert!(
        std::env::var_os("PROACT_REQUIRE_ROSBAGS").is_none(),
        "PROACT_REQUIRE_ROSBAGS is set but .venv has no rosbags (scripts/setup-onnx.sh)"
    );
    eprintln!("skipped: .venv has no rosbags (scripts/setup-onnx.sh installs it)");
    None
}

fn write_raw<T: Copy>(path: &Path, v: &[T], bytes: impl Fn(T) -> Vec<u8>) {
    let data: Vec<u8> = v.iter().flat_map(|x| bytes(*x)).collect();
    std::fs::write(path, data).expect("raw frame written");
}

/// Renders `world` `n` times 1/15 s apart into `dir` (raw files + meta.json).
fn frames(world: &World, camera: &Camera, dir: &Path, n: usize) {
    let mut renderer = Renderer::new(*camera, 0.0, 1);
    let mut frame = Frame::new(camera.width, camera.height);
    let mut list = Vec::new();
    for k in 0..n {
        renderer.render(world, &mut frame);
        let (rgb, depth, inst) = (format!("rgb{k}"), format!("depth{k}"), format!("inst{k}"));
        std::fs::write(dir.join(&rgb), &frame.rgb).expect("rgb written");
        write_raw(&dir.join(&depth), &frame.depth, |d: f32| {
            d.to_le_bytes().to_vec()
        });
        write_raw(&dir.join(&inst), &frame.instance, |i: u32| {
            i.to_le_bytes().to_vec()
        });
        let labels: serde_json::Map<String, serde_json::Value> = world
            .objects
            .iter()
            .map(|o| (o.uid.to_string(), o.kind.label.into()))
            .collect();
        list.push(serde_json::json!({
            "t": k as f64 / 15.0, "rgb": rgb, "depth": depth, "instance": inst, "labels": labels
        }));
    }
    let p = camera.base_from_camera.translation.vector;
    let q = camera.base_from_camera.rotation.coords;
    let meta = serde_json::json!({
        "width": camera.width, "height": camera.height,
        "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy,
        "pose": { "p": [p.x, p.y, p.z], "q": [q.x, q.y, q.z, q.w] },
        "base_frame": "fr3_link0",
        "object_base": OBJECT_BASE,
        "frames": list,
    });
    std::fs::write(dir.join("meta.json"), meta.to_string()).expect("meta written");
}

fn perceive(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_proact"))
        .args([
            "--set",
            "ros2.sim_truth_topic=\"/proact_sim/instance\"",
            "perceive",
        ])
        .args(args)
        .output()
        .expect("proact runs")
}

#[test]
fn a_rosbag2_mcap_written_by_rosbags_is_perceived_like_the_live_camera() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = proact_sim::builtin("S1").expect("S1");
    let world = World::new(&scenario, 30.0);
    let camera = Camera::default_tabletop();
    let raw = dir.path().join("raw");
    std::fs::create_dir_all(&raw).expect("raw dir");
    frames(&world, &camera, &raw, 4);
    let bag = dir.path().join("bag");
    let status = Command::new(&py)
        .arg(root().join("scripts/ros2_rosbags.py"))
        .arg("bag")
        .arg(&bag)
        .arg(&raw)
        .status()
        .expect("python runs");
    assert!(status.success(), "rosbags wrote the bag");
    let out = dir.path().join("out");
    let workcell = root().join("config/scenarios/S1.toml");
    let o = perceive(&[
        "--mcap",
        bag.to_str().expect("utf-8"),
        "--workcell",
        workcell.to_str().expect("utf-8"),
        "--at-time",
        "0.2",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{text}");
    assert!(text.contains("camera pose from /tf_static"), "{text}");
    assert!(text.contains("in 4 frames"), "every frame replayed: {text}");
    let state: EnvState =
        serde_json::from_slice(&std::fs::read(out.join("state.json")).expect("state.json written"))
            .expect("an EnvState");
    assert!(out.join("augmented.jpg").exists());
    let truth = world.truth(&state.robot, 0);
    assert_eq!(state.objects.len(), truth.objects.len(), "{text}");
    for t in &truth.objects {
        let found = state.objects.iter().any(|o| {
            let d: f64 = (0..3)
                .map(|i| (o.pose.p[i] - t.pose.p[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            o.label == t.label && o.location == t.location && d < 0.02
        });
        assert!(
            found,
            "{} at {:?} ({}) perceived: {text}",
            t.label,
            t.pose.p,
            t.location.as_str()
        );
    }
    // The same bag through the edge (`edge.camera = "mcap"`): it replays
    // at the recorded pace with no arm, publishes what it perceives, and
    // exits 0 when the recording ends.
    let edge = Path::new(env!("CARGO_BIN_EXE_proact")).with_file_name("proact-edge");
    let o = Command::new(&edge)
        .arg("--config")
        .arg(root().join("config/edge.toml"))
        .args([
            "--set",
            "zenoh.mode=\"peer\"",
            "--set",
            "zenoh.connect=[]",
            "--set",
            "zenoh.listen=[]",
            "--set",
            "edge.camera=\"mcap\"",
            "--set",
            &format!("mcap.file={:?}", bag.to_str().expect("utf-8")),
            "--set",
            "ros2.sim_truth_topic=\"/proact_sim/instance\"",
            "--once",
            "--workcell",
        ])
        .arg(&workcell)
        .env("RUST_LOG", "info")
        .output()
        .expect("proact-edge runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains("replaying") && text.contains("pose from /tf_static"),
        "{text}"
    );
}

#[test]
fn recordings_that_cannot_be_replayed_are_refused_naming_file_and_topic() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("out");
    // Not an MCAP file.
    let bogus = dir.path().join("notes.mcap");
    std::fs::write(&bogus, "these are not the bytes you are looking for").expect("written");
    let o = perceive(&[
        "--mcap",
        bogus.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("notes.mcap") && err.contains("MCAP"), "{err}");
    // A missing file.
    let o = perceive(&[
        "--mcap",
        "/nonexistent/bag.mcap",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("/nonexistent/bag.mcap"), "{err}");
    // A real MCAP without the camera topics (a ProAct planner recording has
    // none): the topic is named.
    let rec = dir.path().join("empty.mcap");
    {
        let f = std::fs::File::create(&rec).expect("create");
        let mut w = mcap::Writer::new(std::io::BufWriter::new(f)).expect("writer");
        let ch = w
            .add_channel(0, "/chatter", "cdr", &Default::default())
            .expect("channel");
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 0,
                log_time: 1,
                publish_time: 1,
            },
            b"\x00\x01\x00\x00\x00\x00\x00\x00",
        )
        .expect("message");
        w.finish().expect("finish");
    }
    let o = perceive(&[
        "--mcap",
        rec.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("/camera/camera/color/camera_info") && err.contains("/chatter"),
        "{err}"
    );
}
