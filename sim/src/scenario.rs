//! Scenario files (`../shared/CONTRACT.md` §4): parsing and validation.
//!
//! A bad file is refused with the file, the line and the field that is
//! wrong: unknown kinds and containers, objects off the table or overlapping,
//! a `when` that can never fire, the removal of an object that is not there.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use proact_protocol::{ContainerId, Goal, V1};
use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use toml::Spanned;

use proact_model::objects::{self, ObjectKind};
use proact_model::table;
pub use proact_model::workcell::{ContainerSpec, FileError};
use proact_model::workcell::{RawContainer, TomlCtx, off_table, parse_containers, rects_overlap};

/// Why a scenario file was refused (file, line, field).
pub type ScenarioError = FileError;

/// Where an object starts.
#[derive(Debug, Clone, PartialEq)]
pub enum Placement {
    /// On the table at `(x, y)`.
    Table { x: f64, y: f64 },
    /// Inside this container.
    Container(ContainerId),
    /// In the gripper.
    Gripper,
}

/// An object of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSpec {
    pub kind: &'static ObjectKind,
    pub at: Placement,
    /// Rotation about z, radians.
    pub yaw: f64,
}

/// When a disturbance fires.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum When {
    /// At this simulated time, seconds from the start.
    Time(f64),
    /// When executed action `step` (counting from 1) reaches `progress`.
    Action { step: u32, progress: f64 },
}

/// Which object a removal takes away.
#[derive(Debug, Clone, PartialEq)]
pub enum RemoveTarget {
    /// 0-based index into the scenario's objects (the file says 1-based).
    Index(usize),
    /// The first present object of this kind.
    Kind(&'static ObjectKind),
    /// A container, taken away with everything in it.
    Container(ContainerId),
}

/// What a disturbance changes.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    Add(ObjectSpec),
    Remove(RemoveTarget),
    Goal(Goal),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Disturbance {
    pub when: When,
    pub change: Change,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub goal: Goal,
    pub containers: Vec<ContainerSpec>,
    pub objects: Vec<ObjectSpec>,
    pub disturbances: Vec<Disturbance>,
    /// The object library files it names (their kinds are in the registry).
    pub libraries: Vec<std::path::PathBuf>,
}

// ---- stage one: the file as written ----

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Spanned<String>,
    #[serde(default)]
    description: String,
    goal: Spanned<RawGoal>,
    #[serde(default)]
    container: Vec<Spanned<RawContainer>>,
    #[serde(default)]
    object: Vec<Spanned<RawObject>>,
    #[serde(default)]
    disturbance: Vec<Spanned<RawDisturbance>>,
    /// Object library files (relative to this file) its kinds come from.
    #[serde(default)]
    libraries: Vec<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGoal {
    text: Spanned<String>,
    #[serde(default)]
    assign: Option<Spanned<BTreeMap<String, String>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    kind: Spanned<String>,
    at: Spanned<RawAt>,
    /// Rotation about z, degrees.
    #[serde(default)]
    yaw_deg: f64,
}

enum RawAt {
    Name(String),
    Point([f64; 2]),
}

impl<'de> Deserialize<'de> for RawAt {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = RawAt;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a container id, \"gripper\", or [x, y] on the table")
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<RawAt, E> {
                Ok(RawAt::Name(s.to_owned()))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawAt, A::Error> {
                let x: f64 = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(0, &self))?;
                let y: f64 = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(1, &self))?;
                if seq.next_element::<f64>()?.is_some() {
                    return Err(de::Error::invalid_length(3, &self));
                }
                Ok(RawAt::Point([x, y]))
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDisturbance {
    when: Spanned<RawWhen>,
    #[serde(default)]
    add: Option<Spanned<RawObject>>,
    #[serde(default)]
    remove: Option<Spanned<RawRemove>>,
    #[serde(default)]
    goal: Option<Spanned<RawGoal>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWhen {
    #[serde(default)]
    action: Option<i64>,
    #[serde(default)]
    progress: Option<f64>,
    #[serde(default)]
    time_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRemove {
    #[serde(default)]
    object: Option<i64>,
    #[serde(default)]
    kind: Option<String>,
    #[serde(default)]
    container: Option<String>,
}

// ---- stage two: validation ----

type Ctx<'a> = TomlCtx<'a>;

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = TomlCtx::read(path)?;
        Self::parse(&text, path)
    }

    /// Parses `text` as the scenario file `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let cx = Ctx { file: path, text };
        let raw: RawScenario = toml::from_str(text).map_err(|e| cx.toml_error(&e))?;
        if raw.name.get_ref().trim().is_empty() {
            return Err(cx.err(raw.name.span(), "name", "is empty"));
        }
        let libraries = objects::library::load_listed(&cx, &raw.libraries)?;

        let containers = parse_containers(&cx, &raw.container)?;

        let goal = parse_goal(&cx, &raw.goal, "goal", &containers)?;

        // Objects.
        let mut objects: Vec<ObjectSpec> = Vec::new();
        // Every table position a pick starts from: (span, field, spec).
        let mut on_table: Vec<(std::ops::Range<usize>, String, ObjectSpec)> = Vec::new();
        let mut in_gripper = false;
        for (i, o) in raw.object.iter().enumerate() {
            let field = format!("object[{}]", i + 1);
            let spec = parse_object(&cx, o.get_ref(), &field, &containers)?;
            match &spec.at {
                Placement::Gripper if in_gripper => {
                    return Err(cx.err(
                        o.get_ref().at.span(),
                        format!("{field}.at"),
                        "a second object in the gripper",
                    ));
                }
                Placement::Gripper => in_gripper = true,
                Placement::Table { x, y } => {
                    let r = spec.kind.footprint_radius();
                    for (j, other) in objects.iter().enumerate() {
                        if let Placement::Table { x: ox, y: oy } = other.at
                            && (x - ox).hypot(y - oy) < r + other.kind.footprint_radius()
                        {
                            return Err(cx.err(
                                o.get_ref().at.span(),
                                format!("{field}.at"),
                                format!(
                                    "overlaps object[{}] ({}) at [{ox}, {oy}]",
                                    j + 1,
                                    other.kind.label
                                ),
                            ));
                        }
                    }
                }
                Placement::Container(_) => {}
            }
            if matches!(spec.at, Placement::Table { .. }) {
                on_table.push((o.get_ref().at.span(), format!("{field}.at"), spec.clone()));
            }
            objects.push(spec);
        }

        // Disturbances, simulated in file order for what is present.
        let mut present: Vec<Option<&'static ObjectKind>> =
            objects.iter().map(|o| Some(o.kind)).collect();
        let mut adds = 0;
        let mut removed_containers: Vec<ContainerId> = Vec::new();
        let mut disturbances = Vec::new();
        for (i, d) in raw.disturbance.iter().enumerate() {
            let field = format!("disturbance[{}]", i + 1);
            let d = d.get_ref();
            let changes = [d.add.is_some(), d.remove.is_some(), d.goal.is_some()];
            if changes.iter().filter(|c| **c).count() != 1 {
                return Err(cx.err(
                    d.when.span(),
                    field,
                    "needs exactly one of add = {...}, remove = {...}, goal = {...}",
                ));
            }
            let change = if let Some(a) = &d.add {
                let spec = parse_object(&cx, a.get_ref(), &format!("{field}.add"), &containers)?;
                if spec.at == Placement::Gripper {
                    return Err(cx.err(
                        a.span(),
                        format!("{field}.add.at"),
                        "an added object cannot appear in the gripper",
                    ));
                }
                if let Placement::Container(c) = &spec.at
                    && removed_containers.contains(c)
                {
                    return Err(cx.err(
                        a.span(),
                        format!("{field}.add.at"),
                        format!(
                            "container {:?} was removed by an earlier disturbance",
                            c.as_str()
                        ),
                    ));
                }
                present.push(Some(spec.kind));
                adds += 1;
                if matches!(spec.at, Placement::Table { .. }) {
                    on_table.push((a.span(), format!("{field}.add.at"), spec.clone()));
                }
                Change::Add(spec)
            } else if let Some(r) = &d.remove {
                let rr = r.get_ref();
                let target = match (rr.object, &rr.kind, &rr.container) {
                    (Some(n), None, None) => {
                        let n_objects = objects.len();
                        if n < 1 || n as usize > n_objects {
                            return Err(cx.err(
                                r.span(),
                                format!("{field}.remove.object"),
                                format!("{n} is not an object of this file (it has {n_objects}; they count from 1)"),
                            ));
                        }
                        let idx = n as usize - 1;
                        if present[idx].take().is_none() {
                            return Err(cx.err(
                                r.span(),
                                format!("{field}.remove.object"),
                                format!("object {n} was already removed"),
                            ));
                        }
                        RemoveTarget::Index(idx)
                    }
                    (None, Some(kind), None) => {
                        let k = objects::object(kind).ok_or_else(|| {
                            cx.err(r.span(), format!("{field}.remove.kind"), unknown_kind(kind))
                        })?;
                        let slot = present
                            .iter_mut()
                            .find(|p| p.is_some_and(|pk| pk.label == k.label));
                        match slot {
                            Some(s) => *s = None,
                            None => {
                                return Err(cx.err(
                                    r.span(),
                                    format!("{field}.remove.kind"),
                                    format!("no {kind} is there to remove at this point"),
                                ));
                            }
                        }
                        RemoveTarget::Kind(k)
                    }
                    (None, None, Some(id)) => {
                        let at = format!("{field}.remove.container");
                        let known = containers.iter().any(|c| c.id.as_str() == id.as_str());
                        if !known {
                            return Err(cx.err(r.span(), at, unknown_container(id, &containers)));
                        }
                        if removed_containers
                            .iter()
                            .any(|c: &ContainerId| c.as_str() == id)
                        {
                            return Err(cx.err(
                                r.span(),
                                at,
                                format!("container {id:?} was already removed"),
                            ));
                        }
                        let cid = ContainerId::new(id.clone())
                            .map_err(|e| cx.err(r.span(), at, e.to_string()))?;
                        removed_containers.push(cid.clone());
                        RemoveTarget::Container(cid)
                    }
                    _ => {
                        return Err(cx.err(
                            r.span(),
                            format!("{field}.remove"),
                            "needs exactly one of object = N, kind = \"...\" or container = \"...\"",
                        ));
                    }
                };
                Change::Remove(target)
            } else if let Some(g) = &d.goal {
                let goal = parse_goal(&cx, g, &format!("{field}.goal"), &containers)?;
                if let Some(c) = goal
                    .assign
                    .iter()
                    .flat_map(|m| m.values())
                    .find(|c| removed_containers.contains(c))
                {
                    return Err(cx.err(
                        g.span(),
                        format!("{field}.goal.assign"),
                        format!(
                            "container {:?} was removed by an earlier disturbance",
                            c.as_str()
                        ),
                    ));
                }
                Change::Goal(goal)
            } else {
                unreachable!("exactly one change was checked above")
            };
            let when = parse_when(
                &cx,
                &d.when,
                &format!("{field}.when"),
                2 * (objects.len() + adds),
            )?;
            disturbances.push(Disturbance { when, change });
        }

        check_reach(
            &cx,
            &raw.container,
            &containers,
            &objects,
            &disturbances,
            &on_table,
        )?;

        Ok(Scenario {
            name: raw.name.into_inner(),
            description: raw.description,
            goal,
            containers,
            objects,
            disturbances,
            libraries,
        })
    }
}

/// Whatever the file accepts the arm can attempt: every table position an
/// object starts from, and every container's middle, within reach of a
/// top-down hand at the height the planner carries objects at in this
/// scenario (and at grasp height).
fn check_reach(
    cx: &Ctx<'_>,
    raw: &[Spanned<RawContainer>],
    containers: &[ContainerSpec],
    objects: &[ObjectSpec],
    disturbances: &[Disturbance],
    on_table: &[(std::ops::Range<usize>, String, ObjectSpec)],
) -> Result<(), ScenarioError> {
    use proact_model::reach;
    let kinds: Vec<&ObjectKind> = objects
        .iter()
        .map(|o| o.kind)
        .chain(disturbances.iter().filter_map(|d| match &d.change {
            Change::Add(o) => Some(o.kind),
            _ => None,
        }))
        .collect();
    let floor = objects::container("basket").map_or(0.0, |k| k.wall);
    let highest = kinds
        .iter()
        .map(|k| k.size()[2] + floor)
        .chain(containers.iter().map(|c| c.size[2]))
        .fold(0.0, f64::max);
    let longest = kinds.iter().map(|k| reach::hang(k)).fold(0.0, f64::max);
    let carry = reach::carry_height(highest, longest);
    let refuse = |span: std::ops::Range<usize>, field: &str, [x, y]: [f64; 2], z: f64| {
        cx.err(
            span,
            field,
            format!(
                "[{x}, {y}] is out of the arm's reach: a top-down hand there must be at {z:.2} m, \
                 where the arm reaches {:.2} m from its base in that direction (this point is \
                 {:.2} m away; docs/scenarios.md)",
                reach::reach_towards(x, y, z),
                x.hypot(y)
            ),
        )
    };
    for (span, field, spec) in on_table {
        let Placement::Table { x, y } = spec.at else {
            continue;
        };
        let grasp = spec.kind.size()[2] - reach::GRASP_BELOW_TOP;
        for z in [carry, grasp.max(spec.kind.size()[2] / 2.0)] {
            if !reach::reachable(x, y, z) {
                return Err(refuse(span.clone(), field, [x, y], z));
            }
        }
    }
    for (i, c) in containers.iter().enumerate() {
        let span = raw.get(i).map_or(0..0, |r| r.get_ref().center_span());
        let field = format!("container[{}].center", i + 1);
        for z in [carry, c.size[2] + longest] {
            if !reach::reachable(c.center[0], c.center[1], z) {
                return Err(refuse(span, &field, c.center, z));
            }
        }
    }
    Ok(())
}

fn unknown_kind(kind: &str) -> String {
    format!(
        "unknown object kind {kind:?} (known: {})",
        objects::object_labels().join(", ")
    )
}

fn parse_goal(
    cx: &Ctx<'_>,
    g: &Spanned<RawGoal>,
    field: &str,
    containers: &[ContainerSpec],
) -> Result<Goal, ScenarioError> {
    let raw = g.get_ref();
    if raw.text.get_ref().trim().is_empty() {
        return Err(cx.err(raw.text.span(), format!("{field}.text"), "is empty"));
    }
    let assign = match &raw.assign {
        None => None,
        Some(a) => {
            let mut map = BTreeMap::new();
            for (key, target) in a.get_ref() {
                let known_key = key == "*"
                    || objects::object(key).is_some()
                    || objects::categories().contains(&key.as_str());
                if !known_key {
                    return Err(cx.err(
                        a.span(),
                        format!("{field}.assign.{key}"),
                        format!(
                            "{key:?} is not a category ({}), an object kind or \"*\"",
                            objects::categories().join(", ")
                        ),
                    ));
                }
                let id = containers
                    .iter()
                    .find(|c| c.id == target.as_str())
                    .map(|c| c.id.clone())
                    .ok_or_else(|| {
                        cx.err(
                            a.span(),
                            format!("{field}.assign.{key}"),
                            unknown_container(target, containers),
                        )
                    })?;
                map.insert(key.clone(), id);
            }
            Some(map)
        }
    };
    Ok(Goal {
        v: V1,
        text: raw.text.get_ref().clone(),
        assign,
    })
}

fn unknown_container(name: &str, containers: &[ContainerSpec]) -> String {
    let ids: Vec<&str> = containers.iter().map(|c| c.id.as_str()).collect();
    format!(
        "unknown container {name:?} (this file has: {})",
        ids.join(", ")
    )
}

fn parse_object(
    cx: &Ctx<'_>,
    o: &RawObject,
    field: &str,
    containers: &[ContainerSpec],
) -> Result<ObjectSpec, ScenarioError> {
    let kind = objects::object(o.kind.get_ref()).ok_or_else(|| {
        cx.err(
            o.kind.span(),
            format!("{field}.kind"),
            unknown_kind(o.kind.get_ref()),
        )
    })?;
    let at = match o.at.get_ref() {
        RawAt::Name(n) if n == "gripper" => Placement::Gripper,
        RawAt::Name(n) if n == "table" => {
            return Err(cx.err(
                o.at.span(),
                format!("{field}.at"),
                "give a position on the table as [x, y]",
            ));
        }
        RawAt::Name(n) => {
            let c = containers
                .iter()
                .find(|c| c.id == n.as_str())
                .ok_or_else(|| {
                    cx.err(
                        o.at.span(),
                        format!("{field}.at"),
                        unknown_container(n, containers),
                    )
                })?;
            Placement::Container(c.id.clone())
        }
        RawAt::Point([x, y]) => {
            let r = kind.footprint_radius();
            if !(x.is_finite() && y.is_finite() && table::holds_circle(*x, *y, r)) {
                return Err(cx.err(o.at.span(), format!("{field}.at"), off_table([*x, *y])));
            }
            for c in containers {
                if rects_overlap(
                    [*x, *y],
                    [2.0 * r, 2.0 * r],
                    c.center,
                    [c.size[0], c.size[1]],
                ) {
                    return Err(cx.err(
                        o.at.span(),
                        format!("{field}.at"),
                        format!(
                            "[{x}, {y}] overlaps container {} (to put it inside, write at = {:?})",
                            c.id,
                            c.id.as_str()
                        ),
                    ));
                }
            }
            Placement::Table { x: *x, y: *y }
        }
    };
    if !o.yaw_deg.is_finite() {
        return Err(cx.err(o.kind.span(), format!("{field}.yaw_deg"), "is not a number"));
    }
    Ok(ObjectSpec {
        kind,
        at,
        yaw: o.yaw_deg.to_radians(),
    })
}

fn parse_when(
    cx: &Ctx<'_>,
    w: &Spanned<RawWhen>,
    field: &str,
    max_steps: usize,
) -> Result<When, ScenarioError> {
    let raw = w.get_ref();
    let err = |m: String| cx.err(w.span(), field, m);
    match (raw.action, raw.progress, raw.time_s) {
        (None, None, Some(t)) if t.is_finite() && t >= 0.0 => Ok(When::Time(t)),
        (None, None, Some(t)) => Err(err(format!(
            "time_s = {t} can never come; it must be 0 or later"
        ))),
        (Some(k), p, None) => {
            let p = p.unwrap_or(0.0);
            if !(0.0..=1.0).contains(&p) {
                return Err(err(format!(
                    "progress = {p} can never be reached; it is a fraction 0 to 1"
                )));
            }
            if k < 1 {
                return Err(err(format!(
                    "action = {k} never runs; actions count from 1"
                )));
            }
            if k as usize > max_steps {
                return Err(err(format!(
                    "action = {k} never runs: the scene needs at most {max_steps} actions (two per object)"
                )));
            }
            Ok(When::Action {
                step: u32::try_from(k).unwrap_or(u32::MAX),
                progress: p,
            })
        }
        (None, Some(_), _) => Err(err("progress needs action = K".into())),
        (Some(_), _, Some(_)) => Err(err(
            "give either action (and progress) or time_s, not both".into()
        )),
        (None, None, None) => Err(err("needs action = K (with progress) or time_s = T".into())),
    }
}

/// The scenarios that ship in `config/scenarios`, embedded so that every
/// command finds them by name from any folder.
pub const BUILTIN: [(&str, &str); 7] = [
    ("S1", include_str!("../../config/scenarios/S1.toml")),
    ("S2", include_str!("../../config/scenarios/S2.toml")),
    ("S3", include_str!("../../config/scenarios/S3.toml")),
    ("S4", include_str!("../../config/scenarios/S4.toml")),
    ("S5", include_str!("../../config/scenarios/S5.toml")),
    ("S6", include_str!("../../config/scenarios/S6.toml")),
    ("S7", include_str!("../../config/scenarios/S7.toml")),
];

/// A shipped scenario by name (`S1`…`S7`, any case).
pub fn builtin(name: &str) -> Result<Scenario, ScenarioError> {
    let upper = name.to_ascii_uppercase();
    match BUILTIN.iter().find(|(n, _)| *n == upper) {
        Some((n, text)) => Scenario::parse(text, Path::new(&format!("{n}.toml"))),
        None => Err(FileError {
            file: format!("{name}.toml").into(),
            line: None,
            field: "name".into(),
            message: format!("{name:?} is not a shipped scenario (S1 to S7)"),
        }),
    }
}

impl Scenario {
    /// The scenario's fixtures as a work cell (its containers; the
    /// configured camera and the standard table).
    pub fn workcell(&self) -> proact_model::Workcell {
        proact_model::Workcell::new(self.name.clone(), self.containers.clone())
    }
}

impl Scenario {
    /// Whether success on this scenario can be judged: its goal and every
    /// goal change assign a target (by label, category or `"*"`) to the
    /// label of every object the scenario holds or adds. A goal without
    /// `assign`, or one that leaves such a label out, makes any end state a
    /// success for those objects; an evaluation must refuse it. The error
    /// names the goal's field (`goal.assign`, `disturbance[N].goal.assign`)
    /// and the labels left without a target.
    pub fn judgeable(&self) -> Result<(), String> {
        let mut labels: Vec<&str> = self.objects.iter().map(|o| o.kind.label).collect();
        for d in &self.disturbances {
            if let Change::Add(o) = &d.change {
                labels.push(o.kind.label);
            }
        }
        labels.sort_unstable();
        labels.dedup();
        let goals = std::iter::once(("goal".to_owned(), &self.goal)).chain(
            self.disturbances
                .iter()
                .enumerate()
                .filter_map(|(i, d)| match &d.change {
                    Change::Goal(g) => Some((format!("disturbance[{}].goal", i + 1), g)),
                    _ => None,
                }),
        );
        for (field, goal) in goals {
            if goal.assign.is_none() {
                return Err(format!(
                    "{field}.assign: missing; a goal given only as text cannot be judged \
                     (give each category or label a container, e.g. assign = {{ \"*\" = \"{}\" }})",
                    self.containers
                        .first()
                        .map_or("basket_id", |c| c.id.as_str())
                ));
            }
            let open: Vec<&str> = labels
                .iter()
                .copied()
                .filter(|l| goal.target_for_object(l, objects::category_of(l)).is_none())
                .collect();
            if !open.is_empty() {
                return Err(format!(
                    "{field}.assign: no container for {} (present in the scenario); \
                     assign each a container by label, by category or with \"*\"",
                    open.join(", ")
                ));
            }
        }
        Ok(())
    }
}
