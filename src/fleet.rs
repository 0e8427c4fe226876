//! `proact fleet --robots N --scenarios PATH... [--out FILE.json]`: N
//! simulated edge agents against one planner. The planner service (the
//! configured backend) runs on its own Zenoh session listening on loopback;
//! every robot has its own session connected to it, its own `ZenohLink` and
//! its own thread, and runs scenario `i mod len(scenarios)` as robot `r{i+1}`.
//! At the end the planner's `Stats` are queried over Zenoh and reported with
//! each robot's outcome (contract §5, `proact fleet --out`).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use proact_edge::agent::{AgentConfig, Outbound, PlanLink};
use proact_edge::link::ZenohLink;
use proact_edge::runner::{self, Pacing, Until};
use proact_edge::sim::{RigConfig, SimRig};
use proact_protocol::{RobotId, Stats};
use proact_sim::scenario::Scenario;
use serde::Serialize;

use crate::config::ProactConfig;

/// How long a robot waits at the start for a planner pool to assign it an
/// instance (planners that predate pools never do).
const POOL_SETTLE: Duration = Duration::from_secs(1);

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
    /// Episodes run (1 unless `--soak`) and how many reached their goal.
    pub episodes: u32,
    pub episodes_ok: u32,
    /// Plan requests (distinct per episode), re-sent copies, replies, and
    /// requests that never got any reply (not even `superseded`).
    pub requests: u64,
    pub resent: u64,
    pub replies: u64,
    pub unanswered: u64,
    pub planner_unreachable: u64,
}

/// What `--out` writes.
#[derive(Debug, Clone, Serialize)]
pub struct FleetReport {
    pub robots: Vec<RobotResult>,
    /// The first planner instance that answered the stats query.
    pub planner: Option<Stats>,
    /// Every instance that answered it, by name (a pool's shares); with
    /// `--soak`, asked when the soak's duration ends, while every robot is
    /// still up.
    pub planners: Vec<Stats>,
    /// From a request's first send to its first answer (`ok` or `error`,
    /// not `superseded`), every robot's, in ms.
    pub reply_wait_ms: Option<proact_protocol::Latency>,
    /// The slowest of those answers: (seconds since the fleet started,
    /// robot, ms waited), slowest first, at most 10.
    pub slowest_replies: Vec<(f64, String, f64)>,
    /// Those waits by the second the answer came in (seconds since the
    /// fleet started): e.g. how fast a pool recovered from a killed
    /// instance.
    pub reply_wait_by_second: Vec<SecondWaits>,
    /// Robots whose planner instance went away (killed, or the pool moved
    /// them): from the moment their link saw its owner token go (or the
    /// request's first send, if later) to their next answer. `None`: no
    /// robot lost its instance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failover: Option<Failover>,
    pub wall_s: f64,
    /// With `--soak`: the process's resident memory over the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub soak: Option<SoakReport>,
}

/// [`FleetReport::failover`].
#[derive(Debug, Clone, Serialize)]
pub struct Failover {
    /// Robots that lost their instance at least once.
    pub robots: usize,
    /// Losses followed by an answer (one robot may lose twice).
    pub answers: usize,
    pub wait_ms: proact_protocol::Latency,
}

/// Answers that came within one second of the run.
#[derive(Debug, Clone, Serialize)]
pub struct SecondWaits {
    pub second: u32,
    pub answers: usize,
    pub p99_ms: f64,
    pub max_ms: f64,
}

/// What `--soak` measures besides the robots' outcomes.
#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub duration_s: f64,
    /// Seconds until every robot's session, link and thread were up.
    pub all_started_s: f64,
    /// (seconds since start, resident set in MiB), every 10 s.
    pub rss_mib: Vec<(f64, f64)>,
    /// Seconds until every robot had run one episode of each of its
    /// scenarios (each scenario's buffers allocated once: the resident set
    /// grows until then by design); `None` when the soak ended first.
    pub warm_s: Option<f64>,
    /// Robots through every one of their scenarios when the soak ended.
    pub warm_robots: usize,
    /// After warm-up (`warm_s`, and at least every robot started + 20 s;
    /// when the soak ended before `warm_s`, the last two thirds of the run,
    /// which then still take in warm-up): last sample minus the first, MiB,
    /// and the least-squares slope over those samples, MiB per minute.
    pub rss_growth_mib: f64,
    pub rss_slope_mib_per_min: f64,
}

/// What the fleet's robots perceive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Observer {
    Camera,
    Truth,
}

/// How the fleet runs.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Repeat episodes (scenario after scenario) in real time until this
    /// long has passed; `None`: one episode per robot, as fast as possible.
    pub soak: Option<Duration>,
    /// Robots perceive the simulator's ground truth instead of rendering
    /// and running the estimator (so that 100 robots fit on a small host).
    pub ground_truth: bool,
    /// Each robot starts its first episode after a delay drawn uniformly
    /// from `[0, stagger)` (seeded by its index): robots that run the same
    /// scenario otherwise act in lockstep and ask at the same instants,
    /// which no real fleet does.
    pub stagger: Duration,
    /// A deployed planner's (or its router's) Zenoh endpoint; `None`: the
    /// planner runs in this process.
    pub planner_at: Option<String>,
}

/// A link that counts what goes through it: requests by (episode, seq),
/// re-sent copies, replies, and `planner_unreachable` events.
#[derive(Debug)]
struct Counted {
    inner: ZenohLink,
    episode: u32,
    open: std::collections::BTreeSet<(u32, u64)>,
    newest: Option<(u32, u64)>,
    /// When each open request was first sent.
    sent: std::collections::BTreeMap<(u32, u64), Instant>,
    /// (answered at, ms waited) of each answered request.
    waits: Vec<(Instant, f64)>,
    requests: u64,
    resent: u64,
    replies: u64,
    unreachable: u64,
    /// The pool instance that owned this robot when last looked at.
    owner: Option<proact_protocol::InstanceId>,
    /// Since when the robot has been without the instance that owned it
    /// (it died, or the pool moved the robot), until its next answer.
    lost: Option<Instant>,
    /// For each such loss: ms from the loss (or the request's first send,
    /// if later) to the next answer.
    failovers: Vec<f64>,
}

impl Counted {
    fn new(inner: ZenohLink) -> Self {
        Self {
            inner,
            episode: 0,
            open: Default::default(),
            newest: None,
            sent: Default::default(),
            waits: Vec::new(),
            requests: 0,
            resent: 0,
            replies: 0,
            unreachable: 0,
            owner: None,
            lost: None,
            failovers: Vec::new(),
        }
    }

    /// Notes when the owning instance goes away.
    fn watch_owner(&mut self) {
        let now = self.inner.planner_owner();
        if self.owner.is_some() && now != self.owner && self.lost.is_none() {
            self.lost = Some(Instant::now());
        }
        if now.is_some() {
            self.owner = now;
        }
    }
}

impl PlanLink for Counted {
    fn request(&mut self, req: &proact_protocol::PlanRequest) {
        // Sequence numbers grow within an episode: one not above the
        // newest seen is a re-sent copy (answered already or not).
        let key = (self.episode, req.seq);
        if self.newest.is_none_or(|n| key > n) {
            self.newest = Some(key);
            self.open.insert(key);
            self.sent.insert(key, Instant::now());
            self.requests += 1;
        } else {
            self.resent += 1;
        }
        self.inner.request(req);
    }

    fn poll(&mut self) -> Option<proact_protocol::PlanReply> {
        self.watch_owner();
        let r = self.inner.poll()?;
        self.replies += 1;
        let key = (self.episode, r.seq);
        self.open.remove(&key);
        if r.status != proact_protocol::ReplyStatus::Superseded
            && let Some(t) = self.sent.remove(&key)
        {
            let now = Instant::now();
            self.waits.push((now, t.elapsed().as_secs_f64() * 1e3));
            if let Some(lost) = self.lost.take() {
                let from = lost.max(t);
                self.failovers
                    .push(now.duration_since(from).as_secs_f64() * 1e3);
            }
        }
        Some(r)
    }

    fn publish(&mut self, out: Outbound<'_>) {
        if let Outbound::Event(e) = out
            && matches!(
                e.body,
                proact_protocol::EventBody::PlannerUnreachable { .. }
            )
        {
            self.unreachable += 1;
        }
        self.inner.publish(out);
    }

    fn goal(&mut self) -> Option<proact_protocol::Goal> {
        self.inner.goal()
    }

    fn planners_alive(&self) -> Option<usize> {
        PlanLink::planners_alive(&self.inner)
    }

    fn wants_images(&self) -> bool {
        self.inner.wants_images()
    }
}

/// Every planner instance's `Stats` (target All: the stats queryable of
/// every instance answers), by instance name.
async fn all_stats(session: &zenoh::Session, key: &str) -> Vec<Stats> {
    let mut all = Vec::new();
    let Ok(replies) = session
        .get(key)
        .target(zenoh::query::QueryTarget::All)
        // Every reply is on the same key: keep them all.
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(5))
        .await
    else {
        return all;
    };
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.into_result()
            && let Ok(s) = proact_protocol::decode::<Stats>(&sample.payload().to_bytes())
        {
            all.push(s);
        }
    }
    all.sort_by(|a, b| a.instance.cmp(&b.instance));
    all
}

/// Least-squares slope of `y` over `x` (0 with fewer than two points).
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return 0.0;
    }
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (num, den) = points.iter().fold((0.0, 0.0), |(num, den), (x, y)| {
        (num + (x - mx) * (y - my), den + (x - mx) * (x - mx))
    });
    if den > 0.0 { num / den } else { 0.0 }
}

/// This process's resident set in MiB (Linux; `None` elsewhere).
fn rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

pub fn run(
    config: &ProactConfig,
    robots: usize,
    scenarios: &[Scenario],
    opts: &Options,
) -> anyhow::Result<FleetReport> {
    anyhow::ensure!(robots >= 1, "--robots must be at least 1");
    anyhow::ensure!(!scenarios.is_empty(), "--scenarios: none given");
    proact_cloud::backend::http::install_crypto();
    let rt = crate::runtime()?;
    let (endpoint, planner_session, service) = match &opts.planner_at {
        // A deployed planner (or the router in front of it): the robots
        // and the stats query connect there.
        Some(ep) => {
            let endpoint = serde_json::to_string(&[ep])?;
            let s = rt.block_on(crate::loopback_session("[]", &endpoint))?;
            (endpoint, s, None)
        }
        None => {
            let port = std::net::TcpListener::bind("127.0.0.1:0")
                .and_then(|l| l.local_addr())
                .context("no free loopback port")?
                .port();
            let endpoint = format!("[\"tcp/127.0.0.1:{port}\"]");
            let (s, service) = rt.block_on(async {
                let s = crate::loopback_session(&endpoint, "[]").await?;
                let backend = config
                    .planner
                    .backend()
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
                let service = crate::serve_planner(&s, config, backend).await?;
                anyhow::Ok((s, service))
            })?;
            (endpoint, s, Some(service))
        }
    };
    let started = Instant::now();
    let mut handles = Vec::new();
    // Robots through one episode of each of their scenarios, and when the
    // last of them got there (the soak's warm-up).
    let warmed = Arc::new(AtomicUsize::new(0));
    let warm_at = Arc::new(Mutex::new(None::<f64>));
    let camera = AgentConfig::from_edge(&config.edge).camera;
    for scenario in scenarios.iter() {
        proact_edge::sim::warn_hidden(scenario, &camera);
    }
    for i in 0..robots {
        let robot =
            RobotId::new(format!("r{}", i + 1)).map_err(|e| anyhow::anyhow!("robot id: {e}"))?;
        // Against a deployed planner's router, each robot is a client of
        // it, as an edge agent on a site is (config/zenoh/client.json5),
        // without shared memory (`session_as`).
        let mode = if opts.planner_at.is_some() {
            "client"
        } else {
            "peer"
        };
        let s = rt.block_on(crate::session_as(mode, "[]", &endpoint))?;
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
        let rig_cfg = RigConfig::from_edge(&edge);
        let scenarios: Vec<Scenario> = (0..scenarios.len())
            .map(|k| scenarios[(i + k) % scenarios.len()].clone())
            .collect();
        let soak_until = opts.soak.map(|d| started + d);
        let ground_truth = opts.ground_truth;
        let delay = opts
            .stagger
            .mul_f64(fastrand::Rng::with_seed(i as u64 ^ 0x57A6_6E40).f64());
        let (warmed, warm_at) = (warmed.clone(), warm_at.clone());
        handles.push(std::thread::spawn(move || {
            let mut link = Counted::new(link);
            let mut total = RobotResult {
                robot: robot.to_string(),
                scenario: scenarios[0].name.clone(),
                success: true,
                steps: 0,
                replans: 0,
                wasted_actions: 0,
                planner_calls: 0,
                simulated_s: 0.0,
                episodes: 0,
                episodes_ok: 0,
                requests: 0,
                resent: 0,
                replies: 0,
                unanswered: 0,
                planner_unreachable: 0,
            };
            let pacing = if soak_until.is_some() {
                // Real time: a fleet's load as the planner sees it.
                Pacing::Realtime
            } else {
                Pacing::Simulated
            };
            // A planner pool assigns each robot an instance a moment after
            // its presence token appears; starting before that would send
            // the whole fleet's first requests to one instance.
            let t0 = Instant::now();
            while link.inner.planner_owner().is_none() && t0.elapsed() < POOL_SETTLE {
                std::thread::sleep(Duration::from_millis(10));
            }
            std::thread::sleep(delay.saturating_sub(t0.elapsed()));
            // One rig per robot; each episode keeps the configured
            // segmenter (ONNX session, detector noise).
            let mut rig = SimRig::new(cfg, rig_cfg, &scenarios[0], segmenter);
            if ground_truth {
                rig = rig.with_ground_truth();
            }
            loop {
                link.episode = total.episodes;
                runner::run(&mut rig, &mut link, pacing, &Until::EpisodeEnd, |_, _| {});
                let o = rig.outcome();
                total.episodes += 1;
                total.episodes_ok += u32::from(o.success);
                total.success &= o.success;
                total.steps += o.steps + o.failed_actions;
                total.replans += o.replans;
                total.wasted_actions += o.wasted_actions;
                total.planner_calls += o.planner_calls;
                total.simulated_s += o.time_s;
                if total.episodes as usize == scenarios.len()
                    && warmed.fetch_add(1, Ordering::Relaxed) + 1 == robots
                    && let Ok(mut at) = warm_at.lock()
                {
                    *at = Some(started.elapsed().as_secs_f64());
                }
                if soak_until.is_none_or(|t| Instant::now() >= t) {
                    break;
                }
                let next = &scenarios[total.episodes as usize % scenarios.len()];
                rig = rig.next_episode(next);
            }
            // Replies still on their way (superseded answers to older
            // requests) are counted before the link goes.
            std::thread::sleep(Duration::from_millis(500));
            while link.poll().is_some() {}
            total.requests = link.requests;
            total.resent = link.resent;
            total.replies = link.replies;
            total.unanswered = link.open.len() as u64;
            total.planner_unreachable = link.unreachable;
            link.inner.stop();
            let waits = std::mem::take(&mut link.waits);
            let failovers = std::mem::take(&mut link.failovers);
            (total, s, waits, failovers)
        }));
    }
    let all_started = started.elapsed().as_secs_f64();
    let mut rss = Vec::new();
    if let Some(d) = opts.soak {
        while started.elapsed() < d {
            if let Some(m) = rss_mib() {
                rss.push((started.elapsed().as_secs_f64(), m));
            }
            std::thread::sleep(Duration::from_secs(10).min(d.saturating_sub(started.elapsed())));
        }
        if let Some(m) = rss_mib() {
            rss.push((started.elapsed().as_secs_f64(), m));
        }
    }
    // With a soak, the planners' view while every robot is still up (their
    // presence tokens go as they finish).
    let stats_key = config.planner.keys.planner_stats();
    let planners_at_soak_end = opts
        .soak
        .map(|_| rt.block_on(all_stats(&planner_session, &stats_key)));
    let mut results = Vec::new();
    let mut sessions = Vec::new();
    let mut waits: Vec<(f64, String, f64)> = Vec::new();
    let mut failovers = Vec::new();
    let mut failover_robots = 0;
    for h in handles {
        match h.join() {
            Ok((r, s, w, f)) => {
                failover_robots += usize::from(!f.is_empty());
                failovers.extend(f);
                waits.extend(
                    w.into_iter().map(|(t, ms)| {
                        (t.duration_since(started).as_secs_f64(), r.robot.clone(), ms)
                    }),
                );
                results.push(r);
                sessions.push(s);
            }
            Err(_) => anyhow::bail!("a robot's thread panicked"),
        }
    }
    let wall = started.elapsed();
    let mut planners = match planners_at_soak_end {
        Some(p) => p,
        None => rt.block_on(all_stats(&planner_session, &stats_key)),
    };
    planners.sort_by(|a, b| a.instance.cmp(&b.instance));
    let planner = planners.first().cloned();
    let reply_wait_ms = proact_protocol::Latency::of_samples(waits.iter().map(|w| w.2).collect());
    let failover =
        proact_protocol::Latency::of_samples(failovers.clone()).map(|wait_ms| Failover {
            robots: failover_robots,
            answers: failovers.len(),
            wait_ms,
        });
    let mut by_second: std::collections::BTreeMap<u32, Vec<f64>> = Default::default();
    for (t, _, ms) in &waits {
        by_second.entry(*t as u32).or_default().push(*ms);
    }
    let reply_wait_by_second = by_second
        .into_iter()
        .filter_map(|(second, v)| {
            let answers = v.len();
            proact_protocol::Latency::of_samples(v).map(|l| SecondWaits {
                second,
                answers,
                p99_ms: l.p99,
                max_ms: l.max,
            })
        })
        .collect();
    waits.sort_by(|a, b| b.2.total_cmp(&a.2));
    waits.truncate(10);
    rt.block_on(async {
        if let Some(service) = service {
            service.shutdown().await;
        }
        for s in sessions {
            let _ = s.close().await;
        }
        let _ = planner_session.close().await;
    });
    let soak = opts.soak.map(|d| {
        // Warm-up: per-robot buffers grow until each robot has run each of
        // its scenarios once, and allocator arenas settle meanwhile.
        let warm_s = warm_at.lock().ok().and_then(|a| *a);
        let from = match warm_s {
            Some(w) => w.max(all_started + 20.0),
            None => (all_started + 20.0).max(d.as_secs_f64() / 3.0),
        };
        let after: Vec<(f64, f64)> = rss.iter().copied().filter(|(t, _)| *t >= from).collect();
        let growth = match (after.first(), after.last()) {
            (Some(a), Some(b)) => b.1 - a.1,
            _ => 0.0,
        };
        SoakReport {
            duration_s: d.as_secs_f64(),
            all_started_s: all_started,
            warm_s,
            warm_robots: warmed.load(Ordering::Relaxed),
            rss_growth_mib: growth,
            rss_slope_mib_per_min: slope(&after) * 60.0,
            rss_mib: rss,
        }
    });
    Ok(FleetReport {
        robots: results,
        planner,
        planners,
        reply_wait_ms,
        slowest_replies: waits,
        reply_wait_by_second,
        failover,
        wall_s: wall.as_secs_f64(),
        soak,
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
    let sum = |f: fn(&RobotResult) -> u64| r.robots.iter().map(f).sum::<u64>();
    let episodes = sum(|x| u64::from(x.episodes));
    let ok_episodes = sum(|x| u64::from(x.episodes_ok));
    let _ = writeln!(
        s,
        "{ok_episodes}/{episodes} episodes succeeded; {} plan requests, {} re-sent, {} replies, \
         {} never answered, {} planner_unreachable",
        sum(|x| x.requests),
        sum(|x| x.resent),
        sum(|x| x.replies),
        sum(|x| x.unanswered),
        sum(|x| x.planner_unreachable)
    );
    if let Some(soak) = &r.soak {
        let first = soak.rss_mib.first().map_or(0.0, |x| x.1);
        let max = soak.rss_mib.iter().map(|x| x.1).fold(0.0, f64::max);
        let last = soak.rss_mib.last().map_or(0.0, |x| x.1);
        let warm = match soak.warm_s {
            Some(w) => {
                format!("warm (every robot through all its scenarios) at {w:.0} s; after it")
            }
            None => format!(
                "warm-up not over ({} of {} robots through all their scenarios: \
                 the growth below is warm-up, not a leak measure); over the last two thirds",
                soak.warm_robots,
                r.robots.len()
            ),
        };
        let _ = writeln!(
            s,
            "soak {:.0} s ({:.0} s to start every robot): resident memory {first:.1} MiB at start, \
             {max:.1} MiB max, {last:.1} MiB at the end; {warm} {:+.1} MiB, {:+.2} MiB/min",
            soak.duration_s, soak.all_started_s, soak.rss_growth_mib, soak.rss_slope_mib_per_min
        );
    }
    let total: u64 = r.planners.iter().map(|p| p.requests).sum();
    for p in &r.planners {
        let share = if total > 0 {
            format!(
                " ({:.0} % of the pool's)",
                100.0 * p.requests as f64 / total as f64
            )
        } else {
            String::new()
        };
        let owned = p
            .pool
            .map(|v| {
                format!(
                    ", serves {} robots of a pool of {}",
                    v.owned_robots, v.instances
                )
            })
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "planner {} ({}): {} requests{share}, {} ok, {} errors, {} superseded{owned}",
            p.instance, p.backend, p.requests, p.replies_ok, p.replies_error, p.superseded
        );
    }
    if let Some(w) = &r.reply_wait_ms {
        let _ = writeln!(
            s,
            "request to answer: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
            w.p50, w.p99, w.max
        );
    }
    if let Some(f) = &r.failover {
        let _ = writeln!(
            s,
            "{} robots lost their planner instance: loss to next answer p50 {:.1} ms, \
             p99 {:.1} ms, max {:.1} ms ({} answers)",
            f.robots, f.wait_ms.p50, f.wait_ms.p99, f.wait_ms.max, f.answers
        );
    }
    s
}

/// N simulated edge agents against one planner (its own Zenoh session
/// on loopback; every robot has its own); per-robot outcomes and the
/// planner's stats.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// How many robots (r1 … rN); robot i runs scenario i mod count.
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub robots: usize,
    /// Scenario files, folders of them, or embedded names (S1 to S7).
    #[arg(long, required = true, num_args = 1.., value_name = "PATH")]
    pub scenarios: Vec<String>,
    /// Write the report as JSON here.
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<std::path::PathBuf>,
    /// Soak test: every robot runs episode after episode in real time
    /// for this many seconds; the report adds requests, re-sends,
    /// unanswered requests and the process's memory over time.
    #[arg(long, value_name = "SECONDS")]
    pub soak: Option<f64>,
    /// Start each robot's first episode after a delay drawn from
    /// [0, SECONDS) (seeded by the robot's index), so that robots running
    /// the same scenario do not ask the planner at the same instants.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0)]
    pub stagger: f64,
    /// camera: render and run the estimator (default); truth: perceive
    /// the simulator's ground truth (for large fleets on small hosts).
    #[arg(long, value_enum, default_value = "camera")]
    pub observer: Observer,
    /// Run the robots against a deployed planner: the Zenoh endpoint of
    /// its router (or of the planner itself), e.g. tcp/10.0.0.5:7447.
    /// Default: the planner runs in this process.
    #[arg(long, value_name = "ENDPOINT")]
    pub planner_at: Option<String>,
}

/// Runs the command; its exit code.
pub fn command(config: &ProactConfig, args: Args) -> std::process::ExitCode {
    let Args {
        robots,
        scenarios,
        out,
        soak,
        stagger,
        observer,
        planner_at,
    } = args;
    if !(stagger.is_finite() && stagger >= 0.0) {
        return crate::fail(
            crate::BAD_INPUT,
            &anyhow::anyhow!("--stagger {stagger}: expected seconds ≥ 0"),
        );
    }
    if let Some(ep) = &planner_at
        && let Err(e) = ep.parse::<zenoh::config::EndPoint>()
    {
        return crate::fail(
            crate::BAD_INPUT,
            &format!("--planner-at {ep:?}: not a Zenoh endpoint like tcp/10.0.0.5:7447: {e}"),
        );
    }
    if robots == 0 {
        return crate::fail(
            crate::BAD_INPUT,
            &anyhow::anyhow!("--robots must be at least 1"),
        );
    }
    let soak = match soak {
        None => None,
        Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
        Some(s) => {
            return crate::fail(
                crate::BAD_INPUT,
                &anyhow::anyhow!("--soak {s}: expected seconds > 0"),
            );
        }
    };
    let opts = Options {
        soak,
        ground_truth: observer == Observer::Truth,
        stagger: Duration::from_secs_f64(stagger),
        planner_at,
    };
    let scenarios = match crate::eval::load_scenarios(&scenarios) {
        Ok(s) => s,
        Err(e) => return crate::fail(crate::BAD_INPUT, &e),
    };
    let report = match run(config, robots, &scenarios, &opts) {
        Ok(r) => r,
        Err(e) => return crate::fail(1, &e),
    };
    println!("{}", summary(&report));
    if let Some(path) = &out {
        let written = serde_json::to_string_pretty(&report)
            .map_err(anyhow::Error::from)
            .and_then(|j| {
                std::fs::write(path, j + "\n")
                    .map_err(|e| anyhow::anyhow!("--out {}: {e}", path.display()))
            });
        if let Err(e) = written {
            return crate::fail(1, &e);
        }
    }
    if report.robots.iter().all(|r| r.success) {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::from(1)
    }
}

#[cfg(test)]
mod tests {
    use super::slope;

    #[test]
    fn slope_is_least_squares() {
        assert_eq!(slope(&[]), 0.0);
        assert_eq!(slope(&[(1.0, 5.0)]), 0.0);
        let s = slope(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]);
        assert!((s - 2.0).abs() < 1e-12, "{s}");
        let flat = slope(&[(0.0, 10.0), (10.0, 12.0), (20.0, 10.0), (30.0, 12.0)]);
        assert!(flat.abs() < 0.1, "{flat}");
    }
}
