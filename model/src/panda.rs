//! The Franka Emika Panda's kinematics: the official modified
//! Denavit–Hartenberg parameters, joint limits, and forward kinematics of
//! every link frame, the flange and the gripper's tool centre point.
//!
//! Parameters from Franka's "Robot and interface specifications": for joint
//! i the frame is `RotX(α_{i−1}) · TransX(a_{i−1}) · RotZ(θ_i) · TransZ(d_i)`.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Number of arm joints.
pub const DOF: usize = 7;

/// A joint configuration, radians.
pub type Joints = [f64; DOF];

/// `(a_{i−1}, d_i, α_{i−1})` for joints 1–7, metres and radians.
pub const DH: [(f64, f64, f64); DOF] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -FRAC_PI_2),
    (0.0, 0.316, FRAC_PI_2),
    (0.0825, 0.0, FRAC_PI_2),
    (-0.0825, 0.384, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.088, 0.0, FRAC_PI_2),
];

/// Joint 7 to the flange: `d = 0.107` along z.
pub const FLANGE_D: f64 = 0.107;

/// Flange to the Franka Hand's tool centre point (between the fingertips):
/// 0.1034 m along z, rotated −45° about z.
pub const TCP_OFFSET: f64 = 0.1034;

/// Position limits, radians.
pub const Q_MIN: Joints = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
];
pub const Q_MAX: Joints = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// Velocity limits, rad/s.
pub const DQ_MAX: Joints = [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100];
/// Acceleration limits, rad/s².
pub const DDQ_MAX: Joints = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
/// Jerk limits, rad/s³.
pub const DDDQ_MAX: Joints = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0];

/// The "ready" pose of Franka's examples.
pub const READY: Joints = [
    0.0,
    -FRAC_PI_4,
    0.0,
    -3.0 * FRAC_PI_4,
    0.0,
    FRAC_PI_2,
    FRAC_PI_4,
];

/// Gripper finger travel: each finger opens 0–0.04 m.
pub const FINGER_MAX: f64 = 0.04;

/// The frame of one DH row for angle `theta`, as the definition writes it
/// (the reference [`link_frames`] is tested against).
#[cfg(test)]
fn dh(a: f64, d: f64, alpha: f64, theta: f64) -> Isometry3<f64> {
    let rx = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    );
    let tx = Isometry3::translation(a, 0.0, 0.0);
    let rz = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    );
    let tz = Isometry3::translation(0.0, 0.0, d);
    rx * tx * rz * tz
}

/// What of each DH row does not depend on its angle: the translation
/// `RotX(α)·(a, 0, d)` (`RotZ(θ)` leaves `d` along z where it is) and
/// `cos(α/2)`, `sin(α/2)`, from which the row's rotation
/// `RotX(α)·RotZ(θ)` is the quaternion
/// `(cos(α/2)·c, sin(α/2)·c, −sin(α/2)·s, cos(α/2)·s)` with
/// `(c, s) = (cos(θ/2), sin(θ/2))`: one `sin_cos` a joint, one product
/// of isometries (the IK evaluates this thousands of times a plan).
static ROWS: std::sync::LazyLock<[(Translation3<f64>, f64, f64); DOF]> =
    std::sync::LazyLock::new(|| {
        DH.map(|(a, d, alpha)| {
            let (sa, ca) = alpha.sin_cos();
            let (sh, ch) = (alpha / 2.0).sin_cos();
            (Translation3::new(a, -sa * d, ca * d), ch, sh)
        })
    });

/// Frames of links 1–7 and the flange, in the base frame.
pub fn link_frames(q: &Joints) -> [Isometry3<f64>; DOF + 1] {
    let mut out = [Isometry3::identity(); DOF + 1];
    let mut t = Isometry3::identity();
    for (i, (&(p, ch, sh), &qi)) in ROWS.iter().zip(q).enumerate() {
        let (s, c) = (qi / 2.0).sin_cos();
        let r = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
            ch * c,
            sh * c,
            -sh * s,
            ch * s,
        ));
        t *= Isometry3::from_parts(p, r);
        out[i] = t;
    }
    out[DOF] = t * Isometry3::translation(0.0, 0.0, FLANGE_D);
    out
}

/// The flange (link 8) pose.
pub fn flange(q: &Joints) -> Isometry3<f64> {
    link_frames(q)[DOF]
}

/// The flange-to-TCP transform of the Franka Hand.
pub fn tcp_from_flange() -> Isometry3<f64> {
    static T: std::sync::LazyLock<Isometry3<f64>> = std::sync::LazyLock::new(|| {
        Isometry3::from_parts(
            Translation3::new(0.0, 0.0, TCP_OFFSET),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -FRAC_PI_4),
        )
    });
    *T
}

/// The tool centre point pose.
pub fn tcp(q: &Joints) -> Isometry3<f64> {
    flange(q) * tcp_from_flange()
}

/// The first joint outside its limits, with its value and limits.
pub fn limit_violation(q: &Joints) -> Option<(usize, f64, f64, f64)> {
    (0..DOF)
        .find(|&i| !(Q_MIN[i]..=Q_MAX[i]).contains(&q[i]) || !q[i].is_finite())
        .map(|i| (i, q[i], Q_MIN[i], Q_MAX[i]))
}

/// Wraps an angle to (−π, π].
pub fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_frames_are_the_products_of_the_dh_rows() {
        // Configurations over the whole joint range (a fixed LCG).
        let mut x: u64 = 12345;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..500 {
            let q: Joints = std::array::from_fn(|i| Q_MIN[i] + (Q_MAX[i] - Q_MIN[i]) * next());
            let mut t = Isometry3::identity();
            for (i, (&(a, d, alpha), f)) in DH.iter().zip(link_frames(&q)).enumerate() {
                t *= dh(a, d, alpha, q[i]);
                assert!(
                    (t.translation.vector - f.translation.vector).norm() < 1e-12,
                    "{i} {q:?}"
                );
                assert!(t.rotation.angle_to(&f.rotation) < 1e-7, "{i} {q:?}");
            }
        }
    }

    #[test]
    fn ready_pose_flange_and_tcp_match_the_published_values() {
        // Franka's ready pose: O_T_EE ≈ (0.3069, 0, 0.4869) with the hand,
        // the flange 0.1034 m above it, pointing down.
        let f = flange(&READY);
        let p = f.translation.vector;
        assert!(
            (p - Vector3::new(0.3069, 0.0, 0.5903)).norm() < 1e-3,
            "{p:?}"
        );
        let t = tcp(&READY).translation.vector;
        assert!(
            (t - Vector3::new(0.3069, 0.0, 0.4869)).norm() < 1e-3,
            "{t:?}"
        );
        // The tool points straight down.
        let z = tcp(&READY).rotation * Vector3::z();
        assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6, "{z:?}");
    }

    #[test]
    fn zero_pose_is_the_stretched_arm() {
        // All joints at zero: the arm stands up; the flange is at
        // x = 0.0825 − 0.0825 + 0.088, z = 0.333 + 0.316 + 0.384 − 0.107.
        let p = flange(&[0.0; DOF]).translation.vector;
        assert!((p - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-9, "{p:?}");
    }

    #[test]
    fn limits() {
        assert_eq!(limit_violation(&READY), None);
        let mut q = READY;
        q[3] = 0.0;
        assert_eq!(limit_violation(&q), Some((3, 0.0, -3.0718, -0.0698)));
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-0.5) + 0.5).abs() < 1e-12);
    }
}
