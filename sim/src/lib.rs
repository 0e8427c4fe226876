//! # proact-sim
//!
//! The simulated Franka tabletop that ProAct's closed loop, tests and
//! evaluation run on: a Panda on a table, baskets, YCB-like objects and one
//! RGB-D camera that sees the workspace.
//!
//! Built so far:
//! - [`mesh`]: triangle meshes generated in code (box, sphere, cylinder,
//!   banana, mug, basket) — also the CAD library for pose estimation;
//! - [`objects`]: the object and container libraries;
//! - [`panda`]: the Panda's official kinematics and limits;
//! - [`ik`]: damped-least-squares inverse kinematics within the limits;
//! - [`scenario`]: scenario files, validated with file/line/field errors;
//! - [`table`]: the table top;
//! - [`camera`], [`render`]: the pinhole RGB-D camera and its software rasterizer;
//! - [`world`]: the world state, gripper attach/release, settling, disturbances, clock.

pub mod camera;
pub mod ik;
pub mod mesh;
pub mod objects;
pub mod panda;
pub mod render;
pub mod scenario;
pub mod table;
pub mod world;
