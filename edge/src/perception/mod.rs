//! The environment state estimator E (paper §III-B): frame in, `EnvState`
//! and augmented image out ([`estimator`]). Its parts: the `Segmenter`
//! trait and its sim backend ([`segment`]: instance buffer → masks and
//! labels, seeded error model, no identities leaked), masks and label maps
//! ([`mask`]), tracks and their pairing costs ([`track`]), optimal
//! assignment ([`assign`]), the paper's CMR new-object
//! test ([`cmr`]), model-based poses ([`pose`], [`kdtree`]: ICP against CAD
//! samples; [`support`]: a pose at rest stands on something;
//! [`visibility`]: what depth says about where something should be) and the
//! augmented image ([`augment`]). The simulated camera
//! lives with the rest of the simulation in `crate::sim`.

pub mod assign;
pub mod augment;
pub mod cmr;
pub mod estimator;
pub mod fixtures;
pub mod kdtree;
pub mod mask;
pub mod onnx;
pub mod pose;
pub mod prompted;
pub mod segment;
pub mod support;
pub mod track;
pub mod visibility;
