//! What depth says about where an object or a container should be: the
//! surface samples facing the camera projected into the depth image. Used
//! by the estimator to tell an object hidden from one gone
//! (`visibility`), a container taken away (`container_seen`), and a
//! pose the camera sees through from a plausible one (`seen_through`).

use nalgebra::{Isometry3, Point3};
use proact_model::camera::Camera;
use proact_protocol::Container;

use crate::perception::pose::Model;
use crate::perception::track::Seen;

/// Model points facing the camera used by the visibility test.
const VISIBILITY_POINTS: usize = 300;
/// The fewest surface samples in clear sight for a verdict (of up to
/// [`VISIBILITY_POINTS`], the half facing the camera).
const VISIBILITY_MIN_CLEAR: u32 = 12;

/// Wall samples per face side (columns × rows).
const WALL_SAMPLES: (usize, usize) = (8, 3);

/// The camera-frame depth of the base-frame point `w` and the depth image's
/// reading at its pixel (0: no reading), if it projects into the image.
fn depth_at(camera: &Camera, depth: &[f32], w: &Point3<f64>) -> Option<(f64, f64)> {
    let c = camera.to_camera(w);
    let (u, v) = camera.project(&c)?;
    if u < 0.0 || v < 0.0 || u >= f64::from(camera.width) || v >= f64::from(camera.height) {
        return None;
    }
    let d = depth.get(v as usize * camera.width as usize + u as usize)?;
    Some((c.z, f64::from(*d)))
}

/// For up to [`VISIBILITY_POINTS`] of `model`'s surface samples at `pose`
/// that face the camera at `eye`: their depth and the image's reading
/// there ([`depth_at`]).
fn facing_depths<'a>(
    model: &'a Model,
    pose: &'a Isometry3<f64>,
    camera: &'a Camera,
    eye: &'a Point3<f64>,
    depth: &'a [f32],
) -> impl Iterator<Item = (f64, f64)> + 'a {
    let stride = (model.points.len() / VISIBILITY_POINTS).max(1);
    model
        .points
        .iter()
        .zip(&model.normals)
        .step_by(stride)
        .filter_map(move |(p, n)| {
            let w = pose * p;
            ((pose.rotation * n).dot(&(eye - w)) > 0.0)
                .then(|| depth_at(camera, depth, &w))
                .flatten()
        })
}

/// What depth says about a container: `Undetected` (its walls are there),
/// `Absent` (the rays through its walls reach further: the table behind),
/// `Occluded` (something in front, or out of view).
pub(super) fn container_seen(
    c: &Container,
    camera: &Camera,
    eye: &Point3<f64>,
    depth: &[f32],
) -> Seen {
    let (lo, hi) = (c.min, c.max);
    // The four outer wall faces: (fixed axis, value, outward sign); only
    // those facing the camera are sampled.
    let faces = [
        (0, lo[0], -1.0),
        (0, hi[0], 1.0),
        (1, lo[1], -1.0),
        (1, hi[1], 1.0),
    ];
    let (mut front, mut same, mut behind) = (0u32, 0u32, 0u32);
    for (axis, at, sign) in faces {
        let other = 1 - axis;
        let towards_eye = if axis == 0 { eye.x - at } else { eye.y - at };
        if towards_eye * sign <= 0.0 {
            continue;
        }
        let (a, b) = (lo[other], hi[other]);
        for i in 0..WALL_SAMPLES.0 {
            let s = a + (b - a) * (0.1 + 0.8 * i as f64 / (WALL_SAMPLES.0 - 1) as f64);
            for j in 0..WALL_SAMPLES.1 {
                let z = lo[2] + (hi[2] - lo[2]) * (0.4 + 0.2 * j as f64);
                let mut w = [0.0; 3];
                w[axis] = at;
                w[other] = s;
                w[2] = z;
                let Some((z, d)) = depth_at(camera, depth, &Point3::new(w[0], w[1], w[2])) else {
                    continue;
                };
                if d <= 0.0 {
                    continue;
                }
                if d < z - 0.015 {
                    front += 1;
                } else if d <= z + 0.015 {
                    same += 1;
                } else {
                    behind += 1;
                }
            }
        }
    }
    let seen = same + behind;
    if seen < 6 || front > seen {
        Seen::Occluded
    } else if f64::from(behind) > 0.8 * f64::from(seen) {
        Seen::Absent
    } else {
        Seen::Undetected
    }
}

/// Whether the camera sees through much of where an object at `pose`
/// would be: its camera-facing surface shows depth [`SEE_THROUGH_M`] or
/// more beyond it at over [`SEE_THROUGH_SHARE`] of the points in clear
/// sight (nothing in front of them; at least [`VISIBILITY_MIN_CLEAR`]). A
/// fit of a partial view can put an object where nothing is (generated
/// G7-0381: an upright sugar box beside another, estimated lying on top
/// of it: the camera saw both tops 4 cm below the estimate's).
pub(super) fn seen_through(
    model: &Model,
    pose: &Isometry3<f64>,
    camera: &Camera,
    eye: &Point3<f64>,
    depth: &[f32],
) -> bool {
    let (mut through, mut total) = (0u32, 0u32);
    for (z, d) in facing_depths(model, pose, camera, eye, depth) {
        // Something in front (a wall, the arm) says nothing either way.
        if d <= 0.0 || d < z - 0.01 {
            continue;
        }
        total += 1;
        if d > z + SEE_THROUGH_M {
            through += 1;
        }
    }
    total >= VISIBILITY_MIN_CLEAR && f64::from(through) > SEE_THROUGH_SHARE * f64::from(total)
}

/// How far beyond a surface point the depth must show for the camera to
/// see through it, metres: a few times the depth noise and a good fit's
/// error at the object's outline.
const SEE_THROUGH_M: f64 = 0.02;
/// The share of the camera-facing points seen through that makes a pose
/// implausible: an outline a few millimetres off shows the background at
/// a few of them.
const SEE_THROUGH_SHARE: f64 = 0.3;

/// Whether an object at `pose` is hidden (`Occluded`), still there
/// (`Undetected`), or gone (`Absent`), from the depth where its
/// camera-facing surface should appear.
pub(super) fn visibility(
    model: &Model,
    pose: &Isometry3<f64>,
    camera: &Camera,
    eye: &Point3<f64>,
    depth: &[f32],
) -> Seen {
    let (mut front, mut same, mut behind) = (0u32, 0u32, 0u32);
    for (z, d) in facing_depths(model, pose, camera, eye, depth) {
        if d > 0.0 && d < z - 0.01 {
            front += 1;
        } else if d > 0.0 && (d - z).abs() <= 0.01 {
            same += 1;
        } else {
            behind += 1;
        }
    }
    // Judged on the surface points with a clear line of sight only: an
    // object whose camera-facing side stands behind a basket wall (or the
    // arm) shows its top, and the top alone says whether it is still there.
    let total = front + same + behind;
    let clear = same + behind;
    if total == 0 || clear < VISIBILITY_MIN_CLEAR.max(total / 4) {
        // Out of view, or too little of it in sight: nothing says it left.
        return Seen::Occluded;
    }
    if f64::from(same) > 0.4 * f64::from(clear) {
        Seen::Undetected
    } else {
        Seen::Absent
    }
}

#[cfg(all(test, feature = "sim"))]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use proact_sim::render::{Frame, Renderer};
    use proact_sim::scenario::Scenario;
    use proact_sim::world::World;

    use super::*;

    #[test]
    fn a_box_put_where_the_camera_sees_the_floor_or_a_lower_top_is_seen_through() {
        // Generated G7-0381's fit: an upright sugar box (top 18.3 cm up)
        // beside another, estimated lying on top of the neighbour (its
        // camera-facing side 22.7 cm up). The camera sees both tops below
        // that surface; the true pose is not seen through.
        let text = "name = \"t\"\ngoal = { text = \"t\" }\n[[container]]\nid = \"b\"\nkind = \"basket\"\n\
                    center = [0.656, 0.34]\nsize = [0.254, 0.258, 0.111]\n\
                    [[object]]\nkind = \"sugar_box\"\nat = \"b\"\n[[object]]\nkind = \"sugar_box\"\nat = \"b\"\n";
        let s = Scenario::parse(text, std::path::Path::new("t.toml")).expect("valid");
        let mut w = World::new(&s, 30.0);
        let floor = proact_model::objects::CONTAINERS[0].wall;
        let h = w.objects[0].kind.size()[2] / 2.0;
        for (o, (x, y, yaw)) in w
            .objects
            .iter_mut()
            .zip([(0.5933, 0.4151, -27.0_f64), (0.6561, 0.3724, 58.0)])
        {
            o.pose = Isometry3::from_parts(
                Translation3::new(x, y, floor + h),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw.to_radians()),
            );
        }
        let camera = Camera::default_tabletop();
        let mut f = Frame::new(camera.width, camera.height);
        Renderer::new(camera, 0.0, 0).render(&w, &mut f);
        let eye = Point3::from(camera.base_from_camera.translation.vector);
        let model = Model::of(w.objects[0].kind);
        for o in &w.objects {
            assert!(
                !seen_through(&model, &o.pose, &camera, &eye, &f.depth),
                "{:?}",
                o.pose
            );
        }
        // Lying on its side across the tops, where G7-0381's fit had it.
        let lying = Isometry3::from_parts(
            Translation3::new(0.631, 0.39, 0.204),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(-0.34, -0.34, 0.61, 0.63)),
        );
        assert!(seen_through(&model, &lying, &camera, &eye, &f.depth));
        // Half a box length aside on the floor, where a neighbour or the
        // floor shows beyond it.
        let aside = Isometry3::from_parts(
            Translation3::new(0.70, 0.30, floor + h),
            w.objects[1].pose.rotation,
        );
        assert!(seen_through(&model, &aside, &camera, &eye, &f.depth));
    }

    #[test]
    fn what_a_wall_hides_does_not_vouch_for_a_fit() {
        // Generated G7-0971: a cube 6 cm behind a basket (as the camera sees
        // it), its front face hidden by the wall, fitted 1.8 cm towards the
        // robot. Counting the hidden face's points as "not seen through"
        // passed that fit; the arm later hid the cube's top, what stayed in
        // sight of the predicted surface showed the table beyond, and the
        // cube was reported removed. Only points in clear sight count.
        let text = "name = \"t\"\ngoal = { text = \"t\" }\n[[container]]\nid = \"b\"\nkind = \"basket\"\n\
                    center = [0.512, -0.162]\nsize = [0.262, 0.245, 0.105]\n\
                    [[object]]\nkind = \"cube\"\nat = [0.317, -0.115]\nyaw_deg = -99\n";
        let s = Scenario::parse(text, std::path::Path::new("t.toml")).expect("valid");
        let w = World::new(&s, 30.0);
        let camera = Camera::default_tabletop();
        let mut f = Frame::new(camera.width, camera.height);
        Renderer::new(camera, 0.0, 0).render(&w, &mut f);
        let eye = Point3::from(camera.base_from_camera.translation.vector);
        let model = Model::of(w.objects[0].kind);
        let truth = w.objects[0].pose;
        assert!(!seen_through(&model, &truth, &camera, &eye, &f.depth));
        let off = Isometry3::from_parts(
            Translation3::new(0.299, -0.113, truth.translation.z),
            truth.rotation,
        );
        assert!(seen_through(&model, &off, &camera, &eye, &f.depth));
    }
}
