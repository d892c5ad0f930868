//! One symbolic assignment (`cargo bench -p hbt-coordinator --bench
//! assign`): who brings the bottle to the counter in the café, with the
//! estimates made from scratch (a fresh reasoner each time, nothing
//! remembered from the last call). Goal: under 100 us.

use divan::{Bencher, black_box};
use hbt_coordinator::{AssignRequest, Reasoner, SymbolicReasoner};
use hbt_planning::Planner;
use hbt_protocol::load::{LoadOptions, load_scenario};
use hbt_protocol::{Atom, Literal};
use std::sync::Arc;

fn main() {
    divan::main();
}

#[divan::bench]
fn cafe_from_scratch(bencher: Bencher) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/scenarios/cafe.toml");
    let s = load_scenario(std::path::Path::new(path), LoadOptions::default())
        .expect("the café loads with its robot files");
    let d = s.domain.clone();
    let mut view = d.empty_set();
    for a in &s.init {
        view.insert(a);
    }
    let planner = Arc::new(Planner::with_statics(d.clone(), &s.init).expect("plannable"));
    let lit = |p: &str, a: &[&str]| {
        Literal::pos(Atom::new(
            d.predicate(p).expect("a predicate of the café"),
            &a.iter()
                .map(|o| d.object(o).expect("an object of the café"))
                .collect::<Vec<_>>(),
        ))
    };
    let ancestors = [
        lit("holding", &["arm", "bottle"]),
        lit("on", &["bottle", "counter_spot"]),
    ];
    let req = AssignRequest {
        condition: lit("on", &["bottle", "counter"]),
        requester: d.robot("arm"),
        ancestors: &ancestors,
        view: &view,
        load: &[0, 0],
        alive: &[],
        protected: &[],
    };
    bencher.bench_local(|| {
        let mut reasoner = SymbolicReasoner::new(planner.clone());
        black_box(reasoner.assign(black_box(&req)).expect("the rover can"))
    });
}
