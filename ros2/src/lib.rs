//! ProAct's ROS 2 face over rmw_zenoh, with no ROS install: the CDR codec
//! ([`cdr`]), the messages ProAct speaks ([`msg`]), RIHS01 type hashes
//! computed from their definitions ([`hash`]), the rmw_zenoh key,
//! liveliness and attachment mapping ([`keys`]), and topics, services and
//! actions over a Zenoh session ([`node`]).
//!
//! The mapping is rmw_zenoh's as of ROS 2 Jazzy/Kilted (docs/ros2.md).

pub mod cdr;
pub mod hash;
pub mod keys;
pub mod msg;
pub mod node;
