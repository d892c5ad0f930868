//! hbt's end-to-end tests, one module per capability, linked as one test
//! binary: each file used to be its own binary, and every one of them linked
//! zenoh, tokio and all of hbt (a quarter of a gigabyte each in a debug
//! build), which filled CI's disk. One binary links once; nextest still runs
//! every test in its own process, so the modules share no state.

mod agent_node;
mod alex_node;
mod behavior;

mod bench;
mod bounded;
mod coherent;
mod distributed;
mod exec_node;
mod executors;
mod faults;
mod fuzz;
mod interchange;
mod llm;
mod llm_real;
mod loss;
mod mesh;
mod missions;
mod multihost;
mod partition;
mod planning_equivalence;
mod random_worlds;
mod resync;
mod secure;
mod soak;
mod teamwork;
mod ui;
mod validate;
