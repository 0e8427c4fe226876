//! A planner pool over real Zenoh on loopback: three `proact-cloud` services
//! (a scripted 300 ms backend) behind a router, sixty robots' `ZenohLink`s.
//! The robots' requests spread evenly over the instances by owner token;
//! an instance that dies with requests in flight loses none of them (the
//! links re-ask on the general key, the others take its robots); when it
//! comes back it takes its share again. No robot ever gets two `ok` replies
//! to one request.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use proact_cloud::backend::scripted::ScriptedBackend;
use proact_cloud::planner::Planner;
use proact_cloud::pool::assign;
use proact_cloud::scheduler::Limits;
use proact_cloud::service::{ServiceConfig, ServiceHandle, serve};
use proact_cloud::testkit::fixtures::s2_replan;
use proact_edge::agent::PlanLink;
use proact_edge::link::ZenohLink;
use proact_protocol::{InstanceId, KeySpace, ReplyStatus, RobotId, Strategy};

#[allow(dead_code)]
mod common;
use common::{config, free_port};

const ROBOTS: usize = 60;
const T: Duration = Duration::from_secs(20);

struct Instance {
    name: InstanceId,
    session: zenoh::Session,
    handle: ServiceHandle,
}

async fn instance(endpoint: &str, name: &str) -> Instance {
    let session = tokio::time::timeout(T, zenoh::open(config("client", endpoint, false)))
        .await
        .expect("in time")
        .expect("instance session");
    let name = InstanceId::new(name).expect("valid");
    let cfg = ServiceConfig {
        keys: KeySpace::default(),
        instance: name.clone(),
        limits: Limits {
            batch_window: Duration::from_millis(5),
            max_batch: 64,
            max_queue: 1024,
            max_concurrency: 64,
            wait_credit: proact_cloud::scheduler::DEFAULT_WAIT_CREDIT,
        },
        // Every robot asks the same question; with dedup off each is a
        // backend call of its own, in flight for 300 ms.
        dedup_ttl: Duration::ZERO,
        recorder: None,
        pool: true,
        workers: 2,
    };
    let backend = Arc::new(ScriptedBackend::optimal(Duration::from_millis(300), 64));
    let planner = Planner::new(backend, 3, Strategy::Proact);
    let handle = serve(&session, cfg, planner).await.expect("serves");
    Instance {
        name,
        session,
        handle,
    }
}

struct Robot {
    id: RobotId,
    link: ZenohLink,
    /// `ok` replies per seq.
    ok: BTreeMap<u64, u32>,
}

/// Waits until every robot's link addresses the instance the pool assigns
/// it (the assignment is a pure function of the membership: a link that
/// still sees an old owner's token, or not yet the new one's, is not
/// settled) and the instances agree on the pool's size.
fn settle(robots: &[Robot], live: &[&Instance]) {
    let t0 = Instant::now();
    let expected = assign(robots.iter().map(|r| &r.id), live.iter().map(|i| &i.name));
    loop {
        let owners_ok = robots
            .iter()
            .all(|r| r.link.planner_owner().as_ref() == expected.get(&r.id));
        let owned: u32 = live.iter().map(|i| i.handle.pool().owned()).sum();
        let sizes = live
            .iter()
            .all(|i| i.handle.pool().instances() as usize == live.len());
        if owners_ok && sizes && owned as usize == robots.len() {
            return;
        }
        assert!(
            t0.elapsed() < T,
            "the pool did not settle: owned {owned}, sizes {:?}",
            live.iter()
                .map(|i| i.handle.pool().instances())
                .collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn send(robots: &mut [Robot], seq: u64) {
    for r in robots.iter_mut() {
        let mut req = s2_replan(Strategy::Proact);
        req.robot = r.id.clone();
        req.state.robot = r.id.clone();
        req.seq = seq;
        req.request_id = format!("{}-{seq}", r.id);
        r.link.request(&req);
    }
}

/// Polls until every robot has an `ok` reply to `seq`; counts them all.
fn answered(robots: &mut [Robot], seq: u64) {
    let t0 = Instant::now();
    loop {
        for r in robots.iter_mut() {
            while let Some(reply) = r.link.poll() {
                if reply.status == ReplyStatus::Ok {
                    *r.ok.entry(reply.seq).or_insert(0) += 1;
                }
            }
        }
        let waiting: Vec<&str> = robots
            .iter()
            .filter(|r| !r.ok.contains_key(&seq))
            .map(|r| r.id.as_str())
            .collect();
        if waiting.is_empty() {
            return;
        }
        assert!(
            t0.elapsed() < T,
            "seq {seq}: {} robots never answered: {waiting:?}",
            waiting.len()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Requests each instance received since `before`.
fn shares(live: &[&Instance], before: &[u64]) -> Vec<u64> {
    live.iter()
        .zip(before)
        .map(|(i, b)| i.handle.metrics().requests.get() - b)
        .collect()
}

fn counts(live: &[&Instance]) -> Vec<u64> {
    live.iter()
        .map(|i| i.handle.metrics().requests.get())
        .collect()
}

fn within_20_percent(shares: &[u64], robots: usize) -> bool {
    let mean = robots as f64 / shares.len() as f64;
    shares
        .iter()
        .all(|s| (*s as f64 - mean).abs() <= 0.2 * mean)
}

#[test]
fn a_pool_spreads_robots_evenly_and_loses_no_request_when_an_instance_dies() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let router = rt.block_on(async {
        tokio::time::timeout(T, zenoh::open(config("router", &endpoint, true)))
            .await
            .expect("in time")
            .expect("router")
    });
    let (a, b, c) = rt.block_on(async {
        (
            instance(&endpoint, "cloud-a").await,
            instance(&endpoint, "cloud-b").await,
            instance(&endpoint, "cloud-c").await,
        )
    });
    // Six robot hosts, ten robots each (each link its own tokens and queries).
    let hosts: Vec<zenoh::Session> = (0..6)
        .map(|_| {
            rt.block_on(async {
                tokio::time::timeout(T, zenoh::open(config("client", &endpoint, false)))
                    .await
                    .expect("in time")
                    .expect("robot session")
            })
        })
        .collect();
    let keys = KeySpace::default();
    let mut robots: Vec<Robot> = (0..ROBOTS)
        .map(|i| {
            let id = RobotId::new(format!("robot-{i}")).expect("valid");
            let link = ZenohLink::spawn(
                rt.handle(),
                hosts[i % 6].clone(),
                keys.clone(),
                id.clone(),
                64,
            );
            Robot {
                id,
                link,
                ok: BTreeMap::new(),
            }
        })
        .collect();

    // Three instances share sixty robots.
    settle(&robots, &[&a, &b, &c]);
    let before = counts(&[&a, &b, &c]);
    send(&mut robots, 1);
    answered(&mut robots, 1);
    let s = shares(&[&a, &b, &c], &before);
    assert_eq!(
        s.iter().sum::<u64>(),
        ROBOTS as u64,
        "one request each: {s:?}"
    );
    assert!(within_20_percent(&s, ROBOTS), "shares {s:?}");

    // c dies with its robots' requests in flight (300 ms each).
    send(&mut robots, 2);
    std::thread::sleep(Duration::from_millis(100));
    let in_flight = c.handle.metrics().requests.get() - before[2] - s[2];
    assert!(in_flight > 0, "c had requests in flight when it died");
    let c_name = c.name.clone();
    rt.block_on(async {
        let _ = c.session.close().await;
        c.handle.shutdown().await;
    });
    answered(&mut robots, 2);
    settle(&robots, &[&a, &b]);
    let before = counts(&[&a, &b]);
    send(&mut robots, 3);
    answered(&mut robots, 3);
    let s = shares(&[&a, &b], &before);
    assert!(within_20_percent(&s, ROBOTS), "two instances: {s:?}");

    // c comes back and takes its share again.
    let c = rt.block_on(instance(&endpoint, c_name.as_str()));
    settle(&robots, &[&a, &b, &c]);
    let before = counts(&[&a, &b, &c]);
    send(&mut robots, 4);
    answered(&mut robots, 4);
    let s = shares(&[&a, &b, &c], &before);
    assert!(within_20_percent(&s, ROBOTS), "c back: {s:?}");

    // Every request answered `ok` once, never twice.
    std::thread::sleep(Duration::from_millis(400));
    for r in robots.iter_mut() {
        while let Some(reply) = r.link.poll() {
            if reply.status == ReplyStatus::Ok {
                *r.ok.entry(reply.seq).or_insert(0) += 1;
            }
        }
        for seq in 1..=4 {
            assert_eq!(r.ok.get(&seq), Some(&1), "{} seq {seq}: {:?}", r.id, r.ok);
        }
    }

    for r in robots {
        r.link.stop();
    }
    rt.block_on(async {
        for i in [a, b, c] {
            i.handle.shutdown().await;
            let _ = i.session.close().await;
        }
        for h in hosts {
            let _ = h.close().await;
        }
        let _ = router.close().await;
    });
}

/// A request whose addressed instance goes away without answering is asked
/// again on the general key saying how long it has waited
/// (`PlanRequest.waited_ms`), so that the instance that gets it queues it
/// by its first send rather than behind what it queued meanwhile.
#[test]
fn a_request_moved_off_a_dead_instance_says_how_long_it_waited() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let open = |mode: &str, listen: bool| {
        rt.block_on(async {
            tokio::time::timeout(T, zenoh::open(config(mode, &endpoint, listen)))
                .await
                .expect("in time")
                .expect("session")
        })
    };
    let _router = open("router", true);
    let ghost = open("client", false);
    let live = open("client", false);
    let host = open("client", false);
    let keys = KeySpace::default();
    let robot = RobotId::new("robot-moved").expect("valid");
    let instance = InstanceId::new("ghost").expect("valid");
    // The instance that owns the robot takes its query and dies 300 ms
    // later without an answer (its queries are finalised with none).
    let (_token, _dead, general) = rt.block_on(async {
        let token = ghost
            .liveliness()
            .declare_token(keys.planner_owner(&robot, &instance))
            .await
            .expect("owner token");
        let dead = ghost
            .declare_queryable(keys.planner_plan_at(&robot, &instance))
            .callback(|query| {
                std::thread::spawn(move || {
                    std::thread::sleep(Duration::from_millis(300));
                    drop(query);
                });
            })
            .await
            .expect("addressed queryable");
        let (tx, rx) = std::sync::mpsc::channel();
        let general = live
            .declare_queryable(keys.planner_plan(&robot))
            .callback(move |query| {
                let bytes = query.payload().map(|p| p.to_bytes().to_vec());
                let req = bytes
                    .and_then(|b| proact_protocol::decode::<proact_protocol::PlanRequest>(&b).ok());
                let _ = tx.send(req.map(|r| r.waited_ms));
            })
            .await
            .expect("general queryable");
        (token, dead, (general, rx))
    });
    let mut link = ZenohLink::spawn(rt.handle(), host, keys, robot.clone(), 8);
    let t0 = Instant::now();
    while link.planner_owner().is_none() {
        assert!(t0.elapsed() < T, "the owner token never showed");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut req = s2_replan(Strategy::Proact);
    req.robot = robot.clone();
    req.state.robot = robot;
    req.seq = 1;
    req.request_id = "robot-moved-1".into();
    link.request(&req);
    let waited = general
        .1
        .recv_timeout(T)
        .expect("asked on the general key")
        .expect("a plan request");
    let ms = waited.expect("waited_ms set on the second ask");
    assert!((300..5_000).contains(&ms), "waited_ms {ms}");
    link.stop();
}

/// During a handover a robot can see two owner tokens for a moment (the new
/// owner's declared before the old one's withdrawal arrives). The link
/// addresses the newest: it is the assignment in force, whatever the names'
/// order; when it goes, the one still up is addressed again.
#[test]
fn the_newest_owner_token_is_the_one_addressed() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let open = |mode: &str, listen: bool| {
        rt.block_on(async {
            tokio::time::timeout(T, zenoh::open(config(mode, &endpoint, listen)))
                .await
                .expect("in time")
                .expect("session")
        })
    };
    let _router = open("router", true);
    let pool = open("client", false);
    let host = open("client", false);
    let keys = KeySpace::default();
    let robot = RobotId::new("robot-handover").expect("valid");
    let link = ZenohLink::spawn(rt.handle(), host, keys.clone(), robot.clone(), 8);
    let owner_is = |want: Option<&str>| {
        let t0 = Instant::now();
        loop {
            let now = link.planner_owner();
            if now.as_ref().map(InstanceId::as_str) == want {
                return;
            }
            assert!(t0.elapsed() < T, "owner {now:?}, want {want:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let token = |name: &str| {
        let instance = InstanceId::new(name).expect("valid");
        rt.block_on(async {
            pool.liveliness()
                .declare_token(keys.planner_owner(&robot, &instance))
                .await
                .expect("owner token")
        })
    };
    // "cloud-z" sorts after "cloud-a": the newest wins, not the first name.
    let z = token("cloud-z");
    owner_is(Some("cloud-z"));
    let a = token("cloud-a");
    owner_is(Some("cloud-a"));
    let z2 = {
        rt.block_on(async { z.undeclare().await.expect("undeclared") });
        token("cloud-z")
    };
    owner_is(Some("cloud-z"));
    rt.block_on(async { z2.undeclare().await.expect("undeclared") });
    owner_is(Some("cloud-a"));
    rt.block_on(async { a.undeclare().await.expect("undeclared") });
    owner_is(None);
    link.stop();
}
