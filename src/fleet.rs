//! `proact fleet --robots N --scenarios PATH... [--out FILE.json]`: N
//! simulated edge agents against one planner. The planner service (the
//! configured backend) runs on its own Zenoh session listening on loopback;
//! every robot has its own session connected to it, its own `ZenohLink` and
//! its own thread, and runs scenario `i mod len(scenarios)` as robot `r{i+1}`.
//! At the end the planner's `Stats` are queried over Zenoh and reported with
//! each robot's outcome (contract §5, `proact fleet --out`).

use std::time::{Duration, Instant};

use anyhow::Context as _;
use proact_cloud::planner::Planner;
use proact_edge::agent::{Agent, AgentConfig};
use proact_edge::link::ZenohLink;
use proact_protocol::{RobotId, Stats};
use proact_sim::scenario::Scenario;
use serde::Serialize;

use crate::config::ProactConfig;

/// One robot's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct RobotResult {
    pub robot: String,
    pub scenario: String,
    pub success: bool,
    pub steps: u32,
    pub replans: u32,
    /// Extensions beyond the contract's fields.
    pub wasted_actions: u32,
    pub planner_calls: u32,
    pub simulated_s: f64,
}

/// What `--out` writes.
#[derive(Debug, Clone, Serialize)]
pub struct FleetReport {
    pub robots: Vec<RobotResult>,
    pub planner: Option<Stats>,
    pub wall_s: f64,
}

async fn session(listen: &str, connect: &str) -> anyhow::Result<zenoh::Session> {
    let mut cfg = zenoh::Config::default();
    let mut set = |k: &str, v: &str| {
        cfg.insert_json5(k, v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
    };
    set("mode", "\"peer\"")?;
    set("listen/endpoints", listen)?;
    set("connect/endpoints", connect)?;
    set("scouting/multicast/enabled", "false")?;
    // The endpoint is known: do not wait for scouting to find more peers.
    set("open/return_conditions/connect_scouted", "false")?;
    zenoh::open(cfg)
        .await
        .map_err(|e| anyhow::anyhow!("cannot open a Zenoh session: {e}"))
}

pub fn run(
    config: &ProactConfig,
    robots: usize,
    scenarios: &[Scenario],
) -> anyhow::Result<FleetReport> {
    anyhow::ensure!(robots >= 1, "--robots must be at least 1");
    anyhow::ensure!(!scenarios.is_empty(), "--scenarios: none given");
    proact_cloud::backend::http::install_crypto();
    let rt = crate::runtime()?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("no free loopback port")?
        .port();
    let endpoint = format!("[\"tcp/127.0.0.1:{port}\"]");
    let (planner_session, service) = rt.block_on(async {
        let s = session(&endpoint, "[]").await?;
        let backend = proact_cloud::backend::from_config(&config.planner)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let planner = Planner::new(
            backend,
            config.planner.raw.max_attempts,
            config.planner.raw.strategy,
        );
        let service = proact_cloud::service::serve(&s, config.planner.service_config(), planner)
            .await
            .map_err(|e| anyhow::anyhow!("cannot start the planner service: {e}"))?;
        anyhow::Ok((s, service))
    })?;
    let started = Instant::now();
    let mut handles = Vec::new();
    for i in 0..robots {
        let scenario = scenarios[i % scenarios.len()].clone();
        let robot =
            RobotId::new(format!("r{}", i + 1)).map_err(|e| anyhow::anyhow!("robot id: {e}"))?;
        let s = rt.block_on(session("[]", &endpoint))?;
        let mut edge = config.edge.clone();
        edge.robot = robot.clone();
        edge.sim.seed = edge.sim.seed.wrapping_add(i as u64);
        let link = ZenohLink::spawn(
            rt.handle(),
            s.clone(),
            edge.keys.clone(),
            robot.clone(),
            edge.edge.channel_capacity,
        );
        let segmenter = edge
            .perception
            .segmenter(edge.sim.seed)
            .context("cannot start the segmenter")?;
        let cfg = AgentConfig::from_edge(&edge);
        handles.push(std::thread::spawn(move || {
            let mut link = link;
            let mut agent = Agent::with_segmenter(cfg, &scenario, segmenter);
            agent.start(&mut link);
            while !agent.finished() {
                agent.step(&mut link);
                if agent.waiting() {
                    // The planner answers in wall-clock time: do not race
                    // the simulated clock ahead while holding for it.
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
            std::thread::sleep(Duration::from_millis(50));
            link.stop();
            let o = agent.outcome.clone();
            (
                RobotResult {
                    robot: robot.to_string(),
                    scenario: scenario.name.clone(),
                    success: o.success,
                    steps: o.steps + o.failed_actions,
                    replans: o.replans,
                    wasted_actions: o.wasted_actions,
                    planner_calls: o.planner_calls,
                    simulated_s: o.time_s,
                },
                s,
            )
        }));
    }
    let mut results = Vec::new();
    let mut sessions = Vec::new();
    for h in handles {
        match h.join() {
            Ok((r, s)) => {
                results.push(r);
                sessions.push(s);
            }
            Err(_) => anyhow::bail!("a robot's thread panicked"),
        }
    }
    let wall = started.elapsed();
    let stats_key = config.planner.keys.planner_stats();
    let planner = rt.block_on(async {
        let replies = planner_session.get(&stats_key).await.ok()?;
        let reply = tokio::time::timeout(Duration::from_secs(5), replies.recv_async())
            .await
            .ok()?
            .ok()?;
        let sample = reply.into_result().ok()?;
        proact_protocol::decode::<Stats>(&sample.payload().to_bytes()).ok()
    });
    rt.block_on(async {
        service.shutdown().await;
        for s in sessions {
            let _ = s.close().await;
        }
        let _ = planner_session.close().await;
    });
    Ok(FleetReport {
        robots: results,
        planner,
        wall_s: wall.as_secs_f64(),
    })
}

/// A short table for the terminal.
pub fn summary(r: &FleetReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::from(
        "| robot | scenario | success | steps | replans | wasted |\n|---|---|---|---:|---:|---:|\n",
    );
    for x in &r.robots {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            x.robot,
            x.scenario,
            if x.success { "yes" } else { "NO" },
            x.steps,
            x.replans,
            x.wasted_actions
        );
    }
    let ok = r.robots.iter().filter(|x| x.success).count();
    let _ = writeln!(
        s,
        "\n{ok}/{} robots reached their goal in {:.1} s wall",
        r.robots.len(),
        r.wall_s
    );
    if let Some(p) = &r.planner {
        let _ = writeln!(
            s,
            "planner {}: {} requests, {} ok, {} errors, {} superseded",
            p.backend, p.requests, p.replies_ok, p.replies_error, p.superseded
        );
    }
    s
}
