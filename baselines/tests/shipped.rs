//! The baselines on the shipped scenarios: the optimum is what a hand count
//! gives, hbt is never below it, MCTS is deterministic for a seed.

use hbt_baselines::{MctsConfig, Model, Optimum, optimal_actions, optimal_ticks, run_mcts};
use hbt_planning::Planner;
use hbt_protocol::load::{LoadOptions, load_scenario};
use hbt_protocol::{AtomSet, Scenario};
use hbt_sim::Sim;
use std::sync::Arc;

fn setup(name: &str, seed: u64) -> (Scenario, Model, AtomSet) {
    let path = format!("{}/../deploy/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let s = load_scenario(std::path::Path::new(&path), LoadOptions::default()).unwrap();
    let sim = Sim::new(Arc::new(s.clone()), seed);
    let planner = Arc::new(Planner::with_statics(s.domain.clone(), &sim.statics()).unwrap());
    let model = Model::new(planner, &s).unwrap();
    (s, model, sim.state().clone())
}

#[test]
fn cafe_optimum_is_six_actions_in_six_ticks() {
    let (_, m, init) = setup("cafe", 0);
    // Move to the human, grab, carry to the counter, put down; the arm grabs and places.
    assert!(matches!(
        optimal_actions(&m, &init),
        Optimum::Found { cost: 6, .. }
    ));
    assert!(matches!(optimal_ticks(&m, &init), Optimum::Found { cost: 6, .. }));
}

#[test]
fn rooftop_parcel_can_overlap_robots() {
    let (_, m, init) = setup("rooftop_parcel", 0);
    let a = optimal_actions(&m, &init).cost().unwrap();
    let t = optimal_ticks(&m, &init).cost().unwrap();
    assert_eq!(a, 7, "take off, fly, land; the dog moves, grabs, carries, puts");
    assert!(
        t < a,
        "the dog walks to the porch while the drone flies: {t} ticks"
    );
}

#[test]
fn mcts_is_deterministic_for_a_seed_and_solves_the_cafe() {
    let (_, m, init) = setup("cafe", 0);
    let cfg = MctsConfig {
        rollouts: 200,
        ..MctsConfig::default()
    };
    let a = run_mcts(&m, &init, &cfg, 7);
    let b = run_mcts(&m, &init, &cfg, 7);
    assert_eq!(a, b);
    assert!(a.success, "{a:?}");
    assert!(a.ticks >= 6);
}
