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

use proact_protocol::{Action, ContainerId, EnvState, Goal, Location, Object};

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
    let target = |o: &Object| goal.target_for_label(&o.label).cloned();
    let misplaced = |o: &Object| match (target(o), &o.location) {
        (Some(t), Location::Container(c)) => *c != t,
        (Some(_), _) => true,
        (None, _) => false,
    };

    let mut actions = Vec::new();
    let held = state.gripper.holding.and_then(|id| state.object(id));
    // Objects to move, other than the one in hand: those in a wrong
    // container first (taken out before more goes in, so that nothing put
    // into a container later stands in the fingers' way), then table ones;
    // by ID within each group, so that plans are deterministic; and an
    // object that stands where the open fingers would come down beside
    // another is moved before it. Every order has the same length: this
    // one only makes the motions easier.
    let mut to_move: Vec<&Object> = state
        .objects
        .iter()
        .filter(|o| o.location != Location::Gripper && misplaced(o))
        .collect();
    to_move.sort_by_key(|o| (o.location == Location::Table, o.id));
    let to_move = blockers_first(to_move);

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

/// The length of the optimal plan: the paper's "minimum number of steps to
/// goal", the numerator of efficiency.
pub fn min_steps(state: &EnvState, goal: &Goal) -> Result<usize, BuiltinError> {
    plan(state, goal).map(|p| p.len())
}

/// How far from an object's centre the fully open fingers reach (half
/// their 8 cm opening and their 5 mm thickness), with 1 cm to spare, metres.
pub const FINGER_ROOM: f64 = 0.055;

/// Whether `b` stands where the open fingers come down around `a`: within
/// [`FINGER_ROOM`] of its centre, b's footprint counted.
fn in_the_way(a: &Object, b: &Object) -> bool {
    let r = proact_model::objects::object(&b.label).map_or(0.04, |k| k.footprint_radius());
    let d = (a.pose.p[0] - b.pose.p[0]).hypot(a.pose.p[1] - b.pose.p[1]);
    d < FINGER_ROOM + r
}

/// `objects` reordered so that none comes before an object still to move
/// that stands in its way; otherwise in the given order (a ring of objects
/// each in the next one's way keeps it).
fn blockers_first(mut objects: Vec<&Object>) -> Vec<&Object> {
    let mut out = Vec::with_capacity(objects.len());
    while !objects.is_empty() {
        let free = (0..objects.len())
            .find(|&i| {
                objects
                    .iter()
                    .enumerate()
                    .all(|(j, b)| j == i || !in_the_way(objects[i], b))
            })
            .unwrap_or(0);
        out.push(objects.remove(free));
    }
    out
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
        assert_eq!(picks(&p), [2, 3, 1]);
        assert_eq!(p.len(), 6, "the same length as any order");
        // Moved 20 cm away it is in nobody's way: by ID again.
        at(&mut s, 3, 0.40, 0.30);
        assert_eq!(picks(&plan(&s, &sort_goal()).expect("plans")), [1, 2, 3]);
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
