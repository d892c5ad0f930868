//! The Zenoh driver: each role in its own process, messages on the key
//! expressions of `hbt_protocol::keys`, in lock-step with the sim's clock.
//!
//! One tick over the network, the same order as the in-process driver: the sim
//! sends every robot its `Tick`; each agent ticks, sends its `Commands` to the
//! sim and its `Report` to Alex; once Alex has every robot's report it ends
//! its tick (reports taken in robot order), sends the patches, waits for every
//! ack and sends `AlexDone`; once the sim has every robot's commands, the halts
//! the patches caused and `AlexDone`, it applies the commands in robot order
//! and advances the world. So a distributed run gives the same ticks, actions
//! and trees as an in-process one: the roles are the same nodes
//! (`SimNode`, `AlexNode`, `AgentNode`), these files only pump them.

mod agent_node;
mod alex_node;
mod bus;
pub mod journal;
mod launcher;
mod recorder;
mod router;
pub mod secure;
pub mod secure_run;
mod sim_node;
pub mod stream;

pub use agent_node::{AdapterKind, AgentOptions, run_agent};
pub use alex_node::{AlexOptions, run_alex};
pub use bus::{Bus, Incoming, NetOptions, Presence, QUEUE_BYTES, Raw, zenoh_config};
pub use launcher::{ExecutorLaunch, LaunchOptions, Mesh, SecureLaunch, free_port, run_distributed};
pub use recorder::NetRecorder;
pub use router::{RouterMesh, open_router};
pub use sim_node::{SimClock, run_sim};

/// Sleeps until a node's next timer, or forever when it has none (it waits
/// for input only).
async fn sleep_until_or_never(at: Option<std::time::Instant>) {
    match at {
        Some(t) => tokio::time::sleep_until(tokio::time::Instant::from_std(t)).await,
        None => std::future::pending().await,
    }
}
