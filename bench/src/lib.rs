//! hbt's benchmarks, out of the binary: `hbt bench paper` (the paper's
//! experiment: three scenarios of 20 tasks, 5 seeded trials each, for hbt,
//! the optimum and MCTS, with the paper's tables, JSON, CSV and an SVG
//! chart), `hbt bench scale` (warehouse teams up to 100 robots) and
//! COHERENT (its task files, their conversion to hbt scenarios for
//! `hbt import coherent`, and `hbt bench coherent`), and `hbt bench soak`
//! (many missions against one router).

pub mod behavior;
pub mod coherent;
pub mod depot;
pub mod failover;
pub mod instructions;
pub mod llm_mcts;
pub mod output;
pub mod paper;
pub mod parallel;
pub mod random_world;
pub mod scale;
pub mod soak;
pub mod warehouse;

pub use paper::{BenchOptions, Method, PaperRun, run_paper};
