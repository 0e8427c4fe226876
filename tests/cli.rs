//! The `proact` CLI as a user runs it: `proact goal` against a stand-in
//! robot on a real Zenoh session on loopback (its liveliness token and a
//! subscriber on its goal key), `proact render`, bad input and configs.

use std::process::Command;
use std::time::Duration;

use proact_protocol::{Goal, decode};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn proact() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_proact"));
    c.env_remove("RUST_LOG");
    c
}

async fn robot_session(port: u16) -> zenoh::Session {
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"peer\"").expect("mode");
    cfg.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .expect("listen");
    cfg.insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    tokio::time::timeout(Duration::from_secs(10), zenoh::open(cfg))
        .await
        .expect("open in time")
        .expect("session")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn goal_reaches_a_live_robot() {
    let port = free_port();
    let robot = robot_session(port).await;
    let _token = robot
        .liveliness()
        .declare_token("proact/robots/r7/alive")
        .await
        .expect("token");
    let sub = robot
        .declare_subscriber("proact/robots/r7/goal")
        .await
        .expect("subscriber");

    let out = tokio::task::spawn_blocking(move || {
        proact()
            .args(["goal", "--robot", "r7", "--assign", "*=white_basket"])
            .args([
                "--set",
                &format!("zenoh.connect=[\"tcp/127.0.0.1:{port}\"]"),
            ])
            .arg("Put everything in the white_basket.")
            .output()
            .expect("runs")
    })
    .await
    .expect("joined");
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    let sample = tokio::time::timeout(Duration::from_secs(10), sub.recv_async())
        .await
        .expect("goal arrives in time")
        .expect("sample");
    let goal: Goal = decode(&sample.payload().to_bytes()).expect("a valid Goal");
    assert_eq!(goal.text, "Put everything in the white_basket.");
    assert_eq!(
        goal.target_for("food").map(|c| c.as_str()),
        Some("white_basket")
    );
    robot.close().await.expect("close");
}

#[test]
fn goal_to_an_absent_robot_fails_with_exit_1() {
    let port = free_port();
    let out = proact()
        .args(["goal", "--robot", "ghost", "--wait", "0.5"])
        .args([
            "--set",
            &format!("zenoh.connect=[\"tcp/127.0.0.1:{port}\"]"),
        ])
        .arg("anything")
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("robot ghost is not alive"), "{err}");
}

#[test]
fn bad_input_exits_2_with_the_reason() {
    for (args, expected) in [
        (vec!["goal", "--robot", "r/1", "x"], "--robot \"r/1\""),
        (
            vec!["goal", "--robot", "r1", "--assign", "food", "x"],
            "expected CATEGORY=CONTAINER",
        ),
        (
            vec!["goal", "--robot", "r1", "--assign", "food=table", "x"],
            "reserved",
        ),
        (vec!["goal", "--robot", "r1", ""], "Goal.text: is empty"),
        (
            vec!["--set", "edge.monitor=always", "config"],
            "key `edge.monitor`",
        ),
        (
            vec!["--config", "/nonexistent.toml", "config"],
            "cannot read config file",
        ),
        (
            vec!["router", "--listen", "nowhere"],
            "--listen \"nowhere\"",
        ),
        (
            vec!["fleet", "--scenarios", "S1", "--soak", "0"],
            "--soak 0: expected seconds > 0",
        ),
        (
            vec!["fleet", "--scenarios", "S1", "--stagger=-1"],
            "--stagger -1: expected seconds",
        ),
    ] {
        let out = proact().args(&args).output().expect("runs");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{args:?}: {err}");
    }
}

#[test]
fn shipped_configs_validate() {
    let root = env!("CARGO_MANIFEST_DIR");
    for file in ["config/edge.toml", "config/cloud.toml"] {
        let out = proact()
            .args(["--config", &format!("{root}/{file}"), "config"])
            .output()
            .expect("runs");
        assert!(
            out.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn render_writes_three_images_and_refuses_bad_scenarios() {
    let dir = tempfile::tempdir().expect("tempdir");
    let root = env!("CARGO_MANIFEST_DIR");
    let out = proact()
        .args([
            "render",
            "--scenario",
            &format!("{root}/config/scenarios/S7.toml"),
        ])
        .args([
            "--out",
            &dir.path().display().to_string(),
            "--at-time",
            "0.5",
        ])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for name in ["rgb.png", "depth.png", "ids.png", "depth_mm.png"] {
        let bytes = std::fs::read(dir.path().join(name)).expect(name);
        assert!(bytes.starts_with(b"\x89PNG"), "{name} is a PNG");
    }
    // Metric depth: 16-bit mm, the table 0.6–2 m from the camera.
    let depth = image::open(dir.path().join("depth_mm.png")).expect("decodes");
    let depth = depth.as_luma16().expect("16-bit grey");
    let mid = depth.get_pixel(depth.width() / 2, depth.height() * 3 / 4)[0];
    assert!((600..2000).contains(&mid), "{mid} mm");
    // The camera comes from config.
    let small = dir.path().join("small");
    let out = proact()
        .args([
            "render",
            "--scenario",
            &format!("{root}/config/scenarios/S1.toml"),
        ])
        .args(["--out", &small.display().to_string()])
        .args([
            "--set",
            "sim.camera.width=320",
            "--set",
            "sim.camera.height=240",
        ])
        .args([
            "--set",
            "sim.camera.cx=160",
            "--set",
            "sim.camera.cy=120",
            "--set",
            "sim.camera.fx=300.0",
            "--set",
            "sim.camera.fy=300.0",
        ])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = std::fs::read(small.join("rgb.png")).expect("rgb.png");
    let (w, h) = (
        u32::from_be_bytes([png[16], png[17], png[18], png[19]]),
        u32::from_be_bytes([png[20], png[21], png[22], png[23]]),
    );
    assert_eq!((w, h), (320, 240));
    let out = proact()
        .args([
            "render",
            "--scenario",
            &format!("{root}/config/scenarios/S1.toml"),
            "--out",
            "/tmp/never",
        ])
        .args(["--set", "sim.camera.cx=900"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("key `sim.camera.cx`"));

    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        "name = \"x\"\ngoal = { text = \"t\" }\n[[object]]\nkind = \"unicorn\"\nat = [0.5, 0.0]\n",
    )
    .expect("write");
    let out = proact()
        .args([
            "render",
            "--scenario",
            &bad.display().to_string(),
            "--out",
            "/tmp/never",
        ])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml:4: object[1].kind: unknown object kind \"unicorn\""),
        "{err}"
    );
}

#[test]
fn perceive_writes_the_perceived_state_the_image_and_the_truth() {
    let dir = tempfile::tempdir().expect("tempdir");
    let root = env!("CARGO_MANIFEST_DIR");
    // S1 plus an apple that appears at t = 0.5 s.
    let scenario = dir.path().join("S1-apple.toml");
    let text = std::fs::read_to_string(format!("{root}/config/scenarios/S1.toml")).expect("S1")
        + "\n[[disturbance]]\nwhen = { time_s = 0.5 }\nadd = { kind = \"apple\", at = [0.66, 0.18] }\n";
    std::fs::write(&scenario, text).expect("write");
    let out_dir = dir.path().join("out");
    let out = proact()
        .args(["perceive", "--scenario", &scenario.display().to_string()])
        .args(["--out", &out_dir.display().to_string(), "--at-time", "1.0"])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read = |name: &str| {
        let bytes = std::fs::read(out_dir.join(name)).expect(name);
        decode::<proact_protocol::EnvState>(&bytes).expect("a valid EnvState")
    };
    let (state, truth) = (read("state.json"), read("truth.json"));
    assert_eq!(state.objects.len(), 5, "four objects and the apple");
    assert_eq!(truth.objects.len(), 5);
    assert_eq!(state.containers, truth.containers);
    for t in &truth.objects {
        let p = state
            .objects
            .iter()
            .filter(|o| o.label == t.label)
            .map(|o| {
                let d: f64 = (0..3).map(|k| (o.pose.p[k] - t.pose.p[k]).powi(2)).sum();
                d.sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(p < 0.01, "{} perceived {p:.4} m from the truth", t.label);
    }
    let jpg = std::fs::read(out_dir.join("augmented.jpg")).expect("augmented.jpg");
    assert!(jpg.starts_with(&[0xff, 0xd8]), "a JPEG");

    // PNG when the config says so; bad input exits 2.
    let out = proact()
        .args([
            "perceive",
            "--scenario",
            &format!("{root}/config/scenarios/S3.toml"),
        ])
        .args(["--out", &out_dir.display().to_string()])
        .args(["--set", "edge.image_format=png"])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = std::fs::read(out_dir.join("augmented.png")).expect("augmented.png");
    assert!(png.starts_with(b"\x89PNG"));
    let out = proact()
        .args([
            "perceive",
            "--scenario",
            &format!("{root}/config/scenarios/S3.toml"),
        ])
        .args(["--out", &out_dir.display().to_string(), "--at-time", "-1"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn demo_runs_a_closed_loop_episode_over_zenoh_and_exits_0() {
    let out = proact()
        .args(["demo", "--scenario", "S3"])
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("S3: goal reached"), "{stdout}");
    assert!(stdout.contains("plan #1 adopted"), "{stdout}");
    assert!(
        stdout.contains("Φ: object_added"),
        "S3's disturbance is seen: {stdout}"
    );
    assert!(
        stdout.contains("efficiency 100 %"),
        "the summary measures efficiency: {stdout}"
    );
    let out = proact()
        .args(["demo", "--scenario", "S99"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("S99"));
}

#[test]
fn router_relays_between_clients_and_stops_on_sigterm() {
    let port = free_port();
    let mut router = proact()
        .args(["router", "--listen", &format!("tcp/127.0.0.1:{port}")])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("starts");
    let client = |port: u16| {
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"client\"").expect("mode");
        c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
            .expect("connect");
        c.insert_json5(
            "connect/timeout_ms",
            "{ router: 10000, peer: 10000, client: 10000 }",
        )
        .expect("timeout");
        c.insert_json5("scouting/multicast/enabled", "false")
            .expect("scouting");
        c
    };
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let got = rt.block_on(async {
        let a = tokio::time::timeout(Duration::from_secs(15), zenoh::open(client(port)))
            .await
            .expect("in time")
            .expect("client a connects to the router");
        let b = tokio::time::timeout(Duration::from_secs(15), zenoh::open(client(port)))
            .await
            .expect("in time")
            .expect("client b connects to the router");
        let sub = b
            .declare_subscriber("proact/robots/r1/state")
            .await
            .expect("subscribes");
        tokio::time::sleep(Duration::from_millis(300)).await;
        a.put("proact/robots/r1/state", "{}").await.expect("puts");
        let got = tokio::time::timeout(Duration::from_secs(5), sub.recv_async()).await;
        let _ = a.close().await;
        let _ = b.close().await;
        got.is_ok_and(|s| s.is_ok())
    });
    assert!(
        got,
        "a client's put reached the other client through the router"
    );
    let term = Command::new("kill")
        .args(["-TERM", &router.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(term.success());
    let status = router.wait().expect("router exits");
    assert!(status.success(), "exit 0 on SIGTERM: {status:?}");
    let mut out = String::new();
    if let Some(mut o) = router.stdout.take() {
        let _ = std::io::Read::read_to_string(&mut o, &mut out);
    }
    assert!(out.contains("listening on"), "{out}");
}

#[test]
fn dataset_writes_a_yolo_seg_folder_whose_labels_match_its_masks() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = proact()
        .args([
            "dataset",
            "--frames",
            "4",
            "--seed",
            "3",
            "--val-every",
            "2",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("4 frames") && stdout.contains("2 train, 2 val"),
        "{stdout}"
    );
    let yaml = std::fs::read_to_string(dir.path().join("data.yaml")).expect("data.yaml");
    assert!(
        yaml.contains("train: images/train") && yaml.contains("  7: mug"),
        "{yaml}"
    );
    let manifest = std::fs::read_to_string(dir.path().join("frames.jsonl")).expect("manifest");
    let lines: Vec<serde_json::Value> = manifest
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(lines.len(), 4);
    for m in &lines {
        let split = m["split"].as_str().expect("split");
        let name = m["file"].as_str().expect("file").trim_end_matches(".png");
        let labels = std::fs::read_to_string(dir.path().join(format!("labels/{split}/{name}.txt")))
            .expect("labels");
        let objects = m["objects"].as_array().expect("objects");
        assert_eq!(labels.lines().count(), objects.len(), "{name}");
        assert!(!objects.is_empty());
        let mask = image::open(dir.path().join(format!("masks/{split}/{name}.png")))
            .expect("mask")
            .into_luma8();
        for (i, (line, o)) in labels.lines().zip(objects).enumerate() {
            let t: Vec<&str> = line.split(' ').collect();
            assert_eq!(t[0], o["class"].as_u64().expect("class").to_string());
            assert!(
                t.len() >= 7 && t.len() % 2 == 1,
                "class + x y pairs: {line}"
            );
            let xy: Vec<f64> = t[1..]
                .iter()
                .map(|v| v.parse().expect("a number"))
                .collect();
            assert!(xy.iter().all(|v| (0.0..=1.0).contains(v)), "{line}");
            // The mask holds the line's object, as many pixels as the
            // manifest says.
            let id = u8::try_from(i + 1).expect("few objects");
            let px = mask.pixels().filter(|p| p.0[0] == id).count() as u64;
            assert_eq!(
                px,
                o["pixels"].as_u64().expect("pixels"),
                "{name} object {i}"
            );
            // The outline's first point lies on the object's box.
            let bbox: Vec<u64> = o["bbox"]
                .as_array()
                .expect("bbox")
                .iter()
                .map(|v| v.as_u64().expect("u"))
                .collect();
            let u = (xy[0] * 640.0 - 0.5).round() as u64;
            assert!((bbox[0]..=bbox[2]).contains(&u), "{line} vs {bbox:?}");
        }
        let depth = image::open(dir.path().join(format!("depth/{split}/{name}.png")))
            .expect("depth")
            .into_luma16();
        let centre = depth.get_pixel(320, 240).0[0];
        assert!(
            (500..2000).contains(&centre),
            "the table is 0.5–2 m away: {centre} mm"
        );
    }
    assert!(dir.path().join("grid.png").is_file());
    let again = proact()
        .args(["dataset", "--frames", "0", "--out"])
        .arg(dir.path())
        .output()
        .expect("runs");
    assert_eq!(again.status.code(), Some(2));
}

#[test]
fn a_bad_object_library_exits_2_naming_the_file_line_and_field() {
    let dir = tempfile::tempdir().expect("dir");
    let lib = dir.path().join("objects.toml");
    std::fs::write(
        &lib,
        "[[kind]]\nname = \"lab_can\"\ncategory = \"food\"\nmesh = \"missing.stl\"\n",
    )
    .expect("write");
    // From the configuration, for any command.
    let out = proact()
        .args(["config", "--set"])
        .arg(format!(
            "model.object_libraries=[{:?}]",
            lib.display().to_string()
        ))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("model.object_libraries")
            && err.contains("objects.toml:4: kind[1].mesh")
            && err.contains("missing.stl"),
        "{err}"
    );
    // From a scenario that names it: refused with exit 2, stderr.
    let render_refused = |scenario: &std::path::Path| {
        let out = proact()
            .args(["render", "--scenario"])
            .arg(scenario)
            .args(["--out", "/tmp/never"])
            .output()
            .expect("runs");
        assert_eq!(out.status.code(), Some(2));
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let scenario = dir.path().join("site.toml");
    std::fs::write(
        &scenario,
        "name = \"x\"\nlibraries = [\"objects.toml\"]\ngoal = { text = \"t\", assign = { \"*\" = \"b\" } }\n\
         [[container]]\nid = \"b\"\nkind = \"basket\"\ncenter = [0.45, 0.40]\n",
    )
    .expect("write");
    let err = render_refused(&scenario);
    assert!(err.contains("objects.toml:4: kind[1].mesh"), "{err}");
    // A library file that is not there: the scenario's line.
    std::fs::remove_file(&lib).expect("rm");
    let err = render_refused(&scenario);
    assert!(err.contains("site.toml:2: libraries[1]"), "{err}");
}
