//! Where to release an object in a container, and how a held object hangs
//! below the hand.
//!
//! Spots are candidates on a grid over the floor, where the object's
//! footprint (the rectangle its box covers) clears the walls and the
//! objects inside. A spot is only as good as the picks it leaves
//! possible: every object in the container, the new one included, must
//! keep a way down to it. With the hand's body modelled (the described
//! hand, the default) that is the pick planner's own test of the hand at
//! the grasp in 3-D — the description's body and fingers at every finger
//! yaw, approach tilt, grasp height and (for a box) off-centre shift the
//! planner tries, against the walls, the objects inside and anything
//! beside the container — and something let go beside an object spoils it
//! when it stands in the way of every one of its clear ways. With the
//! fingers alone it is the 2-D finger box of a later pick (the box
//! [`crate::collision`] checks) clear of the neighbours and the walls. A
//! small container must also keep room for the next object (it fills from
//! a corner rather than from its centre), counted with the finger boxes
//! over the many pairs of spots. The arm reaching down (its links, IK, the
//! line down) is the planner's to check on the spots ranked best
//! (`Planner::spoiled_picks`).

use nalgebra::{Vector2, Vector3};
use proact_protocol::{Container, EnvState};

use super::planner::half_height;
use crate::collision::{HandModel, Scene, WALL, extent_along, half_extents};
use item::{Grasp, Item, Rect, blocks, blocks_2d};
use reach::Reach;
use view::HIDDEN_STEP;

pub(crate) use away::release_spots_away;

/// What a release is asked for: the state, the container, the held
/// object's label and the model of the hand whose later picks the spot
/// must leave possible.
#[derive(Clone, Copy)]
pub(crate) struct Ask<'a> {
    pub state: &'a EnvState,
    pub target: &'a Container,
    pub label: &'a str,
    pub hand: HandModel,
}

impl<'a> Ask<'a> {
    /// With the default model of the hand (the description's).
    #[cfg(test)]
    pub fn new(state: &'a EnvState, target: &'a Container, label: &'a str) -> Self {
        Self {
            state,
            target,
            label,
            hand: HandModel::default(),
        }
    }
}

/// Candidate spots per side of the floor's grid.
const GRID: usize = 9;
/// Room kept between an object's footprint and any other's or a wall,
/// metres: more than a clean pose estimate's error.
const GAP: f64 = 0.005;
/// Room kept around the finger box of a later pick, metres.
const FINGER_GAP: f64 = 0.004;
/// How much of the best spot's room for the next object a spot may give
/// up for more room around itself.
const CAPACITY_SLACK: f64 = 0.25;

/// A container's floor as the release planner sees it: the walls (the
/// rectangles beyond their inner faces, as high as the rim) and the objects
/// inside.
struct Floor {
    ilo: Vector2<f64>,
    ihi: Vector2<f64>,
    rim: f64,
    floor: f64,
    walls: [Rect; 4],
    inside: Vec<Item>,
    /// The objects inside, each with how high it stands.
    standing: Vec<(Rect, f64)>,
    /// Room kept between footprints ([`GAP`] scaled), and around the
    /// fingers ([`FINGER_GAP`] scaled), metres.
    gap: f64,
    finger_gap: f64,
    /// With the hand's body modelled, the scenes its grasps are checked
    /// against in 3-D.
    scenes: Option<Scenes>,
}

/// The scenes [`Item::clear_grasps`] checks the hand against: everything
/// but the held object (for where it is let go); the table and the
/// containers alone (where it comes to rest on the others); and for each
/// object inside, everything but it and the held one (for picking it).
struct Scenes {
    all: Scene,
    fixtures: Scene,
    without: Vec<Scene>,
}

/// A spot for an object and its grasps there that clear the walls and the
/// objects inside.
struct Spot {
    item: Item,
    clear: Vec<Grasp>,
}

impl Floor {
    /// The floor of `target`, its margins [`GAP`] and [`FINGER_GAP`] times
    /// `scale`, its objects' grasps as `hand` models the hand: with the
    /// description's body and fingers checked at each grasp in 3-D against
    /// everything about ([`Scenes`]; the container's walls, the objects
    /// inside and beside it, a neighbouring container), or by the finger
    /// boxes alone.
    fn new(state: &EnvState, target: &Container, scale: f64, hand: HandModel) -> Self {
        let (gap, finger_gap) = (GAP * scale, FINGER_GAP * scale);
        let (lo, hi) = (target.min, target.max);
        let rim = hi[2];
        let in_target: Vec<&proact_protocol::Object> = state
            .objects
            .iter()
            .filter(|o| o.location.container() == Some(&target.id))
            .collect();
        let inside: Vec<Item> = in_target
            .iter()
            .map(|o| {
                let at = crate::collision::box_pose(&o.label, &o.pose);
                Item::new(
                    &o.label,
                    at.translation.vector,
                    &at.rotation,
                    rim,
                    finger_gap,
                )
            })
            .collect();
        let scenes = (hand == HandModel::Described).then(|| {
            let every: Vec<_> = state.objects.iter().map(|o| o.id).collect();
            Scenes {
                all: Scene::from_state(state, &[]),
                fixtures: Scene::from_state(state, &every),
                without: in_target
                    .iter()
                    .map(|o| Scene::from_state(state, &[o.id]))
                    .collect(),
            }
        });
        let (ilo, ihi) = (
            Vector2::new(lo[0] + WALL, lo[1] + WALL),
            Vector2::new(hi[0] - WALL, hi[1] - WALL),
        );
        let mid = (ilo + ihi) / 2.0;
        let size = ihi - ilo;
        let walls = [
            (
                Vector2::new(ilo.x - 0.05, mid.y),
                [0.05, size.y / 2.0 + 0.1],
            ),
            (
                Vector2::new(ihi.x + 0.05, mid.y),
                [0.05, size.y / 2.0 + 0.1],
            ),
            (
                Vector2::new(mid.x, ilo.y - 0.05),
                [size.x / 2.0 + 0.1, 0.05],
            ),
            (
                Vector2::new(mid.x, ihi.y + 0.05),
                [size.x / 2.0 + 0.1, 0.05],
            ),
        ]
        .map(|(c, half)| Rect::new(c, 0.0, half));
        let standing = inside.iter().map(|o| (o.foot, o.top)).collect();
        Self {
            ilo,
            ihi,
            rim,
            floor: lo[2] + WALL,
            walls,
            inside,
            standing,
            gap,
            finger_gap,
            scenes,
        }
    }

    fn mid(&self) -> Vector2<f64> {
        (self.ilo + self.ihi) / 2.0
    }

    /// An object of `label` turned by `rot`, standing on the floor at its
    /// middle.
    fn item(&self, label: &str, rot: &nalgebra::UnitQuaternion<f64>) -> Item {
        let m = self.mid();
        let z = self.floor + extent_along(rot, half_extents(label), &Vector3::z()) / 2.0;
        Item::new(
            label,
            Vector3::new(m.x, m.y, z),
            rot,
            self.rim,
            self.finger_gap,
        )
    }

    /// The grid of spots for `item` whose footprint, with room to spare,
    /// keeps off the walls: none where it is wider than the floor (a
    /// banana across a narrow basket), the middle line where it fits only
    /// without the room to spare.
    fn grid(&self, item: &Item) -> Vec<Item> {
        let spare = 2.0 * self.gap + 1e-9;
        let axis = |from: f64, to: f64, mid: f64| -> Vec<f64> {
            if to < from - spare {
                return Vec::new();
            }
            if to <= from {
                return vec![mid];
            }
            (0..GRID)
                .map(|i| from + (to - from) * i as f64 / (GRID - 1) as f64)
                .collect()
        };
        let mid = self.mid();
        let rx = item.foot.reach(&Vector2::x()) + self.gap;
        let ry = item.foot.reach(&Vector2::y()) + self.gap;
        let xs = axis(self.ilo.x + rx, self.ihi.x - rx, mid.x);
        let ys = axis(self.ilo.y + ry, self.ihi.y - ry, mid.y);
        xs.iter()
            .flat_map(|&x| ys.iter().map(move |&y| Vector2::new(x, y)))
            .map(|c| item.moved_to(c))
            .collect()
    }

    /// The spots of [`Floor::grid`] clear of the objects inside, each
    /// with its grasps there: checked in 3-D where the hand's body is
    /// modelled and `in_3d` asks for it (the object let go; not the
    /// objects that may come next, weighed by their finger boxes).
    fn spots(&self, item: &Item, in_3d: bool) -> Vec<Spot> {
        let scene = self.scenes.as_ref().filter(|_| in_3d).map(|s| &s.all);
        self.grid(item)
            .into_iter()
            .filter(|s| {
                let grown = s.foot.grown(self.gap);
                self.inside.iter().all(|o| !grown.overlaps(&o.foot))
            })
            .map(|item| Spot {
                clear: item.clear_grasps(&self.walls, self.rim, &self.standing, scene, 1),
                item,
            })
            .collect()
    }

    /// The grasps of `item` (standing on the others, or the floor) clear
    /// of the walls alone.
    fn wall_grasps(&self, item: &Item) -> Vec<Grasp> {
        let scene = self.scenes.as_ref().map(|s| &s.fixtures);
        item.clear_grasps(&self.walls, self.rim, &[], scene, 1)
    }

    /// How far `c` is from the objects inside (their footprints' outer
    /// circles), to the half millimetre: equals go to the centre.
    fn room(&self, c: &Vector2<f64>) -> f64 {
        let r = self
            .inside
            .iter()
            .map(|o| (c - o.foot.c).norm() - o.foot.half[0].hypot(o.foot.half[1]))
            .fold(f64::INFINITY, f64::min);
        (r * 2e3).round() / 2e3
    }

    /// The grasps of each object inside that clear the walls and the
    /// others: all of them (in 3-D, every way the check finds clear), for
    /// whether something let go beside it blocks them all.
    fn inside_clear(&self) -> Vec<Vec<Grasp>> {
        (0..self.inside.len())
            .map(|i| {
                let others: Vec<(Rect, f64)> = self
                    .standing
                    .iter()
                    .enumerate()
                    .filter(|&(k, _)| k != i)
                    .map(|(_, r)| *r)
                    .collect();
                let scene = self.scenes.as_ref().map(|s| &s.without[i]);
                self.inside[i].clear_grasps(&self.walls, self.rim, &others, scene, usize::MAX)
            })
            .collect()
    }
}

/// Where in `target` to release an object of `label` (the one in the
/// gripper, turned as it is now): of a grid of spots over the floor where
/// its footprint fits between the walls and the objects already inside,
///
/// 1. those that leave the most objects pickable — each of them, the new
///    one included, keeps a way down whose hand clears the others and the
///    walls (in 3-D with the hand's body modelled, by the finger boxes
///    without; the wrist clear of the walls);
/// 2. of those, with the work cell's camera at `eye`, the ones where the
///    camera sees the object's own top over the walls
///    ([`Floor::out_of_sight`]);
/// 3. of those, the ones that keep at least three quarters of the best
///    spot's room for what may come next: how many spots each kind of
///    object outside the container (and this one's) could still be put in
///    and picked from;
/// 4. of those, the ones that hide the fewest objects about from the
///    camera, then the least surface ([`Floor::view_lost`]);
/// 5. of those, the one farthest from the objects already inside, nearest
///    the centre among equals.
///
/// Spots the hand cannot reach at `carry` (the transit height) are
/// left out before the ranking: a basket near the edge of the arm's reach
/// fills from its near side. When the object fits nowhere clear of the
/// others, the spot that leaves the most objects pickable, farthest from
/// them among equals. The object is tried as it hangs, then turned
/// ([`release_turns`], [`Release::turn`]): a turn is taken only where it
/// leaves more objects pickable.
///
/// Never empty: the choice first, then the next spots of its ranking (the
/// same turn, at most [`ALTERNATIVES`]), for where the first turns out to
/// spoil a pick the 2-D model does not see (a link of the arm against a
/// tall neighbour, checked by the planner: [`Planner::spoiled_picks`]) or
/// its motion fails.
pub(crate) fn release_spots(ask: &Ask, carry: f64, eye: Option<&Vector3<f64>>) -> Vec<Release> {
    let &Ask {
        state,
        target,
        label,
        ..
    } = ask;
    let (lo, hi) = (target.min, target.max);
    let centre = Vector3::new((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, 0.0);
    // With the margins, then (a crowded container) without them: the
    // planner's own checks keep none. At each, the object as it hangs
    // now, then turned a quarter (a banana that lies along the free side
    // of a basket only across the hand's way now), an eighth either way,
    // and to lie square with the container's sides: a turn only where it
    // leaves more objects pickable.
    let mut best: Option<(Choice, f64)> = None;
    let turns = release_turns(state, label);
    let reach = Reach::new(target, carry);
    'scales: for scale in [1.0, 0.0] {
        for &turn in &turns {
            let Some(c) = choose(ask, &reach, eye, scale, turn) else {
                continue;
            };
            // A full container's spot (not clear) never ends the search:
            // without the margins a clear one may fit.
            let all = c.clear && c.pickable == c.total;
            if best.as_ref().is_none_or(|(b, _)| {
                c.pickable > b.pickable || (c.pickable == b.pickable && c.clear && !b.clear)
            }) {
                best = Some((c, turn));
            }
            if all {
                break 'scales;
            }
        }
    }
    let Some((best, turn)) = best else {
        tracing::debug!(
            "release {label} in {}: no reachable spot; at its centre",
            target.id
        );
        return vec![Release {
            at: centre,
            turn: 0.0,
            clear: false,
        }];
    };
    tracing::debug!(
        "release {label} in {}: {}{}",
        target.id,
        best.why,
        if turn == 0.0 {
            String::new()
        } else {
            format!(", the hand turned {:.0}°", turn.to_degrees())
        }
    );
    let clear = best.clear;
    std::iter::once(best.at)
        .chain(best.next.iter().copied())
        .map(|at| Release {
            at: Vector3::new(at.x, at.y, 0.0),
            turn,
            clear,
        })
        .collect()
}

/// Release spots at the turns other than `except` (one of
/// [`release_turns`]): for each, its best spot and the next of its ranking
/// ([`TURNED_ALTERNATIVES`] at most), the turns that leave the most objects
/// pickable first (the order [`release_turns`] gives among equals). For
/// where every spot of [`release_spots`]'s own turn spoils a pick the 2-D
/// model does not see: the hand's body against the walls, which leaves a
/// long object in a basket only as wide as that body pickable lying along
/// it, with the body across the other way.
pub(crate) fn release_spots_turned(
    ask: &Ask,
    carry: f64,
    eye: Option<&Vector3<f64>>,
    except: f64,
) -> Vec<Release> {
    let reach = Reach::new(ask.target, carry);
    let mut found: Vec<(usize, bool, f64, Choice)> = Vec::new();
    for turn in release_turns(ask.state, ask.label) {
        if (turn - except).abs() < 1e-9 {
            continue;
        }
        let choice = [1.0, 0.0]
            .into_iter()
            .find_map(|scale| choose(ask, &reach, eye, scale, turn));
        if let Some(c) = choice {
            found.push((c.pickable, c.clear, turn, c));
        }
    }
    // Stable: among equals, the order of the turns.
    found.sort_by(|a, b| b.0.cmp(&a.0).then(b.1.cmp(&a.1)));
    found
        .into_iter()
        .flat_map(|(_, clear, turn, c)| {
            std::iter::once(c.at)
                .chain(c.next.into_iter().take(TURNED_ALTERNATIVES))
                .map(move |at| Release {
                    at: Vector3::new(at.x, at.y, 0.0),
                    turn,
                    clear,
                })
        })
        .collect()
}

/// Spots [`release_spots_turned`] offers after each turn's best one.
const TURNED_ALTERNATIVES: usize = 2;

/// The turns of the hand [`release_spots`] tries for the held object of
/// `label`, radians from how it hangs now: none; a quarter; an eighth
/// either way (a banana longer than a square basket is wide, across its
/// diagonal); and the two that lay its footprint square with the
/// container's sides (a banana held at −70° goes into the strip beside two
/// balls along a basket's long side only lying along it: G7-0554). Each is
/// taken modulo a half turn (the footprint is the same), duplicates
/// dropped. A square footprint (a cube, a ball) is the same turned.
fn release_turns(state: &EnvState, label: &str) -> Vec<f64> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let [hx, hy, _] = half_extents(label);
    if (hx - hy).abs() < 0.005 {
        return vec![0.0];
    }
    let half_wrap = |a: f64| a - PI * (a / PI).round();
    let yaw = state
        .gripper
        .holding
        .and_then(|id| state.object(id))
        .map_or(0.0, |o| {
            crate::collision::box_pose(&o.label, &o.pose)
                .rotation
                .euler_angles()
                .2
        });
    let mut turns: Vec<f64> = Vec::with_capacity(5);
    for t in [0.0, FRAC_PI_2, FRAC_PI_4, -FRAC_PI_4, -yaw, FRAC_PI_2 - yaw] {
        let t = half_wrap(t);
        if !turns
            .iter()
            .any(|u| half_wrap(u - t).abs() < 1f64.to_radians())
        {
            turns.push(t);
        }
    }
    turns
}

/// Where to let go of a held object: the spot its centre lands on, and
/// the turn of the hand about the vertical from its yaw now (one of
/// [`release_turns`]), radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Release {
    pub at: Vector3<f64>,
    pub turn: f64,
    /// Whether the spot is clear of the objects inside (the object rests
    /// on the floor there), not one where it will rest on them.
    pub clear: bool,
}

/// A release spot and what it leaves: how many of the objects inside, the
/// new one included, stay pickable, and why it was chosen.
struct Choice {
    at: Vector2<f64>,
    pickable: usize,
    total: usize,
    why: String,
    /// The next reachable spots in the same order, best first (at most
    /// [`ALTERNATIVES`]).
    next: Vec<Vector2<f64>>,
    /// Whether the spots are clear of the objects inside.
    clear: bool,
}

/// Spots [`release_spots`] offers after the best one.
const ALTERNATIVES: usize = 6;

/// How far apart the spots [`release_spots`] offers are, metres: the
/// floor's grid repeats a spot for each way of picking there, and spots a
/// centimetre apart in a crowded container spoil the same picks (generated
/// G7-0692: a sugar box's six alternatives within 5 cm of each other all
/// left the tennis ball beside it in the wrist's way; 3 cm apart, one does
/// not).
pub(crate) const ALTERNATIVES_APART: f64 = 0.03;

/// Up to [`ALTERNATIVES`] of `ranked`, in order, each at least
/// [`ALTERNATIVES_APART`] from `first` and from those taken before it.
fn apart(first: Vector2<f64>, ranked: impl Iterator<Item = Vector2<f64>>) -> Vec<Vector2<f64>> {
    let mut taken = vec![first];
    for at in ranked {
        if taken.len() > ALTERNATIVES {
            break;
        }
        if taken.iter().all(|t| (t - at).norm() >= ALTERNATIVES_APART) {
            taken.push(at);
        }
    }
    taken.split_off(1)
}

/// [`release_spots`]'s choice with the margins times `scale`; `None` when
/// no spot is reachable.
fn choose(
    ask: &Ask,
    reach: &Reach,
    eye: Option<&Vector3<f64>>,
    scale: f64,
    turn: f64,
) -> Option<Choice> {
    let &Ask {
        state,
        target,
        label,
        hand,
    } = ask;
    let turned =
        |o: &proact_protocol::Object| crate::collision::box_pose(&o.label, &o.pose).rotation;
    let held = state.gripper.holding.and_then(|id| state.object(id));
    let rot = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn)
        * held.map_or_else(nalgebra::UnitQuaternion::identity, turned);
    let floor = Floor::new(state, target, scale, hand);
    let new = floor.item(label, &rot);
    let mid = floor.mid();
    let total = floor.inside.len() + 1;
    let reachable = |c: &Vector2<f64>| reach.at(c);
    let spots = floor.spots(&new, true);
    if spots.is_empty() {
        // Full: it will rest on the others. Where it leaves the most of
        // them pickable (generated G7-0547: a goal change sent a baseball
        // into a basket full of food that was to leave it; let go as far
        // from the others as it got, it stood against the apple's only
        // grasps and every pick of the apple was refused), then as far
        // from them as it gets.
        let inside_clear = floor.inside_clear();
        let mut far: Vec<(usize, f64, f64, Vector2<f64>)> = floor
            .grid(&new)
            .iter()
            .map(|s| {
                // Itself, by its grasps clear of the walls (it rests
                // against the others: generated G11-0050, an apple let go
                // against a basket's wall, where no finger yaw cleared it).
                let own = !floor.wall_grasps(s).is_empty();
                let pickable = usize::from(own)
                    + floor
                        .inside
                        .iter()
                        .zip(&inside_clear)
                        .filter(|(o, clear)| !s.foot.overlaps(&o.foot) && !blocks(s, o, clear))
                        .count();
                (
                    pickable,
                    floor.room(&s.foot.c),
                    (s.foot.c - mid).norm(),
                    s.foot.c,
                )
            })
            .collect();
        far.sort_by(|a, b| {
            b.0.cmp(&a.0)
                .then(b.1.total_cmp(&a.1))
                .then(a.2.total_cmp(&b.2))
        });
        let mut ranked = far.iter().filter(|s| reachable(&s.3));
        let &(pickable, _, _, at) = ranked.next()?;
        let next = apart(at, ranked.map(|s| s.3));
        return Some(Choice {
            at,
            pickable,
            total,
            next,
            clear: false,
            why: format!(
                "no spot clear of the {} objects inside (margins × {scale}); at ({:.3}, {:.3}), \
                 {pickable} of {total} objects left pickable",
                floor.inside.len(),
                at.x,
                at.y
            ),
        });
    }
    // Ranked among the spots the hand reaches only (generated G1-0041: a
    // basket at the edge of the reach, its roomiest spots out of it; the
    // mustard bottle went to the first reachable spot of a ranking made
    // without them, its view of the camera never weighed, and hid the
    // baseball added behind it).
    let spots: Vec<Spot> = spots
        .into_iter()
        .filter(|s| reachable(&s.item.foot.c))
        .collect();
    if spots.is_empty() {
        return None;
    }
    // What may come next: an object of each kind outside the container,
    // turned as it is now, and one more like this.
    let mut kinds: Vec<(&str, nalgebra::UnitQuaternion<f64>)> = vec![(label, rot)];
    for o in &state.objects {
        if o.location.container() != Some(&target.id)
            && Some(o.id) != state.gripper.holding
            && !kinds.iter().any(|(l, _)| *l == o.label)
        {
            kinds.push((&o.label, turned(o)));
        }
    }
    // Room counts only where the hand reaches (generated G7-0282: a banana
    // laid across a basket at the side of the reach left "room for 1 more"
    // beyond the hand; the tennis ball that came next had no reachable spot
    // and was dropped onto the banana, which could not be picked again).
    let probes: Vec<Spot> = kinds
        .iter()
        .flat_map(|(l, r)| floor.spots(&floor.item(l, r), false))
        .filter(|p| !p.clear.is_empty() && reachable(&p.item.foot.c))
        .collect();
    let inside_clear = floor.inside_clear();
    struct Scored {
        pickable: usize,
        capacity: usize,
        /// The objects about and the surface it hides from the camera,
        /// the latter in [`HIDDEN_STEP`]s.
        hides: (usize, i64),
        /// Whether the camera sees its top ([`Floor::out_of_sight`]).
        seen: bool,
        room: f64,
        off: f64,
        at: Vector2<f64>,
    }
    let mut scored: Vec<Scored> = spots
        .iter()
        .map(|s| {
            let at = s.item.foot.c;
            let pickable = usize::from(!s.clear.is_empty())
                + floor
                    .inside
                    .iter()
                    .zip(&inside_clear)
                    .filter(|(o, clear)| !clear.is_empty() && !blocks(&s.item, o, clear))
                    .count();
            // A spot with no clear grasp blocks itself for every probe.
            let capacity = if s.clear.is_empty() {
                0
            } else {
                // Weighed by the finger boxes of all its grasps.
                let fingers =
                    s.item
                        .clear_grasps(&floor.walls, floor.rim, &floor.standing, None, usize::MAX);
                probes
                    .iter()
                    .filter(|p| {
                        (p.item.foot.c - at).norm() > 1e-9
                            && !p.item.foot.grown(floor.gap).overlaps(&s.item.foot)
                            && !blocks_2d(&s.item, &p.item, &p.clear)
                            && !blocks_2d(&p.item, &s.item, &fingers)
                    })
                    .count()
            };
            Scored {
                pickable,
                capacity,
                hides: (0, 0),
                seen: true,
                room: floor.room(&at),
                off: (at - mid).norm(),
                at,
            }
        })
        .collect();
    let most_pickable = scored.iter().map(|s| s.pickable).max().unwrap_or(0);
    let most_room = scored
        .iter()
        .filter(|s| s.pickable == most_pickable)
        .map(|s| s.capacity)
        .max()
        .unwrap_or(0);
    let enough = (most_room as f64 * (1.0 - CAPACITY_SLACK)).ceil() as usize;
    // Where the camera sees the object's own top (it is watched for a
    // removal), before the room left; asked of the spots that leave the
    // most pickable only (the others rank below them anyway).
    if let Some(e) = eye {
        for (s, spot) in scored.iter_mut().zip(&spots) {
            s.seen = s.pickable != most_pickable || !floor.out_of_sight(&spot.item, e, target);
        }
    }
    let rank = |s: &Scored| (s.pickable == most_pickable, s.seen, s.capacity >= enough);
    let first = scored.iter().map(rank).max();
    // What the camera loses, weighed among the spots of the first rank
    // alone (it costs a grid of lines of sight each).
    if let Some(e) = eye {
        let tops = view::tops(state);
        for (s, spot) in scored.iter_mut().zip(&spots) {
            if Some(rank(s)) == first {
                let (objects, area) = floor.view_lost(&spot.item, e, target, &tops);
                s.hides = (objects, (area / HIDDEN_STEP).round() as i64);
            }
        }
    }
    scored.sort_by(|a, b| {
        rank(b)
            .cmp(&rank(a))
            .then(a.hides.cmp(&b.hides))
            .then(b.room.total_cmp(&a.room))
            .then(a.off.total_cmp(&b.off))
    });
    let mut ranked = scored.iter();
    let best = ranked.next()?;
    let next = apart(best.at, ranked.map(|s| s.at));
    let why = format!(
        "at ({:.3}, {:.3}): footprint {:.3} x {:.3} m turned {:.0}°, {} of {total} objects \
         left pickable, room for {} more (best {most_room}), {:.3} m from the nearest, \
         {} objects and {:.0} cm² hidden from the camera{} (margins × {scale})",
        best.at.x,
        best.at.y,
        2.0 * new.foot.half[0],
        2.0 * new.foot.half[1],
        new.foot.u.y.atan2(new.foot.u.x).to_degrees(),
        best.pickable,
        best.capacity,
        best.room,
        best.hides.0,
        best.hides.1 as f64 * HIDDEN_STEP * 1e4,
        if best.seen {
            ""
        } else {
            ", its own top out of its sight"
        },
    );
    Some(Choice {
        at: best.at,
        pickable: best.pickable,
        total,
        why,
        next,
        clear: true,
    })
}

/// How far below the TCP a held object of `label` reaches, when grasped by
/// [`Planner::pick`](super::Planner::pick) (fingertips 3 cm below its top).
pub fn hang_of(label: &str) -> f64 {
    let h = half_height(label);
    (2.0 * h - 0.03).max(h)
}

mod away;
mod item;
mod reach;
mod view;

#[cfg(all(test, feature = "sim"))]
mod tests;
