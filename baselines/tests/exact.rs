//! The optimal searches prune (relevance, LM-cut, a known plan's cost as a
//! cut-off, whole ticks built robot by robot): they must still give what a
//! plain breadth-first search over every joint step gives, with the sim's
//! semantics written out a second way here (`Model::step` on every joint
//! choice).

use hbt_baselines::{Model, Optimum, optimal_actions, optimal_ticks};
use hbt_planning::Planner;
use hbt_protocol::AtomSet;
use hbt_protocol::load::{LoadOptions, load_scenario};
use hbt_sim::Sim;
use std::collections::{HashSet, VecDeque};
use std::sync::Arc;

/// States a breadth-first search may visit before the test gives up.
const LIMIT: usize = 400_000;

fn setup(name: &str, seed: u64) -> (Model, AtomSet) {
    let path = format!("{}/../deploy/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let s = load_scenario(std::path::Path::new(&path), LoadOptions::default()).unwrap();
    let sim = Sim::new(Arc::new(s.clone()), seed);
    let planner = Arc::new(Planner::with_statics(s.domain.clone(), &sim.statics()).unwrap());
    let model = Model::new(planner, &s).unwrap();
    (model, sim.state().clone())
}

/// The fewest steps to the goal, by breadth-first search over `next`.
fn bfs(model: &Model, init: &AtomSet, next: impl Fn(&AtomSet) -> Vec<AtomSet>) -> u32 {
    let mut seen: HashSet<AtomSet> = HashSet::from([init.clone()]);
    let mut queue = VecDeque::from([(init.clone(), 0u32)]);
    while let Some((s, d)) = queue.pop_front() {
        if model.goal_holds(&s) {
            return d;
        }
        for n in next(&s) {
            if seen.insert(n.clone()) {
                queue.push_back((n, d + 1));
            }
        }
        assert!(
            seen.len() < LIMIT,
            "the breadth-first search passed {LIMIT} states"
        );
    }
    panic!("the goal is unreachable");
}

/// Every joint step: each robot idles or starts one action applicable at
/// the tick's start.
fn joint_steps(model: &Model, s: &AtomSet) -> Vec<AtomSet> {
    let options = model.applicable_all(s);
    let mut out = Vec::new();
    let mut joint = vec![None; options.len()];
    hbt_baselines::optimal::product(&options, 0, &mut joint, &mut |j| out.push(model.step(s, j).0));
    out
}

fn single_steps(model: &Model, s: &AtomSet) -> Vec<AtomSet> {
    (0..model.per_robot.len())
        .flat_map(|r| model.applicable(s, r))
        .map(|a| model.step(s, &[Some(a)]).0)
        .collect()
}

#[test]
fn optima_equal_a_breadth_first_search_on_every_shipped_scenario() {
    for name in ["cafe", "rooftop_parcel", "apple_handover"] {
        for seed in 0..3 {
            let (m, init) = setup(name, seed);
            let ticks = bfs(&m, &init, |s| joint_steps(&m, s));
            let actions = bfs(&m, &init, |s| single_steps(&m, s));
            assert_eq!(
                optimal_ticks(&m, &init).cost(),
                Some(ticks),
                "{name} seed {seed}: ticks"
            );
            assert_eq!(
                optimal_actions(&m, &init).cost(),
                Some(actions),
                "{name} seed {seed}: actions"
            );
        }
    }
}

/// Two of the paper's tasks where the tick search that stored partial
/// ticks as nodes ran out of budget with only a lower bound: both proved. (A
/// breadth-first check is out of reach here: in the joint space of S2's
/// and S3's robots it passes 400 000 states within three ticks.)
#[test]
fn s3_tasks_that_were_lower_bounds_are_proved() {
    let path = format!("{}/../deploy/bench/paper/s3.toml", env!("CARGO_MANIFEST_DIR"));
    let scenarios =
        hbt_protocol::load::load_suite(std::path::Path::new(&path), LoadOptions::default()).unwrap();
    for (task, seed) in [("T12", 1), ("T19", 0)] {
        let s = scenarios.iter().find(|s| s.name == format!("S3/{task}")).unwrap();
        let sim = Sim::new(Arc::new(s.clone()), seed);
        let planner = Arc::new(Planner::with_statics(s.domain.clone(), &sim.statics()).unwrap());
        let m = Model::new(planner, s).unwrap();
        let found = optimal_ticks(&m, sim.state());
        assert!(
            matches!(found, Optimum::Found { .. }),
            "S3 {task} seed {seed}: {found:?}"
        );
    }
}
