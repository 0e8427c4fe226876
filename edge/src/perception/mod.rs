//! The environment state estimator E (paper §III-B): frame in, `EnvState`
//! and augmented image out. Built so far: masks and label maps, the CMR
//! new-object test of the environment-updating phase, the `Segmenter`
//! trait with its sim backend (instance buffer → masks and labels, seeded
//! error model, no identities leaked), and model-based pose estimation
//! (k-d tree, ICP).

pub mod assign;
pub mod augment;
pub mod cmr;
pub mod estimator;
pub mod kdtree;
pub mod mask;
pub mod pose;
pub mod segment;
