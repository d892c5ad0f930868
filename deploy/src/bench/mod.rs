//! `hbt bench paper`: the paper's experiment (three scenarios of 20 tasks,
//! 5 seeded trials each) for hbt, the optimum and MCTS, with the paper's
//! tables, JSON, CSV and an SVG chart.

pub mod coherent;
pub mod llm_mcts;
pub mod output;
pub mod paper;
pub mod parallel;
pub mod scale;
pub mod warehouse;

pub use paper::{BenchOptions, Method, PaperRun, run_paper};
