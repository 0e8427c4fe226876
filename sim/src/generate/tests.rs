use super::*;

use crate::scenario::{Change as C, Placement, RemoveTarget, Scenario, When as W};
use proact_protocol::catalog;

/// A goal change or an add that names a basket some disturbance removes.
fn uses_a_removed_basket(s: &Scenario) -> Option<String> {
    let gone: Vec<_> = s
        .disturbances
        .iter()
        .filter_map(|d| match &d.change {
            C::Remove(RemoveTarget::Container(c)) => Some(c),
            _ => None,
        })
        .collect();
    s.disturbances.iter().find_map(|d| match &d.change {
        C::Goal(goal) => goal
            .assign
            .iter()
            .flat_map(|a| a.values())
            .find(|c| gone.contains(c))
            .map(|c| format!("a goal names removed {c}")),
        C::Add(o) => match &o.at {
            Placement::Container(c) if gone.contains(&c) => {
                Some(format!("an add into removed {c}"))
            }
            _ => None,
        },
        _ => None,
    })
}

/// G12-0008 as first drawn: a baseball added at action 7 into the white
/// basket, which a time trigger took away at 9.7 s — before the add fired.
#[test]
fn no_draw_adds_into_a_basket_it_takes_away() {
    let g = generate(12, 8).expect("a valid draw");
    assert_eq!(uses_a_removed_basket(&g.scenario), None, "{}", g.text);
}

#[test]
fn every_draw_is_valid_and_the_draws_span_the_space() {
    let mut kinds = std::collections::BTreeSet::new();
    let (mut counts, mut dist_counts) = (std::collections::BTreeSet::new(), [0usize; 5]);
    let (mut gripper, mut in_basket, mut three_baskets) = (0, 0, 0);
    let (mut adds, mut adds_in, mut by_index, mut by_kind, mut baskets_gone, mut goals) =
        (0, 0, 0, 0, 0, 0);
    let (mut timed, mut same_action) = (0, 0);
    for k in 0..400 {
        let g = generate(11, k).expect("a valid draw");
        // What was written reads back to the same scenario.
        assert_eq!(reload(&g).expect("valid"), g.scenario, "{}", g.text);
        let s = &g.scenario;
        counts.insert(s.objects.len());
        dist_counts[s.disturbances.len()] += 1;
        three_baskets += usize::from(s.containers.len() == 3);
        for o in &s.objects {
            kinds.insert(o.kind.label);
            gripper += usize::from(o.at == Placement::Gripper);
            in_basket += usize::from(matches!(o.at, Placement::Container(_)));
        }
        let mut steps = std::collections::BTreeMap::new();
        for d in &s.disturbances {
            match &d.when {
                W::Time(_) => timed += 1,
                W::Action { step, .. } => *steps.entry(*step).or_insert(0) += 1,
            }
            match &d.change {
                C::Add(o) => {
                    adds += 1;
                    adds_in += usize::from(matches!(o.at, Placement::Container(_)));
                }
                C::Remove(RemoveTarget::Index(_)) => by_index += 1,
                C::Remove(RemoveTarget::Kind(_)) => by_kind += 1,
                C::Remove(RemoveTarget::Container(_)) => baskets_gone += 1,
                C::Goal(_) => goals += 1,
            }
        }
        same_action += usize::from(steps.values().any(|n| *n >= 2));
        // No goal repeats: whatever the order they fire in, each goal
        // change changes the goal in force.
        let all_goals: Vec<_> = std::iter::once(&s.goal)
            .chain(s.disturbances.iter().filter_map(|d| match &d.change {
                C::Goal(g) => Some(g),
                _ => None,
            }))
            .collect();
        for (i, a) in all_goals.iter().enumerate() {
            assert!(
                !all_goals[..i].contains(a),
                "goal {i} repeats an earlier one:\n{}",
                g.text
            );
        }
        // No goal change names a basket the scenario takes away, and no
        // add goes into one: either may fire after the removal whatever
        // order they were drawn in.
        if let Some(why) = uses_a_removed_basket(s) {
            panic!("{why}:\n{}", g.text);
        }
        // Every goal judges every category.
        for goal in
            std::iter::once(&s.goal).chain(s.disturbances.iter().filter_map(|d| match &d.change {
                C::Goal(g) => Some(g),
                _ => None,
            }))
        {
            for (label, _) in catalog::LABELS {
                assert!(
                    goal.target_for_label(label).is_some(),
                    "{label}: {}",
                    g.text
                );
            }
        }
    }
    assert_eq!(
        kinds.len(),
        objects::builtin().len(),
        "every kind: {kinds:?}"
    );
    assert_eq!(counts, (2..=10).collect(), "2 to 10 objects");
    assert!(
        dist_counts.iter().all(|n| *n > 0),
        "0 to 4 disturbances: {dist_counts:?}"
    );
    for (what, n) in [
        ("in the gripper", gripper),
        ("in a basket", in_basket),
        ("three baskets", three_baskets),
        ("added", adds),
        ("added into a basket", adds_in),
        ("removed by index", by_index),
        ("removed by kind", by_kind),
        ("basket removed", baskets_gone),
        ("goal changes", goals),
        ("at a time", timed),
        ("several in one action", same_action),
    ] {
        assert!(n >= 5, "{what}: only {n} in 400");
    }
}

#[test]
fn an_object_behind_a_basket_wall_is_out_of_view_and_in_front_of_it_in_view() {
    // The default camera looks from the table's far side (x = 1.2 m):
    // a cube just on the robot's side of a 12 cm basket wall is hidden.
    let text = |x: f64| {
        format!(
            r#"
name = "view"
goal = {{ text = "Put the cube into the red basket.", assign = {{ cube = "red_basket" }} }}
[[container]]
id = "red_basket"
kind = "basket"
color = [200, 40, 40]
center = [0.57, 0.313]
size = [0.271, 0.222, 0.119]
[[object]]
kind = "cube"
at = [{x}, 0.332]
"#
        )
    };
    let behind = Scenario::parse(&text(0.387), Path::new("behind.toml")).expect("valid");
    let hidden_ones = hidden(&behind, Camera::default_tabletop());
    assert_eq!(hidden_ones.len(), 1, "{hidden_ones:?}");
    assert_eq!(hidden_ones[0].1, "cube");
    assert!(!in_view(&behind));
    // Further from the wall, the same cube shows its top.
    let clear = Scenario::parse(&text(0.30), Path::new("clear.toml")).expect("valid");
    assert!(
        in_view(&clear),
        "{:?}",
        hidden(&clear, Camera::default_tabletop())
    );
}

#[test]
fn the_same_seed_and_index_give_the_same_file() {
    let text = |s, k| generate(s, k).expect("valid").text;
    assert_eq!(text(7, 3), text(7, 3));
    assert_ne!(text(7, 3), text(7, 4));
    assert_ne!(text(7, 3), text(8, 3));
}

/// Ten objects: the draws pass about 1 in 200; this index's first
/// thousand all failed (`proact scenarios --generate 300 --seed 13` stopped
/// there with "the generator found no valid draw").
#[test]
fn a_crowded_index_still_gets_its_scenario() {
    let g = generate(13, 210).expect("a valid draw");
    assert_eq!(g.scenario.objects.len(), 10, "{}", g.text);
}
