//! Per-request costs of the planner, on one core:
//!   cargo bench -p proact-cloud --bench planner
//!
//! `pipeline` is the planner's overhead per request with the builtin
//! backend: decode the query payload, build the prompt, plan, validate,
//! encode the reply (target ≤ 100 µs).

use std::hint::black_box;
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use proact_cloud::backend::builtin::BuiltinBackend;
use proact_cloud::planner::Planner;
use proact_cloud::scheduler::{Limits, Scheduler, Ticket};
use proact_cloud::testkit::fixtures::s2_replan;
use proact_cloud::{builtin, fingerprint, parse, prompt};
use proact_protocol::{PlanRequest, RobotId, Strategy, decode, encode};

fn benches(c: &mut Criterion) {
    let req = s2_replan(Strategy::Proact);
    let bytes = encode(&req).expect("encodes");
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let planner = Planner::new(Arc::new(BuiltinBackend), 3, Strategy::Proact);

    c.bench_function("builtin_plan/s2", |b| {
        b.iter(|| builtin::plan(black_box(&req.state), black_box(&req.goal)))
    });
    c.bench_function("prompt/proact_s2", |b| {
        b.iter(|| prompt::build(black_box(&req), Strategy::Proact))
    });
    let answer = r#"{"Full Plan": ["pick(['2'], {})", "place(['2'], {'white_basket'})", "pick(['3'], {})", "place(['3'], {'red_basket'})", "pick(['4'], {})", "place(['4'], {'white_basket'})", "pick(['5'], {})", "place(['5'], {'red_basket'})"]}"#;
    c.bench_function("parse/paper_format_8_steps", |b| {
        b.iter(|| parse::parse_answer(black_box(answer)))
    });
    c.bench_function("codec/decode_plan_request", |b| {
        b.iter(|| decode::<PlanRequest>(black_box(&bytes)))
    });
    c.bench_function("fingerprint/s2", |b| {
        b.iter(|| fingerprint::fingerprint(black_box(&req)))
    });
    c.bench_function("pipeline/decode_plan_encode", |b| {
        b.iter(|| {
            let received = Instant::now();
            let req: PlanRequest = decode(black_box(&bytes)).expect("decodes");
            let outcome = runtime.block_on(planner.plan(&req));
            let reply = proact_cloud::reply::planned(
                &req,
                proact_cloud::reply::Answerer::BUILTIN,
                received.elapsed().as_secs_f64() * 1e3,
                1,
                Ok(outcome.result.expect("plans")),
            );
            encode(&reply).expect("encodes")
        })
    });
    let robots: Vec<RobotId> = (0..100)
        .map(|i| RobotId::new(format!("r{i}")).expect("valid"))
        .collect();
    c.bench_function("scheduler/100_jobs_submit_dispatch_finish", |b| {
        b.iter(|| {
            let mut s = Scheduler::new(Limits {
                batch_window: Duration::from_millis(20),
                max_batch: 32,
                max_queue: 1024,
                max_concurrency: 64,
                wait_credit: Duration::ZERO,
            });
            let now = Instant::now();
            for (i, r) in robots.iter().enumerate() {
                s.submit(
                    Ticket {
                        id: i as u64,
                        robot: r.clone(),
                        seq: 1,
                        deadline: None,
                        holding: true,
                        waited: Duration::ZERO,
                    },
                    now,
                );
            }
            for (i, r) in robots.iter().enumerate() {
                black_box(s.finished(r, i as u64, now));
            }
            black_box(s.poll(now + Duration::from_millis(20)))
        })
    });
}

criterion_group!(planner, benches);
criterion_main!(planner);
