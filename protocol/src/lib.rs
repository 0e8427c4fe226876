//! # proact-protocol
//!
//! The wire contract between ProAct's edge agents, its planner service and
//! outside tools (`../shared/CONTRACT.md` §2–§3), as pure data: no tokio, no
//! Zenoh sessions, no backend traits.
//!
//! Layout, one concept per file:
//! - [`catalog`]: object labels and their categories.
//! - [`ids`]: validated `RobotId`, `InstanceId`, `ContainerId`.
//! - [`keys`]: every key expression, built and parsed by named functions.
//! - [`geometry`], [`state`], [`goal`], [`plan`], [`planner`], [`event`],
//!   [`stats`]: the messages.
//! - [`codec`]: the one `encode` / `decode`, strict, with errors that name
//!   the message and the field.
//! - [`validate`]: the semantic checks both directions run.
//! - [`schema`]: JSON Schemas generated from the types.
//!
//! ```
//! use proact_protocol::{decode, encode, Goal};
//! let goal: Goal = decode(br#"{"v":1,"text":"Put everything in the red basket.",
//!                             "assign":{"*":"red_basket"}}"#).unwrap();
//! assert_eq!(goal.target_for("food").map(|c| c.as_str()), Some("red_basket"));
//! let err = decode::<Goal>(br#"{"v":2,"text":"x"}"#).unwrap_err();
//! assert_eq!(err.field(), Some("v"));
//! assert!(encode(&goal).is_ok());
//! ```

pub mod catalog;
pub mod codec;
pub mod event;
pub mod geometry;
pub mod goal;
pub mod ids;
pub mod keys;
pub mod plan;
pub mod planner;
pub mod schema;
pub mod state;
pub mod stats;
pub mod validate;
pub mod version;

pub use codec::{DecodeError, EncodeError, Message, decode, encode};
pub use event::{Event, EventBody};
pub use geometry::Pose;
pub use goal::{Goal, Verdict};
pub use ids::{ContainerId, IdError, InstanceId, ObjectId, RobotId};
pub use keys::{Key, KeySpace, RobotTopic};
pub use plan::{Action, Plan};
pub use planner::{
    ActionFailure, Base64Bytes, Disturbance, DisturbanceKind, ErrorCode, ImageData, ImageEncoding,
    PlanReply, PlanRequest, Reason, ReplyError, ReplyStatus, Strategy, TokenUsage,
};
pub use state::{Container, EnvState, Gripper, Location, Object};
pub use stats::{Latency, LimitStats, PoolStats, Stats};
pub use validate::{Invalid, Validate};
pub use version::{PROTOCOL_VERSION, V1};
