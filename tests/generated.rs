//! The closed-loop property test of issue 20: scenarios drawn by the
//! generator (`proact scenarios --generate`), a fixed seed the motion and
//! perception code was not tuned on, run at episode level with clean
//! perception and the builtin planner, as a user runs them.
//!
//! The target is every one reaching its goal with no wasted action. Until
//! that holds the test is a ratchet: it fails when fewer succeed, or more
//! actions are wasted, than the counts measured when it was written (below),
//! and it copies every failing scenario to `target/tmp/generated-failures/`
//! and names it, with its reason, in the message. Raise the counts as fixes
//! land; the 1,000-scenario sweep is a command (docs/evaluation.md).

use std::path::Path;
use std::process::Command;

use serde_json::Value;

const SEED: &str = "3";
const COUNT: usize = 30;
/// Measured on 2026-12-25 with the described hand (the default) and the
/// generator refusing layouts the hand cannot undo: 29 of 30 reach their
/// goals. G3-0002 fails with either hand model: the arm's IK jumps
/// between waypoints over a basket on a place and on a pick (no
/// continuous joint path), four times in a row. None wastes an action.
const AT_LEAST_SUCCEEDING: usize = 29;
const AT_MOST_WASTED: f64 = 0.0;

fn proact() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_proact"));
    c.env_remove("RUST_LOG");
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// `proact eval` at episode level, one trial, over the scenario files in
/// `dir`: its JSON report and its stderr (the agents' reasons).
fn eval(dir: &Path) -> (Value, String) {
    eval_with(dir, &[])
}

/// [`eval`] with config overrides (`KEY=VALUE`, as `--set` takes them).
fn eval_with(dir: &Path, sets: &[&str]) -> (Value, String) {
    let json = dir.join("eval.json");
    let mut cmd = proact();
    for set in sets {
        cmd.args(["--set", set]);
    }
    let out = cmd
        .args([
            "eval",
            "--level",
            "episode",
            "--trials",
            "1",
            "--quiet",
            "--scenarios",
        ])
        .arg(dir)
        .arg("--out")
        .arg(&json)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("eval.json")).expect("JSON");
    (report, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// [`eval`] over copies of the scenario files `names` of tests/data: its
/// JSON report.
fn eval_data(names: &[&str]) -> Value {
    eval_data_with(names, &[])
}

/// [`eval_data`] with config overrides.
fn eval_data_with(names: &[&str], sets: &[&str]) -> Value {
    let dir = tempfile::tempdir().expect("tempdir");
    for name in names {
        std::fs::copy(
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/data/{name}.toml")),
            dir.path().join(format!("{name}.toml")),
        )
        .expect("scenario copied");
    }
    eval_with(dir.path(), sets).0
}

#[test]
fn generated_scenarios_reach_their_goals_without_wasted_actions() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = proact()
        .args([
            "scenarios",
            "--generate",
            &COUNT.to_string(),
            "--seed",
            SEED,
            "--out",
        ])
        .arg(dir.path())
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (report, stderr) = eval(dir.path());
    let rows = report["scenarios"].as_array().expect("scenarios");
    assert_eq!(rows.len(), COUNT, "one row per generated scenario");
    let keep = Path::new(env!("CARGO_TARGET_TMPDIR")).join("generated-failures");
    let _ = std::fs::remove_dir_all(&keep);
    let mut failures = Vec::new();
    let mut wasted = 0.0;
    for row in rows {
        let name = row["name"].as_str().expect("name");
        let success = row["success_rate"].as_f64() == Some(100.0);
        let w = row["wasted_actions"].as_f64().unwrap_or(f64::INFINITY);
        wasted += w;
        if !success || w > 0.0 {
            std::fs::create_dir_all(&keep).expect("failure dir");
            let file = format!("{name}.toml");
            std::fs::copy(dir.path().join(&file), keep.join(&file)).expect("copy");
            failures.push(format!(
                "{} (success {}, wasted {w})",
                keep.join(&file).display(),
                row["success_rate"]
            ));
        }
    }
    let succeeded = rows
        .iter()
        .filter(|r| r["success_rate"].as_f64() == Some(100.0))
        .count();
    // The agent's and the perfect observer's (efficiency's baseline).
    let reasons: Vec<&str> = stderr.lines().filter(|l| l.contains("giving up")).collect();
    let report = format!(
        "{succeeded} of {COUNT} reached their goals, {wasted} actions wasted; not clean:\n  {}\nreasons:\n  {}",
        failures.join("\n  "),
        reasons.join("\n  ")
    );
    eprintln!("{report}");
    assert!(succeeded >= AT_LEAST_SUCCEEDING, "{report}");
    assert!(wasted <= AT_MOST_WASTED, "{report}");
}

/// Generated G7-0692 (`proact scenarios --generate 1000 --seed 7`, a copy
/// in tests/data): a sugar box put into a crowded basket, every release spot
/// the chooser offered within 5 cm of the first, each leaving the tennis
/// ball beside it unpickable for the wrist; the box was moved aside twice
/// and the episode gave up. Alternatives 3 cm apart reach a spot that
/// leaves the ball pickable.
#[test]
fn a_release_tries_spots_apart_enough_to_leave_a_neighbour_pickable() {
    let report = eval_data(&["G7-0692"]);
    let row = &report["scenarios"][0];
    assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
    assert_eq!(row["wasted_actions"].as_f64(), Some(0.0), "{row}");
}

/// Generated G7-0383, G7-0578 and G7-0939 (copies in tests/data): an object
/// the camera lost behind a tall one the robot had stood in a basket — a
/// tennis ball added on the table behind a sugar box (never reported, the
/// goal missed), one put into a basket behind a mustard bottle (the same),
/// a tennis ball on the table that two mustard bottles hid (its removal seen
/// only when the arm picked at its place: a wasted pick). Release spots
/// that hide the least from the camera, the objects about first, keep them
/// in view: every disturbance reported, no action wasted.
#[test]
fn tall_objects_are_released_where_the_camera_keeps_its_view() {
    let report = eval_data(&["G7-0383", "G7-0578", "G7-0939"]);
    for row in report["scenarios"].as_array().expect("scenarios") {
        assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
        assert_eq!(row["missed_detections"].as_f64(), Some(0.0), "{row}");
        assert_eq!(row["wasted_actions"].as_f64(), Some(0.0), "{row}");
    }
}

/// Generated G7-0755 (a copy in tests/data): a pick refused because an
/// object that already stands in its target is in the way, which the
/// builtin planner then moves aside within its basket. The truth refuses
/// that pick for the same object, so moving it is what a perfect observer
/// must do too: not a wasted action (docs/evaluation.md, `wasted_actions`).
#[test]
fn a_blocker_moved_aside_for_a_pick_the_truth_refuses_too_is_not_wasted() {
    let report = eval_data(&["G7-0755"]);
    let row = &report["scenarios"][0];
    assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
    assert_eq!(row["wasted_actions"].as_f64(), Some(0.0), "{row}");
}

/// Generated G7-0547 (a copy in tests/data): a goal change swaps two
/// crowded baskets while the hand holds a baseball for the one full of
/// food. Let go where it was farthest from the others, it stood against
/// the apple's grasps; the pick of the apple and of the ball itself were
/// refused in turn and the ball was moved twice (2 wasted). A spot in a
/// full container is now chosen for the objects it leaves pickable and
/// checked by the motion planner's picks as a clear one is. Planned for
/// the fingers alone (`motion.hand = "fingers"`), the model this case was
/// found with: a real Franka Hand's 20.4 cm body fits the red basket (17.7
/// cm across inside) only lying along it, and the four objects the goal
/// puts there leave it no way down to some of them (with the described
/// hand the scene fails, or touches them with the fallback).
#[test]
fn an_object_let_go_in_a_full_basket_leaves_the_others_pickable() {
    let report = eval_data_with(&["G7-0547"], &["motion.hand=fingers"]);
    let row = &report["scenarios"][0];
    assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
    assert_eq!(row["wasted_actions"].as_f64(), Some(0.0), "{row}");
}

/// Generated G7-0997 (a copy in tests/data): a banana added into a basket
/// across the banana already there, half of its points inside the first
/// one's long box. Taken for a piece of the first (which had its own mask
/// that frame), it was never reported; a second mask is a piece of a
/// paired track only with 80 % of its points in its box.
#[test]
fn an_object_added_across_a_tracked_one_of_its_kind_is_reported() {
    let report = eval_data(&["G7-0997"]);
    let row = &report["scenarios"][0];
    assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
    assert_eq!(row["missed_detections"].as_f64(), Some(0.0), "{row}");
    assert_eq!(row["false_detections"].as_f64(), Some(0.0), "{row}");
}

/// Generated G11-0050 (`--seed 11`, a copy in tests/data): a second apple
/// let go in a full basket at the spot that left the most of the others
/// pickable — against the wall, where no finger yaw of its own grasps
/// cleared it; after a goal change every pick of it was refused. A full
/// container's spot now counts the object's own grasps clear of the walls.
#[test]
fn a_full_basket_spot_leaves_the_released_object_itself_pickable() {
    let report = eval_data(&["G11-0050"]);
    let row = &report["scenarios"][0];
    assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
    assert_eq!(row["wasted_actions"].as_f64(), Some(0.0), "{row}");
}

/// Generated G1-0041 (`--seed 1`, a copy in tests/data): a basket at the
/// edge of the arm's reach, its roomiest spots beyond it. The release
/// spots were ranked with those and the mustard bottle went to the first
/// reachable one, what it hid from the camera never weighed; a baseball
/// added behind it was never seen. Spots are ranked among the reachable
/// ones now.
#[test]
fn release_spots_are_ranked_among_those_the_hand_reaches() {
    let report = eval_data(&["G1-0041"]);
    let row = &report["scenarios"][0];
    assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
    assert_eq!(row["missed_detections"].as_f64(), Some(0.0), "{row}");
}

/// Generated G11-0078 (`--seed 11`, a copy in tests/data): after a goal
/// change the perfect observer had to take a tennis ball out of a basket
/// where it had stood a mustard bottle 11 cm from it. Every release spot
/// offered for the bottle spoiled the ball's pick (link 7 against the
/// bottle, which footprints do not foresee); moved aside, the bottle went
/// back to the same spot and the observer gave up, so the scenario had no
/// efficiency. The edge now tries the floor's spots farthest from the
/// spoiled objects before letting go where one is spoiled.
#[test]
fn a_release_that_spoils_every_offered_spot_looks_farther_away() {
    let report = eval_data(&["G11-0078"]);
    let row = &report["scenarios"][0];
    assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
    assert_eq!(row["observer_failed"].as_f64(), Some(0.0), "{row}");
    assert!(row["efficiency"].as_f64().is_some(), "{row}");
}

/// Generated G12-0008 as the generator first drew it (`--seed 12`, a copy
/// in tests/data): a baseball added at action 7 into a basket that a time
/// trigger had taken away at 9.7 s. The simulator's truth put it into the
/// missing basket, the planner refused the perfect observer's state and
/// the scenario had no efficiency. It lands on the table where the basket
/// stood now.
#[test]
fn an_add_into_a_basket_already_taken_away_lands_on_the_table() {
    let report = eval_data(&["G12-0008"]);
    let row = &report["scenarios"][0];
    assert_eq!(row["success_rate"].as_f64(), Some(100.0), "{row}");
    assert_eq!(row["observer_failed"].as_f64(), Some(0.0), "{row}");
    assert_eq!(row["efficiency"].as_f64(), Some(100.0), "{row}");
}
