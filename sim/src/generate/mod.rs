//! Random valid scenarios across the space the file format accepts
//! (`proact scenarios --generate N --seed S --out DIR`; issue 20).
//!
//! Scenario `k` of seed `S` depends on `(S, k)` only, so a failure in a sweep
//! of a thousand is replayed from its file, or regenerated alone. Every
//! scenario is written as a readable TOML file and passes
//! [`Scenario::parse`]; beyond the validator, the generator keeps to what a
//! person could set up on a real table:
//! - 2–3 baskets of random sizes anywhere on the usable table, apart;
//! - 2–10 objects of every kind: on the table (uniformly, along the table's
//!   edges and corners, against a basket wall, or next to another object),
//!   already in a basket (in the right one or a wrong one; at most as many as
//!   the basket's floor slots), or one in the gripper;
//! - a goal that assigns every category (by category, by kind overriding its
//!   category, or everything to one basket), and no basket asked to take
//!   more than half its floor area in footprints, nor an object its hand
//!   cannot take out of it again (`hand_can_pick`: a 19 cm banana in a
//!   basket 17 cm across inside, where the Franka Hand's 20.4 cm body
//!   cannot go down beside it at any yaw, tilt or grasp height);
//! - 0–4 disturbances of every kind (objects added on the table or into a
//!   basket, removed by index or by kind, a basket removed with its contents
//!   — followed by a goal that no longer names it —, goal changes), at a
//!   time or at an action's progress, several possibly within one action;
//! - every object, and every object a disturbance adds, in the default
//!   camera's view at the start: at least [`MIN_VIEW_PX`] pixels of it
//!   visible, not hidden behind a basket's wall, a tall object or the arm
//!   (a camera cannot report what it never sees; the validator cannot
//!   refuse this, since the camera is configuration, not scenario).

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use proact_model::camera::Camera;
use proact_model::objects::{self, ObjectKind};
use proact_model::{arm, grasp, reach, table};

use crate::render::{Frame, Renderer};
use crate::scenario::{self, Scenario, ScenarioError};
use crate::world::{Where, World};

/// One generated scenario: its file's text and the validated scenario.
#[derive(Debug, Clone)]
pub struct Generated {
    pub name: String,
    pub text: String,
    pub scenario: Scenario,
}

/// Baskets the generator draws from: id and colour.
const BASKETS: [(&str, [u8; 3]); 3] = [
    ("red_basket", [200, 40, 40]),
    ("white_basket", [235, 235, 235]),
    ("green_basket", [50, 160, 70]),
];

/// Room kept between baskets and between objects and baskets, metres.
const GAP: f64 = 0.02;

/// Slots a basket's floor has for objects placed in it by the file (the
/// simulator's 2 × 2 grid and the centre).
const FLOOR_SLOTS: usize = 4;

/// The tallest basket drawn, metres.
const MAX_BASKET_HEIGHT: f64 = 0.12;

/// A basket's share of floor area the goal may fill with footprints.
const FILL: f64 = 0.5;

#[derive(Debug, Clone)]
struct Basket {
    id: &'static str,
    color: [u8; 3],
    center: [f64; 2],
    size: [f64; 3],
}

#[derive(Debug, Clone)]
enum At {
    Table([f64; 2]),
    In(usize),
    Gripper,
}

#[derive(Debug, Clone)]
struct Obj {
    kind: &'static ObjectKind,
    at: At,
    yaw_deg: f64,
}

/// A goal: `(key, basket index)` pairs; keys are categories, labels or `*`.
type Assign = Vec<(String, usize)>;

#[derive(Debug, Clone)]
enum Change {
    Add(Obj),
    RemoveIndex(usize),
    RemoveKind(&'static ObjectKind),
    RemoveBasket(usize),
    Goal(Assign),
}

#[derive(Debug, Clone)]
enum When {
    Time(f64),
    Action(u32, f64),
}

/// Draws per scenario before the generator gives up. Most scenes pass in a
/// few, but with 9 or 10 objects the rule that every goal fits its baskets
/// (half their floor in footprints) refuses nearly every draw: about 1 in
/// 200 passes (measured over seed 13's indices 200–229), so a thousand
/// draws left one index in some 1,300 without a scenario (G13-0210; `proact
/// scenarios --generate 300 --seed 13` stopped there). At 20,000 the chance
/// of that is below e⁻⁶⁰, and a draw refused for room costs no render.
/// An index that passed within fewer draws gives the same file as before.
const MAX_DRAWS: u32 = 20_000;

/// Scenario `index` of `seed`. An error is a generator bug: a thousand
/// draws in a row the validator refused (the last refusal).
pub fn generate(seed: u64, index: u32) -> Result<Generated, ScenarioError> {
    let mix = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(u64::from(index).wrapping_mul(0xD1B5_4A32_D192_ED03));
    let mut rng = fastrand::Rng::with_seed(mix);
    let name = format!("G{seed}-{index:04}");
    let file = format!("{name}.toml");
    let mut last = None;
    let n = rng.usize(2..=10);
    // A draw can paint itself into a corner (no room left for a basket) or
    // miss the validator's reach rule at this scenario's own carrying
    // height; the next draw from the same stream follows, still
    // deterministic.
    for _ in 0..MAX_DRAWS {
        let Some(text) = draw(&mut rng, n, &name, seed, index) else {
            continue;
        };
        match Scenario::parse(&text, Path::new(&file)) {
            Ok(scenario) if !in_view(&scenario) => {}
            Ok(scenario) => {
                return Ok(Generated {
                    name,
                    text,
                    scenario,
                });
            }
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| ScenarioError {
        file: file.into(),
        line: None,
        field: String::new(),
        message: format!("the generator found no valid draw in {MAX_DRAWS}"),
    }))
}

/// Pixels of an object the default camera must see at the start: twice the
/// change-mask test's minimum area (150 px), so that a pose estimate has
/// surface to fit.
pub const MIN_VIEW_PX: usize = 300;

/// The view test renders at 1/`VIEW_SCALE` of the camera's resolution.
const VIEW_SCALE: u32 = 4;

/// Whether the default camera sees every object of `s` (see [`hidden`]).
pub fn in_view(s: &Scenario) -> bool {
    hidden(s, Camera::default_tabletop()).is_empty()
}

/// The objects of `s` that `camera` sees less than [`MIN_VIEW_PX`] of at
/// the start, with the arm at rest, the ones disturbances add among them
/// (all at once): (uid as the simulator numbers them, kind, pixels seen).
/// A held object is not counted (the hand hides it).
pub fn hidden(s: &Scenario, camera: Camera) -> Vec<(u32, &'static str, usize)> {
    let mut world = World::new(s, 30.0);
    for d in &s.disturbances {
        if let scenario::Change::Add(spec) = &d.change {
            world.spawn(spec);
        }
    }
    // At a quarter of the resolution (a sixteenth of the pixels to fill):
    // the count is scaled back.
    let coarse = Camera {
        width: camera.width / VIEW_SCALE,
        height: camera.height / VIEW_SCALE,
        fx: camera.fx / f64::from(VIEW_SCALE),
        fy: camera.fy / f64::from(VIEW_SCALE),
        cx: camera.cx / f64::from(VIEW_SCALE),
        cy: camera.cy / f64::from(VIEW_SCALE),
        ..camera
    };
    let mut frame = Frame::new(coarse.width, coarse.height);
    Renderer::new(coarse, 0.0, 1).render(&world, &mut frame);
    let pixels = frame.object_pixels();
    world
        .objects
        .iter()
        .filter(|o| o.at != Where::Held)
        .map(|o| {
            (
                o.uid,
                o.kind.label,
                pixels.get(&o.uid).copied().unwrap_or(0) * (VIEW_SCALE * VIEW_SCALE) as usize,
            )
        })
        .filter(|&(_, _, n)| n < MIN_VIEW_PX)
        .collect()
}

/// Writes `n` scenarios of `seed` into `dir` as `G{seed}-{k}.toml`.
pub fn write_all(dir: &Path, seed: u64, n: u32) -> Result<Vec<Generated>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    (0..n)
        .map(|k| {
            let g = generate(seed, k).map_err(|e| format!("generator bug: {e}"))?;
            let path = dir.join(format!("{}.toml", g.name));
            std::fs::write(&path, &g.text)
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            Ok(g)
        })
        .collect()
}

/// Reads a generated file back (what a replay does).
pub fn reload(g: &Generated) -> Result<Scenario, ScenarioError> {
    Scenario::parse(&g.text, Path::new(&format!("{}.toml", g.name)))
}

fn draw(rng: &mut fastrand::Rng, n: usize, name: &str, seed: u64, index: u32) -> Option<String> {
    let baskets = draw_baskets(rng)?;
    let mut objects: Vec<Obj> = Vec::new();
    let mut in_gripper = false;
    for _ in 0..n {
        let kind = {
            let kinds = objects::kinds();
            kinds[rng.usize(..kinds.len())]
        };
        let roll = rng.f64();
        let at = if roll < 0.12 && !in_gripper && fits_gripper(kind) {
            in_gripper = true;
            At::Gripper
        } else if roll < 0.35 {
            let b = rng.usize(..baskets.len());
            let inside: Vec<(&ObjectKind, f64)> = objects
                .iter()
                .filter(|o| matches!(o.at, At::In(i) if i == b))
                .map(|o| (o.kind, o.yaw_deg))
                .collect();
            let y = yaw(rng);
            if slot_fits(&baskets[b], &inside, kind, y) && hand_can_pick(&baskets[b], kind) {
                objects.push(Obj {
                    kind,
                    at: At::In(b),
                    yaw_deg: y,
                });
                continue;
            }
            At::Table(table_spot(rng, kind, &baskets, &table_circles(&objects))?)
        } else {
            At::Table(table_spot(rng, kind, &baskets, &table_circles(&objects))?)
        };
        objects.push(Obj {
            kind,
            at,
            yaw_deg: yaw(rng),
        });
    }
    let goal = draw_goal(rng, &baskets, &[]);

    // Disturbances, with what is present tracked as the validator does.
    let mut present: Vec<Option<&'static ObjectKind>> =
        objects.iter().map(|o| Some(o.kind)).collect();
    let mut all_kinds: Vec<&'static ObjectKind> = objects.iter().map(|o| o.kind).collect();
    let mut removed: Vec<usize> = Vec::new();
    let mut occupied = table_circles(&objects);
    let mut changes: Vec<(When, Change)> = Vec::new();
    let mut goals: Vec<Assign> = vec![goal.clone()];
    let n_dist = rng.usize(0..=4);
    let mut last_action: Option<u32> = None;
    while changes.len() < n_dist {
        let max_steps = 2 * present.len() as u32;
        let when = if rng.f64() < 0.3 {
            When::Time((rng.f64() * 40.0 * 10.0).round() / 10.0)
        } else {
            // Several within one action: reuse the last action now and then.
            let step = match last_action {
                Some(s) if rng.f64() < 0.35 => s,
                _ => rng.u32(1..=max_steps.clamp(1, 8)),
            };
            last_action = Some(step);
            When::Action(step, (rng.f64() * 100.0).round() / 100.0)
        };
        let live: Vec<usize> = (0..baskets.len())
            .filter(|b| !removed.contains(b))
            .collect();
        let change = match rng.usize(0..10) {
            0..=3 => {
                let kind = {
                    let kinds = objects::kinds();
                    kinds[rng.usize(..kinds.len())]
                };
                let into = if rng.f64() < 0.25 {
                    Some(live[rng.usize(..live.len())])
                } else {
                    None
                };
                // Into a basket the hand can take it out of again.
                let at = if let Some(b) = into.filter(|&b| hand_can_pick(&baskets[b], kind)) {
                    At::In(b)
                } else {
                    At::Table(table_spot(rng, kind, &baskets, &occupied)?)
                };
                if let At::Table(p) = at {
                    occupied.push((p[0], p[1], kind.footprint_radius()));
                }
                present.push(Some(kind));
                all_kinds.push(kind);
                Change::Add(Obj {
                    kind,
                    at,
                    yaw_deg: yaw(rng),
                })
            }
            4..=5 => {
                let idx: Vec<usize> = (0..objects.len())
                    .filter(|&i| present[i].is_some())
                    .collect();
                if idx.is_empty() {
                    continue;
                }
                let i = idx[rng.usize(..idx.len())];
                if rng.bool() {
                    present[i] = None;
                    Change::RemoveIndex(i)
                } else {
                    let kind = present[i]?;
                    // The validator takes the first present one of the kind.
                    let first = present
                        .iter()
                        .position(|p| p.is_some_and(|k| k.label == kind.label))?;
                    present[first] = None;
                    Change::RemoveKind(kind)
                }
            }
            6 if live.len() >= 2 && changes.len() + 2 <= n_dist => {
                let b = live[rng.usize(..live.len())];
                removed.push(b);
                changes.push((when.clone(), Change::RemoveBasket(b)));
                // The operator says where things go now (right after, or
                // later in the same action).
                let after = match when {
                    When::Time(t) => When::Time(t + (rng.f64() * 5.0 * 10.0).round() / 10.0),
                    When::Action(s, p) => {
                        When::Action(s, (p + (1.0 - p) * rng.f64() * 0.5).min(1.0))
                    }
                };
                let assign = draw_new_goal(rng, &baskets, &removed, &goals)?;
                goals.push(assign.clone());
                changes.push((after, Change::Goal(assign)));
                continue;
            }
            _ => {
                let assign = draw_new_goal(rng, &baskets, &removed, &goals)?;
                goals.push(assign.clone());
                Change::Goal(assign)
            }
        };
        changes.push((when, change));
    }
    // Time and action triggers interleave as the episode runs, so a goal
    // change drawn before a basket's removal may fire after it: no goal
    // change names a removed basket (the episode could only end waiting for
    // a goal that never comes).
    let names_removed = changes
        .iter()
        .any(|(_, c)| matches!(c, Change::Goal(g) if g.iter().any(|(_, b)| removed.contains(b))));
    if names_removed {
        return None;
    }
    // Every goal the episode may end on must fit its baskets with every
    // object that may be present.
    for g in &goals {
        if !fits(g, &baskets, &all_kinds) {
            return None;
        }
    }
    // Nor an add into a basket that is removed at all: drawn while the
    // basket was live, it may still fire after the removal (G12-0008: an
    // add at action 7 into a basket a time trigger took away at 9.7 s).
    // The simulator would set it on the table where the basket stood, but
    // the file would not say what it means.
    let adds_into_removed = changes
        .iter()
        .any(|(_, c)| matches!(c, Change::Add(Obj { at: At::In(b), .. }) if removed.contains(b)));
    if adds_into_removed {
        return None;
    }
    Some(write(
        name, seed, index, &baskets, &objects, &goal, &changes,
    ))
}

fn draw_baskets(rng: &mut fastrand::Rng) -> Option<Vec<Basket>> {
    let n = if rng.f64() < 0.3 { 3 } else { 2 };
    let mut out: Vec<Basket> = Vec::new();
    for &(id, color) in BASKETS.iter().take(n) {
        let size = [
            round3(0.20 + rng.f64() * 0.10),
            round3(0.18 + rng.f64() * 0.08),
            round3(0.08 + rng.f64() * (MAX_BASKET_HEIGHT - 0.08)),
        ];
        let spot = (0..200).find_map(|_| {
            let x = round3(
                table::X_RANGE.0
                    + size[0] / 2.0
                    + rng.f64() * (table::X_RANGE.1 - table::X_RANGE.0 - size[0]),
            );
            let y = round3(
                table::Y_RANGE.0
                    + size[1] / 2.0
                    + rng.f64() * (table::Y_RANGE.1 - table::Y_RANGE.0 - size[1]),
            );
            let apart = out.iter().all(|o| {
                (x - o.center[0]).abs() >= (size[0] + o.size[0]) / 2.0 + GAP
                    || (y - o.center[1]).abs() >= (size[1] + o.size[1]) / 2.0 + GAP
            });
            (apart && table::holds_rect(x, y, [size[0], size[1]]) && reachable(x, y, size[2]))
                .then_some([x, y])
        })?;
        out.push(Basket {
            id,
            color,
            center: spot,
            size,
        });
    }
    Some(out)
}

/// A free spot on the table for `kind`, away from baskets and `occupied`
/// footprints: uniform, along an edge or corner, against a basket wall, or
/// next to another object.
fn table_spot(
    rng: &mut fastrand::Rng,
    kind: &ObjectKind,
    baskets: &[Basket],
    occupied: &[(f64, f64, f64)],
) -> Option<[f64; 2]> {
    let r = kind.footprint_radius();
    let (x0, x1) = (table::X_RANGE.0 + r, table::X_RANGE.1 - r);
    let (y0, y1) = (table::Y_RANGE.0 + r, table::Y_RANGE.1 - r);
    for _ in 0..300 {
        let (x, y) = match rng.usize(0..4) {
            0 => (x0 + rng.f64() * (x1 - x0), y0 + rng.f64() * (y1 - y0)),
            1 => {
                // Hugging an edge (or a corner: both coordinates at edges).
                let edge = |rng: &mut fastrand::Rng, lo: f64, hi: f64| {
                    let d = rng.f64() * 0.02;
                    if rng.bool() { lo + d } else { hi - d }
                };
                match rng.usize(0..3) {
                    0 => (edge(rng, x0, x1), y0 + rng.f64() * (y1 - y0)),
                    1 => (x0 + rng.f64() * (x1 - x0), edge(rng, y0, y1)),
                    _ => (edge(rng, x0, x1), edge(rng, y0, y1)),
                }
            }
            2 if !baskets.is_empty() => {
                // Against a wall of a basket.
                let b = &baskets[rng.usize(..baskets.len())];
                let d = r + GAP * 0.5 + rng.f64() * 0.02;
                let (hx, hy) = (b.size[0] / 2.0, b.size[1] / 2.0);
                match rng.usize(0..4) {
                    0 => (
                        b.center[0] - hx - d,
                        b.center[1] + (rng.f64() - 0.5) * 2.0 * hy,
                    ),
                    1 => (
                        b.center[0] + hx + d,
                        b.center[1] + (rng.f64() - 0.5) * 2.0 * hy,
                    ),
                    2 => (
                        b.center[0] + (rng.f64() - 0.5) * 2.0 * hx,
                        b.center[1] - hy - d,
                    ),
                    _ => (
                        b.center[0] + (rng.f64() - 0.5) * 2.0 * hx,
                        b.center[1] + hy + d,
                    ),
                }
            }
            _ if !occupied.is_empty() => {
                // Next to another object (a few millimetres to 3 cm apart).
                let &(ox, oy, or) = &occupied[rng.usize(..occupied.len())];
                let a = rng.f64() * std::f64::consts::TAU;
                let d = or + r + 0.005 + rng.f64() * 0.025;
                (ox + d * a.cos(), oy + d * a.sin())
            }
            _ => (x0 + rng.f64() * (x1 - x0), y0 + rng.f64() * (y1 - y0)),
        };
        let (x, y) = (round3(x), round3(y));
        let on_table = table::holds_circle(x, y, r);
        let clear_of_baskets = baskets.iter().all(|b| {
            (x - b.center[0]).abs() >= b.size[0] / 2.0 + r + 0.004
                || (y - b.center[1]).abs() >= b.size[1] / 2.0 + r + 0.004
        });
        let clear_of_objects = occupied
            .iter()
            .all(|&(ox, oy, or)| (x - ox).hypot(y - oy) >= r + or + 0.003);
        if on_table && clear_of_baskets && clear_of_objects && reachable(x, y, kind.size()[2]) {
            return Some([x, y]);
        }
    }
    None
}

/// The validator's reach rule (`proact_model::reach`), at the highest
/// carrying height any scenario of the generator can need, and at the
/// height of the thing itself.
fn reachable(x: f64, y: f64, height: f64) -> bool {
    let floor = objects::container("basket").map_or(0.0, |k| k.wall);
    let highest = objects::kinds()
        .iter()
        .map(|k| k.size()[2] + floor)
        .fold(MAX_BASKET_HEIGHT, f64::max);
    let longest = objects::kinds()
        .into_iter()
        .map(reach::hang)
        .fold(0.0, f64::max);
    let carry = reach::carry_height(highest, longest);
    // Beyond the reach at carrying height (0.74 m) nothing needs asking.
    x.hypot(y) <= 0.75
        && [carry, height / 2.0, height + longest]
            .iter()
            .all(|&z| reach::reachable(x, y, z))
}

/// A goal unlike every goal of the scenario so far: a goal change fires in
/// an order the draw does not know (by time or by action), so a repeat of
/// any earlier goal could arrive as the goal already in force — a message,
/// not a change, that nothing should report. `None` if the draws keep
/// repeating (the scenario is drawn again).
fn draw_new_goal(
    rng: &mut fastrand::Rng,
    baskets: &[Basket],
    removed: &[usize],
    goals: &[Assign],
) -> Option<Assign> {
    (0..16)
        .map(|_| draw_goal(rng, baskets, removed))
        .find(|g| !goals.contains(g))
}

fn draw_goal(rng: &mut fastrand::Rng, baskets: &[Basket], removed: &[usize]) -> Assign {
    let live: Vec<usize> = (0..baskets.len())
        .filter(|b| !removed.contains(b))
        .collect();
    let pick = |rng: &mut fastrand::Rng| live[rng.usize(..live.len())];
    match rng.usize(0..10) {
        0..=1 => vec![("*".into(), pick(rng))],
        2..=6 => {
            let a = pick(rng);
            let b = if live.len() > 1 {
                *live.iter().find(|&&b| b != a).unwrap_or(&a)
            } else {
                a
            };
            // The categories split between two baskets.
            objects::categories()
                .iter()
                .enumerate()
                .map(|(i, c)| ((*c).to_owned(), if i % 2 == 0 { a } else { b }))
                .collect()
        }
        _ => {
            let mut v: Assign = objects::categories()
                .iter()
                .map(|c| ((*c).to_owned(), pick(rng)))
                .collect();
            let kind = {
                let kinds = objects::kinds();
                kinds[rng.usize(..kinds.len())]
            };
            v.push((kind.label.into(), pick(rng)));
            v
        }
    }
}

fn target(assign: &Assign, kind: &ObjectKind) -> Option<usize> {
    assign
        .iter()
        .find(|(k, _)| k == kind.label)
        .or_else(|| assign.iter().find(|(k, _)| k == kind.category))
        .or_else(|| assign.iter().find(|(k, _)| k == "*"))
        .map(|(_, b)| *b)
}

/// Whether every basket can take what `assign` sends it, if every object
/// that ever appears were present.
fn fits(assign: &Assign, baskets: &[Basket], kinds: &[&'static ObjectKind]) -> bool {
    let mut load = vec![0.0; baskets.len()];
    for k in kinds {
        match target(assign, k) {
            Some(b) if hand_can_pick(&baskets[b], k) => load[b] += footprint(k),
            _ => return false,
        }
    }
    load.iter()
        .zip(baskets)
        .all(|(l, b)| *l <= basket_floor(b) * FILL)
}

/// Whether `kind` at `yaw_deg` fits the next floor slot of `b` (the
/// simulator's order: a 2 × 2 grid, then the centre) inside the walls and
/// clear of what the earlier slots hold.
fn slot_fits(b: &Basket, inside: &[(&ObjectKind, f64)], kind: &ObjectKind, yaw_deg: f64) -> bool {
    let n = inside.len();
    if n >= FLOOR_SLOTS {
        return false;
    }
    let (dx, dy) = (b.size[0] / 4.0, b.size[1] / 4.0);
    let slot = |i: usize| [(-dx, -dy), (dx, dy), (-dx, dy), (dx, -dy)][i];
    // Half extents of the rotated footprint's bounding box.
    let half = |k: &ObjectKind, yaw_deg: f64| {
        let (s, c) = yaw_deg.to_radians().sin_cos();
        let z = k.size();
        (
            c.abs() * z[0] / 2.0 + s.abs() * z[1] / 2.0,
            s.abs() * z[0] / 2.0 + c.abs() * z[1] / 2.0,
        )
    };
    let wall = objects::container("basket").map_or(0.008, |k| k.wall);
    let (hx, hy) = half(kind, yaw_deg);
    let (sx, sy) = slot(n);
    let inner = (
        b.size[0] / 2.0 - wall - 0.005,
        b.size[1] / 2.0 - wall - 0.005,
    );
    if sx.abs() + hx > inner.0 || sy.abs() + hy > inner.1 {
        return false;
    }
    inside.iter().enumerate().all(|(i, (k, y))| {
        let (ox, oy) = slot(i);
        let (ohx, ohy) = half(k, *y);
        (sx - ox).abs() >= hx + ohx + 0.005 || (sy - oy).abs() >= hy + ohy + 0.005
    })
}

/// Whether the robot's hand can take `kind` out of basket `b` again: some
/// grasp of [`grasp::fits_in_container`] (finger yaws, tilted approaches,
/// grasp heights) with the object at the basket's centre — its roomiest
/// spot — turned by one of four headings. Where none fits, no real hand
/// picks it there, and a goal that may send it there (or a layout that
/// starts it there) is not drawn.
fn hand_can_pick(b: &Basket, kind: &ObjectKind) -> bool {
    let wall = objects::container("basket").map_or(0.008, |k| k.wall);
    let z = wall + kind.size()[2] / 2.0;
    (0..4).any(|k| {
        let heading = f64::from(k) * std::f64::consts::FRAC_PI_4;
        let pose = Isometry3::from_parts(
            Translation3::new(b.center[0], b.center[1], z),
            UnitQuaternion::from_euler_angles(0.0, 0.0, heading),
        );
        grasp::fits_in_container(arm::robot(), kind, &pose, b.center, b.size, wall)
    })
}

fn footprint(kind: &ObjectKind) -> f64 {
    let s = kind.size();
    s[0] * s[1]
}

fn basket_floor(b: &Basket) -> f64 {
    let wall = objects::container("basket").map_or(0.008, |k| k.wall);
    (b.size[0] - 2.0 * wall) * (b.size[1] - 2.0 * wall)
}

/// What the Franka hand can hold across: the object's narrow side.
fn fits_gripper(kind: &ObjectKind) -> bool {
    kind.size()[1] < 2.0 * arm::finger_max() - 0.005
}

fn table_circles(objects: &[Obj]) -> Vec<(f64, f64, f64)> {
    objects
        .iter()
        .filter_map(|o| match o.at {
            At::Table([x, y]) => Some((x, y, o.kind.footprint_radius())),
            _ => None,
        })
        .collect()
}

fn yaw(rng: &mut fastrand::Rng) -> f64 {
    (rng.f64() * 360.0 - 180.0).round()
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

// ---- the file ----

fn write(
    name: &str,
    seed: u64,
    index: u32,
    baskets: &[Basket],
    objects: &[Obj],
    goal: &Assign,
    changes: &[(When, Change)],
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Generated by `proact scenarios --generate N --seed {seed}` (scenario {index}).\n\
         # Replay: proact eval --scenarios {name}.toml"
    );
    let _ = writeln!(s, "name = \"{name}\"");
    let plural =
        |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
    let _ = writeln!(
        s,
        "description = \"{}, {}, {} (generated)\"",
        plural(objects.len(), "object", "objects"),
        plural(baskets.len(), "basket", "baskets"),
        plural(changes.len(), "disturbance", "disturbances")
    );
    // A site's own kinds: the files they come from (read where this
    // file is replayed).
    let libraries: Vec<String> = objects::library_files()
        .iter()
        .map(|p| format!("{:?}", p.display().to_string()))
        .collect();
    if !libraries.is_empty() {
        let _ = writeln!(s, "libraries = [{}]", libraries.join(", "));
    }
    let _ = writeln!(s, "goal = {}", goal_toml(goal, baskets));
    for b in baskets {
        let _ = writeln!(
            s,
            "\n[[container]]\nid = \"{}\"\nkind = \"basket\"\ncolor = [{}, {}, {}]\ncenter = [{}, {}]\nsize = [{}, {}, {}]",
            b.id,
            b.color[0],
            b.color[1],
            b.color[2],
            b.center[0],
            b.center[1],
            b.size[0],
            b.size[1],
            b.size[2]
        );
    }
    for o in objects {
        let _ = writeln!(
            s,
            "\n[[object]]\nkind = \"{}\"\nat = {}\nyaw_deg = {}",
            o.kind.label,
            at_toml(&o.at, baskets),
            o.yaw_deg
        );
    }
    for (when, change) in changes {
        let when = match when {
            When::Time(t) => format!("{{ time_s = {t:.1} }}"),
            When::Action(k, p) => format!("{{ action = {k}, progress = {p:.2} }}"),
        };
        let change = match change {
            Change::Add(o) => format!(
                "add = {{ kind = \"{}\", at = {}, yaw_deg = {} }}",
                o.kind.label,
                at_toml(&o.at, baskets),
                o.yaw_deg
            ),
            Change::RemoveIndex(i) => format!("remove = {{ object = {} }}", i + 1),
            Change::RemoveKind(k) => format!("remove = {{ kind = \"{}\" }}", k.label),
            Change::RemoveBasket(b) => format!("remove = {{ container = \"{}\" }}", baskets[*b].id),
            Change::Goal(g) => format!("goal = {}", goal_toml(g, baskets)),
        };
        let _ = writeln!(s, "\n[[disturbance]]\nwhen = {when}\n{change}");
    }
    s
}

fn at_toml(at: &At, baskets: &[Basket]) -> String {
    match at {
        At::Table([x, y]) => format!("[{x}, {y}]"),
        At::In(b) => format!("\"{}\"", baskets[*b].id),
        At::Gripper => "\"gripper\"".into(),
    }
}

fn goal_toml(assign: &Assign, baskets: &[Basket]) -> String {
    let text: Vec<String> = assign
        .iter()
        .map(|(k, b)| {
            let what = match k.as_str() {
                "*" => "everything".to_owned(),
                c if objects::categories().contains(&c) => format!("the {c} items"),
                l => format!("every {l}"),
            };
            format!("{what} into the {}", baskets[*b].id)
        })
        .collect();
    let map: Vec<String> = assign
        .iter()
        .map(|(k, b)| format!("\"{k}\" = \"{}\"", baskets[*b].id))
        .collect();
    format!(
        "{{ text = \"Put {}.\", assign = {{ {} }} }}",
        text.join(", "),
        map.join(", ")
    )
}

#[cfg(test)]
mod tests;
