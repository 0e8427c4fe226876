//! Fixtures shared by the planner's tests (they live in the crate's testkit
//! so that benchmarks and other crates can use them too).
#![allow(unused_imports)]

pub use proact_cloud::testkit::fixtures::*;
