//! Prints the optimum's plan of a scenario, tick by tick: what the team
//! does where hbt takes longer.
//!
//! `cargo run --release -p hbt-baselines --example tick_plan -- FILE.toml [BUDGET]`
//! (a scenario as `hbt run` takes it, e.g. one of `hbt import bddl`'s;
//! BUDGET: states the search may expand, 1 000 unless given).

use hbt_baselines::{Limits, Model, Optimum, optimal_tick_plan};
use hbt_planning::Planner;
use hbt_protocol::load::{LoadOptions, load_scenario};
use hbt_sim::Sim;
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or("usage: tick_plan FILE.toml [BUDGET]")?;
    let budget: usize = match args.next() {
        Some(b) => b.parse().map_err(|e| format!("budget `{b}`: {e}"))?,
        None => 1_000,
    };
    let s = load_scenario(std::path::Path::new(&path), LoadOptions::default())?;
    let sim = Sim::new(Arc::new(s.clone()), 0);
    let planner = Arc::new(Planner::with_statics(s.domain.clone(), &sim.statics())?);
    let model = Model::new(planner, &s)?;
    let (optimum, plan) = optimal_tick_plan(&model, sim.state(), Limits::expanded(budget));
    match optimum {
        Optimum::Found { cost, expanded } => println!("{cost} ticks (optimal; {expanded} states expanded)"),
        Optimum::Budget { bound } => println!("no plan within the budget; at least {bound} ticks"),
        Optimum::Unreachable { .. } => println!("the goal cannot be reached"),
    }
    for (t, tick) in plan.iter().enumerate() {
        let named: Vec<String> = tick.iter().map(|a| s.domain.fmt_action(a)).collect();
        println!("[t={t}] {}", named.join(", "));
    }
    Ok(())
}
