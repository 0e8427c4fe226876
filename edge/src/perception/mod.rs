//! The environment state estimator E (paper §III-B): frame in, `EnvState`
//! and augmented image out. Built so far: masks and label maps, the CMR
//! new-object test of the environment-updating phase, and the `Segmenter`
//! trait with its sim backend (instance buffer → masks and labels, seeded
//! error model, no identities leaked).

pub mod cmr;
pub mod mask;
pub mod segment;
