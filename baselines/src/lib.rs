//! What hbt is measured against, on the same symbolic world: exhaustive
//! optimal search (the lower bound for actions and ticks) and Monte Carlo tree
//! search over the team's joint actions (the paper's baseline).

pub mod lmcut;
pub mod mcts;
pub mod model;
pub mod optimal;

pub use mcts::{Joint, MctsConfig, MctsOutcome, Prior, run_mcts, run_mcts_with};
pub use model::Model;
pub use optimal::{
    Limits, MAX_EXPANSIONS, Optimum, optimal_action_plan, optimal_actions, optimal_actions_within,
    optimal_tick_plan, optimal_ticks, optimal_ticks_limited, optimal_ticks_within,
};
