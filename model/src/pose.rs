//! Conversions between the wire's `Pose` (`p`, `q` as x, y, z, w) and
//! isometries, in one place for both directions.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use proact_protocol::Pose;

/// A protocol pose as an isometry (the quaternion is normalised).
pub fn isometry(p: &Pose) -> Isometry3<f64> {
    let [x, y, z] = p.p;
    let [qx, qy, qz, qw] = p.q;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    )
}

/// An isometry as a protocol pose.
pub fn pose_of(p: &Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    Pose {
        p: [t.x, t.y, t.z],
        q: [q.i, q.j, q.k, q.w],
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    #[test]
    fn round_trip() {
        let iso = Isometry3::from_parts(
            Translation3::new(0.4, -0.2, 0.1),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.7),
        );
        let back = isometry(&pose_of(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
        let p = pose_of(&iso);
        assert!((p.q[2] - (0.35f64).sin()).abs() < 1e-12, "x, y, z, w order");
    }
}
