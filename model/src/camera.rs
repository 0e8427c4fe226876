//! A pinhole RGB-D camera: intrinsics and the camera-to-base extrinsic.
//!
//! Camera frame: x right, y down, z forward (the optical axis), as OpenCV
//! and the RealSense SDK use it. Depth is the z coordinate in metres.

use nalgebra::{Isometry3, Point3, Vector3};

/// Intrinsics and pose of one camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Camera frame → robot base frame.
    pub base_from_camera: Isometry3<f64>,
}

impl Camera {
    /// A RealSense D435-like colour camera (640 × 480, ~69° horizontal
    /// field of view) at `eye`, looking at `target`.
    pub fn d435_looking_at(eye: Point3<f64>, target: Point3<f64>) -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 615.0,
            fy: 615.0,
            cx: 320.0,
            cy: 240.0,
            base_from_camera: look_at(eye, target),
        }
    }

    /// A camera from intrinsics and an eye/target placement.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        eye: [f64; 3],
        target: [f64; 3],
    ) -> Self {
        Self {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            base_from_camera: look_at(Point3::from(eye), Point3::from(target)),
        }
    }

    /// The default: in front of the table, looking down at it at an angle so
    /// that the whole workspace and both baskets are in view.
    pub fn default_tabletop() -> Self {
        Self::d435_looking_at(Point3::new(1.20, 0.0, 0.95), Point3::new(0.45, 0.0, 0.0))
    }

    /// A point in the base frame, in the camera frame.
    pub fn to_camera(&self, p: &Point3<f64>) -> Point3<f64> {
        self.base_from_camera.inverse_transform_point(p)
    }

    /// Pixel coordinates (u right, v down) of a camera-frame point in front.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        (p.z > 1e-6).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The base-frame point seen at pixel `(u, v)` at depth `z`.
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        let pc = Point3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z);
        self.base_from_camera * pc
    }
}

/// The camera-to-base pose of a camera at `eye` whose optical axis passes
/// through `target`, image "up" towards base +z.
pub fn look_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let up = if z.cross(&Vector3::z()).norm() < 1e-6 {
        Vector3::x()
    } else {
        Vector3::z()
    };
    let x = z.cross(&up).normalize();
    let y = z.cross(&x);
    let r = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        eye.coords.into(),
        nalgebra::UnitQuaternion::from_rotation_matrix(&r),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_principal_point() {
        let cam = Camera::default_tabletop();
        let t = cam.to_camera(&Point3::new(0.45, 0.0, 0.0));
        let (u, v) = cam.project(&t).expect("in front");
        assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
        // Base +z (up) appears towards the top of the image (smaller v).
        let up = cam.to_camera(&Point3::new(0.45, 0.0, 0.1));
        assert!(cam.project(&up).expect("in front").1 < 240.0);
        // Base +y (the robot's left) appears on the image's right when the
        // camera faces the robot.
        let left = cam.to_camera(&Point3::new(0.45, 0.2, 0.0));
        assert!(cam.project(&left).expect("in front").0 > 320.0);
        let back = cam.back_project(u, v, t.z);
        assert!((back - Point3::new(0.45, 0.0, 0.0)).norm() < 1e-9);
    }
}
