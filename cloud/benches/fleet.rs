//! The planner service under load over Zenoh on loopback:
//!   cargo bench -p proact-cloud --bench fleet
//!
//! 1. A bare Zenoh get/queryable round trip (an echo of the same payload)
//!    and the replan round trip through the planner, sequentially, same run.
//! 2. The builtin backend with 1, 100 and 1000 concurrent robots, each in a
//!    closed loop: requests per second, p50 and p99 latency.
//! 3. A scripted backend of 1 s latency with a cap of C calls: throughput,
//!    and the backend calls that supersession and dedup save under bursts.
//!
//! Prints a Markdown table. Bounded in time; loopback only. `--quick`
//! shortens every section; `--process-only` runs only the one with
//! `proact-cloud` in its own process.
#![allow(clippy::print_stdout)]

use std::sync::Arc;
use std::time::{Duration, Instant};

use proact_cloud::backend::VlmBackend;
use proact_cloud::backend::builtin::BuiltinBackend;
use proact_cloud::backend::scripted::ScriptedBackend;
use proact_cloud::planner::Planner;
use proact_cloud::scheduler::Limits;
use proact_cloud::service::{ServiceConfig, serve};
use proact_cloud::testkit::fixtures::{request, s2_replan, state};
use proact_cloud::testkit::{free_port, loopback_session};
use proact_protocol::{
    InstanceId, KeySpace, PlanReply, PlanRequest, Reason, ReplyStatus, RobotId, Strategy, decode,
    encode,
};

async fn session(listen: Option<u16>, connect: Option<u16>) -> zenoh::Session {
    loopback_session(listen, connect).await.expect("session")
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

async fn get(client: &zenoh::Session, key: &str, payload: Vec<u8>) -> Vec<u8> {
    let replies = client
        .get(key)
        .payload(payload)
        .timeout(Duration::from_secs(30))
        .await
        .expect("get");
    let reply = replies.recv_async().await.expect("a reply");
    reply
        .result()
        .expect("ok")
        .payload()
        .to_bytes()
        .into_owned()
}

fn cfg(keys: &KeySpace, limits: Limits, dedup: Duration) -> ServiceConfig {
    ServiceConfig {
        keys: keys.clone(),
        instance: InstanceId::new("bench").expect("valid"),
        limits,
        dedup_ttl: dedup,
        recorder: None,
        pool: false,
        workers: 2,
    }
}

fn limits(cap: usize) -> Limits {
    Limits {
        batch_window: Duration::from_millis(20),
        max_batch: 32,
        max_queue: 4096,
        max_concurrency: cap,
        wait_credit: proact_cloud::scheduler::DEFAULT_WAIT_CREDIT,
    }
}

/// A request of robot `r` whose state differs from every other robot's, so
/// nothing is deduplicated.
fn robot_request(r: usize, seq: u64) -> PlanRequest {
    let robot = RobotId::new(format!("robot-{r}")).expect("valid");
    let mut s = state(&[
        (1, "cube", "table"),
        (2, "banana", "table"),
        (3, "apple", "red_basket"),
    ]);
    s.robot = robot.clone();
    s.objects[0].pose.p[0] += r as f64 * 1e-4;
    let mut req = request(s, Reason::Replan, Strategy::Proact);
    req.robot = robot;
    req.seq = seq;
    req.request_id = format!("robot-{r}-{seq}");
    req
}

async fn wait_for_planner(client: &zenoh::Session, keys: &KeySpace) {
    loop {
        let replies = client
            .liveliness()
            .get(keys.planner_alive_any())
            .await
            .expect("get");
        if let Ok(r) = replies.recv_async().await
            && r.result().is_ok()
        {
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Robot `r`'s request `seq` through the planner: its latency in ms when
/// answered `ok`.
async fn ask(client: &zenoh::Session, keys: &KeySpace, r: usize, seq: u64) -> Option<f64> {
    let req = robot_request(r, seq);
    let t = Instant::now();
    let reply: PlanReply = decode(
        &get(
            client,
            &keys.planner_plan(&req.robot),
            encode(&req).expect("e"),
        )
        .await,
    )
    .expect("reply");
    (reply.status == ReplyStatus::Ok).then(|| t.elapsed().as_secs_f64() * 1e3)
}

/// `robots` tasks each asking again as soon as answered, for `duration`:
/// (ok replies, seconds, their latencies in ms).
async fn closed_loop(
    client: &Arc<zenoh::Session>,
    keys: &KeySpace,
    robots: usize,
    duration: Duration,
) -> (usize, f64, Vec<f64>) {
    let deadline = Instant::now() + duration;
    let started = Instant::now();
    let mut tasks = Vec::new();
    for r in 0..robots {
        let client = client.clone();
        let keys = keys.clone();
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut seq = 1;
            while Instant::now() < deadline {
                lat.extend(ask(&client, &keys, r, seq).await);
                seq += 1;
            }
            lat
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.expect("joined"));
    }
    (all.len(), started.elapsed().as_secs_f64(), all)
}

#[tokio::main(flavor = "multi_thread")]
async fn main() {
    // Criterion-style flags (e.g. --bench) are accepted and ignored.
    let quick = std::env::args().any(|a| a == "--quick");
    // Only section "`proact-cloud` in its own process" (to compare the
    // planner process's settings, e.g. ZENOH_RUNTIME or
    // PROACT__ZENOH__CONFIG_FILE, which it inherits).
    if std::env::args().any(|a| a == "--process-only") {
        let duration = Duration::from_secs(if quick { 1 } else { 3 });
        planner_process(&KeySpace::default(), duration).await;
        return;
    }
    let port = free_port();
    let server = session(Some(port), None).await;
    let client = session(None, Some(port)).await;
    let keys = KeySpace::default();

    // The echo queryable: the bare Zenoh round trip.
    let echo = server.declare_queryable("bench/echo").await.expect("echo");
    tokio::spawn(async move {
        while let Ok(q) = echo.recv_async().await {
            let p = q
                .payload()
                .map(|p| p.to_bytes().into_owned())
                .unwrap_or_default();
            let _ = q.reply("bench/echo", p).await;
        }
    });
    let handle = serve(
        &server,
        cfg(&keys, limits(64), Duration::ZERO),
        Planner::new(Arc::new(BuiltinBackend), 3, Strategy::Proact),
    )
    .await
    .expect("serves");
    wait_for_planner(&client, &keys).await;

    let n = if quick { 300 } else { 2000 };
    let req = s2_replan(Strategy::Proact);
    let payload = encode(&req).expect("encodes");
    for _ in 0..100 {
        get(&client, "bench/echo", payload.clone()).await;
    }
    let mut bare = Vec::with_capacity(n);
    let mut replan = Vec::with_capacity(n);
    for i in 0..n {
        // Interleave, so that both see the same machine state.
        let t = Instant::now();
        get(&client, "bench/echo", payload.clone()).await;
        bare.push(t.elapsed().as_secs_f64() * 1e6);
        let mut r = req.clone();
        r.seq = i as u64 + 10;
        let bytes = encode(&r).expect("encodes");
        let t = Instant::now();
        let reply: PlanReply =
            decode(&get(&client, &keys.planner_plan(&r.robot), bytes).await).expect("reply");
        replan.push(t.elapsed().as_secs_f64() * 1e6);
        assert_eq!(reply.status, ReplyStatus::Ok);
    }
    let (bare50, bare99) = (percentile(&mut bare, 0.5), percentile(&mut bare, 0.99));
    let (re50, re99) = (percentile(&mut replan, 0.5), percentile(&mut replan, 0.99));
    println!(
        "## Round trips over Zenoh on loopback ({n} sequential, payload {} B)\n",
        payload.len()
    );
    println!("| round trip | p50 µs | p99 µs |\n|---|---|---|");
    println!("| bare get/queryable echo | {bare50:.0} | {bare99:.0} |");
    println!("| replan through the planner (builtin) | {re50:.0} | {re99:.0} |");
    println!("\nreplan / bare at p50: {:.2}×\n", re50 / bare50);

    println!("## Builtin backend, robots in closed loops\n");
    println!("| robots | requests | req/s | p50 ms | p99 ms |\n|---|---|---|---|---|");
    let duration = Duration::from_secs(if quick { 1 } else { 3 });
    let client = Arc::new(client);
    for robots in [1usize, 100, 1000] {
        let (count, secs, mut all) = closed_loop(&client, &keys, robots, duration).await;
        println!(
            "| {robots} | {count} | {:.0} | {:.2} | {:.2} |",
            count as f64 / secs,
            percentile(&mut all, 0.5),
            percentile(&mut all, 0.99)
        );
    }
    handle.shutdown().await;

    planner_process(&keys, duration).await;

    // A 1 s "VLM" with a cap of C calls in flight.
    let cap = 8;
    let backend = Arc::new(ScriptedBackend::optimal(Duration::from_secs(1), cap));
    let handle = serve(
        &server,
        cfg(&keys, limits(64), Duration::from_secs(5)),
        Planner::new(backend.clone() as Arc<dyn VlmBackend>, 3, Strategy::Proact),
    )
    .await
    .expect("serves");
    wait_for_planner(&client, &keys).await;
    let jobs = 4 * cap;
    let started = Instant::now();
    let mut tasks = Vec::new();
    for r in 0..jobs {
        let client = client.clone();
        let keys = keys.clone();
        tasks.push(tokio::spawn(async move {
            let req = robot_request(r, 1);
            get(
                &client,
                &keys.planner_plan(&req.robot),
                encode(&req).expect("e"),
            )
            .await
        }));
    }
    for t in tasks {
        t.await.expect("joined");
    }
    let secs = started.elapsed().as_secs_f64();
    println!("\n## Scripted backend: 1 s per call, cap C = {cap}\n");
    println!(
        "{jobs} distinct requests in {secs:.2} s: {:.2} requests/s (≈ C per second expected)\n",
        jobs as f64 / secs
    );

    // Bursts: 20 robots send 5 updates each, 50 ms apart; 10 twin robots
    // send identical requests.
    let calls_before = backend.calls();
    let mut tasks = Vec::new();
    for r in 100..120 {
        let client = client.clone();
        let keys = keys.clone();
        tasks.push(tokio::spawn(async move {
            let mut gets = Vec::new();
            for seq in 1..=5 {
                let req = robot_request(r, seq);
                let client = client.clone();
                let key = keys.planner_plan(&req.robot);
                gets.push(tokio::spawn(async move {
                    get(&client, &key, encode(&req).expect("e")).await
                }));
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            for g in gets {
                g.await.expect("joined");
            }
        }));
    }
    for r in 0..10 {
        let client = client.clone();
        let keys = keys.clone();
        tasks.push(tokio::spawn(async move {
            let mut req = s2_replan(Strategy::Proact);
            req.robot = RobotId::new(format!("twin-{r}")).expect("valid");
            req.state.robot = req.robot.clone();
            get(
                &client,
                &keys.planner_plan(&req.robot),
                encode(&req).expect("e"),
            )
            .await;
        }));
    }
    for t in tasks {
        t.await.expect("joined");
    }
    let requests = 20 * 5 + 10;
    let calls = backend.calls() - calls_before;
    let stats = handle
        .metrics()
        .snapshot(&InstanceId::new("bench").expect("v"), "scripted", None);
    println!("Bursts: {requests} requests (20 robots × 5 updates 50 ms apart, 10 identical twins)");
    println!(
        "→ {calls} backend calls started, {} saved; superseded {}, deduplicated {}\n",
        requests as u64 - calls,
        stats.superseded,
        stats.deduplicated
    );
    handle.shutdown().await;

    // A pool: the same 1 s backend, cap 8 per instance, 1 and 3 instances.
    println!("## Pool: scripted 1 s backend, cap 8 per instance, 96 robots\n");
    println!("| instances | requests | seconds | req/s | shares |\n|---|---|---|---|---|");
    let mut rates = Vec::new();
    for n in [1usize, 3] {
        let (rate, line) = pool_round(&keys, n, 96).await;
        println!("{line}");
        rates.push(rate);
    }
    println!("\n3 instances / 1: {:.2}×", rates[1] / rates[0]);
}

/// CPU seconds (user + system, every thread) that process `pid` has used,
/// from /proc (Linux; `USER_HZ` is 100 on every Linux ABI).
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // The command name is in parentheses and may hold spaces: count after it.
    let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // utime and stime are fields 14 and 15 of the line, 12 and 13 here.
    (ticks(11) + ticks(12)) / 100.0
}

/// Context switches (voluntary and not) of every thread of process `pid`
/// so far, from /proc (Linux): how often its threads hand work to each
/// other and sleep, which its CPU time per request pays for.
fn context_switches(pid: u32) -> f64 {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return 0.0;
    };
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("status")).ok())
        .flat_map(|status| {
            status
                .lines()
                .filter(|l| l.contains("ctxt_switches:"))
                .filter_map(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
                .collect::<Vec<_>>()
        })
        .sum()
}

/// `robots` robots each asking every `robots / rate` seconds (staggered),
/// the next request once the previous one is answered and its time has
/// come: an open loop at `rate` requests per second while the planner keeps
/// up. (ok replies, seconds, their latencies in ms).
async fn paced(
    client: &Arc<zenoh::Session>,
    keys: &KeySpace,
    robots: usize,
    rate: f64,
    duration: Duration,
) -> (usize, f64, Vec<f64>) {
    let period = Duration::from_secs_f64(robots as f64 / rate);
    let started = tokio::time::Instant::now();
    let deadline = started + duration;
    let mut tasks = Vec::new();
    for r in 0..robots {
        let client = client.clone();
        let keys = keys.clone();
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut next = started + period.mul_f64(r as f64 / robots as f64);
            let mut seq = 1;
            while next < deadline {
                tokio::time::sleep_until(next).await;
                lat.extend(ask(&client, &keys, 20_000 + r, seq).await);
                seq += 1;
                next += period;
            }
            lat
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.expect("joined"));
    }
    (all.len(), started.elapsed().as_secs_f64(), all)
}

/// The planner as a site deploys it: `proact-cloud` in its own process
/// (router mode, builtin backend, dedup off as above), the robots' clients
/// in this one. Besides the robots' view (throughput, latency), the
/// planner process's own CPU time per request: what one request costs the
/// planner host, Zenoh's side of the query included, with nothing of the
/// clients' work in it — the figure that sizes a planner host whose robots
/// are elsewhere (`capacity` = its cores / that cost).
///
/// `PROACT_BENCH_ZENOH_JSON5=FILE`: both sides' Zenoh settings from FILE
/// (the planner's `zenoh.config_file`; the clients' config under their
/// mode and endpoints), to compare transport settings;
/// `PROACT_BENCH_PLANNER_ZENOH_RUNTIME=SPEC`: the planner's `ZENOH_RUNTIME`
/// alone (the clients keep this process's).
async fn planner_process(keys: &KeySpace, duration: Duration) {
    let port = free_port();
    let zenoh_file = std::env::var("PROACT_BENCH_ZENOH_JSON5").ok();
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/cloud.toml");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_proact-cloud"));
    child
        .args(["--config", config])
        .args(["--set", "zenoh.mode=router"])
        .args(["--set", &format!("zenoh.listen=[\"tcp/127.0.0.1:{port}\"]")])
        .args(["--set", "planner.instance=bench-process"])
        .args(["--set", "planner.metrics_listen=\"\""])
        .args(["--set", "planner.scheduler.dedup_ttl_ms=0"])
        .args(
            zenoh_file
                .iter()
                .flat_map(|f| ["--set".to_owned(), format!("zenoh.config_file={f:?}")]),
        )
        .env("RUST_LOG", "warn");
    if let Ok(rt) = std::env::var("PROACT_BENCH_PLANNER_ZENOH_RUNTIME") {
        child.env("ZENOH_RUNTIME", rt);
    }
    let mut child = child.spawn().expect("proact-cloud starts");
    let client = Arc::new(match &zenoh_file {
        None => session(None, Some(port)).await,
        Some(f) => {
            let mut c = zenoh::Config::from_file(f).expect("PROACT_BENCH_ZENOH_JSON5 reads");
            c.insert_json5("mode", "\"peer\"").expect("mode");
            c.insert_json5("listen/endpoints", "[]").expect("listen");
            c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
                .expect("connect");
            c.insert_json5("scouting/multicast/enabled", "false")
                .expect("scouting");
            zenoh::open(c).await.expect("session")
        }
    });
    wait_for_planner(&client, keys).await;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    println!("## Builtin backend, `proact-cloud` in its own process\n");
    println!(
        "| robots | load | requests | req/s | p50 ms | p99 ms | planner CPU µs/request | \
         planner context switches/request | capacity on {cores} cores, req/s |\n\
         |---|---|---|---|---|---|---|---|---|"
    );
    let pid = child.id();
    let usage = move || (cpu_seconds(pid), context_switches(pid));
    let row = |robots: usize,
               load: String,
               (count, secs, mut all): (usize, f64, Vec<f64>),
               (cpu, switches): (f64, f64)| {
        let n = count.max(1) as f64;
        let us = cpu * 1e6 / n;
        println!(
            "| {robots} | {load} | {count} | {:.0} | {:.2} | {:.2} | {us:.1} | {:.2} | {:.0} |",
            count as f64 / secs,
            percentile(&mut all, 0.5),
            percentile(&mut all, 0.99),
            switches / n,
            cores * 1e6 / us
        );
    };
    let since = |(c0, s0): (f64, f64)| {
        let (c1, s1) = usage();
        (c1 - c0, s1 - s0)
    };
    for robots in [1usize, 100, 1000] {
        let before = usage();
        let run = closed_loop(&client, keys, robots, duration).await;
        row(robots, "closed loop".into(), run, since(before));
    }
    for rate in [2_000.0, 5_000.0, 10_000.0, 20_000.0, 30_000.0] {
        let before = usage();
        let run = paced(&client, keys, 1000, rate, duration).await;
        row(1000, format!("{rate:.0} req/s offered"), run, since(before));
    }
    let _ = child.kill();
    let _ = child.wait();
    println!();
}

/// `robots` robots, each with its presence token, ask once each through a
/// pool of `n` instances (each its own session, scripted 1 s backend, cap
/// 8), addressed by their owner tokens as the edge's link does.
async fn pool_round(keys: &KeySpace, n: usize, robots: usize) -> (f64, String) {
    // A site: a router, the instances and the robots' host its clients.
    let port = free_port();
    let mode = |mode: &str, key: &str| {
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", &format!("\"{mode}\""))
            .expect("mode");
        c.insert_json5(key, &format!("[\"tcp/127.0.0.1:{port}\"]"))
            .expect("endpoint");
        c.insert_json5("scouting/multicast/enabled", "false")
            .expect("scouting");
        c
    };
    let router = zenoh::open(mode("router", "listen/endpoints"))
        .await
        .expect("router");
    let client_session = || async {
        zenoh::open(mode("client", "connect/endpoints"))
            .await
            .expect("client")
    };
    let mut instances = Vec::new();
    for i in 0..n {
        let s = client_session().await;
        let mut c = cfg(keys, limits(8), Duration::ZERO);
        c.instance = InstanceId::new(format!("pool-{n}-{i}")).expect("valid");
        c.pool = true;
        let backend = Arc::new(ScriptedBackend::optimal(Duration::from_secs(1), 8));
        let h = serve(&s, c, Planner::new(backend, 3, Strategy::Proact))
            .await
            .expect("serves");
        instances.push((s, h));
    }
    let client = client_session().await;
    let ids: Vec<RobotId> = (0..robots)
        .map(|r| RobotId::new(format!("pool-robot-{n}-{r}")).expect("valid"))
        .collect();
    let mut tokens = Vec::new();
    for id in &ids {
        tokens.push(
            client
                .liveliness()
                .declare_token(keys.alive(id))
                .await
                .expect("token"),
        );
    }
    // Wait until every robot has an owner.
    let started_wait = Instant::now();
    let owners = loop {
        let mut owners = std::collections::HashMap::new();
        let replies = client
            .liveliness()
            .get(format!("{}/planner/owner/**", keys.prefix()))
            .await
            .expect("liveliness get");
        while let Ok(r) = replies.recv_async().await {
            if let Ok(sample) = r.result()
                && let Some(proact_protocol::Key::PlannerOwner { robot, instance }) =
                    keys.parse(sample.key_expr().as_str())
            {
                owners.insert(robot, instance);
            }
        }
        let own_pool = owners
            .values()
            .filter(|i| i.as_str().starts_with(&format!("pool-{n}-")))
            .count();
        if own_pool == robots {
            break owners;
        }
        assert!(
            started_wait.elapsed() < Duration::from_secs(30),
            "the pool of {n} owns {own_pool} of {robots} robots"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let started = Instant::now();
    let mut tasks = Vec::new();
    for (r, id) in ids.iter().enumerate() {
        let client = client.clone();
        let key = keys.planner_plan_at(id, &owners[id]);
        let mut req = robot_request(10_000 + r, 1);
        req.robot = id.clone();
        req.state.robot = id.clone();
        tasks.push(tokio::spawn(async move {
            let reply: PlanReply =
                decode(&get(&client, &key, encode(&req).expect("e")).await).expect("reply");
            reply.status == ReplyStatus::Ok
        }));
    }
    let mut ok = 0;
    for t in tasks {
        ok += usize::from(t.await.expect("joined"));
    }
    let secs = started.elapsed().as_secs_f64();
    let shares: Vec<String> = instances
        .iter()
        .map(|(_, h)| h.metrics().requests.get().to_string())
        .collect();
    drop(tokens);
    for (s, h) in instances {
        h.shutdown().await;
        let _ = s.close().await;
    }
    let _ = client.close().await;
    let _ = router.close().await;
    let rate = ok as f64 / secs;
    (
        rate,
        format!(
            "| {n} | {ok} | {secs:.2} | {rate:.2} | {} |",
            shares.join(" / ")
        ),
    )
}
