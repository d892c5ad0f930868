//! The symbolic world of hbt: state as ground atoms, action execution with
//! durations, per-robot observation, the lock-step clock, seeded randomization
//! and scripted disturbances.

mod rng;
mod world;

pub use rng::SplitMix64;
pub use world::{Sim, SimEvent};
