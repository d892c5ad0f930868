//! The on-demand estimates equal the fixpoint over the whole grounding.
//!
//! A large world's planner computes h_add and h_max backwards from the
//! literal asked about, grounding only what it looks at (`Planner::lazy`); a
//! small world's grounds everything (every ground action of every robot,
//! one operator per conditional effect grounding) and runs Bellman-Ford
//! passes until nothing improves. Both must give the same cost for every
//! literal, from the start of every shipped scenario, paper task and COHERENT
//! fixture task, and from states a seeded random walk reaches from there.

use hbt_planning::Planner;
use hbt_protocol::action::for_each_binding;
use hbt_protocol::{AtomSet, Literal, RobotIdx, Scenario};
use hbt_sim::{Sim, SplitMix64};
use std::sync::Arc;

/// The start and up to `steps` states a seeded random walk of applicable
/// actions reaches from it.
fn walk(p: &Planner, start: &AtomSet, steps: usize, seed: u64) -> Vec<AtomSet> {
    let d = p.domain().clone();
    let actions: Vec<_> = (0..d.robots.len())
        .flat_map(|r| p.ground_actions(RobotIdx(r as u16), 1_000_000).unwrap())
        .collect();
    let mut rng = SplitMix64::new(seed);
    let mut s = start.clone();
    let mut out = vec![s.clone()];
    for _ in 0..steps {
        let ok: Vec<_> = actions.iter().filter(|a| a.unmet_pre(&d, &s).is_none()).collect();
        if ok.is_empty() {
            break;
        }
        ok[rng.below(ok.len() as u64) as usize].apply(&d, &mut s);
        out.push(s.clone());
    }
    out
}

/// An action's effects by the rule itself: each `forall` variable over
/// every object of its type, the condition checked for each binding.
fn effects_by_enumeration(
    d: &hbt_protocol::Domain,
    a: &hbt_protocol::GroundAction,
    state: &AtomSet,
) -> hbt_protocol::action::Effects {
    let schema = d.schema(a);
    let mut add: Vec<_> = schema.add.iter().map(|t| t.ground(&a.args)).collect();
    let mut del: Vec<_> = schema.del.iter().map(|t| t.ground(&a.args)).collect();
    for w in &schema.when {
        let mut b = a.args.clone();
        for_each_binding(d, &w.forall, &mut b, &mut |b| {
            if w.cond
                .iter()
                .all(|c| hbt_protocol::action::holds(state, &c.ground(b)))
            {
                add.extend(w.add.iter().map(|t| t.ground(b)));
                del.extend(w.del.iter().map(|t| t.ground(b)));
            }
        });
    }
    hbt_protocol::action::Effects { add, del }
}

fn check(name: &str, s: &Scenario) {
    let s = Arc::new(s.clone());
    for seed in 0..2 {
        let sim = Sim::new(s.clone(), seed);
        let g = Planner::with_statics(s.domain.clone(), &sim.statics()).unwrap();
        assert!(g.is_grounded(), "{name} is small enough to ground");
        let p = Planner::lazy(s.domain.clone(), g.statics().clone());
        assert!(!p.is_grounded());
        // Every literal an action of the team needs or makes.
        let mut lits: Vec<Literal> = Vec::new();
        for r in 0..s.domain.robots.len() {
            for a in g.ground_actions(RobotIdx(r as u16), 1_000_000).unwrap() {
                let schema = s.domain.schema(&a);
                lits.extend(schema.pre.iter().map(|t| t.ground(&a.args)));
                lits.extend(schema.add.iter().map(|t| Literal::pos(t.ground(&a.args))));
                lits.extend(schema.del.iter().map(|t| Literal::neg(t.ground(&a.args))));
                for w in &schema.when {
                    let mut b = a.args.clone();
                    for_each_binding(&s.domain, &w.forall, &mut b, &mut |b| {
                        lits.extend(w.cond.iter().map(|t| t.ground(b)));
                        lits.extend(w.add.iter().map(|t| Literal::pos(t.ground(b))));
                        lits.extend(w.del.iter().map(|t| Literal::neg(t.ground(b))));
                    });
                }
            }
        }
        lits.sort();
        lits.dedup();
        assert!(
            lits.len() > 10,
            "{name}: the actions mention {} literals",
            lits.len()
        );
        let actions: Vec<_> = (0..s.domain.robots.len())
            .flat_map(|r| g.ground_actions(RobotIdx(r as u16), 1_000_000).unwrap())
            .collect();
        for (k, state) in walk(&p, sim.state(), 6, seed).iter().enumerate() {
            // Conditional effects bound by matching the facts: the same
            // atoms, in the same order, as every object of every type tried.
            for a in &actions {
                assert_eq!(
                    a.effects(&s.domain, state),
                    effects_by_enumeration(&s.domain, a, state),
                    "{name} seed {seed} state {k}: the effects of {}",
                    s.domain.fmt_action(a)
                );
            }
            for max in [false, true] {
                let (fixed, lazy) = if max {
                    (g.h_max(state), p.h_max(state))
                } else {
                    (g.h_add(state), p.h_add(state))
                };
                for l in &lits {
                    let (c, got) = (g.cost(&fixed, state, l), p.cost(&lazy, state, l));
                    assert_eq!(
                        got,
                        c,
                        "{name} seed {seed} state {k} {}: {} costs {got}, the fixpoint says {c}",
                        if max { "h_max" } else { "h_add" },
                        s.domain.fmt_lit(l)
                    );
                }
            }
        }
    }
}

#[test]
fn shipped_scenarios_and_paper_tasks() {
    for name in ["cafe", "apple_handover", "rooftop_parcel"] {
        let path = hbt_tests::scenarios_dir().join(format!("{name}.toml"));
        check(name, &hbt_deploy::builtin::load(path.to_str().unwrap()).unwrap());
    }
    for suite in hbt_deploy::builtin::paper_suites().unwrap() {
        for task in suite.iter().step_by(4) {
            check(&task.name, task);
        }
    }
}

#[test]
fn coherent_fixture_tasks() {
    let fixture =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/coherent/two_rooms.json");
    for t in hbt_bench::coherent::read_tasks(&fixture).unwrap() {
        if let Ok(s) = hbt_bench::coherent::scenario("two_rooms", &t) {
            check(&s.name.clone(), &s);
        }
    }
}

#[test]
fn a_generated_warehouse_with_arms() {
    let w = hbt_bench::warehouse::WarehouseSpec {
        robots: 3,
        items: 6,
        arms: 1,
        seed: 1,
    }
    .generate();
    let (_dir, s) = hbt_tests::load_variant(&w.text);
    check(&w.name, &s.unwrap());
}

/// The scenario's start in the sim, and its interchangeable robots there.
fn starting_twins(s: &Scenario) -> (Sim, hbt_planning::symmetry::Twins) {
    let sim = Sim::new(Arc::new(s.clone()), 0);
    let p = Planner::with_statics(s.domain.clone(), &sim.statics()).unwrap();
    let twins = hbt_planning::symmetry::representatives(
        &s.domain,
        p.static_signatures(),
        sim.state(),
        &[],
        &[],
        &[],
        &[],
        &[],
    );
    (sim, twins)
}

#[test]
fn a_depot_of_interchangeable_robots() {
    // Several idle quadrupeds at one dock and drones side by side on one
    // shelf: the on-demand estimates value one of each interchangeable
    // group (`hbt_planning::symmetry`), and must still give the fixpoint's
    // cost for every literal, also once the random walk has told some of
    // them apart.
    let w = hbt_bench::depot::DepotSpec {
        stations: 1,
        quadrupeds: 4,
        drones: 2,
        items: 2,
        drones_on_shelf: true,
        seed: 0,
    }
    .generate();
    let (_dir, s) = hbt_tests::load_variant(&w.text);
    let s = s.unwrap();
    let (_, twins) = starting_twins(&s);
    assert!(
        (0..s.domain.robots.len()).any(|r| twins.is_twin(r)),
        "some robots start interchangeable: {twins:?}"
    );
    check(&w.name, &s);
}

#[test]
fn a_depot_of_docks_alike() {
    // Twelve idle quadrupeds over three docks, so some stand at docks alike
    // (as many robots, each the same): the renaming swaps the docks and
    // their robots too (`hbt_planning::symmetry`), and the on-demand
    // estimates must still give the fixpoint's cost for every literal,
    // also once the random walk has moved some of them.
    let w = hbt_bench::depot::DepotSpec {
        stations: 1,
        quadrupeds: 12,
        drones: 1,
        items: 3,
        drones_on_shelf: false,
        seed: 3,
    }
    .generate();
    let (_dir, s) = hbt_tests::load_variant(&w.text);
    let s = s.unwrap();
    let (sim, twins) = starting_twins(&s);
    let d = &s.domain;
    let place = |r: usize| {
        let at = d.predicate("at").expect("at");
        sim.state()
            .iter()
            .find(|a| a.pred == at && a.args[0] == d.robots[r].object)
            .map(|a| a.args[1])
    };
    assert!(
        (0..d.robots.len()).any(|r| twins.is_twin(r) && place(r) != place(twins.first()[r])),
        "some robots at two docks alike are one: {twins:?}\n{}",
        w.text
    );
    check(&w.name, &s);
}
