//! A robot of hbt: the tick engine, independent (local) extension, the robot
//! adapter trait, and the agent role that ties them together.

pub mod adapter;
pub mod agent;
pub mod engine;
pub mod extension;

pub use adapter::{LoggingAdapter, RobotAdapter, SimAdapter, SimCommands};
pub use agent::Agent;
pub use engine::{Engine, TickOutcome};
