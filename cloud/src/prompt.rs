//! The paper's prompt template (its prompt figure) and the four grounding
//! strategies compared in its Table III, plus the replanning additions of P′.
//!
//! | strategy | image | Env_state(t) | Object_poses(t) | objects named by |
//! |---|---|---|---|---|
//! | `proact` | augmented (IDs drawn) | IDs + class labels | yes | ID |
//! | `llm3-image` | raw | IDs + class labels | yes | ID |
//! | `owg` | augmented | IDs only (the model infers classes) | no | ID |
//! | `vila` | raw | class names only | no | class, grounded afterwards |

use std::fmt::Write as _;

use proact_protocol::{
    Action, DisturbanceKind, EnvState, ImageData, PlanRequest, Reason, Strategy,
};

use crate::parse::PlanError;

/// A prompt ready for a backend: a system message, a user message and the
/// image to attach (if the request carried one).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Prompt {
    pub system: String,
    pub user: String,
    pub image: Option<ImageData>,
}

impl Prompt {
    /// The whole prompt as text, for recordings and snapshot tests.
    pub fn to_text(&self) -> String {
        let image = match &self.image {
            Some(i) => format!("[image: {}, {} bytes]\n", i.encoding.mime(), i.data.0.len()),
            None => String::new(),
        };
        format!("System message: {}\n\n{image}{}", self.system, self.user)
    }
}

/// Builds the prompt of `req` under `strategy`.
pub fn build(req: &PlanRequest, strategy: Strategy) -> Prompt {
    let state = &req.state;
    let by_class = strategy == Strategy::Vila;
    let mut system = format!(
        "You are an AI robot that generates a plan of actions to reach the goal. We have an \
         environment that has a robot arm, {} and several objects.",
        describe_containers(state)
    );
    if req.reason == Reason::Replan {
        system.push_str(
            " You need to re-plan because something happened in the environment which requires \
             a new plan, please be efficient.",
        );
    }

    let mut u = String::new();
    if req.image.is_some() {
        let what = match strategy {
            Strategy::Proact | Strategy::Owg => {
                "The attached image shows the scene now; every object is outlined and marked with its ID."
            }
            Strategy::Llm3Image | Strategy::Vila => "The attached image shows the scene now.",
        };
        let _ = writeln!(u, "Image: {what}\n");
    }

    if req.reason == Reason::Replan {
        let _ = writeln!(u, "What happened:");
        for d in &req.disturbances {
            let _ = writeln!(
                u,
                "- {}",
                describe_disturbance(
                    d.kind,
                    d.object,
                    d.container.as_ref().map(|c| c.as_str()),
                    state,
                    by_class,
                    strategy,
                )
            );
        }
        if req.disturbances.is_empty() && req.failure.is_none() {
            let _ = writeln!(u, "- The scene no longer matches the plan.");
        }
        if let Some(f) = &req.failure {
            let _ = writeln!(
                u,
                "- The action {} failed: {}",
                action_text(&f.action, state, by_class),
                f.reason
            );
        }
        let done: Vec<String> = req
            .done
            .iter()
            .map(|a| action_text(a, state, by_class))
            .collect();
        let done = if done.is_empty() {
            "none".to_owned()
        } else {
            done.join(", ")
        };
        let _ = writeln!(u, "Actions already executed: {done}.\n");
    }

    // Env_state(t)
    let _ = write!(u, "Env_state(t): ");
    if by_class {
        let names: Vec<String> = state.objects.iter().map(|o| words(&o.label)).collect();
        let _ = writeln!(u, "The scene contains these objects: {}.", names.join(", "));
    } else {
        let ids: Vec<String> = state.objects.iter().map(|o| o.id.to_string()).collect();
        let _ = writeln!(
            u,
            "There are several objects in the environment with these ids: {}",
            ids.join(",")
        );
        if strategy != Strategy::Owg && !state.objects.is_empty() {
            let labels: Vec<String> = state
                .objects
                .iter()
                .map(|o| {
                    format!(
                        "the object with id {} is {}",
                        o.id,
                        with_article(&words(&o.label))
                    )
                })
                .collect();
            let _ = writeln!(u, "- {}.", capitalise(&labels.join(", ")));
        }
    }
    let _ = writeln!(u, "- {}\n", describe_gripper(state, by_class));

    // Object_poses(t)
    if matches!(strategy, Strategy::Proact | Strategy::Llm3Image) {
        let _ = writeln!(u, "Object_poses(t):");
        for o in &state.objects {
            let [x, y, z] = o.pose.p;
            let _ = writeln!(
                u,
                "- The object with id {} is at position [{x:.3}, {y:.3}, {z:.3}]",
                o.id
            );
        }
        for c in &state.containers {
            let _ = writeln!(
                u,
                "- The {} occupies a rectangular area defined by x-range from x_min={:.3} to \
                 x_max={:.3}, y-range from y_min={:.3} to y_max={:.3}",
                c.id, c.min[0], c.max[0], c.min[1], c.max[1]
            );
        }
        u.push('\n');
    }

    let (obj, obj_json) = if by_class {
        ("class_name", "'class_name'")
    } else {
        ("obj_id", "'obj_id'")
    };
    let _ = writeln!(u, "Actions available:\nRobot has these primitive actions:");
    let _ = writeln!(u, "- pick([{obj}], {{}})");
    let _ = writeln!(u, "- place([{obj}], {{basket_id}})\n");
    let _ = writeln!(u, "Goal: {}\n", req.goal.text);
    let _ = writeln!(
        u,
        "Output format: Please generate output step-by-step. Output format (JSON):\n\
         {{\"Full Plan\": [\"pick([{obj_json}], {{}})\", \"place([{obj_json}], {{'basket_id'}})\", ... ]}}"
    );

    Prompt {
        system,
        user: u,
        image: req.image.clone(),
    }
}

/// The follow-up message when an answer was not a valid plan.
pub fn feedback(error: &PlanError) -> String {
    format!(
        "Your previous answer could not be executed: {error}. Answer again with the full plan, \
         in the output format above."
    )
}

fn describe_containers(state: &EnvState) -> String {
    let n = state.containers.len();
    let ids: Vec<String> = state
        .containers
        .iter()
        .map(|c| with_article(c.id.as_str()))
        .collect();
    let noun = match state.containers.first() {
        Some(c) if state.containers.iter().all(|d| d.label == c.label) => words(&c.label),
        _ => "container".to_owned(),
    };
    match n {
        0 => "no baskets".to_owned(),
        1 => format!("one {noun}, {}", ids[0]),
        _ => format!("{} {noun}s {}", count_word(n), join_and(&ids)),
    }
}

fn describe_gripper(state: &EnvState, by_class: bool) -> String {
    match state.gripper.holding.and_then(|id| state.object(id)) {
        None => "The robot gripper is empty.".to_owned(),
        Some(o) if by_class => format!(
            "The robot gripper is holding {}.",
            with_article(&words(&o.label))
        ),
        Some(o) => format!("The robot gripper is holding the object with id {}.", o.id),
    }
}

fn describe_disturbance(
    kind: DisturbanceKind,
    object: Option<u32>,
    container: Option<&str>,
    state: &EnvState,
    by_class: bool,
    strategy: Strategy,
) -> String {
    let known = object.and_then(|id| state.object(id));
    let who = match (object, known) {
        (_, Some(o)) if by_class => with_article(&words(&o.label)),
        (Some(id), Some(o)) if strategy != Strategy::Owg => {
            format!("object {id} ({})", words(&o.label))
        }
        (Some(id), _) if !by_class => format!("object {id}"),
        _ => "an object".to_owned(),
    };
    match kind {
        DisturbanceKind::ObjectAdded => format!("{} was added to the scene.", capitalise(&who)),
        DisturbanceKind::ObjectRemoved => {
            format!("{} was removed from the scene.", capitalise(&who))
        }
        DisturbanceKind::GoalChanged => "The goal changed; the new goal is below.".to_owned(),
        DisturbanceKind::ContainerRemoved => format!(
            "The {} was taken away with everything in it; do not place anything into it.",
            container.map_or_else(|| "a container".to_owned(), words)
        ),
    }
}

fn action_text(a: &Action, state: &EnvState, by_class: bool) -> String {
    let name = |id: u32| match state.object(id) {
        Some(o) if by_class => o.label.clone(),
        _ => id.to_string(),
    };
    match a {
        Action::Pick { object } => format!("pick({})", name(*object)),
        Action::Place { object, target } => format!("place({}, {target})", name(*object)),
    }
}

/// `tennis_ball` → `tennis ball`.
fn words(label: &str) -> String {
    label.replace(['_', '-'], " ")
}

fn with_article(noun: &str) -> String {
    let an = noun
        .chars()
        .next()
        .is_some_and(|c| "aeiouAEIOU".contains(c));
    format!("{} {noun}", if an { "an" } else { "a" })
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

fn count_word(n: usize) -> String {
    const WORDS: [&str; 9] = [
        "", "one", "two", "three", "four", "five", "six", "seven", "eight",
    ];
    WORDS
        .get(n)
        .map(|w| (*w).to_owned())
        .unwrap_or_else(|| n.to_string())
}

fn join_and(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} and {last}", init.join(", ")),
    }
}
