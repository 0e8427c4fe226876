//! Model-based 6-DoF pose estimation — FoundationPose's role in the paper,
//! done geometrically: the mask's depth pixels are back-projected into the
//! robot base frame, an initial pose is taken from their centroid and
//! principal axis, and point-to-point ICP refines it against points sampled
//! from the object's CAD mesh.
//!
//! ICP: for each observed point p, the nearest model sample m under the
//! current pose (a k-d tree query in the model frame), then the pose update.
//! The first iterations minimise point-to-point distances Σ‖R m + t − p‖²
//! in closed form (Kabsch/Umeyama: the SVD of the cross-covariance), which
//! pulls hard from far away; then point-to-plane distances Σ((q − m)·n)²
//! against the model's surface normals (Chen & Medioni; linearised as in
//! Low 2004, a 6 × 6 solve), which converges in a few iterations along
//! directions point-to-point ICP only creeps along (a curved tube rolling
//! about its axis, a box sliding along a face). Matching each *observed*
//! point to the model makes a partial view (the camera sees one side) pull
//! only on the surface it shows.
//!
//! Tracking starts from the previous pose; a new object tries a few yaw
//! hypotheses about its principal axis on a subsample and refines the best.
//! The models it fits are in `model.rs`.

mod model;

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};
use proact_model::camera::Camera;

use crate::perception::mask::Mask;

pub use model::{MODEL_POINTS, MODEL_SPACING, Model, library};

/// ICP's knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpParams {
    pub max_iterations: u32,
    /// Pairs farther apart than this are ignored in the first iteration;
    /// the distance then shrinks towards `3 × rmse` but not below `min_reject`.
    pub reject: f64,
    pub min_reject: f64,
    /// Stop when an iteration moves the pose by less than this (metres,
    /// and radians scaled by 0.1 m).
    pub converged: f64,
    /// Point-to-point iterations before switching to point-to-plane.
    pub point_to_point: u32,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            reject: 0.03,
            min_reject: 0.006,
            converged: 1e-5,
            point_to_point: 3,
        }
    }
}

/// What ICP found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// Object frame → base frame.
    pub pose: Isometry3<f64>,
    /// Root-mean-square distance of the accepted pairs (metres).
    pub rmse: f64,
    /// Share of observed points with a model point within `min_reject`.
    pub inliers: f64,
    pub iterations: u32,
}

impl Fit {
    /// Lower is better: residual, penalised for unexplained points.
    pub fn score(&self) -> f64 {
        self.rmse + 0.01 * (1.0 - self.inliers)
    }
}

/// Refines `init` so that the model's surface fits `observed` (base frame).
pub fn icp(
    model: &Model,
    observed: &[Point3<f64>],
    init: Isometry3<f64>,
    params: IcpParams,
) -> Fit {
    let mut pose = init;
    let mut reject = params.reject;
    let mut rmse = f64::INFINITY;
    let mut iterations = 0;
    if observed.len() < 3 || model.points.is_empty() {
        return Fit {
            pose,
            rmse,
            inliers: 0.0,
            iterations,
        };
    }
    for it in 0..params.max_iterations {
        iterations = it + 1;
        let inv = pose.inverse();
        let r2 = reject * reject;
        let plane = it >= params.point_to_point;
        let mut n = 0.0;
        let mut sq = 0.0;
        // Point-to-point sums.
        let mut sm = Vector3::zeros();
        let mut sp = Vector3::zeros();
        let mut h = Matrix3::zeros();
        // Point-to-plane normal equations, in the model frame.
        let mut ata = Matrix6::zeros();
        let mut atb = Vector6::zeros();
        // The inverse pose as a plain matrix and vector: cheaper per point.
        let rm = inv.rotation.to_rotation_matrix().into_inner();
        let tv = inv.translation.vector;
        // Upper triangle of AᵀA, row-major.
        let mut upper = [0.0f64; 21];
        for p in observed {
            let q = Point3::from(rm * p.coords + tv);
            let Some((j, d2)) = model.near(&q, r2) else {
                continue;
            };
            let m = model.points[j].coords;
            n += 1.0;
            sq += d2;
            if plane {
                let nm = model.normals[j];
                let c = q.coords.cross(&nm);
                let a = [c.x, c.y, c.z, nm.x, nm.y, nm.z];
                let b = -(q.coords - m).dot(&nm);
                let mut k = 0;
                for r in 0..6 {
                    for col in r..6 {
                        upper[k] += a[r] * a[col];
                        k += 1;
                    }
                    atb[r] += a[r] * b;
                }
            } else {
                sm += m;
                sp += p.coords;
                h += m * p.coords.transpose();
            }
        }
        if n < 3.0 {
            break;
        }
        let next = if plane {
            let mut k = 0;
            for r in 0..6 {
                for col in r..6 {
                    ata[(r, col)] = upper[k];
                    ata[(col, r)] = upper[k];
                    k += 1;
                }
            }
            // Damping keeps unobservable directions (a sphere's rotation)
            // where they are.
            for i in 0..6 {
                ata[(i, i)] += 1e-9 * n;
            }
            let Some(x) = ata.cholesky().map(|c| c.solve(&atb)) else {
                break;
            };
            let d = Isometry3::from_parts(
                Translation3::new(x[3], x[4], x[5]),
                UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2])),
            );
            // The update moves the observations in the model frame: q' = d q.
            pose * d.inverse()
        } else {
            let (mc, pc) = (sm / n, sp / n);
            let cov = h / n - mc * pc.transpose();
            let svd = cov.svd(true, true);
            let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
                break;
            };
            let v = vt.transpose();
            let mut d = Matrix3::identity();
            if (v * u.transpose()).determinant() < 0.0 {
                d[(2, 2)] = -1.0;
            }
            let rot = Rotation3::from_matrix_unchecked(v * d * u.transpose());
            let t = pc - rot * mc;
            Isometry3::from_parts(
                Translation3::from(t),
                UnitQuaternion::from_rotation_matrix(&rot),
            )
        };
        let delta = pose.inverse() * next;
        pose = next;
        rmse = (sq / n).sqrt();
        reject = (3.0 * rmse).clamp(params.min_reject, reject);
        if plane
            && delta.translation.vector.norm() + 0.1 * delta.rotation.angle() < params.converged
        {
            break;
        }
    }
    // Final residual and inlier share under the final pose.
    let inv = pose.inverse();
    let r2 = params.min_reject * params.min_reject;
    let (mut n, mut sq) = (0usize, 0.0);
    for p in observed {
        if let Some((_, d2)) = model.near(&(inv * p), r2) {
            n += 1;
            sq += d2;
        }
    }
    Fit {
        pose,
        rmse: if n > 0 { (sq / n as f64).sqrt() } else { rmse },
        inliers: n as f64 / observed.len() as f64,
        iterations,
    }
}

/// The base-frame points a mask's depth pixels show, at most `max_points`
/// of them (an even stride through the mask). Pixels without depth are
/// skipped, and so are those more than 5 cm behind the mask's median
/// depth: the background a dilated mask edge picks up.
pub fn back_project(
    mask: &Mask,
    depth: &[f32],
    camera: &Camera,
    max_points: usize,
) -> Vec<Point3<f64>> {
    let w = mask.width;
    let mut zs: Vec<f32> = mask
        .pixels()
        .iter()
        .filter_map(|&p| depth.get(p as usize).copied())
        .filter(|&z| z > 0.0)
        .collect();
    if zs.is_empty() {
        return Vec::new();
    }
    let mid = zs.len() / 2;
    let median = *zs.select_nth_unstable_by(mid, f32::total_cmp).1;
    let stride = (mask.area() / max_points.max(1)).max(1);
    mask.pixels()
        .iter()
        .step_by(stride)
        .filter_map(|&p| {
            let z = *depth.get(p as usize)?;
            (z > 0.0 && z < median + 0.05).then(|| {
                camera.back_project(f64::from(p % w) + 0.5, f64::from(p / w) + 0.5, f64::from(z))
            })
        })
        .collect()
}

/// How much worse (in [`Fit::score`], about metres of residual) the fit
/// from the prior may be than the best one and still be chosen.
const PRIOR_SLACK: f64 = 0.001;

/// Points used while choosing among initial hypotheses.
const COARSE_POINTS: usize = 250;

/// The pose of a newly seen object from its points alone. Two guesses of
/// the centre — the centroid pushed away from the camera by the model's
/// smallest half extent, and the centroid below the highest point seen by
/// half the model's height (the top of an upright object is what a camera
/// above sees best) — each with the object upright at the yaw of the
/// points' principal horizontal axis plus k·45°; `prior` (e.g. the last
/// known pose) is one more hypothesis. Each is refined on a subsample; the
/// best is refined on all points.
pub fn estimate(
    model: &Model,
    observed: &[Point3<f64>],
    camera_eye: &Point3<f64>,
    prior: Option<Isometry3<f64>>,
    params: IcpParams,
) -> Option<Fit> {
    estimate_where(model, observed, camera_eye, prior, params, &|_| true, false)
}

/// [`estimate`] among the poses `plausible` accepts (e.g. resting on a
/// support): the best hypothesis whose fit it accepts wins over a better
/// fitting one it refuses — a partial view (a sliver past an occluder) fits
/// many poses — and the prior's fit wins unless another is better by
/// `PRIOR_SLACK`. When it accepts none, the best fit overall.
/// `past_occluders`: the view may be the far side of an object whose near
/// side something hides (a basket wall between it and the camera), so
/// centres towards the camera are tried too when nothing else is
/// plausible; not for an object between the fingers, where a pose that
/// merely touches the hand can fit far from the grasp (generated G7-0953).
pub fn estimate_where(
    model: &Model,
    observed: &[Point3<f64>],
    camera_eye: &Point3<f64>,
    prior: Option<Isometry3<f64>>,
    params: IcpParams,
    plausible: &dyn Fn(&Isometry3<f64>) -> bool,
    past_occluders: bool,
) -> Option<Fit> {
    if observed.len() < 10 {
        return None;
    }
    let n = observed.len() as f64;
    let c = observed.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let top = observed
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max);
    // Principal horizontal axis.
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in observed {
        let (dx, dy) = (p.x - c.x, p.y - c.y);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let away = (Point3::from(c) - camera_eye).normalize();
    let pushed = c + away * model.min_half_extent;
    let mut level = away;
    level.z = 0.0;
    let level = level.try_normalize(1e-9).unwrap_or_else(Vector3::zeros);
    let below_top = Vector3::new(
        c.x + level.x * model.min_half_extent,
        c.y + level.y * model.min_half_extent,
        top - model.half_height,
    );
    // At each centre, 8 yaws about the principal axis (one for a model
    // any turn fits).
    let yaw = |k: u32| {
        let turn = if model.rotation_free {
            0.0
        } else {
            theta + f64::from(k) * std::f64::consts::FRAC_PI_4
        };
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn)
    };
    let yaws = if model.rotation_free { 1 } else { 8 };
    let hypotheses_at = |centres: &[Vector3<f64>]| -> Vec<Isometry3<f64>> {
        centres
            .iter()
            .flat_map(|c| (0..yaws).map(move |k| Isometry3::from_parts((*c).into(), yaw(k))))
            .collect()
    };
    let mut hypotheses = hypotheses_at(&[pushed, below_top]);
    // The prior's hypothesis, by index: its fit is weighed apart below.
    let prior_at = prior.map(|p| {
        hypotheses.push(p);
        hypotheses.len() - 1
    });
    let stride = (observed.len() / COARSE_POINTS).max(1);
    let coarse: Vec<Point3<f64>> = observed.iter().step_by(stride).copied().collect();
    let coarse_params = IcpParams {
        max_iterations: 15,
        ..params
    };
    let mut fits: Vec<Fit> = hypotheses
        .into_iter()
        .map(|h| icp(model, &coarse, h, coarse_params))
        .collect();
    // Seen past an occluder between it and the camera (a basket's near
    // wall), the part in view is the far side of its top: the centre lies
    // towards the camera, not away. Tried only when nothing above is
    // plausible (generated G1-0009: a cube behind a 12 cm wall showed a
    // 2 cm strip of its top; every fit away from the camera was seen
    // through, the best of them stood 4 cm off, and the grasp closed on
    // nothing four times).
    if past_occluders && !fits.iter().any(|f| plausible(&f.pose)) {
        let near_top = Vector3::new(
            c.x - level.x * model.min_half_extent,
            c.y - level.y * model.min_half_extent,
            top - model.half_height,
        );
        let below_centroid = Vector3::new(c.x, c.y, top - model.half_height);
        fits.extend(
            hypotheses_at(&[near_top, below_centroid])
                .into_iter()
                .map(|h| icp(model, &coarse, h, coarse_params)),
        );
    }
    let best_of = |ok: &dyn Fn(&Fit) -> bool| {
        fits.iter()
            .filter(|f| ok(f))
            .min_by(|a, b| a.score().total_cmp(&b.score()))
            .copied()
    };
    // A partial view fits many poses about equally well: the prior (the
    // last estimate, or where a released object settles) moves only for a
    // clearly better fit.
    let from_prior = prior_at
        .and_then(|i| fits.get(i).copied())
        .filter(|f| plausible(&f.pose));
    let best = match (best_of(&|f| plausible(&f.pose)), from_prior) {
        (Some(b), Some(p)) if p.score() <= b.score() + PRIOR_SLACK => Some(p),
        (b, _) => b,
    };
    match best {
        Some(best) => {
            let fine = icp(model, observed, best.pose, params);
            // Refining on every point does not move a fit far; if it does
            // leave what is plausible, the coarse fit stands.
            Some(if plausible(&fine.pose) { fine } else { best })
        }
        None => best_of(&|_| true).map(|best| icp(model, observed, best.pose, params)),
    }
}

/// Position error (metres) and rotation error (radians, the smallest over
/// the model's symmetries; `None` for a rotation-free model).
pub fn pose_error(
    model: &Model,
    estimate: &Isometry3<f64>,
    truth: &Isometry3<f64>,
) -> (f64, Option<f64>) {
    let dp = (estimate.translation.vector - truth.translation.vector).norm();
    if model.rotation_free {
        return (dp, None);
    }
    let rot = model
        .symmetries
        .iter()
        .map(|s| (estimate.rotation * s).angle_to(&truth.rotation))
        .fold(f64::INFINITY, f64::min);
    (dp, Some(rot))
}

/// ADD-S (the symmetric average distance of PoseCNN): the mean distance
/// from each model point under `estimate` to the nearest model point under
/// `truth`. Meaningful for every object, symmetric or not.
pub fn add_s(model: &Model, estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> f64 {
    let inv = truth.inverse();
    let total: f64 = model
        .points
        .iter()
        .map(|p| {
            let q = inv * (estimate * p);
            model
                .nearest(&q, f64::INFINITY)
                .map_or(0.0, |(_, d2)| d2.sqrt())
        })
        .sum();
    total / model.points.len().max(1) as f64
}

#[cfg(all(test, feature = "sim"))]
mod tests {
    use proact_model::camera::Camera;
    use proact_model::objects;
    use proact_sim::render::{Frame, Instance, Renderer};
    use proact_sim::scenario::Scenario;
    use proact_sim::world::World;

    use super::*;

    /// One object on the table, rendered by the simulator's camera: the
    /// base-frame points its depth pixels show, and its true pose.
    fn rendered(label: &str, x: f64, y: f64, yaw_deg: f64) -> (Vec<Point3<f64>>, Isometry3<f64>) {
        let text = format!(
            "name = \"t\"\ngoal = {{ text = \"t\" }}\n[[container]]\nid = \"b\"\nkind = \"basket\"\ncenter = [0.45, 0.45]\n\
             [[object]]\nkind = \"{label}\"\nat = [{x}, {y}]\nyaw_deg = {yaw_deg}\n"
        );
        let s = Scenario::parse(&text, std::path::Path::new("t.toml")).expect("valid");
        let w = World::new(&s, 30.0);
        let cam = Camera::default_tabletop();
        let mut f = Frame::new(cam.width, cam.height);
        Renderer::new(cam, 0.0, 0).render(&w, &mut f);
        let uid = w.objects[0].uid;
        let px: Vec<u32> = (0..f.instance.len() as u32)
            .filter(|&i| Instance::decode(f.instance[i as usize]) == Instance::Object(uid))
            .collect();
        let mask = Mask::from_indices(f.width, f.height, px);
        (back_project(&mask, &f.depth, &cam, 2000), w.objects[0].pose)
    }

    fn eye() -> Point3<f64> {
        Point3::from(
            Camera::default_tabletop()
                .base_from_camera
                .translation
                .vector,
        )
    }

    #[test]
    fn symmetries_are_found_from_shape() {
        let cube = Model::of(objects::object("cube").expect("cube"));
        assert_eq!(cube.symmetries.len(), 24);
        let sugar = Model::of(objects::object("sugar_box").expect("box"));
        assert_eq!(
            sugar.symmetries.len(),
            4,
            "a box with three different sides"
        );
        let mug = Model::of(objects::object("mug").expect("mug"));
        assert!(mug.symmetries.len() <= 2, "the handle breaks most symmetry");
        assert!(Model::of(objects::object("apple").expect("apple")).rotation_free);
    }

    #[test]
    fn icp_recovers_a_perturbed_pose_from_a_rendered_view() {
        for label in ["mustard_bottle", "banana", "sugar_box", "mug"] {
            let model = Model::of(objects::object(label).expect("known"));
            let (seen, truth) = rendered(label, 0.5, 0.1, 40.0);
            assert!(seen.len() > 300, "{label}: {}", seen.len());
            let init = Isometry3::from_parts(
                Translation3::from(truth.translation.vector + Vector3::new(0.01, -0.01, 0.008)),
                truth.rotation * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.15),
            );
            let fit = icp(&model, &seen, init, IcpParams::default());
            let (dp, dr) = pose_error(&model, &fit.pose, &truth);
            assert!(dp < 0.003, "{label}: {dp} {fit:?}");
            assert!(
                dr.expect("has rotation") < 0.05,
                "{label}: {dr:?} {:?} {fit:?}",
                (truth.rotation.inverse() * fit.pose.rotation).axis_angle()
            );
            assert!(fit.inliers > 0.95, "{label}: {fit:?}");
        }
    }

    #[test]
    fn a_new_object_is_found_without_a_prior() {
        for (label, yaw) in [
            ("banana", -60.0),
            ("mustard_bottle", 10.0),
            ("cube", 33.0),
            ("baseball", 0.0),
            ("mug", 120.0),
        ] {
            let model = Model::of(objects::object(label).expect("known"));
            let (seen, truth) = rendered(label, 0.4, -0.2, yaw);
            let fit = estimate(&model, &seen, &eye(), None, IcpParams::default()).expect("fits");
            let (dp, dr) = pose_error(&model, &fit.pose, &truth);
            assert!(dp < 0.01, "{label}: {dp} {fit:?}");
            if let Some(dr) = dr {
                assert!(dr.to_degrees() < 10.0, "{label}: {}", dr.to_degrees());
            }
            assert!(add_s(&model, &fit.pose, &truth) < 0.005, "{label}");
        }
    }

    /// The top `cut` metres of a rendered sugar box, only the half of it
    /// nearer the robot's right (y below the centre): what shows past a
    /// bottle and the hand.
    fn sliver(x: f64, y: f64, cut: f64) -> (Vec<Point3<f64>>, Isometry3<f64>) {
        let (seen, truth) = rendered("sugar_box", x, y, 24.0);
        let top = seen.iter().map(|p| p.z).fold(f64::MIN, f64::max);
        let c = truth.translation.vector;
        let part = seen
            .into_iter()
            .filter(|p| p.z > top - cut && p.y < c.y)
            .collect();
        (part, truth)
    }

    #[test]
    fn a_partial_view_gets_a_pose_at_rest_where_one_fits() {
        let model = Model::of(objects::object("sugar_box").expect("known"));
        let (part, truth) = sliver(0.3, -0.5, 0.03);
        let on_table =
            |p: &Isometry3<f64>| (p.translation.z - model.reach_below(&p.rotation)).abs() < 0.02;
        let free = estimate(&model, &part, &eye(), None, IcpParams::default()).expect("fits");
        let fit = estimate_where(
            &model,
            &part,
            &eye(),
            None,
            IcpParams::default(),
            &on_table,
            false,
        )
        .expect("fits");
        // Unconstrained, the few points fit the box on its side in mid-air.
        assert!(!on_table(&free.pose), "{free:?}");
        assert!(on_table(&fit.pose), "{fit:?}");
        let (dp, _) = pose_error(&model, &fit.pose, &truth);
        assert!(dp < 0.025, "{dp}");
        // Nothing at rest fits: the best fit overall.
        let nowhere = estimate_where(
            &model,
            &part,
            &eye(),
            None,
            IcpParams::default(),
            &|_| false,
            true,
        );
        assert_eq!(nowhere.map(|f| f.pose), Some(free.pose));
    }

    #[test]
    fn on_a_partial_view_the_prior_stands_against_fits_no_better() {
        let model = Model::of(objects::object("sugar_box").expect("known"));
        for (x, y, cut) in [(0.3, -0.5, 0.03), (0.3, -0.5, 0.05)] {
            let (part, truth) = sliver(x, y, cut);
            let prior = Isometry3::from_parts(
                Translation3::from(truth.translation.vector + Vector3::new(0.004, -0.003, 0.0)),
                truth.rotation,
            );
            let fit =
                estimate(&model, &part, &eye(), Some(prior), IcpParams::default()).expect("fits");
            let (dp, dr) = pose_error(&model, &fit.pose, &truth);
            assert!(dp < 0.005, "{x} {y}: {dp}");
            assert!(
                dr.expect("a box turns").to_degrees() < 5.0,
                "{x} {y}: {dr:?}"
            );
            let (blind, _) = pose_error(
                &model,
                &estimate(&model, &part, &eye(), None, IcpParams::default())
                    .expect("fits")
                    .pose,
                &truth,
            );
            assert!(
                blind > 0.02,
                "{x} {y}: the view alone is ambiguous ({blind})"
            );
        }
    }

    #[test]
    fn too_few_points_give_no_estimate() {
        let model = Model::of(objects::object("cube").expect("cube"));
        let eye = Point3::origin();
        assert!(
            estimate(
                &model,
                &[Point3::new(0.5, 0.0, 0.0)],
                &eye,
                None,
                IcpParams::default()
            )
            .is_none()
        );
        let fit = icp(&model, &[], Isometry3::identity(), IcpParams::default());
        assert_eq!(fit.inliers, 0.0);
    }
}
