//! Φ's reports scored by identity. Each disturbance the simulator fires
//! waits for the report that concerns the same thing: an added object for
//! an `object_added` of a perceived object of its label where it is (or in
//! the hand, if it is held); a removed one for an `object_removed` of the
//! ID last perceived with its label where it was (seen from above: one
//! taken from the hand is believed fallen straight down); a container for the
//! `container_removed` naming it; a goal change for `goal_changed`. A
//! report that concerns nothing that fired is false (a phantom, a track
//! lost and found under a new ID); what never gets its report is missed.
//! An addition first reported under a look-alike's label is the added
//! object's report once its track's label turns to that object's (within
//! [`RELABEL_S`]): identity is the ID, the label is what it is seen as.
//! What fires before the initial plan request and is in its state is
//! reported by that request ([`Ledger::initial`]).
//! Removals of objects that left with a container belong to that
//! container's report and count as neither.

use std::collections::HashMap;

use nalgebra::Vector3;
use proact_protocol::{ContainerId, DisturbanceKind, EnvState, Goal, Location, ObjectId};
use proact_sim::world::{Fired, World};

/// How near (m) a perceived object must be to where the true one is (or
/// was) to be that object.
pub const MATCH_M: f64 = 0.10;

/// One object as the world held it just before a tick: (uid, label,
/// position).
pub type Snapshot = (u32, &'static str, Vector3<f64>);

/// What the world held just before a tick.
pub type Before = Vec<Snapshot>;

/// A fired disturbance still waiting for its report.
#[derive(Debug, Clone)]
struct Pending {
    at: f64,
    kind: DisturbanceKind,
    uid: Option<u32>,
    label: &'static str,
    /// Where the object was when it fired (added: where it appeared).
    place: Vector3<f64>,
    container: Option<ContainerId>,
}

/// Seconds within which an addition reported under a look-alike's label
/// may turn out, by its track's label, to be the added object.
pub const RELABEL_S: f64 = 2.0;

/// Where a perceived ID was last seen.
#[derive(Debug, Clone)]
struct Perceived {
    label: String,
    place: Vector3<f64>,
    held: bool,
}

impl Perceived {
    fn of(o: &proact_protocol::Object) -> Self {
        Self {
            label: o.label.clone(),
            place: Vector3::from(o.pose.p),
            held: o.location == Location::Gripper,
        }
    }
}

/// The disturbances of one episode and Φ's reports of them.
#[derive(Debug, Clone, Default)]
pub struct Ledger {
    pending: Vec<Pending>,
    /// Objects that left with a container (label, where they were).
    gone_with_containers: Vec<(&'static str, Vector3<f64>)>,
    perceived: HashMap<ObjectId, Perceived>,
    /// Each matched report: its kind and seconds from the disturbance.
    pub latencies: Vec<(DisturbanceKind, f64)>,
    /// Reports that concerned nothing that fired.
    pub false_reports: u32,
    /// Additions reported (ID, when) that matched no pending one, counted
    /// false until their track's label may say otherwise ([`RELABEL_S`]).
    relabel: Vec<(ObjectId, f64)>,
    /// The goal in force: a goal change to it again is a message, not a
    /// change, and has no report to wait for.
    goal: Option<Goal>,
}

impl Ledger {
    /// A ledger for an episode that starts with `goal` in force.
    pub fn new(goal: &Goal) -> Self {
        Self {
            goal: Some(goal.clone()),
            ..Self::default()
        }
    }

    /// Disturbances fired and not yet reported.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// What is still waiting for its report, for logs.
    pub fn describe_pending(&self) -> Vec<String> {
        self.pending
            .iter()
            .map(|p| {
                let what = match (&p.uid, &p.container) {
                    (_, Some(c)) => format!("container {c}"),
                    (Some(uid), None) => format!(
                        "{} (uid {uid}) at ({:.3}, {:.3})",
                        p.label, p.place.x, p.place.y
                    ),
                    (None, None) => String::new(),
                };
                format!("{} {what} at t = {:.2} s", p.kind, p.at)
            })
            .collect()
    }

    /// `f` fired at `at`; `before` is what the world held before the tick
    /// (a removed object is gone from `world` by now).
    pub fn fired(&mut self, at: f64, f: &Fired, before: &[Snapshot], world: &World) {
        let was = |uid: u32| before.iter().find(|b| b.0 == uid);
        let pending = match f {
            Fired::Added { uid } => world.object(*uid).map(|o| Pending {
                at,
                kind: DisturbanceKind::ObjectAdded,
                uid: Some(*uid),
                label: o.kind.label,
                place: o.pose.translation.vector,
                container: None,
            }),
            Fired::Removed { uid } => was(*uid).map(|&(_, label, place)| Pending {
                at,
                kind: DisturbanceKind::ObjectRemoved,
                uid: Some(*uid),
                label,
                place,
                container: None,
            }),
            Fired::ContainerRemoved { id, objects } => {
                for uid in objects {
                    if let Some(&(_, label, place)) = was(*uid) {
                        self.gone_with_containers.push((label, place));
                    }
                }
                Some(Pending {
                    at,
                    kind: DisturbanceKind::ContainerRemoved,
                    uid: None,
                    label: "",
                    place: Vector3::zeros(),
                    container: Some(id.clone()),
                })
            }
            Fired::GoalChanged if self.goal.as_ref() == Some(&world.goal) => {
                tracing::debug!("t = {at:.2} s: the goal in force was sent again; no change");
                None
            }
            Fired::GoalChanged => {
                self.goal = Some(world.goal.clone());
                Some(Pending {
                    at,
                    kind: DisturbanceKind::GoalChanged,
                    uid: None,
                    label: "",
                    place: Vector3::zeros(),
                    container: None,
                })
            }
        };
        if let Some(p) = pending {
            self.pending.push(p);
        }
    }

    /// Φ reported a disturbance at `now`; `state` is the state it looked at.
    pub fn reported(
        &mut self,
        now: f64,
        kind: DisturbanceKind,
        object: Option<ObjectId>,
        container: Option<&ContainerId>,
        state: Option<&EnvState>,
        world: &World,
    ) {
        let found = match kind {
            DisturbanceKind::GoalChanged => self.pending.iter().position(|p| p.kind == kind),
            DisturbanceKind::ContainerRemoved => self
                .pending
                .iter()
                .position(|p| p.kind == kind && p.container.as_ref() == container),
            DisturbanceKind::ObjectAdded => {
                let found = object
                    .and_then(|id| state?.object(id))
                    .and_then(|o| self.added(&Perceived::of(o), world));
                if found.is_none()
                    && let Some(id) = object
                {
                    self.relabel.push((id, now));
                }
                found
            }
            DisturbanceKind::ObjectRemoved => {
                let seen = object.and_then(|id| self.perceived.get(&id)).cloned();
                // Horizontally: an object taken from the hand is believed
                // fallen straight down from where the hand held it.
                let found = seen
                    .as_ref()
                    .and_then(|s| self.nearest(kind, s, |p| Some((p.place - s.place).xy().norm())));
                if found.is_none()
                    && seen.is_some_and(|s| {
                        self.gone_with_containers
                            .iter()
                            .any(|(l, at)| *l == s.label && (at - s.place).norm() < MATCH_M)
                    })
                {
                    // Left with its container: that report counts.
                    return;
                }
                found
            }
        };
        match found {
            Some(i) => {
                let p = self.pending.remove(i);
                self.latencies.push((kind, (now - p.at).max(0.0)));
            }
            None => {
                tracing::debug!(
                    "Φ reported {kind} (object {object:?}, container {container:?}) \
                     that matches nothing that fired"
                );
                self.false_reports += 1;
            }
        }
    }

    /// The initial plan request went out at `now` with `state`: what fired
    /// before it (while the initial scene was taken,
    /// `perception.initial_frames`) and is in that state as it now is —
    /// an added object perceived where it is, a removed one no longer
    /// perceived where it was, a container gone, the goal in force — needs
    /// no report: the first plan has it.
    pub fn initial(&mut self, now: f64, state: &EnvState, world: &World) {
        let mut i = 0;
        while i < self.pending.len() {
            let p = &self.pending[i];
            let taken = match p.kind {
                DisturbanceKind::ObjectAdded => state.objects.iter().any(|o| {
                    let seen = Perceived::of(o);
                    self.added(&seen, world).is_some_and(|k| k == i)
                }),
                DisturbanceKind::ObjectRemoved => !state.objects.iter().any(|o| {
                    o.label == p.label && (Vector3::from(o.pose.p) - p.place).xy().norm() < MATCH_M
                }),
                DisturbanceKind::ContainerRemoved => !state
                    .containers
                    .iter()
                    .any(|c| Some(&c.id) == p.container.as_ref()),
                DisturbanceKind::GoalChanged => true,
            };
            if taken {
                let p = self.pending.remove(i);
                self.latencies.push((p.kind, (now - p.at).max(0.0)));
            } else {
                i += 1;
            }
        }
    }

    /// The pending addition that `seen`, reported added, is: of its label,
    /// where the added object is now (or in the hand, if it is held).
    fn added(&self, seen: &Perceived, world: &World) -> Option<usize> {
        self.nearest(DisturbanceKind::ObjectAdded, seen, |p| {
            let now = world.object(p.uid?)?;
            if seen.held {
                return (world.held() == p.uid).then_some(0.0);
            }
            Some((now.pose.translation.vector - seen.place).norm())
        })
    }

    /// The pending disturbance of `kind` and `seen`'s label nearest by
    /// `dist` within [`MATCH_M`].
    fn nearest(
        &self,
        kind: DisturbanceKind,
        seen: &Perceived,
        dist: impl Fn(&Pending) -> Option<f64>,
    ) -> Option<usize> {
        self.pending
            .iter()
            .enumerate()
            .filter(|(_, p)| p.kind == kind && p.label == seen.label)
            .filter_map(|(i, p)| Some((i, dist(p)?)))
            .filter(|&(_, d)| d < MATCH_M)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }

    /// Remembers where each perceived ID is (removal reports name IDs that
    /// the state no longer holds); an addition reported under a
    /// look-alike's label whose track has since turned to the added
    /// object's label is that addition's report after all, from when it
    /// was made.
    pub fn saw(&mut self, state: &EnvState, world: &World) {
        if !self.relabel.is_empty() {
            let now = world.time;
            let mut i = 0;
            while i < self.relabel.len() {
                let (id, at) = self.relabel[i];
                let found = state
                    .object(id)
                    .and_then(|o| self.added(&Perceived::of(o), world));
                if let Some(p) = found {
                    let p = self.pending.remove(p);
                    self.latencies
                        .push((DisturbanceKind::ObjectAdded, (at - p.at).max(0.0)));
                    self.false_reports = self.false_reports.saturating_sub(1);
                    self.relabel.swap_remove(i);
                } else if now - at > RELABEL_S {
                    self.relabel.swap_remove(i);
                } else {
                    i += 1;
                }
            }
        }
        for o in &state.objects {
            let place = Vector3::from(o.pose.p);
            let held = o.location == Location::Gripper;
            match self.perceived.get_mut(&o.id) {
                Some(p) => {
                    if p.label != o.label {
                        p.label.clone_from(&o.label);
                    }
                    p.place = place;
                    p.held = held;
                }
                None => {
                    self.perceived.insert(
                        o.id,
                        Perceived {
                            label: o.label.clone(),
                            place,
                            held,
                        },
                    );
                }
            }
        }
    }
}

/// What `world` holds now, for [`Ledger::fired`], into `out`.
pub fn before(world: &World, out: &mut Before) {
    out.extend(
        world
            .objects
            .iter()
            .map(|o| (o.uid, o.kind.label, o.pose.translation.vector)),
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use proact_protocol::RobotId;

    /// S5 (cube 1 in the red basket, banana 2 in the gripper, tennis ball
    /// 3 and mustard bottle 4 on the table), its truth as a perceived
    /// state (IDs are the simulator's uids), and a ledger that saw it.
    fn s5() -> (World, EnvState, Ledger) {
        let scenario = proact_sim::builtin("S5").expect("S5");
        let world = World::new(&scenario, 100.0);
        let state = world.truth(&RobotId::new("r").expect("id"), 0);
        let mut ledger = Ledger::default();
        ledger.saw(&state, &world);
        (world, state, ledger)
    }

    fn snapshot(world: &World) -> Before {
        let mut out = Vec::new();
        before(world, &mut out);
        out
    }

    const ADDED: DisturbanceKind = DisturbanceKind::ObjectAdded;
    const REMOVED: DisturbanceKind = DisturbanceKind::ObjectRemoved;

    #[test]
    fn a_false_removal_does_not_take_a_real_ones_latency() {
        let (world, state, mut l) = s5();
        let taken = snapshot(&world);
        l.fired(1.0, &Fired::Removed { uid: 3 }, &taken, &world);
        assert_eq!(l.pending(), 1);
        // Under noise the estimator drops the bottle (it is still there),
        // then an ID it never had: both are false, the ball still waits.
        l.reported(1.2, REMOVED, Some(4), None, Some(&state), &world);
        l.reported(1.3, REMOVED, Some(99), None, Some(&state), &world);
        assert_eq!((l.false_reports, l.pending()), (2, 1));
        assert!(l.latencies.is_empty(), "popped by count: {:?}", l.latencies);
        l.reported(1.5, REMOVED, Some(3), None, Some(&state), &world);
        assert_eq!(l.pending(), 0);
        assert_eq!(l.latencies.len(), 1);
        assert_eq!(l.latencies[0].0, REMOVED);
        assert!((l.latencies[0].1 - 0.5).abs() < 1e-9, "{:?}", l.latencies);
    }

    #[test]
    fn an_object_taken_from_the_hand_is_matched_where_it_was_believed_to_fall() {
        let (world, mut state, mut l) = s5();
        // The banana (uid 2) is taken from the hand; the estimator believes
        // it fell straight down onto the table and, never seeing it there,
        // reports it removed from that spot, well below the hand.
        let taken = snapshot(&world);
        l.fired(1.0, &Fired::Removed { uid: 2 }, &taken, &world);
        if let Some(o) = state.objects.iter_mut().find(|o| o.id == 2) {
            o.pose.p[2] = 0.02;
            o.location = Location::Table;
        }
        l.saw(&state, &world);
        let hand = taken.iter().find(|t| t.0 == 2).map(|t| t.2.z);
        assert!(hand.is_some_and(|z| z > 0.02 + MATCH_M), "{hand:?}");
        l.reported(2.2, REMOVED, Some(2), None, Some(&state), &world);
        assert_eq!((l.false_reports, l.pending()), (0, 0));
    }

    #[test]
    fn an_addition_is_the_perceived_object_of_its_label_where_it_is() {
        let (world, state, mut l) = s5();
        // Say the bottle (uid 4) was the one added.
        l.fired(2.0, &Fired::Added { uid: 4 }, &snapshot(&world), &world);
        // A phantom cube reported added is not it.
        l.reported(2.1, ADDED, Some(1), None, Some(&state), &world);
        assert_eq!((l.false_reports, l.pending()), (1, 1));
        // A bottle perceived 20 cm from where the true one is is not it.
        let mut far = state.clone();
        if let Some(o) = far.objects.iter_mut().find(|o| o.id == 4) {
            o.pose.p[0] += 0.2;
        }
        l.reported(2.2, ADDED, Some(4), None, Some(&far), &world);
        assert_eq!((l.false_reports, l.pending()), (2, 1));
        l.reported(2.3, ADDED, Some(4), None, Some(&state), &world);
        assert_eq!((l.false_reports, l.pending()), (2, 0));
        assert!((l.latencies[0].1 - 0.3).abs() < 1e-9);
        // The held banana reported as added matches only a held addition.
        l.fired(3.0, &Fired::Added { uid: 2 }, &snapshot(&world), &world);
        l.reported(3.1, ADDED, Some(2), None, Some(&state), &world);
        assert_eq!(l.pending(), 0, "the banana is in the hand in both");
    }

    #[test]
    fn an_addition_first_seen_under_a_look_alikes_label_is_its_report_once_relabelled() {
        let (mut world, state, mut l) = s5();
        // The bottle (uid 4) was added at 2.0 s; at 2.1 s Φ reports it
        // added as a sugar box, its track's first label.
        l.fired(2.0, &Fired::Added { uid: 4 }, &snapshot(&world), &world);
        let mut first = state.clone();
        if let Some(o) = first.objects.iter_mut().find(|o| o.id == 4) {
            o.label = "sugar_box".into();
        }
        l.reported(2.1, ADDED, Some(4), None, Some(&first), &world);
        assert_eq!((l.false_reports, l.pending()), (1, 1));
        // Still a sugar box a frame later: nothing changes.
        world.time = 2.2;
        l.saw(&first, &world);
        assert_eq!((l.false_reports, l.pending()), (1, 1));
        // Its votes turn to the bottle: the report was the bottle's, 0.1 s
        // after it was added.
        world.time = 2.3;
        l.saw(&state, &world);
        assert_eq!((l.false_reports, l.pending()), (0, 0));
        assert!((l.latencies[0].1 - 0.1).abs() < 1e-9);

        // One that turns only after RELABEL_S stays false, and the
        // addition missed.
        let (mut world, state, mut l) = s5();
        l.fired(2.0, &Fired::Added { uid: 4 }, &snapshot(&world), &world);
        l.reported(2.1, ADDED, Some(4), None, Some(&first), &world);
        world.time = 2.1 + RELABEL_S + 0.1;
        l.saw(&first, &world);
        l.saw(&state, &world);
        assert_eq!((l.false_reports, l.pending()), (1, 1));
        // A phantom of another label nowhere near stays false too.
        let (world, state, mut l) = s5();
        l.fired(2.0, &Fired::Added { uid: 4 }, &snapshot(&world), &world);
        l.reported(2.1, ADDED, Some(1), None, Some(&state), &world);
        l.saw(&state, &world);
        assert_eq!((l.false_reports, l.pending()), (1, 1));
    }

    #[test]
    fn what_fired_before_the_initial_request_and_is_in_its_state_needs_no_report() {
        // The bottle (uid 4) added and the ball (uid 3) removed at 0.1 s,
        // while the initial scene was taken; the initial request at 0.27 s
        // has the bottle where it is and no ball.
        let (mut world, state, mut l) = s5();
        l.fired(0.1, &Fired::Added { uid: 4 }, &snapshot(&world), &world);
        let before = snapshot(&world);
        world.objects.retain(|o| o.uid != 3);
        l.fired(0.1, &Fired::Removed { uid: 3 }, &before, &world);
        let mut initial = state.clone();
        initial.objects.retain(|o| o.id != 3);
        l.initial(0.27, &initial, &world);
        assert_eq!((l.false_reports, l.pending()), (0, 0));
        assert_eq!(l.latencies.len(), 2);
        assert!(l.latencies.iter().all(|(_, s)| (s - 0.17).abs() < 1e-9));
        // One the initial state does not show stays pending: the bottle
        // added but not yet seen, the ball removed but still believed there.
        let (mut world, state, mut l) = s5();
        l.fired(0.1, &Fired::Added { uid: 4 }, &snapshot(&world), &world);
        let before = snapshot(&world);
        world.objects.retain(|o| o.uid != 3);
        l.fired(0.1, &Fired::Removed { uid: 3 }, &before, &world);
        let mut unseen = state.clone();
        unseen.objects.retain(|o| o.id != 4);
        l.initial(0.27, &unseen, &world);
        assert_eq!((l.false_reports, l.pending()), (0, 2));
    }

    #[test]
    fn removals_of_a_containers_contents_belong_to_its_report() {
        let (world, state, mut l) = s5();
        let red = ContainerId::new("red_basket").expect("id");
        let gone = Fired::ContainerRemoved {
            id: red.clone(),
            objects: vec![1],
        };
        l.fired(4.0, &gone, &snapshot(&world), &world);
        // The cube that went with it: neither matched nor false.
        l.reported(4.2, REMOVED, Some(1), None, Some(&state), &world);
        assert_eq!((l.false_reports, l.pending()), (0, 1));
        let white = ContainerId::new("white_basket").expect("id");
        let kind = DisturbanceKind::ContainerRemoved;
        l.reported(4.3, kind, None, Some(&white), Some(&state), &world);
        assert_eq!((l.false_reports, l.pending()), (1, 1), "the other basket");
        l.reported(4.4, kind, None, Some(&red), Some(&state), &world);
        assert_eq!((l.false_reports, l.pending()), (1, 0));
        // A goal change nobody made.
        let goal = DisturbanceKind::GoalChanged;
        l.reported(5.0, goal, None, None, Some(&state), &world);
        assert_eq!(l.false_reports, 2);
        l.fired(6.0, &Fired::GoalChanged, &[], &world);
        l.reported(6.0, goal, None, None, Some(&state), &world);
        assert_eq!((l.false_reports, l.pending(), l.latencies.len()), (2, 0, 2));
    }

    #[test]
    fn the_goal_in_force_sent_again_is_not_a_change_to_detect() {
        let (mut world, _, _) = s5();
        let mut l = Ledger::new(&world.goal);
        l.fired(1.0, &Fired::GoalChanged, &[], &world);
        assert_eq!(l.pending(), 0, "the same goal: nothing to report");
        world.goal = Goal::new("Put everything into the white basket.");
        l.fired(2.0, &Fired::GoalChanged, &[], &world);
        assert_eq!(l.pending(), 1, "a new goal waits for its report");
        l.fired(3.0, &Fired::GoalChanged, &[], &world);
        assert_eq!(l.pending(), 1, "sent again: still one change");
    }
}
