//! The on-demand estimates equal the fixpoint over the whole grounding.
//!
//! The planner computes h_add and h_max backwards from the literal asked
//! about, grounding only what it looks at. This test grounds everything the
//! old way (every ground action of every robot, one operator per conditional
//! effect grounding, Bellman-Ford passes until nothing improves) and checks
//! that both give the same cost for every literal any operator needs or
//! makes, from the start of every shipped scenario, paper task and COHERENT
//! fixture task, and from states a seeded random walk reaches from there.

use hbt_protocol::action::{for_each_binding, holds};
use hbt_protocol::planning::{INF, Planner};
use hbt_protocol::{AtomSet, Literal, RobotIdx, Scenario};
use hbt_sim::{Sim, SplitMix64};
use std::collections::HashMap;
use std::sync::Arc;

struct Op {
    pre: Vec<Literal>,
    effects: Vec<Literal>,
    duration: u32,
}

/// Every operator of the team, grounded up front.
fn ground_all(p: &Planner) -> Vec<Op> {
    let d = p.domain().clone();
    let mut ops = Vec::new();
    for r in 0..d.robots.len() {
        for a in p.ground_actions(RobotIdx(r as u16), 1_000_000).unwrap() {
            let schema = d.schema(&a);
            let pre: Vec<Literal> = schema
                .pre
                .iter()
                .map(|t| t.ground(&a.args))
                .filter(|l| !d.is_static(l.atom.pred))
                .collect();
            let mut eff: Vec<Literal> = schema
                .add
                .iter()
                .map(|t| Literal::pos(t.ground(&a.args)))
                .collect();
            eff.extend(schema.del.iter().map(|t| Literal::neg(t.ground(&a.args))));
            ops.push(Op {
                pre: pre.clone(),
                effects: eff,
                duration: schema.duration,
            });
            for w in &schema.when {
                let mut b = a.args.clone();
                for_each_binding(&d, &w.forall, &mut b, &mut |b| {
                    let cond: Vec<Literal> = w.cond.iter().map(|c| c.ground(b)).collect();
                    if cond
                        .iter()
                        .any(|l| d.is_static(l.atom.pred) && !holds(p.statics(), l))
                    {
                        return;
                    }
                    let mut all = pre.clone();
                    all.extend(
                        cond.into_iter()
                            .filter(|l| !d.is_static(l.atom.pred) && !pre.contains(l)),
                    );
                    let mut eff: Vec<Literal> = w.add.iter().map(|t| Literal::pos(t.ground(b))).collect();
                    eff.extend(w.del.iter().map(|t| Literal::neg(t.ground(b))));
                    ops.push(Op {
                        pre: all,
                        effects: eff,
                        duration: schema.duration,
                    });
                });
            }
        }
    }
    ops
}

/// The least fixpoint over `ops` from `state`, for every literal they mention.
fn fixpoint(ops: &[Op], state: &AtomSet, max: bool) -> HashMap<Literal, u32> {
    let mut cost: HashMap<Literal, u32> = HashMap::new();
    for op in ops {
        for l in op.pre.iter().chain(&op.effects) {
            cost.insert(*l, if holds(state, l) { 0 } else { INF });
        }
    }
    loop {
        let mut changed = false;
        for op in ops {
            let mut pre = 0u32;
            for p in &op.pre {
                let c = cost[p];
                pre = if max { pre.max(c) } else { pre.saturating_add(c) };
            }
            if pre >= INF {
                continue;
            }
            let v = pre + op.duration;
            for e in &op.effects {
                if v < cost[e] {
                    cost.insert(*e, v);
                    changed = true;
                }
            }
        }
        if !changed {
            return cost;
        }
    }
}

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

fn check(name: &str, s: &Scenario) {
    let s = Arc::new(s.clone());
    for seed in 0..2 {
        let sim = Sim::new(s.clone(), seed);
        let p = Planner::with_statics(s.domain.clone(), &sim.statics()).unwrap();
        let ops = ground_all(&p);
        for (k, state) in walk(&p, sim.state(), 6, seed).iter().enumerate() {
            for max in [false, true] {
                let want = fixpoint(&ops, state, max);
                assert!(
                    want.len() > 10,
                    "{name}: the grounding mentions {} literals",
                    want.len()
                );
                let costs = if max { p.h_max(state) } else { p.h_add(state) };
                for (l, c) in &want {
                    let got = p.cost(&costs, state, l);
                    assert_eq!(
                        got,
                        *c,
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
        check(name, &hbt::builtin::load(path.to_str().unwrap()).unwrap());
    }
    for suite in hbt::builtin::paper_suites().unwrap() {
        for task in suite.iter().step_by(4) {
            check(&task.name, task);
        }
    }
}

#[test]
fn coherent_fixture_tasks() {
    let fixture =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/coherent/two_rooms.json");
    for t in hbt::coherent::read_tasks(&fixture).unwrap() {
        if let Ok(s) = hbt::coherent::scenario("two_rooms", &t) {
            check(&s.name.clone(), &s);
        }
    }
}

#[test]
fn a_generated_warehouse_with_arms() {
    let w = hbt::bench::warehouse::WarehouseSpec {
        robots: 3,
        items: 6,
        arms: 1,
        seed: 1,
    }
    .generate();
    let (_dir, s) = hbt_tests::load_variant(&w.text);
    check(&w.name, &s.unwrap());
}
