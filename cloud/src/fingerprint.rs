//! A request's fingerprint: a stable 64-bit hash of everything that can
//! change its plan (state, goal, strategy, history, image) and nothing that
//! names the robot or the moment (robot, seq, request_id, stamps, deadline).
//!
//! Two uses: identical requests from a fleet share one backend call
//! (deduplication), and `replay:FILE.mcap` finds a recorded answer by it.
//! Because recordings outlive builds, the hash is FNV-1a over canonical JSON
//! (struct fields in declaration order, maps sorted), not `std`'s hasher.

use proact_protocol::{
    Action, ActionFailure, Container, Disturbance, Goal, Object, PlanRequest, Reason, Strategy,
};
use serde::Serialize;

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// FNV-1a, 64 bit.
fn fnv1a(mut h: u64, bytes: &[u8]) -> u64 {
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(FNV_PRIME);
    }
    h
}

/// The fingerprint of `req`.
pub fn fingerprint(req: &PlanRequest) -> u64 {
    #[derive(Serialize)]
    struct Key<'a> {
        objects: &'a [Object],
        containers: &'a [Container],
        holding: Option<u32>,
        goal: &'a Goal,
        reason: Reason,
        disturbances: &'a [Disturbance],
        done: &'a [Action],
        strategy: Option<Strategy>,
        failure: &'a Option<ActionFailure>,
    }
    let key = Key {
        objects: &req.state.objects,
        containers: &req.state.containers,
        holding: req.state.gripper.holding,
        goal: &req.goal,
        reason: req.reason,
        disturbances: &req.disturbances,
        done: &req.done,
        strategy: req.strategy,
        failure: &req.failure,
    };
    let json = serde_json::to_vec(&key).unwrap_or_default();
    let h = fnv1a(FNV_OFFSET, &json);
    match &req.image {
        Some(img) => fnv1a(fnv1a(h, img.encoding.mime().as_bytes()), &img.data.0),
        None => h,
    }
}

/// The fingerprint as recordings spell it: 16 lowercase hex digits.
pub fn hex(fp: u64) -> String {
    format!("{fp:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_reference_values() {
        assert_eq!(fnv1a(FNV_OFFSET, b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(FNV_OFFSET, b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(FNV_OFFSET, b"foobar"), 0x8594_4171_f739_67e8);
    }
}
