//! An object as the release planner sees it — its footprint on the floor,
//! its box, its grasps — and whether something standing beside it leaves
//! it a way down: by the pick planner's own test of the hand at the grasp
//! in 3-D (the described hand), or by the finger boxes (the fingers alone).

use nalgebra::{Vector2, Vector3};

use crate::collision::{Hand, PLATE_THICKNESS, Scene, extent_along, half_extents};
use crate::motion::planner::{Planner, half_height};

/// Half the finger box's width along the TCP's x axis (its 2 cm), metres.
const FINGER_HALF_WIDTH: f64 = 0.01;

/// A rectangle on the floor: centre, unit axis of its first side, half
/// extents along that axis and the one square to it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Rect {
    pub(super) c: Vector2<f64>,
    pub(super) u: Vector2<f64>,
    pub(super) half: [f64; 2],
    /// Half its diagonal: the circle about `c` that covers it.
    pub(super) r: f64,
}

impl Rect {
    pub(super) fn new(c: Vector2<f64>, yaw: f64, half: [f64; 2]) -> Self {
        let (sin, cos) = yaw.sin_cos();
        Self::along(c, Vector2::new(cos, sin), half)
    }

    /// With its first side along the unit vector `u`.
    pub(super) fn along(c: Vector2<f64>, u: Vector2<f64>, half: [f64; 2]) -> Self {
        Self {
            c,
            u,
            half,
            r: (half[0] * half[0] + half[1] * half[1]).sqrt(),
        }
    }

    pub(super) fn grown(self, by: f64) -> Self {
        Self {
            half: [self.half[0] + by, self.half[1] + by],
            // Still covering it (the diagonal grows by at most √2 `by`).
            r: self.r + std::f64::consts::SQRT_2 * by,
            ..self
        }
    }

    pub(super) fn axes(&self) -> [Vector2<f64>; 2] {
        [self.u, Vector2::new(-self.u.y, self.u.x)]
    }

    /// Half its extent along the unit vector `d`.
    pub(super) fn reach(&self, d: &Vector2<f64>) -> f64 {
        let [a, b] = self.axes();
        self.half[0] * a.dot(d).abs() + self.half[1] * b.dot(d).abs()
    }

    /// How far the point `p` is from it (0 inside).
    pub(super) fn distance_to(&self, p: &Vector2<f64>) -> f64 {
        let [a, b] = self.axes();
        let d = p - self.c;
        let da = (d.dot(&a).abs() - self.half[0]).max(0.0);
        let db = (d.dot(&b).abs() - self.half[1]).max(0.0);
        da.hypot(db)
    }

    /// Whether the two overlap (separating axis test, after a test of
    /// bounding circles: many pairs a release spot weighs are apart). On
    /// its own axes a rectangle reaches its half extents; the other's reach
    /// along them needs only the cosine and sine between the two (their
    /// axes' four dot products are ±those two).
    pub(super) fn overlaps(&self, other: &Rect) -> bool {
        let d = other.c - self.c;
        if d.norm_squared() >= (self.r + other.r).powi(2) {
            return false;
        }
        let (a, b) = (self.u, Vector2::new(-self.u.y, self.u.x));
        let (c, s) = (a.dot(&other.u).abs(), b.dot(&other.u).abs());
        let (h, k) = (self.half, other.half);
        let ob = Vector2::new(-other.u.y, other.u.x);
        d.dot(&a).abs() < h[0] + k[0] * c + k[1] * s
            && d.dot(&b).abs() < h[1] + k[0] * s + k[1] * c
            && d.dot(&other.u).abs() < k[0] + h[0] * c + h[1] * s
            && d.dot(&ob).abs() < k[1] + h[0] * s + h[1] * c
    }
}

/// An object as the release planner sees it: its footprint, its height
/// range, and the finger yaws a pick of it may use.
#[derive(Debug, Clone)]
pub(super) struct Item {
    pub(super) foot: Rect,
    /// Its top, metres above the table.
    pub(super) top: f64,
    /// The lowest the fingertips go when picking it.
    pub(super) grasp_z: f64,
    /// The finger yaws of its grasps: each as a unit vector across the
    /// fingers' side and the opening of the fingers there (shared by its
    /// copies moved about the floor).
    pub(super) yaws: std::rc::Rc<[(Vector2<f64>, f64)]>,
    /// The radius of the wrist (the link-7 capsule around the hand's axis,
    /// [`crate::collision::LINK_RADII`]) at the container's rim when the
    /// fingers are down at the grasp; 0 when it stays above the rim.
    pub(super) wrist: f64,
    /// Room kept around the fingers and the wrist, metres.
    pub(super) gap: f64,
    /// Its box in 3-D: pose (its centre over the footprint's) and half
    /// extents, and its half height (the grasp heights are below its top).
    pub(super) at: nalgebra::Isometry3<f64>,
    pub(super) half: [f64; 3],
    pub(super) h: f64,
    /// Its box as a scene of its own, built when first asked: what the
    /// hand at another object's grasp touches of it.
    pub(super) alone: std::cell::OnceCell<Scene>,
    /// Its label, and its hull as the hand grasping it sees it (built when
    /// first asked): the body keeps clear of it, a tilted approach too.
    pub(super) label: std::rc::Rc<str>,
    pub(super) held: std::cell::OnceCell<Scene>,
}

/// A grasp of an object as the release planner sees it: the finger box
/// (the 2-D model's), and where the hand is checked in 3-D, the TCP frame
/// and opening of a way down to it that the hand's body and fingers found
/// clear ([`Item::clear_grasps`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct Grasp {
    pub(super) fingers: Rect,
    pub(super) way: Option<(nalgebra::Isometry3<f64>, f64)>,
}

impl Grasp {
    /// Whether `by` standing where it is is in the way of this grasp of
    /// `of`: of the hand at the grasp in 3-D where it was checked so,
    /// otherwise of the finger box where `by` stands as high as the
    /// fingers go.
    pub(super) fn blocked_by(&self, of: &Item, by: &Item) -> bool {
        match self.way {
            Some((tcp, opening)) => by.hand_hits(&tcp, opening),
            None => self.blocked_2d(of, by),
        }
    }

    /// [`Grasp::blocked_by`] by the finger box alone.
    pub(super) fn blocked_2d(&self, of: &Item, by: &Item) -> bool {
        of.reaches_down_to(by.top) && self.fingers.overlaps(&by.foot)
    }
}

impl Item {
    pub(super) fn new(
        label: &str,
        c: Vector3<f64>,
        rot: &nalgebra::UnitQuaternion<f64>,
        rim: f64,
        gap: f64,
    ) -> Self {
        let half = half_extents(label);
        let (_, _, yaw) = rot.euler_angles();
        let u = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        let v = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
        let foot = Rect::new(
            Vector2::new(c.x, c.y),
            yaw,
            [
                extent_along(rot, half, &u) / 2.0,
                extent_along(rot, half, &v) / 2.0,
            ],
        );
        let top = c.z + extent_along(rot, half, &Vector3::z()) / 2.0;
        let h = half_height(label);
        let grasp_z = (c.z + h - 0.03).max(c.z);
        let open = 2.0 * proact_model::arm::finger_max();
        let yaws = Planner::grasp_yaws(rot, label, 0.0)
            .into_iter()
            .map(|y| {
                let (sin, cos) = y.sin_cos();
                (Vector2::new(cos, sin), open)
            })
            .collect();
        // The capsule's lower end is a half ball around the flange.
        let r = crate::collision::LINK_RADII[4];
        let above = grasp_z
            + proact_model::arm::tcp_from_flange()
                .translation
                .vector
                .norm()
            - rim;
        let wrist = if above <= 0.0 {
            r
        } else {
            (r * r - above * above).max(0.0).sqrt()
        };
        Self {
            foot,
            top,
            grasp_z,
            yaws,
            wrist,
            gap,
            at: nalgebra::Isometry3::from_parts(c.into(), *rot),
            half,
            h,
            alone: std::cell::OnceCell::new(),
            label: label.into(),
            held: std::cell::OnceCell::new(),
        }
    }

    pub(super) fn moved_to(&self, c: Vector2<f64>) -> Self {
        let mut at = self.at;
        at.translation.x = c.x;
        at.translation.y = c.y;
        Self {
            foot: Rect { c, ..self.foot },
            at,
            alone: std::cell::OnceCell::new(),
            held: std::cell::OnceCell::new(),
            ..self.clone()
        }
    }

    /// Whether the hand at `tcp` with the fingers `opening` apart touches
    /// this object's box.
    pub(super) fn hand_hits(&self, tcp: &nalgebra::Isometry3<f64>, opening: f64) -> bool {
        self.alone
            .get_or_init(|| Scene::of_box(&self.at, self.half))
            .hand_hit(tcp, Hand::Open(opening))
            .is_some()
    }

    /// The finger box of a pick of it across the yaw whose unit vector is
    /// `u`, `opening` apart, with room to spare.
    pub(super) fn fingers(&self, u: Vector2<f64>, opening: f64) -> Rect {
        Rect::along(
            self.foot.c,
            u,
            [FINGER_HALF_WIDTH, opening / 2.0 + PLATE_THICKNESS],
        )
        .grown(self.gap)
    }

    /// Whether fingers coming down to it reach as low as `other` stands.
    pub(super) fn reaches_down_to(&self, other_top: f64) -> bool {
        other_top + self.gap > self.grasp_z
    }

    /// Whether the wrist, the hand down at the grasp, clears `walls`.
    pub(super) fn wrist_clears(&self, walls: &[Rect]) -> bool {
        self.wrist <= 0.0
            || walls
                .iter()
                .all(|w| w.distance_to(&self.foot.c) >= self.wrist + self.gap)
    }

    /// Its grasps that nothing is in the way of, none when the wrist would
    /// touch `walls`. With `scene` (the hand's body modelled): the ways
    /// down the pick planner takes — each finger yaw, the fingers opened
    /// just wider than the object, every approach tilt and grasp height
    /// ([`proact_model::grasp`]) — whose hand (body and fingers, at the
    /// grasp) touches nothing of `scene`, at most `keep` of them. Without:
    /// the finger boxes clear of `walls` (as high as `rim`) and of every
    /// rectangle of `others` (the objects about, each with its top) that
    /// stands as high as the fingers go.
    pub(super) fn clear_grasps(
        &self,
        walls: &[Rect],
        rim: f64,
        others: &[(Rect, f64)],
        scene: Option<&Scene>,
        keep: usize,
    ) -> Vec<Grasp> {
        if !self.wrist_clears(walls) {
            return Vec::new();
        }
        let Some(scene) = scene else {
            return self
                .yaws
                .iter()
                .map(|&(u, w)| Grasp {
                    fingers: self.fingers(u, w),
                    way: None,
                })
                .filter(|g| {
                    let apart =
                        |r: &Rect, top: f64| !self.reaches_down_to(top) || !g.fingers.overlaps(r);
                    walls.iter().all(|w| apart(w, rim))
                        && others.iter().all(|(r, top)| apart(r, *top))
                })
                .collect();
        };
        let c = self.at.translation.vector;
        let heights = proact_model::grasp::heights(c.z, self.h);
        let mut out = Vec::new();
        // On the centre line first, then, for a box, off it along the faces
        // the fingers close on (`pick::MAX_OFF_CENTRE`), as the pick
        // planner does.
        let boxy = proact_model::objects::object(&self.label).is_some_and(|k| k.boxy());
        for off_centre in [false, true] {
            if off_centre && !boxy {
                break;
            }
            for &tilt in &proact_model::grasp::TILTS {
                for &(u, w) in self.yaws.iter() {
                    let yaw = u.y.atan2(u.x);
                    let opening = Planner::preshape(&self.at, self.half, yaw).unwrap_or(w);
                    let shifts: &[f64] = if off_centre {
                        let along = Vector3::new(u.x, u.y, 0.0);
                        let s = (extent_along(&self.at.rotation, self.half, &along) / 2.0
                            - crate::motion::pick::PAD_INSIDE)
                            .min(crate::motion::pick::MAX_OFF_CENTRE);
                        if s < 0.005 { &[] } else { &[s, -s] }
                    } else {
                        &[0.0]
                    };
                    for &shift in shifts {
                        let p = Vector3::new(c.x + shift * u.x, c.y + shift * u.y, 0.0);
                        for &z in &heights {
                            let tcp = crate::motion::planner::Aim { yaw, tilt }
                                .frame(Vector3::new(p.x, p.y, z));
                            let hand = Hand::Open(opening);
                            let own = self
                                .held
                                .get_or_init(|| Scene::grasping(&self.label, &self.at));
                            if scene.hand_hit(&tcp, hand).is_none()
                                && own.hand_hit(&tcp, hand).is_none()
                            {
                                out.push(Grasp {
                                    fingers: self.fingers(u, w),
                                    way: Some((tcp, opening)),
                                });
                                if out.len() >= keep {
                                    return out;
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

/// Whether `by` standing where it is leaves none of `clear`, the grasps
/// of `of` (in 3-D where they were checked so, [`Grasp::blocked_by`]).
pub(super) fn blocks(by: &Item, of: &Item, clear: &[Grasp]) -> bool {
    clear.is_empty() || clear.iter().all(|g| g.blocked_by(of, by))
}

/// [`blocks`] by the finger boxes alone: for the many pairs of spots the
/// room left for what comes next is counted over.
pub(super) fn blocks_2d(by: &Item, of: &Item, clear: &[Grasp]) -> bool {
    clear.is_empty() || clear.iter().all(|g| g.blocked_2d(of, by))
}
