//! Poses in the robot base frame.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Invalid, Path, Validate, all_finite};

/// How far a quaternion's norm may stray from 1 before it is rejected.
/// Loose enough for values rounded to three decimals by a script, tight
/// enough to catch a zero quaternion or Euler angles passed by mistake.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// A rigid pose: position in metres and orientation as a unit quaternion
/// `[qx, qy, qz, qw]`, both in the robot base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Position `[x, y, z]` in metres.
    pub p: [f64; 3],
    /// Orientation `[qx, qy, qz, qw]`, unit norm.
    pub q: [f64; 4],
}

impl Pose {
    pub const IDENTITY_Q: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

    /// A pose at `p` with identity orientation.
    pub fn at(p: [f64; 3]) -> Self {
        Self {
            p,
            q: Self::IDENTITY_Q,
        }
    }
}

impl Validate for Pose {
    fn validate_at(&self, at: Path<'_>) -> Result<(), Invalid> {
        all_finite(at.field("p"), &self.p)?;
        let q = at.field("q");
        all_finite(q, &self.q)?;
        let norm = self.q.iter().map(|c| c * c).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(q.invalid(format_args!(
                "quaternion norm is {norm:.4}; expected a unit quaternion [qx, qy, qz, qw]"
            )));
        }
        Ok(())
    }
}
