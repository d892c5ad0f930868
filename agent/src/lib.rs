//! A robot of hbt: the tick engine, independent (local) extension, the robot
//! adapter trait, the agent role that ties them together, and the robot's node
//! (the agent with what its process knows of the others, sans-IO).

pub mod adapter;
pub mod agent;
pub mod engine;
pub mod exec_adapter;
pub mod extension;
pub mod node;

pub use adapter::{LoggingAdapter, RobotAdapter, SimAdapter, SimCommands};
pub use agent::Agent;
pub use engine::{Engine, LOOKAHEAD_GOALS, TickOutcome};
pub use exec_adapter::{EXEC_TIMEOUT, ExecAdapter};
pub use node::{AgentNode, AgentNodeConfig, AgentNodeError, AgentOutput};
