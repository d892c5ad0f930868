//! The symbolic world of hbt: state as ground atoms, action execution with
//! durations, per-robot observation, the lock-step clock, seeded randomization
//! and scripted disturbances.

mod observation;
mod rng;
mod world;

pub use observation::visible_objects;
pub use rng::SplitMix64;
pub use world::{Sim, SimEvent};
