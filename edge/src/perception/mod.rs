//! The environment state estimator E (paper §III-B): frame in, `EnvState`
//! and augmented image out. Built so far: masks and label maps, and the CMR
//! new-object test of the environment-updating phase.

pub mod cmr;
pub mod mask;
