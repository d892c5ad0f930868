//! The symbolic world of hbt: state as ground atoms, action execution with
//! durations, per-robot observation, the lock-step clock, seeded randomization
//! and scripted disturbances.

pub mod journal;
mod node;
mod observation;
mod rng;
mod world;

pub use journal::SimEntry;
pub use node::{STALL_NOTE, SimNode, SimNodeConfig, SimOutcome, SimOutput};
pub use observation::visible_objects;
pub use rng::SplitMix64;
pub use world::{Sim, drawn_start};
