//! # proact-model
//!
//! What is true of the robot and the work cell whether they are simulated
//! or real. The simulator (`proact-sim`) and the edge agent (`proact-edge`)
//! both build on it; it imports no simulator code.
//!
//! Layout:
//! - [`robot`]: a robot description from a URDF — the arm's chain, its
//!   limits, the hand, the fingers and every link's collision geometry; the
//!   shipped FR3 and Panda descriptions;
//! - [`arm`]: the description this process drives (`model.robot`) and its
//!   kinematics: link frames, flange, TCP, limits, the ready pose;
//! - [`meshfile`]: triangle meshes from STL, OBJ and PLY files;
//! - [`grasp`]: grasp poses (finger yaws, approach tilts, heights) and
//!   whether the description's hand fits around an object in a container;
//! - [`ik`]: damped-least-squares inverse kinematics within the limits;
//! - [`camera`]: the pinhole RGB-D camera model and its extrinsics;
//! - [`mesh`]: triangle meshes and the primitives fixtures are drawn with
//!   (box, sphere, cylinder, basket);
//! - [`objects`]: the object libraries (kinds from TOML files and meshes:
//!   the built-in eight and a site's own) and the container kinds;
//! - [`table`]: the table top the robot stands at;
//! - [`reach`]: where a top-down hand reaches, at the height objects are
//!   carried at (what the scenario validator checks);
//! - [`pose`]: protocol `Pose` ↔ isometry, both directions;
//! - [`workcell`]: workcell files (contract §9) — the containers, camera
//!   and table of a site — and the file/line/field errors shared with
//!   scenario files.

pub mod arm;
pub mod camera;
pub mod grasp;
pub mod ik;
pub mod mesh;
pub mod meshfile;
pub mod objects;
pub mod pose;
pub mod reach;
pub mod robot;
pub mod table;
pub mod workcell;

pub use camera::Camera;
pub use pose::{isometry, pose_of};
pub use workcell::{ContainerSpec, FileError, Workcell};
