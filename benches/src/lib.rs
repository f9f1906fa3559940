//! Benchmarks of the teleoperation stack.
//!
//! * `benches/` — criterion benches of the per-tick compute (Omni FK, ξ, mapping, force, youBot
//!   IK, mecanum, the whole tick) and of sample publish/receive (`cargo bench -p teleop-benches`).
//! * `src/bin/latency.rs` — `teleop-latency`, the latency/jitter/resources harness: it starts the
//!   real binaries (found beside its own executable), a ROS master and `cyclictest` itself;
//!   `--median-of` turns the JSON of repeated runs into medians (`scripts/bench.sh`).
//!
//! The modules here are the harness's parts, kept apart from the binary so their arithmetic
//! (percentiles, histogram and /proc parsing, step detection) is unit-tested.

pub mod cyclictest;
pub mod iox;
pub mod link;
pub mod median;
pub mod procs;
pub mod ros;
pub mod rt;
pub mod stats;
