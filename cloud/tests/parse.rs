//! The plan parser on the paper's format and the variants models produce,
//! grounding, and the validator's rules.

mod common;

use common::{cid, state};
use proact_cloud::parse::{ObjectRef, Step, ground, parse_answer, parse_call, validate};
use proact_protocol::{Action, Strategy};

fn pick(id: u32) -> Step {
    Step::Pick(ObjectRef::Id(id))
}

fn place(id: u32, t: &str) -> Step {
    Step::Place(ObjectRef::Id(id), t.into())
}

#[test]
fn the_papers_format() {
    let answer = r#"{"Full Plan": ["pick(['3'], {})", "place(['3'], {'red_basket'})"]}"#;
    assert_eq!(
        parse_answer(answer),
        Ok(vec![pick(3), place(3, "red_basket")])
    );
}

#[test]
fn usual_variants() {
    let expected = vec![
        pick(3),
        place(3, "red_basket"),
        pick(2),
        place(2, "white_basket"),
    ];
    let answers = [
        // Bare calls.
        r#"{"Full Plan": ["pick(3)", "place(3, red_basket)", "pick(2)", "place(2, 'white_basket')"]}"#,
        // Other keys, a bare array.
        r#"{"plan": ["pick([3], {})", "place([3], {red_basket})", "pick(2)", "place(2, white_basket)"]}"#,
        r#"["pick(3)", "place(3, red_basket)", "pick(2)", "place(2, white_basket)"]"#,
        // JSON objects per step.
        r#"{"Full Plan": [{"action": "pick", "object": 3}, {"op": "place", "object": "3", "target": "red_basket"},
            {"action": "pick", "object_id": [2]}, {"action": "place", "args": [2, "white_basket"]}]}"#,
        // Fenced, with prose around it.
        "Sure! Here is the plan:\n```json\n{\"Full Plan\": [\"pick(['3'], {})\", \"place(['3'], {'red_basket'})\", \"pick(['2'], {})\", \"place(['2'], {'white_basket'})\"]}\n```\nThis sorts the remaining items.",
        // Prose only.
        "First pick(3), then place(3, red_basket). Next, pick(2) and place(2, white_basket).",
        // Object-ish IDs and case.
        r#"{"Full Plan": ["Pick(obj_3)", "PLACE(object_3, red_basket)", "pick(id2)", "place(2, white_basket)"]}"#,
    ];
    for a in answers {
        assert_eq!(parse_answer(a), Ok(expected.clone()), "{a}");
    }
}

#[test]
fn an_empty_plan_is_a_plan() {
    assert_eq!(parse_answer(r#"{"Full Plan": []}"#), Ok(vec![]));
}

#[test]
fn junk_is_refused_with_a_reason() {
    let e = parse_answer("I cannot help with that.").expect_err("no plan");
    assert!(e.message.contains("no plan found"), "{e}");
    let e = parse_answer(r#"{"Full Plan": ["jump(3)"]}"#).expect_err("bad op");
    assert_eq!(e.step, Some(0), "{e}");
    assert!(e.message.contains("unknown action \"jump\""), "{e}");
    let e = parse_answer(r#"{"Full Plan": ["pick(3)", "place(3)"]}"#).expect_err("no basket");
    assert_eq!(e.step, Some(1));
    assert!(e.message.contains("place takes two arguments"), "{e}");
    assert!(e.to_string().starts_with("step 2: "), "{e}");
    let e = parse_answer(r#"{"Full Plan": ["pick(99999999999)"]}"#).expect_err("overflow");
    assert!(e.message.contains("out of range"), "{e}");
    assert!(parse_call("pick 3").is_err());
    assert!(parse_call("pick(3, 4, 5)").is_err());
}

#[test]
fn class_names_ground_to_the_first_match_only_for_vila() {
    let s = state(&[
        (1, "cube", "red_basket"),
        (5, "cube", "table"),
        (2, "banana", "table"),
    ]);
    let steps =
        parse_answer(r#"{"Full Plan": ["pick(['cube'], {})", "place(['cube'], {'red_basket'})"]}"#)
            .expect("parses");
    // ViLA-style grounding takes the first cube, the one already sorted:
    // exactly the ambiguity the paper reports for S2 and S7.
    assert_eq!(
        ground(&steps, &s, Strategy::Vila),
        Ok(vec![
            Action::Pick { object: 1 },
            Action::Place {
                object: 1,
                target: cid("red_basket")
            }
        ])
    );
    let e = ground(&steps, &s, Strategy::Proact).expect_err("IDs required");
    assert!(e.message.contains("not an object ID"), "{e}");
    let relational = parse_answer("pick(blue_box_on_the_table)").expect("parses");
    let e = ground(&relational, &s, Strategy::Vila).expect_err("no such class");
    assert!(e.message.contains("no object of class"), "{e}");
}

#[test]
fn container_names_match_case_insensitively() {
    let s = state(&[(1, "cube", "table")]);
    let steps = parse_answer("pick(1) place(1, Red_Basket)").expect("parses");
    assert_eq!(
        ground(&steps, &s, Strategy::Proact).expect("grounds")[1],
        Action::Place {
            object: 1,
            target: cid("red_basket")
        }
    );
}

#[test]
fn validator_rules() {
    let s = state(&[
        (1, "cube", "table"),
        (2, "banana", "gripper"),
        (3, "apple", "table"),
    ]);
    let ok = [
        Action::Place {
            object: 2,
            target: cid("white_basket"),
        },
        Action::Pick { object: 1 },
        Action::Place {
            object: 1,
            target: cid("red_basket"),
        },
    ];
    assert_eq!(validate(&ok, &s), Ok(()));
    let cases: Vec<(Vec<Action>, usize, &str)> = vec![
        (
            vec![Action::Pick { object: 9 }],
            0,
            "object 9 is not in the environment (objects: 1, 2, 3)",
        ),
        (
            vec![Action::Pick { object: 1 }],
            0,
            "the gripper still holds object 2",
        ),
        (
            vec![Action::Pick { object: 2 }],
            0,
            "already in the gripper",
        ),
        (
            vec![Action::Place {
                object: 2,
                target: cid("blue_basket"),
            }],
            0,
            "blue_basket is not a basket here (baskets: red_basket, white_basket)",
        ),
        (
            vec![
                Action::Place {
                    object: 2,
                    target: cid("white_basket"),
                },
                Action::Place {
                    object: 3,
                    target: cid("white_basket"),
                },
            ],
            1,
            "object 3 is not in the gripper; pick it first",
        ),
        (
            vec![
                Action::Place {
                    object: 2,
                    target: cid("white_basket"),
                },
                Action::Pick { object: 1 },
                Action::Place {
                    object: 3,
                    target: cid("red_basket"),
                },
            ],
            2,
            "the gripper holds object 1, not 3",
        ),
    ];
    for (plan, step, msg) in cases {
        let e = validate(&plan, &s).expect_err(msg);
        assert_eq!(e.step, Some(step), "{e}");
        assert!(e.message.contains(msg), "{e}");
    }
}

#[test]
fn cut_short_answers_are_refused_not_scavenged() {
    let e = parse_answer(r#"{"Full Plan": ["pick(['2'], {})", "place(['2'], {'white_basket'"#)
        .expect_err("truncated JSON");
    assert!(e.message.contains("does not parse"), "{e}");
    let e = parse_answer("pick(2), then place(2, white_bas").expect_err("truncated call");
    assert_eq!(e.step, Some(1));
    assert!(e.message.contains("cut short"), "{e}");
}

#[test]
fn a_dangling_pick_is_invalid() {
    let s = state(&[(1, "cube", "table"), (2, "banana", "gripper")]);
    let e = validate(
        &[
            Action::Place {
                object: 2,
                target: cid("white_basket"),
            },
            Action::Pick { object: 1 },
        ],
        &s,
    )
    .expect_err("dangling");
    assert_eq!(e.step, Some(1));
    assert!(e.message.contains("ends holding object 1"), "{e}");
    // Not placing an object that was already held is allowed (the goal may
    // not constrain it); the success check judges the goal.
    assert_eq!(validate(&[], &s), Ok(()));
}
