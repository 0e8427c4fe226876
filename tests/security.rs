//! TLS with mutual authentication and access control at the router, with
//! the shipped configs (config/zenoh/router-secure.json5, client-tls.json5)
//! and certificates made here: a site CA, the router's certificate (for
//! localhost), and one client certificate per identity (CN planner,
//! operator, r1, r2), plus an r1 certificate from another CA.
//!
//! Shown: a real `proact-edge` (r1) finishes an episode through the secure
//! router against the planner service (CN planner); r2 can neither set r1's
//! goal, nor ask the planner for r1's plan, nor publish as r1; r1 cannot set
//! its own goal; the operator can; a client without a certificate, one with
//! a certificate from another CA and a plain-TCP client cannot connect.

use std::path::{Path, PathBuf};
use std::time::Duration;

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};

use proact_cloud::testkit::free_port;

/// The test's certificates, as PEM files in a temporary folder.
struct Pki {
    dir: tempfile::TempDir,
}

impl Pki {
    fn new() -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let write = |name: &str, pem: String| {
            std::fs::write(dir.path().join(name), pem).expect("writes PEM");
        };
        let ca = |cn: &str| {
            let key = KeyPair::generate().expect("CA key");
            let mut p = CertificateParams::new(Vec::<String>::new()).expect("CA params");
            p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
            p.distinguished_name.push(DnType::CommonName, cn);
            p.key_usages = vec![
                KeyUsagePurpose::KeyCertSign,
                KeyUsagePurpose::CrlSign,
                KeyUsagePurpose::DigitalSignature,
            ];
            let cert = p.self_signed(&key).expect("CA certificate");
            (cert.pem(), Issuer::new(p, key))
        };
        let leaf = |issuer: &Issuer<'_, KeyPair>, cn: &str, server: bool| {
            let names = if server {
                vec!["localhost".to_owned(), "127.0.0.1".to_owned()]
            } else {
                Vec::new()
            };
            let mut p = CertificateParams::new(names).expect("params");
            p.distinguished_name.push(DnType::CommonName, cn);
            p.key_usages = vec![
                KeyUsagePurpose::DigitalSignature,
                KeyUsagePurpose::KeyEncipherment,
            ];
            p.extended_key_usages = vec![if server {
                ExtendedKeyUsagePurpose::ServerAuth
            } else {
                ExtendedKeyUsagePurpose::ClientAuth
            }];
            let key = KeyPair::generate().expect("key");
            let cert = p.signed_by(&key, issuer).expect("signed");
            (cert.pem(), key.serialize_pem())
        };
        let (ca_pem, site) = ca("proact test site CA");
        write("ca.crt", ca_pem);
        let (c, k) = leaf(&site, "router", true);
        write("router.crt", c);
        write("router.key", k);
        for cn in ["planner", "operator", "r1", "r2"] {
            let (c, k) = leaf(&site, cn, false);
            write(&format!("{cn}.crt"), c);
            write(&format!("{cn}.key"), k);
        }
        let (_, rogue) = ca("someone else's CA");
        let (c, k) = leaf(&rogue, "r1", false);
        write("rogue-r1.crt", c);
        write("rogue-r1.key", k);
        Pki { dir }
    }

    fn path(&self, name: &str) -> String {
        self.dir.path().join(name).to_string_lossy().into_owned()
    }

    /// Sets `transport/link/tls/{key}` to this PKI's file `name`.
    fn set_file(&self, c: &mut zenoh::Config, key: &str, name: &str) {
        set(
            c,
            &format!("transport/link/tls/{key}"),
            &format!("{:?}", self.path(name)),
        );
    }
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/zenoh")
        .join(name)
}

fn set(c: &mut zenoh::Config, key: &str, value: &str) {
    c.insert_json5(key, value)
        .unwrap_or_else(|e| panic!("{key} = {value}: {e}"));
}

/// The shipped secure router config, on loopback `port`, with the test's
/// certificates.
fn router_config(pki: &Pki, port: u16) -> zenoh::Config {
    let mut c = zenoh::Config::from_file(shipped("router-secure.json5")).expect("router config");
    set(
        &mut c,
        "listen/endpoints",
        &format!("[\"tls/127.0.0.1:{port}\"]"),
    );
    for (key, file) in [
        ("root_ca_certificate", "ca.crt"),
        ("listen_certificate", "router.crt"),
        ("listen_private_key", "router.key"),
    ] {
        pki.set_file(&mut c, key, file);
    }
    c
}

/// The shipped client config for identity `who` (its `.crt`/`.key` files;
/// `None`: no client certificate). Gives up after a few seconds instead of
/// retrying forever, so a refused client fails its open.
fn client_config(pki: &Pki, who: Option<&str>, port: u16) -> zenoh::Config {
    let mut c = zenoh::Config::from_file(shipped("client-tls.json5")).expect("client config");
    set(
        &mut c,
        "connect/endpoints",
        &format!("[\"tls/localhost:{port}\"]"),
    );
    pki.set_file(&mut c, "root_ca_certificate", "ca.crt");
    match who {
        Some(w) => {
            pki.set_file(&mut c, "connect_certificate", &format!("{w}.crt"));
            pki.set_file(&mut c, "connect_private_key", &format!("{w}.key"));
        }
        None => {
            set(&mut c, "transport/link/tls/connect_certificate", "null");
            set(&mut c, "transport/link/tls/connect_private_key", "null");
        }
    }
    set(
        &mut c,
        "connect/timeout_ms",
        "{ router: 3000, peer: 3000, client: 3000 }",
    );
    set(
        &mut c,
        "connect/exit_on_failure",
        "{ router: true, peer: true, client: true }",
    );
    c
}

async fn open(c: zenoh::Config, what: &str) -> zenoh::Session {
    tokio::time::timeout(Duration::from_secs(15), zenoh::open(c))
        .await
        .unwrap_or_else(|_| panic!("{what}: open timed out"))
        .unwrap_or_else(|e| panic!("{what}: {e}"))
}

async fn planner_service(session: &zenoh::Session) -> proact_cloud::service::ServiceHandle {
    proact_cloud::testkit::builtin_service(session, "secure")
        .await
        .expect("planner serves")
}

/// Replies to a query on `key` (any reply, even an error, means the query
/// reached the planner).
async fn replies(session: &zenoh::Session, key: &str) -> usize {
    let got = session
        .get(key)
        .payload("{}")
        .timeout(Duration::from_secs(2))
        .await
        .expect("get sent");
    let mut n = 0;
    while let Ok(r) = got.recv_async().await {
        if r.result().is_ok() {
            n += 1;
        }
    }
    n
}

/// Liveliness tokens on `key` that `session` can see.
async fn alive(session: &zenoh::Session, key: &str) -> usize {
    let got = session
        .liveliness()
        .get(key)
        .timeout(Duration::from_secs(1))
        .await
        .expect("liveliness get");
    let mut n = 0;
    while let Ok(r) = got.recv_async().await {
        n += usize::from(r.result().is_ok());
    }
    n
}

/// How many samples `sub` receives within `wait`.
async fn received(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    wait: Duration,
) -> usize {
    let mut n = 0;
    let deadline = tokio::time::Instant::now() + wait;
    while let Ok(Ok(_)) = tokio::time::timeout_at(deadline, sub.recv_async()).await {
        n += 1;
    }
    n
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
}

#[test]
fn access_control_lets_each_identity_do_only_its_own_part() {
    let pki = Pki::new();
    let port = free_port();
    let config = router_config(&pki, port);
    runtime().block_on(check_access(&pki, port, config));
}

#[test]
fn a_generated_fleet_config_enforces_the_same_rules() {
    // `proact acl` writes the rules for any list of robots.
    let pki = Pki::new();
    let port = free_port();
    let file = pki.dir.path().join("fleet-router.json5");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_proact"))
        .args(["acl", "--robots", "r1", "r2", "r3", "--listen"])
        .arg(format!("tls/127.0.0.1:{port}"))
        .arg("--tls-dir")
        .arg(pki.dir.path())
        .arg("--out")
        .arg(&file)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let config = zenoh::Config::from_file(&file).expect("a Zenoh config");
    runtime().block_on(check_access(&pki, port, config));
    // A robot ID that is a role's name is refused.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_proact"))
        .args(["acl", "--robots", "r1", "operator"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("role"));
}

/// Runs the identities against a router with `config` and checks what
/// each may and may not do.
async fn check_access(pki: &Pki, port: u16, config: zenoh::Config) {
    let router = open(config, "router").await;
    let planner = open(client_config(pki, Some("planner"), port), "planner").await;
    let handle = planner_service(&planner).await;
    let r1 = open(client_config(pki, Some("r1"), port), "r1").await;
    let r2 = open(client_config(pki, Some("r2"), port), "r2").await;
    let operator = open(client_config(pki, Some("operator"), port), "operator").await;
    let goals = r1
        .declare_subscriber("proact/robots/r1/goal")
        .await
        .expect("r1 subscribes to its goal");
    let watch = operator
        .declare_subscriber("proact/robots/**")
        .await
        .expect("operator watches");
    // Declarations take a moment to reach the router.
    tokio::time::sleep(Duration::from_millis(500)).await;

    // Robots see which planners are up, as the edge's link watches them.
    let planners = r1
        .liveliness()
        .declare_subscriber("proact/planner/alive/*")
        .history(true)
        .await
        .expect("liveliness subscriber");
    let seen = tokio::time::timeout(Duration::from_secs(3), planners.recv_async()).await;
    assert!(
        matches!(seen, Ok(Ok(ref s)) if s.key_expr().as_str() == "proact/planner/alive/secure"),
        "r1 sees the planner's liveliness token: {seen:?}"
    );
    // ... but not the other robots'.
    let _r2_token = r2
        .liveliness()
        .declare_token("proact/robots/r2/alive")
        .await
        .expect("token");
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(
        alive(&r1, "proact/robots/*/alive").await,
        0,
        "r1 must not see r2's presence"
    );
    assert_eq!(
        alive(&operator, "proact/robots/*/alive").await,
        1,
        "the operator sees r2's presence"
    );

    // The pool: the planner sees r1 come up and declares that it serves
    // it; r1 sees that owner token (and may ask that instance), r2 does not.
    let _r1_token = r1
        .liveliness()
        .declare_token("proact/robots/r1/alive")
        .await
        .expect("token");
    let t0 = std::time::Instant::now();
    while alive(&r1, "proact/planner/owner/r1/*").await == 0
        && t0.elapsed() < Duration::from_secs(5)
    {
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(
        alive(&r1, "proact/planner/owner/r1/*").await,
        1,
        "r1 sees the pool instance that serves it"
    );
    assert_eq!(
        alive(&r2, "proact/planner/owner/r1/*").await,
        0,
        "r2 must not see who serves r1"
    );
    assert!(
        replies(&r1, "proact/planner/r1/plan/secure").await >= 1,
        "r1 reaches its pool instance"
    );
    assert_eq!(
        replies(&r2, "proact/planner/r1/plan/secure").await,
        0,
        "r2 must not ask r1's pool instance for r1's plan"
    );

    // The planner: r1 may ask for its own plan, r2 may not ask for r1's.
    assert!(
        replies(&r1, "proact/planner/r1/plan").await >= 1,
        "r1 reaches the planner for its own plan"
    );
    assert_eq!(
        replies(&r2, "proact/planner/r1/plan").await,
        0,
        "r2 must not get r1's plan"
    );
    assert!(
        replies(&r2, "proact/planner/r2/plan").await >= 1,
        "r2 reaches the planner for its own plan"
    );

    // Goals: only the operator sets them. (A session delivers its own
    // puts to its own subscribers without the router, so r1's put on
    // its own goal key is checked where the router decides: at the
    // operator's subscriber.)
    let goal = r#"{"v":1,"text":"put everything into the white_basket"}"#;
    let _ = received(&watch, Duration::from_millis(200)).await;
    r2.put("proact/robots/r1/goal", goal).await.expect("put");
    assert_eq!(
        received(&goals, Duration::from_millis(1500)).await,
        0,
        "r2 must not set r1's goal"
    );
    r1.put("proact/robots/r1/goal", goal).await.expect("put");
    assert_eq!(
        received(&watch, Duration::from_millis(1500)).await,
        0,
        "r2's and r1's goal puts must not pass the router"
    );
    let _ = received(&goals, Duration::from_millis(100)).await;
    operator
        .put("proact/robots/r1/goal", goal)
        .await
        .expect("put");
    assert_eq!(
        received(&goals, Duration::from_millis(1500)).await,
        1,
        "the operator's goal reaches r1"
    );
    let _ = received(&watch, Duration::from_millis(200)).await;

    // Publishing: r1 under its own keys only.
    let _ = received(&watch, Duration::from_millis(200)).await;
    r2.put("proact/robots/r1/state", "{}").await.expect("put");
    let spoofed = received(&watch, Duration::from_millis(1000)).await;
    r1.put("proact/robots/r1/state", "{}").await.expect("put");
    let own = received(&watch, Duration::from_millis(1000)).await;
    assert_eq!(spoofed, 0, "r2 must not publish as r1");
    assert_eq!(own, 1, "r1 publishes its own state");

    handle.shutdown().await;
    for s in [r1, r2, operator, planner, router] {
        let _ = s.close().await;
    }
}

#[test]
fn clients_without_a_certificate_from_the_site_ca_cannot_connect() {
    let pki = Pki::new();
    let port = free_port();
    let rt = runtime();
    rt.block_on(async {
        let router = open(router_config(&pki, port), "router").await;
        let planner = open(client_config(&pki, Some("planner"), port), "planner").await;
        let handle = planner_service(&planner).await;

        let attempt = |c: zenoh::Config| async move {
            tokio::time::timeout(Duration::from_secs(15), zenoh::open(c)).await
        };
        // No client certificate.
        if let Ok(Ok(s)) = attempt(client_config(&pki, None, port)).await {
            let n = replies(&s, "proact/planner/r1/plan").await;
            let _ = s.close().await;
            panic!("a client without a certificate connected ({n} planner replies)");
        }
        // A certificate for "r1" from another CA.
        if let Ok(Ok(s)) = attempt(client_config(&pki, Some("rogue-r1"), port)).await {
            let _ = s.close().await;
            panic!("a certificate from another CA was accepted");
        }
        // Plain TCP to the TLS port.
        let mut plain = zenoh::Config::default();
        set(&mut plain, "mode", "\"client\"");
        set(
            &mut plain,
            "connect/endpoints",
            &format!("[\"tcp/127.0.0.1:{port}\"]"),
        );
        set(&mut plain, "scouting/multicast/enabled", "false");
        set(
            &mut plain,
            "connect/timeout_ms",
            "{ router: 3000, peer: 3000, client: 3000 }",
        );
        if let Ok(Ok(s)) = attempt(plain).await {
            let _ = s.close().await;
            panic!("a plain-TCP client connected to the TLS router");
        }
        // The control: the site's own planner certificate does connect and
        // serve (asked by a properly authenticated r1).
        let r1 = open(client_config(&pki, Some("r1"), port), "r1").await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert!(replies(&r1, "proact/planner/r1/plan").await >= 1);
        handle.shutdown().await;
        for s in [r1, planner, router] {
            let _ = s.close().await;
        }
    });
}

#[test]
fn certificates_from_make_certs_work_with_the_shipped_configs() {
    // scripts/make-certs.sh is what docs/deployment.md tells users to run.
    if std::process::Command::new("openssl")
        .arg("version")
        .output()
        .is_err()
    {
        eprintln!("SKIPPED: openssl not found (scripts/make-certs.sh needs it)");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/make-certs.sh");
    let out = std::process::Command::new(&script)
        .arg(dir.path())
        .arg("localhost")
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bad = std::process::Command::new(&script)
        .arg(dir.path())
        .args(["localhost", "no spaces"])
        .output()
        .expect("runs");
    assert_eq!(bad.status.code(), Some(2), "a bad name is refused");
    let pki = Pki { dir };
    let port = free_port();
    let rt = runtime();
    rt.block_on(async {
        let router = open(router_config(&pki, port), "router").await;
        let planner = open(client_config(&pki, Some("planner"), port), "planner").await;
        let handle = planner_service(&planner).await;
        let r1 = open(client_config(&pki, Some("r1"), port), "r1").await;
        let r2 = open(client_config(&pki, Some("r2"), port), "r2").await;
        tokio::time::sleep(Duration::from_millis(500)).await;
        assert!(replies(&r1, "proact/planner/r1/plan").await >= 1);
        assert_eq!(replies(&r2, "proact/planner/r1/plan").await, 0);
        handle.shutdown().await;
        for s in [r1, r2, planner, router] {
            let _ = s.close().await;
        }
    });
}

#[test]
fn an_edge_runs_its_episode_through_the_secure_router() {
    // The real edge process, with the shipped client config and r1's
    // certificate: every key it uses (state, image, events, plan, goal,
    // liveliness, the planner query and the planners' tokens) must be
    // allowed by the shipped rules.
    let pki = Pki::new();
    let port = free_port();
    let rt = runtime();
    let (router, planner, handle) = rt.block_on(async {
        let router = open(router_config(&pki, port), "router").await;
        let planner = open(client_config(&pki, Some("planner"), port), "planner").await;
        let handle = planner_service(&planner).await;
        (router, planner, handle)
    });
    // The edge's json5: the shipped file with this test's endpoint and
    // certificate paths set through ProAct's [zenoh] keys and the file.
    let shipped_text =
        std::fs::read_to_string(shipped("client-tls.json5")).expect("shipped client config");
    let text = shipped_text
        .replace("/etc/proact-tls/ca.crt", &pki.path("ca.crt"))
        .replace("/etc/proact-tls/client.crt", &pki.path("r1.crt"))
        .replace("/etc/proact-tls/client.key", &pki.path("r1.key"));
    let json5 = pki.dir.path().join("edge-r1.json5");
    std::fs::write(&json5, text).expect("writes");
    let root = env!("CARGO_MANIFEST_DIR");
    let edge = Path::new(env!("CARGO_BIN_EXE_proact")).with_file_name("proact-edge");
    assert!(
        edge.exists(),
        "{} is not built (cargo build --workspace --bins)",
        edge.display()
    );
    let journal = pki.dir.path().join("journal.jsonl");
    let out = std::process::Command::new(edge)
        .args(["--config", &format!("{root}/config/edge.toml")])
        .arg("--journal")
        .arg(&journal)
        .args(["--robot", "r1"])
        .args(["--scenario", &format!("{root}/config/scenarios/S3.toml")])
        .args([
            "--set",
            &format!("zenoh.config_file={:?}", json5.to_string_lossy()),
        ])
        .args([
            "--set",
            &format!("zenoh.connect=[\"tls/localhost:{port}\"]"),
        ])
        .env("RUST_LOG", "warn")
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("S3: goal reached"),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(handle.metrics().requests.get() >= 2, "planned through TLS");
    // The planners' liveliness tokens reached the edge too: with none seen
    // it would have reported planner_unreachable after 1 s of waiting.
    let entries = proact_edge::journal::read(&journal).expect("journal");
    let kinds: Vec<&str> = entries.iter().map(|e| e.event.body.kind()).collect();
    assert!(kinds.contains(&"plan_adopted"), "{kinds:?}");
    assert!(!kinds.contains(&"planner_unreachable"), "{kinds:?}");
    rt.block_on(async {
        handle.shutdown().await;
        let _ = planner.close().await;
        let _ = router.close().await;
    });
}
