//! The builtin planner: an optimal symbolic planner for sorting goals.
//!
//! It is an oracle, not a VLM: it reads `goal.assign` and the state's object
//! locations and returns the shortest plan that puts every constrained object
//! into its container. It is what `proact demo` runs without an API key and
//! where the evaluation's `min_steps` comes from.
//!
//! Optimality: an object that is not where the goal wants it needs at least a
//! `pick` and a `place`, or only a `place` if it is already in the gripper, and
//! the plan below uses exactly those. The one extra step it may take is
//! putting down a held object that the goal does not constrain, when other
//! objects still have to be moved (the gripper must be empty to pick); any
//! plan needs that step too.

use proact_protocol::{Action, ActionFailure, ContainerId, EnvState, Goal, Location, Object};

/// Why the builtin planner cannot plan.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BuiltinError {
    #[error(
        "the builtin planner needs goal.assign (category → container); this goal has only text: {0:?}"
    )]
    NoAssignment(String),
    #[error(
        "the gripper holds object {held}, which must be put down first, but there is no container"
    )]
    NowhereToPutDown { held: u32 },
}

/// The shortest plan from `state` to `goal`.
pub fn plan(state: &EnvState, goal: &Goal) -> Result<Vec<Action>, BuiltinError> {
    if goal.assign.is_none() {
        return Err(BuiltinError::NoAssignment(goal.text.clone()));
    }
    let target = |o: &Object| goal.target_for_object(&o.label, o.category()).cloned();
    let misplaced = |o: &Object| match (target(o), &o.location) {
        (Some(t), Location::Container(c)) => *c != t,
        (Some(_), _) => true,
        (None, _) => false,
    };

    let mut actions = Vec::new();
    let held = state.gripper.holding.and_then(|id| state.object(id));
    // Objects to move, other than the one in hand, in the order of
    // [`motion_order`]: every order has the same length; this one only
    // makes the motions possible where a container is crowded.
    let mut to_move: Vec<&Object> = state
        .objects
        .iter()
        .filter(|o| o.location != Location::Gripper && misplaced(o))
        .collect();
    to_move.sort_by_key(|o| (o.location == Location::Table, o.id));
    let to_move = motion_order(state, to_move, |o| {
        goal.target_for_object(&o.label, o.category())
    });

    if let Some(h) = held {
        match target(h) {
            Some(t) => actions.push(place(h.id, t)),
            None if !to_move.is_empty() => {
                let any = state
                    .containers
                    .first()
                    .ok_or(BuiltinError::NowhereToPutDown { held: h.id })?;
                actions.push(place(h.id, any.id.clone()));
            }
            None => {}
        }
    }
    for o in to_move {
        if let Some(t) = target(o) {
            actions.push(Action::Pick { object: o.id });
            actions.push(place(o.id, t));
        }
    }
    Ok(actions)
}

/// [`plan`] for a request that reports `failure` after the actions `done`:
/// where a pick failed because a perceived object stood in the way
/// ([`ActionFailure::obstacle`]; a link of the arm or the hand against a
/// tall neighbour, which the order of [`plan`] cannot foresee), that
/// object is moved first —
///
/// - to its own target, where the goal moves it anyway (the plan is as
///   long; generated G7-0547: after a goal change swapped two baskets'
///   contents, a baseball beside a mustard bottle that was to leave too);
/// - else out of the way into the container it stands in (two steps more;
///   the edge releases it where the failed pick stays possible, G7-0099:
///   a tennis ball let go beside a mustard bottle that stays, the wrist
///   hit the bottle on every way down), at most twice an episode per
///   object (`done` places it there no more than once), so that two
///   obstacles cannot take turns for ever.
///
/// A failed pick that the plan does not make (the edge was moving an
/// object out of the way, and something blocks that too) puts the
/// obstacle before every pick. An obstacle on the table that stays
/// (nowhere to put it back) and any other failure leave [`plan`]'s answer.
pub fn replan(
    state: &EnvState,
    goal: &Goal,
    failure: Option<&ActionFailure>,
    done: &[Action],
) -> Result<Vec<Action>, BuiltinError> {
    let mut actions = plan(state, goal)?;
    let Some((x, y)) = failure.and_then(|f| match f.action {
        Action::Pick { object } => f.obstacle().map(|y| (object, y)),
        Action::Place { .. } => None,
    }) else {
        return Ok(actions);
    };
    // A pick the plan does not make (the edge moving an object out of the
    // way, itself blocked): the obstacle goes before every pick.
    let px = actions
        .iter()
        .position(|a| *a == Action::Pick { object: x })
        .or_else(|| {
            actions
                .iter()
                .position(|a| matches!(a, Action::Pick { .. }))
        });
    let (Some(px), Some(obstacle)) = (px, state.object(y)) else {
        return Ok(actions);
    };
    if x == y || obstacle.location == Location::Gripper {
        return Ok(actions);
    }
    match actions
        .iter()
        .position(|a| *a == Action::Pick { object: y })
    {
        Some(py) if py > px && py + 1 < actions.len() => {
            let moved: Vec<Action> = actions.drain(py..py + 2).collect();
            actions.splice(px..px, moved);
        }
        Some(_) => {}
        None => {
            let Location::Container(c) = &obstacle.location else {
                return Ok(actions);
            };
            let placed = done
                .iter()
                .filter(|a| matches!(a, Action::Place { object, target } if *object == y && target == c))
                .count();
            if placed <= 1 {
                actions.splice(px..px, [Action::Pick { object: y }, place(y, c.clone())]);
            }
        }
    }
    Ok(actions)
}

/// The length of the optimal plan: the paper's "minimum number of steps to
/// goal", the numerator of efficiency.
pub fn min_steps(state: &EnvState, goal: &Goal) -> Result<usize, BuiltinError> {
    plan(state, goal).map(|p| p.len())
}

/// How far from an object's centre the fully open fingers reach (half
/// their 8 cm opening and their 5 mm thickness), with 1 cm to spare, metres.
pub const FINGER_ROOM: f64 = 0.055;

/// Whether `b` stands where the open fingers come down around `a`: on the
/// same support (both on the table, or both in one container: a basket's
/// wall stands between the inside and the outside anyway) and within
/// [`FINGER_ROOM`] of its centre, b's footprint counted.
fn in_the_way(a: &Object, b: &Object) -> bool {
    if a.location != b.location {
        return false;
    }
    let d = (a.pose.p[0] - b.pose.p[0]).hypot(a.pose.p[1] - b.pose.p[1]);
    d < FINGER_ROOM + footprint(b)
}

/// Whether `b` must be moved before `a`: it stands in the way of the
/// fingers around `a`, and `a` does not stand in its way (of two objects in
/// each other's way, either order frees the second).
fn must_precede(b: &Object, a: &Object) -> bool {
    in_the_way(a, b) && !in_the_way(b, a)
}

/// `objects` (each to be picked and placed into `target(o)`) ordered so
/// that the fingers find room, deterministically (`objects` come sorted:
/// those in a wrong container first, then by ID). At each step:
///
/// 1. Objects whose target still holds objects that must leave it wait for
///    them (nothing goes into a container beside what the fingers must
///    still reach down to), the first in order going first. Where every
///    object waits (a cycle: two baskets' contents to be swapped), one
///    goes where the most floor is free as things stand then, the fingers'
///    room around each object counted ([`free_floor`]): it lands beside
///    what has yet to leave there. The swap so goes back and forth, each
///    basket gaining one only where it has the room, rather than one
///    basket taking all of the other's contents beside its own (generated
///    scenarios G7-0745, G7-0554: two mugs, a banana and an apple each put
///    into a basket still holding two balls, then neither could be
///    picked). Among as roomy, one from the container with the fewest left
///    to leave (emptying it frees everything that waits on it), the
///    smallest of them: it is the likeliest to fit.
/// 2. An object that must precede that one ([`must_precede`]) goes before
///    it, followed along the chain; where the chain comes back on itself,
///    the object reached last goes.
///
/// (Deferring every blocked object behind every free one would take a
/// wrong basket's contents out last — after others had been put in beside
/// them, where the fingers then cannot reach down.)
fn motion_order<'a, 't>(
    state: &EnvState,
    mut objects: Vec<&'a Object>,
    target: impl Fn(&Object) -> Option<&'t ContainerId>,
) -> Vec<&'a Object> {
    let mut out = Vec::with_capacity(objects.len());
    while !objects.is_empty() {
        let waits = |o: &Object| {
            target(o).is_some_and(|t| {
                objects
                    .iter()
                    .any(|p| p.id != o.id && p.location.container() == Some(t))
            })
        };
        let mut next = match (0..objects.len()).find(|&i| !waits(objects[i])) {
            Some(i) => i,
            None => {
                // Only taking something out of a container frees another.
                let left_in = |o: &Object| {
                    objects
                        .iter()
                        .filter(|p| p.location.container().is_some() && p.location == o.location)
                        .count()
                };
                // Among containers with as few left to leave, one whose
                // contents go where there is the most floor left beside
                // what is still in there.
                let room = |o: &Object| {
                    target(o).map_or(0.0, |t| {
                        // As it will be: what has been moved already is
                        // where it goes, the held object too.
                        let inside = state.objects.iter().filter(|p| {
                            let moved = out.iter().any(|m: &&Object| m.id == p.id);
                            let goes = if moved || p.location == Location::Gripper {
                                target(p)
                            } else {
                                p.location.container()
                            };
                            goes == Some(t)
                        });
                        free_floor(state, t, inside)
                    })
                };
                (0..objects.len())
                    .filter(|&i| objects[i].location.container().is_some())
                    .min_by(|&i, &j| {
                        let (a, b) = (objects[i], objects[j]);
                        room(b)
                            .total_cmp(&room(a))
                            .then(left_in(a).cmp(&left_in(b)))
                            .then(footprint(a).total_cmp(&footprint(b)))
                    })
                    .unwrap_or(0)
            }
        };
        let mut chain = vec![next];
        while let Some(b) = (0..objects.len())
            .find(|&j| !chain.contains(&j) && must_precede(objects[j], objects[next]))
        {
            chain.push(b);
            next = b;
        }
        out.push(objects.remove(next));
    }
    out
}

/// The floor of container `id` in `state` not covered by `inside`
/// (bounding-box footprints, 8 × 8 cm for an unknown label, each grown by
/// [`FINGER_PAD`] on every side), m²; negative when overfull.
fn free_floor<'a>(
    state: &EnvState,
    id: &ContainerId,
    inside: impl Iterator<Item = &'a Object>,
) -> f64 {
    let Some(c) = state.containers.iter().find(|c| c.id == *id) else {
        return 0.0;
    };
    let pad = 2.0 * FINGER_PAD;
    let covered: f64 = inside
        .map(|o| {
            let [x, y] = proact_model::objects::object(&o.label).map_or([0.08, 0.08], |k| {
                let [x, y, _] = k.size();
                [x, y]
            });
            (x + pad) * (y + pad)
        })
        .sum();
    (c.max[0] - c.min[0]) * (c.max[1] - c.min[1]) - covered
}

/// How much room each object takes beyond its footprint on every side in
/// [`free_floor`], metres: the fingers that come down beside it (1 cm
/// thick, and a little play) — a floor half covered by two mugs and two
/// balls has no room left to pick them from.
const FINGER_PAD: f64 = 0.02;

/// The radius of `o`'s footprint (4 cm for an unknown label), metres.
fn footprint(o: &Object) -> f64 {
    proact_model::objects::object(&o.label).map_or(0.04, |k| k.footprint_radius())
}

fn place(object: u32, target: ContainerId) -> Action {
    Action::Place { object, target }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use proact_protocol::V1;

    use super::*;
    use crate::testkit::fixtures::{cid as c, sort_goal, state};

    fn blocked(pick: u32, by: u32) -> ActionFailure {
        ActionFailure {
            action: Action::Pick { object: pick },
            reason: format!(
                "collision on down to object {pick}: link 7 would hit object {by} (mustard_bottle)"
            ),
        }
    }

    /// `s` with its objects 30 cm apart: none in another's way.
    fn apart(mut s: EnvState) -> EnvState {
        for (i, o) in s.objects.iter_mut().enumerate() {
            o.pose.p = [0.3 + 0.3 * i as f64, 0.3, 0.03];
        }
        s
    }

    fn shown(p: &[Action]) -> Vec<String> {
        p.iter().map(ToString::to_string).collect()
    }

    #[test]
    fn a_pick_blocked_by_an_object_the_goal_moves_too_moves_that_one_first() {
        // Both on the table, far apart; the plain order takes the ball first.
        let s = apart(state(&[
            (1, "tennis_ball", "table"),
            (2, "mustard_bottle", "table"),
        ]));
        let goal = sort_goal();
        assert_eq!(
            shown(&plan(&s, &goal).expect("plans")),
            [
                "pick(1)",
                "place(1, red_basket)",
                "pick(2)",
                "place(2, white_basket)"
            ]
        );
        let p = replan(&s, &goal, Some(&blocked(1, 2)), &[]).expect("plans");
        assert_eq!(
            shown(&p),
            [
                "pick(2)",
                "place(2, white_basket)",
                "pick(1)",
                "place(1, red_basket)"
            ],
            "as long, the bottle first"
        );
        // Another failure, or none, leaves the plain plan.
        let other = ActionFailure {
            action: Action::Pick { object: 1 },
            reason: "collision on down to object 1: the fingers would hit the wall of red_basket"
                .into(),
        };
        assert_eq!(replan(&s, &goal, Some(&other), &[]), plan(&s, &goal));
        assert_eq!(replan(&s, &goal, None, &[]), plan(&s, &goal));
    }

    #[test]
    fn an_obstacle_the_goal_keeps_is_moved_aside_in_its_container_at_most_twice() {
        let s = apart(state(&[
            (1, "tennis_ball", "white_basket"),
            (2, "mustard_bottle", "white_basket"),
        ]));
        let goal = sort_goal();
        let p = replan(&s, &goal, Some(&blocked(1, 2)), &[]).expect("plans");
        assert_eq!(
            shown(&p),
            [
                "pick(2)",
                "place(2, white_basket)",
                "pick(1)",
                "place(1, red_basket)"
            ]
        );
        // Put there once (how it got there): once more is allowed …
        let once = [place(2, c("white_basket"))];
        let p = replan(&s, &goal, Some(&blocked(1, 2)), &once).expect("plans");
        assert_eq!(p.len(), 4, "{p:?}");
        // … after that the plain plan: the edge gives up in the end.
        let twice = [
            place(2, c("white_basket")),
            Action::Pick { object: 2 },
            place(2, c("white_basket")),
        ];
        let p = replan(&s, &goal, Some(&blocked(1, 2)), &twice).expect("plans");
        assert_eq!(p, plan(&s, &goal).expect("plans"));
        // On the table, with nowhere it belongs, it stays.
        let s = apart(state(&[
            (1, "tennis_ball", "white_basket"),
            (2, "mustard_bottle", "table"),
        ]));
        let goal = Goal {
            assign: Some(BTreeMap::from([("shape".into(), c("red_basket"))])),
            ..sort_goal()
        };
        let p = replan(&s, &goal, Some(&blocked(1, 2)), &[]).expect("plans");
        assert_eq!(shown(&p), ["pick(1)", "place(1, red_basket)"]);
    }

    #[test]
    fn a_blocked_move_aside_puts_its_obstacle_before_every_pick() {
        // The edge moving 3 out of 1's way, 3's own pick met 2, which the
        // goal moves: 2 goes first (3, where it belongs, is not in the plan).
        let s = apart(state(&[
            (1, "tennis_ball", "table"),
            (2, "mustard_bottle", "table"),
            (3, "apple", "white_basket"),
        ]));
        let p = replan(&s, &sort_goal(), Some(&blocked(3, 2)), &[]).expect("plans");
        assert_eq!(
            shown(&p),
            [
                "pick(2)",
                "place(2, white_basket)",
                "pick(1)",
                "place(1, red_basket)"
            ]
        );
    }

    #[test]
    fn s1_start_sorts_everything_in_two_steps_each() {
        let s = state(&[
            (1, "cube", "table"),
            (2, "banana", "table"),
            (3, "tennis_ball", "table"),
            (4, "mustard_bottle", "table"),
        ]);
        let p = plan(&s, &sort_goal()).expect("plans");
        let shown: Vec<String> = p.iter().map(ToString::to_string).collect();
        assert_eq!(
            shown,
            [
                "pick(1)",
                "place(1, red_basket)",
                "pick(2)",
                "place(2, white_basket)",
                "pick(3)",
                "place(3, red_basket)",
                "pick(4)",
                "place(4, white_basket)"
            ]
        );
    }

    #[test]
    fn an_object_in_the_way_of_the_fingers_is_moved_first() {
        let mut s = state(&[
            (1, "tennis_ball", "table"),
            (2, "banana", "table"),
            (3, "mustard_bottle", "table"),
        ]);
        let at = |s: &mut EnvState, id: u32, x: f64, y: f64| {
            if let Some(o) = s.objects.iter_mut().find(|o| o.id == id) {
                o.pose.p = [x, y, 0.03];
            }
        };
        // The bottle (footprint radius 5.6 cm) 10.5 cm from the ball: within
        // the ball's finger room; the ball (4.6 cm) is not within the
        // bottle's. The banana is far from both.
        at(&mut s, 1, 0.40, 0.10);
        at(&mut s, 2, 0.60, -0.30);
        at(&mut s, 3, 0.40, 0.205);
        let picks = |p: &[Action]| -> Vec<u32> {
            p.iter()
                .filter_map(|a| match a {
                    Action::Pick { object } => Some(*object),
                    _ => None,
                })
                .collect()
        };
        let p = plan(&s, &sort_goal()).expect("plans");
        assert_eq!(picks(&p), [3, 1, 2], "the bottle just before the ball");
        assert_eq!(p.len(), 6, "the same length as any order");
        // Moved 20 cm away it is in nobody's way: by ID again.
        at(&mut s, 3, 0.40, 0.30);
        assert_eq!(picks(&plan(&s, &sort_goal()).expect("plans")), [1, 2, 3]);
    }

    #[test]
    fn a_wrong_baskets_contents_leave_before_anything_goes_in_beside_them() {
        // After a goal change: a cube and a baseball side by side in the
        // white basket (each in the other's way), both wanted in the red
        // one; two food items on the table, wanted in the white one. Taking
        // the two shapes out last would put the food in beside them first.
        let mut s = state(&[
            (1, "banana", "table"),
            (2, "mustard_bottle", "table"),
            (3, "cube", "white_basket"),
            (4, "baseball", "white_basket"),
        ]);
        for (id, x, y) in [
            (1, 0.30, -0.30),
            (2, 0.60, -0.30),
            (3, 0.32, 0.42),
            (4, 0.38, 0.44),
        ] {
            if let Some(o) = s.objects.iter_mut().find(|o| o.id == id) {
                o.pose.p = [x, y, 0.03];
            }
        }
        let picks: Vec<u32> = plan(&s, &sort_goal())
            .expect("plans")
            .iter()
            .filter_map(|a| match a {
                Action::Pick { object } => Some(*object),
                _ => None,
            })
            .collect();
        assert_eq!(picks, [3, 4, 1, 2]);
    }

    /// The most objects each container holds at once while `plan` runs
    /// from `s`.
    fn peaks(s: &EnvState, plan: &[Action]) -> BTreeMap<String, usize> {
        let mut at: BTreeMap<u32, Option<String>> = s
            .objects
            .iter()
            .map(|o| (o.id, o.location.container().map(|c| c.as_str().to_owned())))
            .collect();
        let count = |at: &BTreeMap<u32, Option<String>>, c: &str| {
            at.values().filter(|v| v.as_deref() == Some(c)).count()
        };
        let mut peak: BTreeMap<String, usize> = s
            .containers
            .iter()
            .map(|c| (c.id.as_str().to_owned(), count(&at, c.id.as_str())))
            .collect();
        for a in plan {
            match a {
                Action::Pick { object } => {
                    at.insert(*object, None);
                }
                Action::Place { object, target } => {
                    at.insert(*object, Some(target.as_str().to_owned()));
                    let n = count(&at, target.as_str());
                    let p = peak.entry(target.as_str().to_owned()).or_default();
                    *p = (*p).max(n);
                }
            }
        }
        peak
    }

    fn picks(p: &[Action]) -> Vec<u32> {
        p.iter()
            .filter_map(|a| match a {
                Action::Pick { object } => Some(*object),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn two_baskets_swap_contents_back_and_forth_where_the_room_is() {
        // Each basket's pair is wanted in the other: every move waits on
        // another. Each goes where the most floor is free then (the
        // fingers' room around every object counted), so the swap goes
        // back and forth and neither basket ever holds more than one extra
        // (generated scenario G7-0745: two mugs put into a basket beside
        // the two balls still to leave it; then neither mug could be
        // picked).
        let swap = |white: [f64; 2]| {
            let mut s = state(&[
                (1, "mustard_bottle", "red_basket"),
                (2, "sugar_box", "red_basket"),
                (3, "cube", "white_basket"),
                (4, "tennis_ball", "white_basket"),
            ]);
            s.containers[1].max = [
                s.containers[1].min[0] + white[0],
                s.containers[1].min[1] + white[1],
                0.1,
            ];
            let p = plan(&s, &sort_goal()).expect("plans");
            assert_eq!(p.len(), 8, "as long as any order");
            (picks(&p), peaks(&s, &p))
        };
        // Baskets alike (26 × 23 cm): the white one, holding two small
        // shapes, has more floor free; the sugar box goes first, then the
        // cube into the red one it left room in.
        let (order, peak) = swap([0.261, 0.23]);
        assert_eq!(order, [2, 3, 4, 1]);
        assert!(peak.values().all(|&n| n <= 3), "{peak:?}");
        // A 15 × 15 cm white basket: the shapes leave it first, the cube
        // before the tennis ball; it never holds three.
        let (order, peak) = swap([0.15, 0.15]);
        assert_eq!(order, [3, 4, 1, 2]);
        assert_eq!(peak["white_basket"], 2, "{peak:?}");
    }

    #[test]
    fn a_swap_does_not_pile_one_baskets_contents_onto_the_others() {
        // Three food items in the red basket, two shapes in the white one
        // (baskets alike). Emptying the white one first would leave the
        // red one holding all five; going where the room is, no basket
        // holds more than four.
        let mut s = state(&[
            (1, "mustard_bottle", "red_basket"),
            (2, "sugar_box", "red_basket"),
            (3, "sugar_box", "red_basket"),
            (4, "baseball", "white_basket"),
            (5, "cube", "white_basket"),
        ]);
        let at = [
            (1, 0.55, -0.36),
            (2, 0.61, -0.30),
            (3, 0.55, -0.24),
            (4, 0.32, 0.42),
            (5, 0.38, 0.42),
        ];
        for (id, x, y) in at {
            if let Some(o) = s.objects.iter_mut().find(|o| o.id == id) {
                o.pose.p = [x, y, 0.03];
            }
        }
        let p = plan(&s, &sort_goal()).expect("plans");
        assert_eq!(p.len(), 10, "as long as any order");
        assert_eq!(picks(&p), [2, 5, 3, 4, 1]);
        let peak = peaks(&s, &p);
        assert!(peak.values().all(|&n| n <= 4), "{peak:?}");
    }

    #[test]
    fn sorted_objects_stay_and_wrong_baskets_are_fixed() {
        // S4-like: a baseball added to the wrong basket.
        let s = state(&[
            (1, "cube", "red_basket"),
            (2, "tennis_ball", "red_basket"),
            (3, "banana", "white_basket"),
            (4, "mustard_bottle", "table"),
            (5, "baseball", "white_basket"),
        ]);
        let p = plan(&s, &sort_goal()).expect("plans");
        let shown: Vec<String> = p.iter().map(ToString::to_string).collect();
        assert_eq!(
            shown,
            [
                "pick(5)",
                "place(5, red_basket)",
                "pick(4)",
                "place(4, white_basket)"
            ]
        );
    }

    #[test]
    fn a_held_object_is_placed_first_with_one_step() {
        // S5-like: banana in the gripper.
        let s = state(&[
            (1, "cube", "red_basket"),
            (2, "banana", "gripper"),
            (4, "mustard_bottle", "table"),
        ]);
        let p = plan(&s, &sort_goal()).expect("plans");
        assert_eq!(
            p,
            vec![
                place(2, c("white_basket")),
                Action::Pick { object: 4 },
                place(4, c("white_basket"))
            ]
        );
        assert_eq!(min_steps(&s, &sort_goal()), Ok(3));
    }

    #[test]
    fn goal_changes_use_the_catch_all_and_label_entries() {
        let s = state(&[
            (1, "cube", "red_basket"),
            (2, "banana", "table"),
            (3, "apple", "table"),
        ]);
        let all_white = Goal {
            v: V1,
            text: "everything white".into(),
            assign: Some(BTreeMap::from([("*".into(), c("white_basket"))])),
        };
        assert_eq!(min_steps(&s, &all_white), Ok(6));
        let label_wins = Goal {
            v: V1,
            text: "apples red, other food white".into(),
            assign: Some(BTreeMap::from([
                ("food".into(), c("white_basket")),
                ("apple".into(), c("red_basket")),
            ])),
        };
        let p = plan(&s, &label_wins).expect("plans");
        assert!(p.contains(&place(3, c("red_basket"))), "{p:?}");
        assert!(p.contains(&place(2, c("white_basket"))), "{p:?}");
        assert_eq!(p.len(), 4, "the cube is unconstrained and stays");
    }

    #[test]
    fn an_unconstrained_held_object_is_put_down_only_when_needed() {
        let only_shapes = Goal {
            v: V1,
            text: "shapes red".into(),
            assign: Some(BTreeMap::from([("shape".into(), c("red_basket"))])),
        };
        let holding_food = state(&[(1, "banana", "gripper"), (2, "cube", "table")]);
        let p = plan(&holding_food, &only_shapes).expect("plans");
        assert_eq!(p.len(), 3, "{p:?}");
        assert!(matches!(p[0], Action::Place { object: 1, .. }));
        let nothing_else = state(&[(1, "banana", "gripper"), (2, "cube", "red_basket")]);
        assert_eq!(plan(&nothing_else, &only_shapes), Ok(vec![]));
    }

    #[test]
    fn text_only_goals_are_refused() {
        let s = state(&[(1, "cube", "table")]);
        let e = plan(&s, &Goal::new("tidy up")).expect_err("no assign");
        assert!(e.to_string().contains("needs goal.assign"), "{e}");
    }
}
