//! Helpers the edge's integration tests share: a free loopback port and a
//! Zenoh config on one endpoint.

/// A TCP port nothing listens on now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// A peer session that listens on (`listen`) or connects to `endpoint`
/// only, without multicast scouting.
pub fn peer_config(endpoint: &str, listen: bool) -> zenoh::Config {
    config("peer", endpoint, listen)
}

/// A `mode` ("peer", "client", "router") session that listens on
/// (`listen`) or connects to `endpoint` only, without multicast scouting.
pub fn config(mode: &str, endpoint: &str, listen: bool) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", &format!("\"{mode}\""))
        .expect("mode");
    let (key, other) = if listen {
        ("listen/endpoints", "connect/endpoints")
    } else {
        ("connect/endpoints", "listen/endpoints")
    };
    c.insert_json5(key, &format!("[\"{endpoint}\"]"))
        .expect("endpoint");
    c.insert_json5(other, "[]").expect("none");
    c.insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    c
}
