//! The shipped Zenoh configs load, the `[zenoh]` keys override them, and a
//! session opened from them talks on loopback.

use std::path::PathBuf;
use std::time::Duration;

use proact_runtime::{ConfigDoc, ZenohRaw};
use serde::Deserialize;

fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config")
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Only {
    #[serde(default)]
    zenoh: ZenohRaw,
}

fn settings(doc: &ConfigDoc) -> proact_runtime::ZenohSettings {
    let raw: Only = doc.deserialize().expect("raw stage");
    raw.zenoh.validate(doc).expect("validated")
}

#[test]
fn every_shipped_json5_loads() {
    let dir = config_dir().join("zenoh");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("config/zenoh") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "json5") {
            let cfg = zenoh::Config::from_file(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(
                cfg.get_json("scouting/multicast/enabled").expect("key"),
                "false",
                "{}: multicast scouting must be off",
                path.display()
            );
            assert_eq!(
                cfg.get_json("transport/shared_memory/transport_optimization/messages")
                    .expect("key"),
                "[\"put\"]",
                "{}: shared memory for publications only",
                path.display()
            );
            n += 1;
        }
    }
    assert!(
        n >= 3,
        "expected peer, client and router configs, found {n}"
    );
}

#[test]
fn section_keys_override_the_file() {
    let toml =
        "[zenoh]\nconfig_file = \"zenoh/client.json5\"\nconnect = [\"tcp/127.0.0.1:7999\"]\n";
    let doc = ConfigDoc::from_toml(toml, &config_dir().join("edge.toml")).expect("toml");
    let s = settings(&doc);
    assert_eq!(s.config_file, Some(config_dir().join("zenoh/client.json5")));
    let cfg = s.to_zenoh_config().expect("zenoh config");
    assert_eq!(cfg.get_json("mode").expect("mode"), "\"client\"");
    assert_eq!(
        cfg.get_json("connect/endpoints").expect("connect"),
        "[\"tcp/127.0.0.1:7999\"]"
    );
}

#[test]
fn defaults_are_a_loopback_peer_without_multicast() {
    let s = settings(&ConfigDoc::default());
    let cfg = s.to_zenoh_config().expect("zenoh config");
    assert_eq!(cfg.get_json("mode").expect("mode"), "\"peer\"");
    assert_eq!(
        cfg.get_json("listen/endpoints").expect("listen"),
        "[\"tcp/127.0.0.1:0\"]"
    );
    assert_eq!(
        cfg.get_json("scouting/multicast/enabled")
            .expect("scouting"),
        "false"
    );
}

#[test]
fn shared_memory_is_on_for_publications_unless_switched_off() {
    let shm = |cfg: &zenoh::Config| {
        (
            cfg.get_json("transport/shared_memory/enabled")
                .expect("enabled"),
            cfg.get_json("transport/shared_memory/transport_optimization/messages")
                .expect("messages"),
        )
    };
    let on = settings(&ConfigDoc::default())
        .to_zenoh_config()
        .expect("config");
    assert_eq!(shm(&on), ("true".into(), "[\"put\"]".into()));
    let doc = ConfigDoc::from_toml(
        "[zenoh]\nshared_memory = false\n",
        &config_dir().join("x.toml"),
    )
    .expect("toml");
    let off = settings(&doc).to_zenoh_config().expect("config");
    assert_eq!(shm(&off).0, "false");
    // Over a shipped file, the key still wins.
    let doc = ConfigDoc::from_toml(
        "[zenoh]\nconfig_file = \"zenoh/client.json5\"\nshared_memory = false\n",
        &config_dir().join("edge.toml"),
    )
    .expect("toml");
    let off = settings(&doc).to_zenoh_config().expect("config");
    assert_eq!(shm(&off).0, "false");
}

#[test]
fn bad_values_name_the_key() {
    let mut doc = ConfigDoc::default();
    doc.apply_set("zenoh.connect=[\"tcp127.0.0.1\"]")
        .expect("set");
    let raw: Only = doc.deserialize().expect("raw");
    let e = raw
        .zenoh
        .validate(&doc)
        .expect_err("bad endpoint")
        .to_string();
    assert!(
        e.starts_with("--set: key `zenoh.connect[0]`: \"tcp127.0.0.1\" is not a Zenoh endpoint"),
        "{e}"
    );

    let mut doc = ConfigDoc::default();
    doc.apply_set("zenoh.mode=pear").expect("set");
    let e = doc
        .deserialize::<Only>()
        .err()
        .expect("bad mode")
        .to_string();
    assert!(e.contains("key `zenoh.mode`"), "{e}");
    assert!(
        e.contains("expected one of `peer`, `client`, `router`"),
        "{e}"
    );

    let mut doc = ConfigDoc::default();
    doc.apply_set("zenoh.config_file=/nonexistent/z.json5")
        .expect("set");
    let raw: Only = doc.deserialize().expect("raw");
    let e = raw
        .zenoh
        .validate(&doc)
        .expect_err("missing file")
        .to_string();
    assert!(e.contains("key `zenoh.config_file`"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_sessions_from_the_configs_talk_on_loopback() {
    // A peer listening on a free loopback port, and a client of it built from
    // the shipped client config with the endpoint overridden.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let mut peer = ConfigDoc::default();
    peer.apply_set(&format!("zenoh.listen=[\"{ep}\"]"))
        .expect("set");
    let listener = tokio::time::timeout(Duration::from_secs(10), settings(&peer).open())
        .await
        .expect("open in time")
        .expect("peer opens");

    let toml = format!("[zenoh]\nconfig_file = \"zenoh/client.json5\"\nconnect = [\"{ep}\"]\n");
    let doc = ConfigDoc::from_toml(&toml, &config_dir().join("edge.toml")).expect("toml");
    let client = tokio::time::timeout(Duration::from_secs(10), settings(&doc).open())
        .await
        .expect("open in time")
        .expect("client opens");

    let sub = listener
        .declare_subscriber("proact/test/**")
        .await
        .expect("subscriber");
    // Give the subscription a moment to reach the client.
    let payload = b"hello".to_vec();
    let got = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            client
                .put("proact/test/a", payload.clone())
                .await
                .expect("put");
            if let Ok(Ok(sample)) =
                tokio::time::timeout(Duration::from_millis(200), sub.recv_async()).await
            {
                return sample;
            }
        }
    })
    .await
    .expect("a sample arrives");
    assert_eq!(got.payload().to_bytes().as_ref(), b"hello");
    client.close().await.expect("close");
    listener.close().await.expect("close");
}
