//! `proact acl --robots ID...`: writes the secure router's Zenoh config for
//! a fleet — TLS with mutual authentication and the access-control rules of
//! config/zenoh/router-secure.json5, with one rule set per robot (Zenoh's
//! rules have no per-certificate variables, so a fleet of 100 robots needs
//! 300 robot rules; this writes them). Identities are certificate common
//! names: `planner`, `operator` and each robot ID (docs/deployment.md).

use std::collections::BTreeSet;

use anyhow::bail;
use proact_protocol::{KeySpace, RobotId, RobotTopic};
use serde_json::{Value, json};

/// Roles with fixed common names; no robot may be called so.
pub const ROLES: [&str; 2] = ["planner", "operator"];

/// What the generated config needs besides the robots.
#[derive(Debug, Clone)]
pub struct Site {
    pub listen: String,
    pub tls_dir: String,
}

fn rule(id: String, messages: &[&str], flow: &str, permission: &str, keys: Vec<String>) -> Value {
    json!({
        "id": id,
        "messages": messages,
        "flows": [flow],
        "permission": permission,
        "key_exprs": keys,
    })
}

/// The router config (JSON, which json5 reads) for `robots` under `keys`.
pub fn router_config(keys: &KeySpace, robots: &[String], site: &Site) -> anyhow::Result<Value> {
    if robots.is_empty() {
        bail!("--robots: name at least one robot");
    }
    let mut seen = BTreeSet::new();
    let mut ids = Vec::new();
    for r in robots {
        let id = RobotId::new(r.as_str()).map_err(|e| anyhow::anyhow!("--robots {r:?}: {e}"))?;
        if ROLES.contains(&id.as_str()) {
            bail!("--robots {r:?}: that common name is the {r} role's, not a robot's");
        }
        if !seen.insert(id.to_string()) {
            bail!("--robots {r:?}: named twice");
        }
        ids.push(id);
    }
    let p = keys.prefix();
    let mut rules = vec![
        rule(
            "planner-serves".into(),
            &["declare_queryable", "reply", "liveliness_token"],
            "ingress",
            "allow",
            vec![format!("{p}/planner/**")],
        ),
        rule(
            "planner-is-asked".into(),
            &["query"],
            "egress",
            "allow",
            vec![format!("{p}/planner/**")],
        ),
        rule(
            "planner-sees-robots".into(),
            &["declare_liveliness_subscriber", "liveliness_query"],
            "ingress",
            "allow",
            vec![keys.all_robots(RobotTopic::Alive)],
        ),
        rule(
            "planner-sees-robot-tokens".into(),
            &["liveliness_token", "reply"],
            "egress",
            "allow",
            vec![keys.all_robots(RobotTopic::Alive)],
        ),
        rule(
            "operator-sets-goals".into(),
            &["put"],
            "ingress",
            "allow",
            vec![keys.all_robots(RobotTopic::Goal)],
        ),
        rule(
            "operator-watches".into(),
            &[
                "declare_subscriber",
                "query",
                "liveliness_query",
                "declare_liveliness_subscriber",
            ],
            "ingress",
            "allow",
            vec![format!("{p}/**")],
        ),
        rule(
            "operator-sees".into(),
            &["put", "delete", "reply", "liveliness_token"],
            "egress",
            "allow",
            vec![format!("{p}/**")],
        ),
        rule(
            "robots-never-set-goals".into(),
            &["put", "delete"],
            "ingress",
            "deny",
            vec![keys.all_robots(RobotTopic::Goal)],
        ),
        rule(
            "robots-see-planners".into(),
            &["declare_liveliness_subscriber", "liveliness_query"],
            "ingress",
            "allow",
            vec![keys.planner_alive_any()],
        ),
        rule(
            "robots-see-planner-tokens".into(),
            &["liveliness_token", "reply"],
            "egress",
            "allow",
            vec![keys.planner_alive_any()],
        ),
    ];
    let mut subjects = vec![
        json!({ "id": "planner", "cert_common_names": ["planner"] }),
        json!({ "id": "operator", "cert_common_names": ["operator"] }),
    ];
    let mut policies = vec![
        json!({ "rules": ["planner-serves", "planner-is-asked", "planner-sees-robots",
                          "planner-sees-robot-tokens"], "subjects": ["planner"] }),
        json!({ "rules": ["operator-sets-goals", "operator-watches", "operator-sees"],
                "subjects": ["operator"] }),
    ];
    for r in &ids {
        let own = vec![
            keys.goal(r),
            keys.planner_plan(r),
            keys.planner_plan_at_any(r),
        ];
        rules.push(rule(
            format!("{r}-publishes"),
            &["put", "delete", "liveliness_token"],
            "ingress",
            "allow",
            vec![format!("{p}/robots/{r}/**")],
        ));
        rules.push(rule(
            format!("{r}-takes-goals-and-plans"),
            &["declare_subscriber", "query"],
            "ingress",
            "allow",
            own.clone(),
        ));
        rules.push(rule(
            format!("{r}-receives"),
            &["put", "reply"],
            "egress",
            "allow",
            own,
        ));
        rules.push(rule(
            format!("{r}-sees-its-planner"),
            &["declare_liveliness_subscriber", "liveliness_query"],
            "ingress",
            "allow",
            vec![keys.planner_owner_any(r)],
        ));
        rules.push(rule(
            format!("{r}-sees-its-planner-token"),
            &["liveliness_token", "reply"],
            "egress",
            "allow",
            vec![keys.planner_owner_any(r)],
        ));
        subjects.push(json!({ "id": r.as_str(), "cert_common_names": [r.as_str()] }));
        policies.push(json!({
            "rules": [format!("{r}-publishes"), format!("{r}-takes-goals-and-plans"),
                      format!("{r}-receives"), format!("{r}-sees-its-planner"),
                      format!("{r}-sees-its-planner-token")],
            "subjects": [r.as_str()],
        }));
    }
    let robot_subjects: Vec<&str> = ids.iter().map(RobotId::as_str).collect();
    policies.push(json!({
        "rules": ["robots-never-set-goals", "robots-see-planners", "robots-see-planner-tokens"],
        "subjects": robot_subjects,
    }));
    let dir = site.tls_dir.trim_end_matches('/');
    Ok(json!({
        "mode": "router",
        "listen": { "endpoints": [site.listen] },
        "connect": { "endpoints": [] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "unicast": { "max_sessions": (ids.len() * 2 + 100).max(1000) },
            "link": { "tls": {
                "root_ca_certificate": format!("{dir}/ca.crt"),
                "listen_certificate": format!("{dir}/router.crt"),
                "listen_private_key": format!("{dir}/router.key"),
                "enable_mtls": true,
                "close_link_on_expiration": true,
            } },
        },
        "access_control": {
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        },
    }))
}

/// The file text: a comment saying where it came from, then the JSON.
pub fn render(config: &Value, robots: &[String]) -> anyhow::Result<String> {
    let body = serde_json::to_string_pretty(config)?;
    Ok(format!(
        "// Generated by `proact acl --robots {}`: the secure router for this\n\
         // fleet (docs/deployment.md). Regenerate it rather than editing it.\n{body}\n",
        robots.join(" ")
    ))
}

/// Write the secure router's Zenoh config for a fleet: TLS with mutual
/// authentication and access control, one rule set per robot (the
/// rules of config/zenoh/router-secure.json5; docs/deployment.md).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The fleet's robot IDs (each robot's certificate has CN = its ID).
    #[arg(long, required = true, num_args = 1.., value_name = "ID")]
    pub robots: Vec<String>,
    /// Where the router listens.
    #[arg(long, default_value = "tls/0.0.0.0:7447", value_name = "ENDPOINT")]
    pub listen: String,
    /// Folder of ca.crt, router.crt and router.key on the router host.
    #[arg(long, default_value = "/etc/proact-tls", value_name = "DIR")]
    pub tls_dir: String,
    /// Write it here (default: standard output).
    #[arg(long, value_name = "FILE.json5")]
    pub out: Option<std::path::PathBuf>,
}

/// Runs the command; its exit code.
pub fn command(config: &crate::config::ProactConfig, args: Args) -> std::process::ExitCode {
    let Args {
        robots,
        listen,
        tls_dir,
        out,
    } = args;
    if let Err(e) = std::str::FromStr::from_str(&listen).map(|_: zenoh::config::EndPoint| ()) {
        return crate::fail(crate::BAD_INPUT, &format!("--listen {listen:?}: {e}"));
    }
    let site = Site { listen, tls_dir };
    let text =
        match router_config(&config.edge.keys, &robots, &site).and_then(|c| render(&c, &robots)) {
            Ok(t) => t,
            Err(e) => return crate::fail(crate::BAD_INPUT, &e),
        };
    match out {
        Some(path) => match std::fs::write(&path, text) {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(e) => crate::fail(1, &format!("--out {}: {e}", path.display())),
        },
        None => {
            print!("{text}");
            std::process::ExitCode::SUCCESS
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn site() -> Site {
        Site {
            listen: "tls/0.0.0.0:7447".into(),
            tls_dir: "/etc/proact-tls/".into(),
        }
    }

    #[test]
    fn rules_per_robot_and_bad_names_refused() {
        let keys = KeySpace::new("site7").expect("prefix");
        let robots: Vec<String> = (1..=100).map(|i| format!("arm{i}")).collect();
        let c = router_config(&keys, &robots, &site()).expect("config");
        let rules = c["access_control"]["rules"].as_array().expect("rules");
        assert_eq!(rules.len(), 10 + 5 * 100);
        let subjects = c["access_control"]["subjects"]
            .as_array()
            .expect("subjects");
        assert_eq!(subjects.len(), 2 + 100);
        assert!(
            rules
                .iter()
                .any(|r| r["id"] == "arm7-publishes" && r["key_exprs"][0] == "site7/robots/arm7/**")
        );
        assert!(rules.iter().any(|r| r["id"] == "arm7-sees-its-planner"
            && r["key_exprs"][0] == "site7/planner/owner/arm7/*"));
        assert_eq!(
            c["transport"]["link"]["tls"]["root_ca_certificate"],
            "/etc/proact-tls/ca.crt"
        );
        // Zenoh accepts it.
        let text = render(&c, &robots).expect("renders");
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("router.json5");
        std::fs::write(&path, text).expect("writes");
        zenoh::Config::from_file(&path).expect("a valid Zenoh config");

        for (bad, why) in [
            (vec![], "at least one"),
            (vec!["r/1".to_owned()], "\"r/1\""),
            (vec!["planner".to_owned()], "role"),
            (vec!["r1".to_owned(), "r1".to_owned()], "twice"),
        ] {
            let e = router_config(&keys, &bad, &site()).expect_err("refused");
            assert!(e.to_string().contains(why), "{bad:?}: {e}");
        }
    }
}
