//! The planner pool: which instance serves which robot.
//!
//! Every instance sees the same two sets through liveliness tokens: the
//! live planner instances (`{prefix}/planner/alive/*`) and the live robots
//! (`{prefix}/robots/*/alive`). From them each computes the same
//! [`assign`]ment, a pure function — no leader, no messages between
//! instances — and declares an owner token
//! `{prefix}/planner/owner/{robot}/{instance}` for each robot it serves. An
//! edge watches its own owner token and sends its queries to
//! `{prefix}/planner/{robot}/plan/{instance}`; without one (no pool-aware
//! planner, or a moment of churn) it uses the general key, where Zenoh's
//! BestMatching target picks one instance, as before pools existed.
//!
//! The assignment is *rendezvous hashing with bounded loads*: each robot
//! ranks the instances by a stable hash of (robot, instance) and takes the
//! first whose load is under the cap, robots taken in a stable hashed
//! order. The cap is `ceil(robots / instances)`, so the shares differ by at
//! most one (a looser cap moves fewer robots on churn but lets the smallest
//! share fall far below the mean when there are many instances). When an
//! instance goes, its robots and a few displaced by the cap move (2 of 200
//! in the test); a robot coming or going moves about one other (a moved
//! robot's running request is still answered by the instance it was sent
//! to; its next goes to the new owner). See docs/planner.md, "A planner
//! pool".

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use proact_protocol::{InstanceId, KeySpace, RobotId, RobotTopic};
use tokio::sync::mpsc;

/// How long membership changes are gathered before the assignment is
/// recomputed (a fleet starting up changes it hundreds of times a second).
const SETTLE: Duration = Duration::from_millis(20);

/// The most robots one instance serves, given the pool's size.
pub fn capacity(robots: usize, instances: usize) -> usize {
    if instances == 0 {
        return 0;
    }
    robots.div_ceil(instances)
}

/// A stable 64-bit hash (FNV-1a, then the SplitMix64 finaliser): the same on
/// every host and build, unlike `std`'s.
fn stable_hash(parts: &[&str]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in p.bytes().chain(std::iter::once(0xff)) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h ^= h >> 30;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^ (h >> 31)
}

/// Which instance serves each robot. Deterministic in its inputs (not their
/// order); every robot is assigned when there is at least one instance.
pub fn assign<'a>(
    robots: impl IntoIterator<Item = &'a RobotId>,
    instances: impl IntoIterator<Item = &'a InstanceId>,
) -> BTreeMap<RobotId, InstanceId> {
    let instances: BTreeSet<&InstanceId> = instances.into_iter().collect();
    let mut robots: Vec<(u64, &RobotId)> = robots
        .into_iter()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .map(|r| (stable_hash(&["order", r.as_str()]), r))
        .collect();
    robots.sort();
    let mut out = BTreeMap::new();
    if instances.is_empty() {
        return out;
    }
    let cap = capacity(robots.len(), instances.len());
    let mut load: BTreeMap<&InstanceId, usize> = instances.iter().map(|i| (*i, 0)).collect();
    let mut ranked: Vec<(u64, &InstanceId)> = Vec::with_capacity(instances.len());
    for (_, robot) in robots {
        ranked.clear();
        ranked.extend(
            instances
                .iter()
                .map(|i| (stable_hash(&[robot.as_str(), i.as_str()]), *i)),
        );
        ranked.sort_by(|a, b| b.cmp(a));
        // cap · instances ≥ robots, so some instance always has room.
        let pick = ranked
            .iter()
            .map(|(_, i)| *i)
            .find(|i| load.get(i).is_some_and(|l| *l < cap))
            .unwrap_or(ranked[0].1);
        if let Some(l) = load.get_mut(pick) {
            *l += 1;
        }
        out.insert(robot.clone(), pick.clone());
    }
    out
}

/// What this instance knows of its pool, for stats and limits.
#[derive(Debug, Default)]
pub struct PoolView {
    instances: AtomicU32,
    owned: AtomicU32,
}

impl PoolView {
    /// A view of a pool of `n` instances (tests, tools).
    pub fn with_instances(n: u32) -> Self {
        Self {
            instances: AtomicU32::new(n),
            owned: AtomicU32::new(0),
        }
    }

    /// Live instances in the pool, this one included (1 before the first
    /// membership is known).
    pub fn instances(&self) -> u32 {
        self.instances.load(Ordering::Relaxed).max(1)
    }

    /// Robots this instance declares it serves.
    pub fn owned(&self) -> u32 {
        self.owned.load(Ordering::Relaxed)
    }
}

enum Change {
    Instance(InstanceId, bool),
    Robot(RobotId, bool),
}

/// Runs this instance's side of the pool on `session` until aborted: watches
/// membership and keeps one owner token per robot assigned to it. Dropping
/// the task drops the tokens (the instance then serves nobody by token).
pub async fn run(
    session: zenoh::Session,
    keys: KeySpace,
    me: InstanceId,
    view: Arc<PoolView>,
) -> Result<(), zenoh::Error> {
    let (tx, mut rx) = mpsc::unbounded_channel::<Change>();
    let k = keys.clone();
    let t = tx.clone();
    let _instances = session
        .liveliness()
        .declare_subscriber(keys.planner_alive_any())
        .history(true)
        .callback(move |s| {
            if let Some(proact_protocol::Key::PlannerAlive { instance }) =
                k.parse(s.key_expr().as_str())
            {
                let up = s.kind() == zenoh::sample::SampleKind::Put;
                let _ = t.send(Change::Instance(instance, up));
            }
        })
        .await?;
    let k = keys.clone();
    let _robots = session
        .liveliness()
        .declare_subscriber(keys.all_robots(RobotTopic::Alive))
        .history(true)
        .callback(move |s| {
            if let Some(proact_protocol::Key::Robot { robot, .. }) = k.parse(s.key_expr().as_str())
            {
                let up = s.kind() == zenoh::sample::SampleKind::Put;
                let _ = tx.send(Change::Robot(robot, up));
            }
        })
        .await?;
    let mut instances: BTreeSet<InstanceId> = BTreeSet::from([me.clone()]);
    let mut robots: BTreeSet<RobotId> = BTreeSet::new();
    let mut tokens: HashMap<RobotId, zenoh::liveliness::LivelinessToken> = HashMap::new();
    let apply = |c: Change, instances: &mut BTreeSet<InstanceId>, robots: &mut BTreeSet<_>| {
        match c {
            Change::Instance(i, true) => {
                instances.insert(i);
            }
            // This instance serves for as long as it runs, whatever a
            // stale view says.
            Change::Instance(i, false) if i != me => {
                instances.remove(&i);
            }
            Change::Instance(..) => {}
            Change::Robot(r, true) => {
                robots.insert(r);
            }
            Change::Robot(r, false) => {
                robots.remove(&r);
            }
        }
    };
    while let Some(first) = rx.recv().await {
        apply(first, &mut instances, &mut robots);
        tokio::time::sleep(SETTLE).await;
        while let Ok(c) = rx.try_recv() {
            apply(c, &mut instances, &mut robots);
        }
        let mine: BTreeSet<RobotId> = assign(&robots, &instances)
            .into_iter()
            .filter(|(_, i)| *i == me)
            .map(|(r, _)| r)
            .collect();
        let lost: Vec<RobotId> = tokens
            .keys()
            .filter(|r| !mine.contains(*r))
            .cloned()
            .collect();
        for r in lost {
            if let Some(t) = tokens.remove(&r) {
                let _ = t.undeclare().await;
            }
        }
        for r in mine {
            if tokens.contains_key(&r) {
                continue;
            }
            match session
                .liveliness()
                .declare_token(keys.planner_owner(&r, &me))
                .await
            {
                Ok(t) => {
                    tokens.insert(r, t);
                }
                Err(e) => tracing::warn!("cannot declare the owner token of {r}: {e}"),
            }
        }
        view.instances.store(
            u32::try_from(instances.len()).unwrap_or(u32::MAX),
            Ordering::Relaxed,
        );
        view.owned.store(
            u32::try_from(tokens.len()).unwrap_or(u32::MAX),
            Ordering::Relaxed,
        );
        tracing::debug!(
            instances = instances.len(),
            robots = robots.len(),
            owned = tokens.len(),
            "pool assignment"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robots(n: usize) -> Vec<RobotId> {
        (0..n)
            .map(|i| RobotId::new(format!("robot-{i}")).expect("valid"))
            .collect()
    }

    fn instances(names: &[&str]) -> Vec<InstanceId> {
        names
            .iter()
            .map(|n| InstanceId::new(*n).expect("valid"))
            .collect()
    }

    fn shares(a: &BTreeMap<RobotId, InstanceId>) -> BTreeMap<&InstanceId, usize> {
        let mut s = BTreeMap::new();
        for i in a.values() {
            *s.entry(i).or_insert(0) += 1;
        }
        s
    }

    #[test]
    fn every_robot_gets_one_live_instance_and_the_shares_are_even() {
        for n_inst in 1..=6 {
            let names: Vec<String> = (0..n_inst).map(|i| format!("cloud-{i}")).collect();
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            let inst = instances(&refs);
            for m in [1, 7, 60, 100, 500, 1000] {
                let rs = robots(m);
                let a = assign(&rs, &inst);
                assert_eq!(a.len(), m);
                let s = shares(&a);
                let cap = capacity(m, n_inst);
                assert!(s.values().all(|l| *l <= cap), "{n_inst} × {m}: {s:?}");
                if m >= 60 {
                    let mean = m as f64 / n_inst as f64;
                    let lo = *s.values().min().unwrap_or(&0) as f64;
                    let hi = *s.values().max().unwrap_or(&0) as f64;
                    assert!(
                        s.len() == n_inst && hi <= mean * 1.2 && lo >= mean * 0.8,
                        "{n_inst} instances × {m} robots: {s:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_assignment_does_not_depend_on_the_order_it_learns_things_in() {
        let rs = robots(100);
        let inst = instances(&["a", "b", "c"]);
        let mut rev_r = rs.clone();
        rev_r.reverse();
        let mut rev_i = inst.clone();
        rev_i.reverse();
        assert_eq!(assign(&rs, &inst), assign(&rev_r, &rev_i));
    }

    #[test]
    fn when_an_instance_goes_only_its_robots_and_few_others_move() {
        let rs = robots(300);
        let three = instances(&["a", "b", "c"]);
        let before = assign(&rs, &three);
        let after = assign(&rs, &three[..2]);
        let moved: Vec<&RobotId> = rs
            .iter()
            .filter(|r| before[*r] != after[*r] && before[*r].as_str() != "c")
            .collect();
        // Robots of a and b stay where they are, but for those the larger
        // cap lets return to their first choice.
        assert!(
            moved.len() <= rs.len() / 10,
            "{} robots of surviving instances moved",
            moved.len()
        );
        assert!(after.values().all(|i| i.as_str() != "c"));
        // And it comes back: the same assignment as before it went.
        assert_eq!(assign(&rs, &three), before);
    }

    #[test]
    fn a_robot_joining_moves_few_others() {
        let rs = robots(260);
        let inst = instances(&["a", "b", "c"]);
        let mut before = assign(&rs[..200], &inst);
        let (mut most, mut total) = (0, 0);
        for m in 201..=260 {
            let after = assign(&rs[..m], &inst);
            let moved = rs[..m - 1]
                .iter()
                .filter(|r| before[*r] != after[*r])
                .count();
            most = most.max(moved);
            total += moved;
            before = after;
        }
        // Measured: at most 3, 57 in all (about one per join).
        assert!(most <= 6 && total <= 90, "at most {most}, {total} in all");
    }

    #[test]
    fn no_instance_no_assignment() {
        assert!(assign(&robots(3), &Vec::<InstanceId>::new()).is_empty());
        assert_eq!(capacity(10, 0), 0);
        assert_eq!(capacity(0, 3), 0);
    }
}
