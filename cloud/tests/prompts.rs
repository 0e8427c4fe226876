//! Snapshot tests of the paper's prompt under each strategy, for the initial
//! prompt P and the replanning prompt P′. The snapshots live in
//! `tests/snapshots/`; after an intended change run
//! `UPDATE_SNAPSHOTS=1 cargo test -p proact-cloud --test prompts` and review the diff.

mod common;

use std::path::PathBuf;

use common::{request, s2_replan, state};
use proact_cloud::parse::parse_answer;
use proact_cloud::prompt::{build, feedback};
use proact_protocol::{Reason, Strategy};

fn check(name: &str, text: &str) {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("tests/snapshots/{name}.txt"));
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, text).expect("write snapshot");
        return;
    }
    let expected = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; run with UPDATE_SNAPSHOTS=1 to create it",
            path.display()
        )
    });
    assert_eq!(
        text, expected,
        "prompt {name} changed; rerun with UPDATE_SNAPSHOTS=1 if intended"
    );
}

fn s1(strategy: Strategy) -> proact_protocol::PlanRequest {
    let s = state(&[
        (1, "cube", "table"),
        (2, "banana", "table"),
        (3, "tennis_ball", "table"),
        (4, "mustard_bottle", "table"),
    ]);
    request(s, Reason::Initial, strategy)
}

#[test]
fn snapshots() {
    for strategy in Strategy::ALL {
        check(
            &format!("{strategy}_initial"),
            &build(&s1(strategy), strategy).to_text(),
        );
        check(
            &format!("{strategy}_replan"),
            &build(&s2_replan(strategy), strategy).to_text(),
        );
    }
}

#[test]
fn strategies_differ_where_the_paper_says() {
    let text = |s: Strategy| build(&s2_replan(s), s).user;
    let proact = text(Strategy::Proact);
    let llm3 = text(Strategy::Llm3Image);
    let owg = text(Strategy::Owg);
    let vila = text(Strategy::Vila);
    // Class labels per ID: proact and llm3-image, not owg.
    assert!(
        proact.contains("the object with id 3 is a tennis ball"),
        "{proact}"
    );
    assert!(
        llm3.contains("the object with id 3 is a tennis ball"),
        "{llm3}"
    );
    assert!(!owg.contains("tennis ball"), "{owg}");
    // Poses and basket bounds: proact and llm3-image only.
    for (t, has) in [
        (&proact, true),
        (&llm3, true),
        (&owg, false),
        (&vila, false),
    ] {
        assert_eq!(t.contains("Object_poses(t)"), has, "{t}");
        assert_eq!(t.contains("x_min=0.329"), has, "{t}");
    }
    // The augmented image is announced as such for proact and owg only.
    assert!(proact.contains("marked with its ID") && owg.contains("marked with its ID"));
    assert!(!llm3.contains("marked with its ID") && !vila.contains("marked with its ID"));
    // ViLA names classes, never IDs.
    assert!(vila.contains("pick(['class_name'], {})"), "{vila}");
    assert!(!vila.contains("with id"), "{vila}");
}

#[test]
fn the_replanning_prompt_says_what_happened_and_what_was_done() {
    let p = build(&s2_replan(Strategy::Proact), Strategy::Proact);
    assert!(p.system.contains("you need to re-plan") || p.system.contains("You need to re-plan"));
    assert!(
        p.user.contains("Object 5 (cube) was added to the scene."),
        "{}",
        p.user
    );
    assert!(
        p.user
            .contains("Actions already executed: pick(1), place(1, red_basket)."),
        "{}",
        p.user
    );
    let initial = build(&s1(Strategy::Proact), Strategy::Proact);
    assert!(!initial.system.contains("re-plan"));
    assert!(!initial.user.contains("Actions already executed"));
}

#[test]
fn feedback_carries_the_validation_error() {
    let e = parse_answer(r#"{"Full Plan": ["pick(3)", "place(3)"]}"#).expect_err("invalid");
    let f = feedback(&e);
    assert!(f.contains("step 2: "), "{f}");
    assert!(f.contains("Answer again with the full plan"), "{f}");
}
