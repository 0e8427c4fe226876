//! Scenario files: the shipped S1–S7 load and mean what docs/scenarios.md
//! says; every error path names the file, the line and the field.

use std::path::{Path, PathBuf};

use proact_sim::scenario::{Change, Placement, RemoveTarget, Scenario, ScenarioError, When};

fn shipped(name: &str) -> Scenario {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../config/scenarios/{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn count(s: &Scenario, at: &str) -> usize {
    s.objects
        .iter()
        .filter(|o| match (&o.at, at) {
            (Placement::Table { .. }, "table") => true,
            (Placement::Gripper, "gripper") => true,
            (Placement::Container(c), other) => c.as_str() == other,
            _ => false,
        })
        .count()
}

#[test]
fn the_seven_scenarios_of_table_one() {
    let s1 = shipped("S1");
    assert_eq!((count(&s1, "table"), s1.disturbances.len()), (4, 0));
    assert_eq!(s1.containers.len(), 2);
    let goal = s1.goal.assign.as_ref().expect("assign");
    assert_eq!(goal["shape"].as_str(), "red_basket");
    assert_eq!(goal["food"].as_str(), "white_basket");

    let s2 = shipped("S2");
    assert_eq!((count(&s2, "red_basket"), count(&s2, "table")), (1, 3));
    assert!(
        matches!(&s2.disturbances[..], [d] if matches!(&d.change, Change::Add(o) if o.kind.label == "cube"))
    );

    for (name, target) in [("S3", "red_basket"), ("S4", "white_basket")] {
        let s = shipped(name);
        assert_eq!(
            (
                count(&s, "red_basket"),
                count(&s, "white_basket"),
                count(&s, "table")
            ),
            (2, 1, 1)
        );
        let [d] = &s.disturbances[..] else {
            panic!("{name}: one disturbance")
        };
        let Change::Add(o) = &d.change else {
            panic!("{name}: an addition")
        };
        assert_eq!(o.kind.label, "baseball");
        assert_eq!(
            o.at,
            Placement::Container(proact_protocol::ContainerId::new(target).expect("id"))
        );
    }

    let s5 = shipped("S5");
    assert_eq!(count(&s5, "gripper"), 1);
    let [d] = &s5.disturbances[..] else {
        panic!("one disturbance")
    };
    assert!(matches!(&d.change, Change::Remove(RemoveTarget::Kind(k)) if k.label == "tennis_ball"));
    assert_eq!(
        d.when,
        When::Action {
            step: 1,
            progress: 0.5
        }
    );

    let s6 = shipped("S6");
    let [d] = &s6.disturbances[..] else {
        panic!("one disturbance")
    };
    let Change::Goal(g) = &d.change else {
        panic!("a goal change")
    };
    assert_eq!(
        g.target_for_label("banana").map(|c| c.as_str()),
        Some("white_basket")
    );
    assert_eq!(
        g.target_for_label("cube").map(|c| c.as_str()),
        Some("white_basket")
    );

    let s7 = shipped("S7");
    assert_eq!(s7.disturbances.len(), 2);
    assert!(matches!(s7.disturbances[0].change, Change::Add(_)));
    assert!(matches!(s7.disturbances[1].change, Change::Goal(_)));
}

const BASE: &str = r#"name = "T"
goal = { text = "Sort.", assign = { shape = "red_basket", food = "white_basket" } }

[[container]]
id = "red_basket"
kind = "basket"
center = [0.45, 0.40]

[[container]]
id = "white_basket"
kind = "basket"
center = [0.45, -0.40]

[[object]]
kind = "cube"
at = [0.35, 0.10]

[[object]]
kind = "banana"
at = [0.55, -0.05]
"#;

fn parse(extra: &str) -> Result<Scenario, ScenarioError> {
    Scenario::parse(&format!("{BASE}{extra}"), Path::new("t.toml"))
}

fn line_of(extra: &str, needle: &str) -> usize {
    let text = format!("{BASE}{extra}");
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle")
        + 1
}

#[track_caller]
fn refused(extra: &str, needle: &str, field: &str, message: &str) {
    refused_below(extra, needle, 0, field, message);
}

/// As `refused`, with the error `below` lines under the needle's line.
#[track_caller]
fn refused_below(extra: &str, needle: &str, below: usize, field: &str, message: &str) {
    let e = parse(extra).expect_err("must be refused");
    let line = line_of(extra, needle) + below;
    assert_eq!(e.line, Some(line), "line of {needle:?} + {below}: {e}");
    assert_eq!(e.field, field, "{e}");
    assert!(e.message.contains(message), "{e}");
    assert!(
        e.to_string()
            .starts_with(&format!("t.toml:{line}: {field}: ")),
        "{e}"
    );
}

#[test]
fn the_base_file_is_valid() {
    let s = parse("").expect("valid");
    assert_eq!(s.objects.len(), 2);
    // Default size and colour come from the container library.
    assert_eq!(s.containers[0].size, [0.26, 0.22, 0.10]);
    assert_eq!(s.containers[0].color, [200, 40, 40]);
}

#[test]
fn unknown_kinds_and_containers() {
    refused(
        "\n[[object]]\nkind = \"cuube\"\nat = [0.6, 0.15]\n",
        "cuube",
        "object[3].kind",
        "unknown object kind \"cuube\"",
    );
    refused(
        "\n[[object]]\nkind = \"apple\"\nat = \"blue_basket\"\n",
        "blue_basket",
        "object[3].at",
        "unknown container \"blue_basket\"",
    );
    refused(
        "\n[[container]]\nid = \"crate\"\nkind = \"crate\"\ncenter = [0.7, 0.0]\n",
        "kind = \"crate\"",
        "container[3].kind",
        "unknown container kind",
    );
    let e = Scenario::parse(
        &BASE.replace("shape = \"red_basket\"", "shape = \"green_basket\""),
        Path::new("t.toml"),
    )
    .expect_err("unknown target");
    assert_eq!((e.field.as_str(), e.line), ("goal.assign.shape", Some(2)));
}

#[test]
fn objects_off_the_table_or_overlapping() {
    refused(
        "\n[[object]]\nkind = \"apple\"\nat = [1.2, 0.0]\n",
        "1.2",
        "object[3].at",
        "off the table",
    );
    refused(
        "\n[[object]]\nkind = \"apple\"\nat = [0.37, 0.11]\n",
        "0.37",
        "object[3].at",
        "overlaps object[1] (cube)",
    );
    refused(
        "\n[[object]]\nkind = \"apple\"\nat = [0.45, 0.38]\n",
        "0.38",
        "object[3].at",
        "overlaps container red_basket",
    );
    refused(
        "\n[[container]]\nid = \"blue_basket\"\nkind = \"basket\"\ncenter = [0.50, 0.35]\n",
        "[0.50, 0.35]",
        "container[3].center",
        "overlaps container red_basket",
    );
    // On the table but out of the arm's reach: a far corner.
    refused(
        "\n[[object]]\nkind = \"apple\"\nat = [0.70, 0.52]\n",
        "0.70, 0.52",
        "object[3].at",
        "out of the arm's reach",
    );
    // Reachable low, not at the height a tall object is carried at.
    let tall = "\n[[object]]\nkind = \"mustard_bottle\"\nat = \"red_basket\"\n";
    assert!(parse("\n[[object]]\nkind = \"apple\"\nat = [0.74, 0.2]\n").is_ok());
    let err = parse(&format!(
        "{tall}\n[[object]]\nkind = \"apple\"\nat = [0.74, 0.2]\n"
    ))
    .expect_err("out of reach when carrying high");
    assert!(err.to_string().contains("out of the arm's reach"), "{err}");
    assert_eq!(err.field, "object[4].at", "{err}");
    // An added object is held to the same rule.
    let err = parse(
        "\n[[disturbance]]\nwhen = { time_s = 1.0 }\nadd = { kind = \"cube\", at = [0.70, -0.45] }\n",
    )
    .expect_err("added out of reach");
    assert_eq!(err.field, "disturbance[1].add.at", "{err}");
    // A container whose middle the hand cannot reach.
    refused(
        "\n[[container]]\nid = \"blue_basket\"\nkind = \"basket\"\ncenter = [0.70, 0.50]\nsize = [0.20, 0.18, 0.10]\n",
        "[0.70, 0.50]",
        "container[3].center",
        "out of the arm's reach",
    );
    refused_below(
        "\n[[object]]\nkind = \"apple\"\nat = \"gripper\"\n\n[[object]]\nkind = \"mug\"\nat = \"gripper\"\n",
        "kind = \"mug\"",
        1,
        "object[4].at",
        "a second object in the gripper",
    );
}

#[test]
fn whens_that_can_never_fire() {
    let add = "add = { kind = \"apple\", at = [0.65, 0.15] }\n";
    for (when, message) in [
        ("{ action = 0, progress = 0.5 }", "actions count from 1"),
        ("{ action = 1, progress = 1.5 }", "a fraction 0 to 1"),
        ("{ action = 99 }", "at most 6 actions"),
        ("{ time_s = -1.0 }", "must be 0 or later"),
        ("{ progress = 0.5 }", "needs action = K"),
        ("{ action = 1, time_s = 2.0 }", "not both"),
        ("{ }", "needs action = K (with progress) or time_s = T"),
    ] {
        let extra = format!("\n[[disturbance]]\nwhen = {when}\n{add}");
        refused(&extra, "when =", "disturbance[1].when", message);
    }
    let ok = parse(&format!(
        "\n[[disturbance]]\nwhen = {{ time_s = 3.5 }}\n{add}"
    ))
    .expect("valid");
    assert_eq!(ok.disturbances[0].when, When::Time(3.5));
}

#[test]
fn removing_what_is_not_there() {
    refused(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { object = 5 }\n",
        "remove =",
        "disturbance[1].remove.object",
        "it has 2",
    );
    refused(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { kind = \"mug\" }\n",
        "remove =",
        "disturbance[1].remove.kind",
        "no mug is there",
    );
    refused(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { object = 1 }\n\n[[disturbance]]\nwhen = { action = 2 }\nremove = { kind = \"cube\" }\n",
        "remove = { kind",
        "disturbance[2].remove.kind",
        "no cube is there",
    );
    refused_below(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { object = 2 }\n\n[[disturbance]]\nwhen = { action = 2 }\nremove = { object = 2 }\n",
        "when = { action = 2 }",
        1,
        "disturbance[2].remove.object",
        "already removed",
    );
    refused(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { container = \"blue_bin\" }\n",
        "remove =",
        "disturbance[1].remove.container",
        "red_basket, white_basket",
    );
    refused_below(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { container = \"red_basket\" }\n\n[[disturbance]]\nwhen = { action = 2 }\nremove = { container = \"red_basket\" }\n",
        "when = { action = 2 }",
        1,
        "disturbance[2].remove.container",
        "already removed",
    );
    refused(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { container = \"red_basket\", object = 1 }\n",
        "remove =",
        "disturbance[1].remove",
        "exactly one of",
    );
    // Nothing may be put into or assigned to a container once it is gone.
    refused(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { container = \"red_basket\" }\n\n[[disturbance]]\nwhen = { action = 2 }\nadd = { kind = \"mug\", at = \"red_basket\" }\n",
        "add =",
        "disturbance[2].add.at",
        "removed by an earlier disturbance",
    );
    refused(
        "\n[[disturbance]]\nwhen = { action = 1 }\nremove = { container = \"red_basket\" }\n\n[[disturbance]]\nwhen = { action = 2 }\ngoal = { text = \"x\", assign = { shape = \"red_basket\" } }\n",
        "goal = { text = \"x\"",
        "disturbance[2].goal.assign",
        "removed by an earlier disturbance",
    );
    let s = parse("\n[[disturbance]]\nwhen = { action = 2, progress = 0.3 }\nremove = { container = \"red_basket\" }\n\n[[disturbance]]\nwhen = { time_s = 30.0 }\ngoal = { text = \"All white.\", assign = { \"*\" = \"white_basket\" } }\n")
        .expect("valid");
    assert!(matches!(
        &s.disturbances[0].change,
        Change::Remove(RemoveTarget::Container(c)) if c.as_str() == "red_basket"
    ));
    // An added object can be removed by kind afterwards.
    parse("\n[[disturbance]]\nwhen = { action = 1 }\nadd = { kind = \"mug\", at = [0.65, 0.15] }\n\n[[disturbance]]\nwhen = { action = 2 }\nremove = { kind = \"mug\" }\n")
        .expect("valid");
}

#[test]
fn malformed_files() {
    let e = Scenario::parse(
        "name = \"x\"\ngoal = { text = \"t\" }\n[[object]\n",
        Path::new("bad.toml"),
    )
    .expect_err("syntax");
    assert_eq!((e.field.as_str(), e.line), ("toml", Some(3)), "{e}");
    let e = parse("\ncolour = 3\n").expect_err("unknown key");
    assert!(e.message.contains("unknown field `colour`"), "{e}");
    let e = parse("\n[[disturbance]]\nwhen = { action = 1 }\n").expect_err("no change");
    assert!(e.message.contains("exactly one of add"), "{e}");
    let e = Scenario::load(Path::new("/nonexistent/S9.toml")).expect_err("missing");
    assert!(
        e.to_string()
            .starts_with("/nonexistent/S9.toml: file: cannot read it"),
        "{e}"
    );
}

#[test]
fn goals_that_cannot_be_judged() {
    for n in 1..=7 {
        let s = shipped(&format!("S{n}"));
        assert_eq!(s.judgeable(), Ok(()), "S{n}");
    }
    assert_eq!(parse("").expect("valid").judgeable(), Ok(()));
    // A text-only goal: valid to run (an operator's instruction), but no
    // end state can be judged against it.
    let text_only = BASE.replace(
        r#"goal = { text = "Sort.", assign = { shape = "red_basket", food = "white_basket" } }"#,
        r#"goal = { text = "Sort." }"#,
    );
    assert_ne!(text_only, BASE);
    let s = Scenario::parse(&text_only, Path::new("t.toml")).expect("valid");
    let e = s.judgeable().expect_err("must not be judgeable");
    assert!(e.starts_with("goal.assign: missing"), "{e}");
    // A goal change that leaves the banana (food) without a container.
    let change = |assign: &str| {
        format!(
            "\n[[disturbance]]\nwhen = {{ action = 1, progress = 0.5 }}\n\
             goal = {{ text = \"New.\", assign = {assign} }}\n"
        )
    };
    let s = parse(&change(r#"{ shape = "white_basket" }"#)).expect("valid");
    let e = s.judgeable().expect_err("banana has no target");
    assert!(
        e.starts_with("disturbance[1].goal.assign: no container for banana"),
        "{e}"
    );
    // An added object's label counts too.
    let added =
        "\n[[disturbance]]\nwhen = { time_s = 1.0 }\nadd = { kind = \"mug\", at = [0.6, 0.2] }\n";
    let s = parse(&format!("{}{added}", change(r#"{ "*" = "white_basket" }"#))).expect("valid");
    assert_eq!(s.judgeable(), Ok(()));
    let s = parse(&format!(
        "{}{added}",
        change(r#"{ cube = "red_basket", banana = "red_basket" }"#)
    ))
    .expect("valid");
    let e = s.judgeable().expect_err("mug has no target");
    assert!(e.contains("no container for mug"), "{e}");
}
