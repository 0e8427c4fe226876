//! `proact demo --record`: the MCAP file read back as a user's tools would
//! (channels, schemas, message counts, event kinds, Foxglove messages that
//! decode), and a recording cut short still readable up to its last chunk.

use std::collections::BTreeMap;
use std::process::Command;

use foxglove::Decode as _;
use foxglove::messages::{CompressedImage, SceneUpdate};

fn record(scenario: &str, path: &std::path::Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_proact"))
        .env_remove("RUST_LOG")
        .args(["demo", "--scenario", scenario, "--record"])
        .arg(path)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_recorded_demo_has_every_channel_with_its_schema() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("s3.mcap");
    record("S3", &path);
    let bytes = std::fs::read(&path).expect("written");
    let summary = mcap::Summary::read(&bytes)
        .expect("readable")
        .expect("has a summary");
    let mut channels: BTreeMap<String, (String, String, String)> = BTreeMap::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        channels.insert(
            ch.topic.clone(),
            (
                ch.message_encoding.clone(),
                schema.name.clone(),
                schema.encoding.clone(),
            ),
        );
    }
    let want = [
        ("/robots/r1/state", "json", "proact.EnvState", "jsonschema"),
        ("/robots/r1/events", "json", "proact.Event", "jsonschema"),
        ("/robots/r1/plan", "json", "proact.Plan", "jsonschema"),
        (
            "/planner/requests",
            "json",
            "proact.PlanRequest",
            "jsonschema",
        ),
        ("/planner/replies", "json", "proact.PlanReply", "jsonschema"),
        (
            "/robots/r1/camera/image",
            "protobuf",
            "foxglove.CompressedImage",
            "protobuf",
        ),
        (
            "/robots/r1/camera/annotations",
            "protobuf",
            "foxglove.ImageAnnotations",
            "protobuf",
        ),
        (
            "/robots/r1/scene",
            "protobuf",
            "foxglove.SceneUpdate",
            "protobuf",
        ),
        ("/tf", "protobuf", "foxglove.FrameTransforms", "protobuf"),
    ];
    for (topic, enc, schema, schema_enc) in want {
        assert_eq!(
            channels.get(topic),
            Some(&(enc.to_owned(), schema.to_owned(), schema_enc.to_owned())),
            "{topic}: {channels:?}"
        );
    }
    // Message counts, and what the messages say.
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut kinds: Vec<String> = Vec::new();
    let mut image_ok = false;
    let mut objects_in_scene = 0;
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        match m.channel.topic.as_str() {
            "/robots/r1/events" => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).expect("JSON event");
                assert_eq!(v["v"], 1);
                kinds.push(v["kind"].as_str().expect("kind").to_owned());
            }
            "/robots/r1/state" | "/robots/r1/plan" | "/planner/requests" | "/planner/replies" => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).expect("JSON");
                assert_eq!(v["v"], 1, "{}", m.channel.topic);
            }
            "/robots/r1/camera/image" if !image_ok => {
                let img = CompressedImage::decode(&m.data[..]).expect("protobuf");
                assert_eq!(img.format, "jpeg");
                assert_eq!(&img.data[..3], &[0xff, 0xd8, 0xff], "a JPEG");
                image_ok = true;
            }
            "/robots/r1/scene" => {
                let s = SceneUpdate::decode(&m.data[..]).expect("protobuf");
                objects_in_scene = objects_in_scene.max(
                    s.entities
                        .iter()
                        .filter(|e| e.id.starts_with("object/"))
                        .count(),
                );
                assert!(s.entities.iter().any(|e| e.id == "arm"));
            }
            _ => {}
        }
    }
    assert!(image_ok);
    assert!(
        objects_in_scene >= 5,
        "S3 ends with five objects: {objects_in_scene}"
    );
    for kind in [
        "episode_started",
        "disturbance",
        "replan_requested",
        "plan_adopted",
        "episode_finished",
    ] {
        assert!(
            kinds.iter().any(|k| k == kind),
            "{kind} recorded: {kinds:?}"
        );
    }
    assert_eq!(kinds.last().map(String::as_str), Some("episode_finished"));
    // ~10 Hz state over S3's ~8 s, ~5 Hz images; requests and replies pair up.
    assert!(counts["/robots/r1/state"] >= 50, "{counts:?}");
    assert!(counts["/robots/r1/camera/image"] >= 25, "{counts:?}");
    assert_eq!(
        counts["/planner/requests"], counts["/planner/replies"],
        "{counts:?}"
    );
    assert!(counts["/planner/requests"] >= 2, "{counts:?}");

    // Cut short as by a crash: what was chunked before the cut still reads.
    let cut = &bytes[..bytes.len() * 2 / 3];
    let mut read = 0;
    for m in mcap::MessageStream::new(cut).expect("the header is intact") {
        match m {
            Ok(_) => read += 1,
            Err(_) => break,
        }
    }
    let total: usize = counts.values().sum();
    assert!(
        read > total / 3 && read < total,
        "{read} of {total} messages before the cut"
    );
}

#[test]
fn a_bad_record_path_is_refused_with_exit_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_proact"))
        .args([
            "demo",
            "--scenario",
            "S3",
            "--record",
            "/proc/no/such/dir/x.mcap",
        ])
        .output()
        .expect("runs");
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("--record"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_live_view_advertises_the_same_channels_over_the_foxglove_protocol() {
    use futures_util::StreamExt as _;
    use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;
    use tokio_tungstenite::tungstenite::http::HeaderValue;

    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    /// Kills the demo however the test ends.
    struct Killed(std::process::Child);
    impl Drop for Killed {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let _child = Killed(
        Command::new(env!("CARGO_BIN_EXE_proact"))
            .env_remove("RUST_LOG")
            .args(["demo", "--scenario", "S3", "--realtime", "--foxglove"])
            .arg(format!("127.0.0.1:{port}"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("starts"),
    );
    let url = format!("ws://127.0.0.1:{port}");
    let mut ws = None;
    for _ in 0..100 {
        let mut req = url.as_str().into_client_request().expect("request");
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static("foxglove.sdk.v1"),
        );
        if let Ok((s, _)) = tokio_tungstenite::connect_async(req).await {
            ws = Some(s);
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    let mut ws = ws.expect("the demo's Foxglove server accepts a connection");
    let mut topics = std::collections::BTreeSet::new();
    let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(20);
    while topics.len() < 9 && tokio::time::Instant::now() < deadline {
        let Ok(Some(Ok(msg))) = tokio::time::timeout_at(deadline, ws.next()).await else {
            break;
        };
        let Ok(text) = msg.to_text() else { continue };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
            continue;
        };
        if v["op"] == "advertise" {
            for ch in v["channels"].as_array().into_iter().flatten() {
                topics.insert(ch["topic"].as_str().unwrap_or_default().to_owned());
            }
        }
    }
    for t in [
        "/robots/r1/state",
        "/robots/r1/events",
        "/robots/r1/plan",
        "/planner/requests",
        "/planner/replies",
        "/robots/r1/camera/image",
        "/robots/r1/camera/annotations",
        "/robots/r1/scene",
        "/tf",
    ] {
        assert!(topics.contains(t), "{t} advertised: {topics:?}");
    }
}
