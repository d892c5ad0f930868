//! One symbolic assignment (`cargo bench -p hbt-coordinator --bench
//! assign`): who brings the bottle to the counter in the café, a fresh
//! reasoner each time (the planner keeps the view's costs, as in a run).
//! Goal: under 100 us. `cafe_with_idle_rovers`: the same with N more
//! rovers, each idle at a spot of its own; the spots are alike, so the
//! rovers are one candidate (`hbt_planning::symmetry`) and what grows is
//! the world's places (each one more place to move from).
//! `cafe_with_idle_rovers_at_one_spot`: N more rovers idle at one spot, the
//! places the same: more idle robots should cost nothing but reading the
//! view.

use divan::{Bencher, black_box};
use hbt_coordinator::{AssignRequest, Reasoner, SymbolicReasoner};
use hbt_planning::Planner;
use hbt_protocol::load::{LoadOptions, load_scenario, load_scenario_text};
use hbt_protocol::{Atom, Literal};
use std::sync::Arc;

fn main() {
    divan::main();
}

/// The café (or `text`, a variant of it) loaded, its start as the view,
/// and its planner.
fn world(text: Option<String>) -> (Arc<hbt_protocol::Domain>, hbt_protocol::AtomSet, Arc<Planner>) {
    let path = std::path::Path::new(CAFE);
    let s = match text {
        None => load_scenario(path, LoadOptions::default()),
        Some(t) => load_scenario_text(path.to_path_buf(), t, LoadOptions::default()),
    }
    .expect("the café loads with its robot files");
    let d = s.domain.clone();
    let mut view = d.empty_set();
    for a in &s.init {
        view.insert(a);
    }
    let planner = Arc::new(Planner::with_statics(d.clone(), &s.init).expect("plannable"));
    (d, view, planner)
}

/// A positive literal of the café's vocabulary.
fn lit(d: &hbt_protocol::Domain, p: &str, a: &[&str]) -> Literal {
    Literal::pos(Atom::new(
        d.predicate(p).expect("a predicate of the café"),
        &a.iter()
            .map(|o| d.object(o).expect("an object of the café"))
            .collect::<Vec<_>>(),
    ))
}

const CAFE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/scenarios/cafe.toml");

#[divan::bench]
fn cafe_from_scratch(bencher: Bencher) {
    let (d, view, planner) = world(None);
    let lit = |p: &str, a: &[&str]| lit(&d, p, a);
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

#[divan::bench(args = [0, 8, 32, 128])]
fn cafe_with_idle_rovers(bencher: Bencher, idle: usize) {
    cafe_with_idle(bencher, idle, idle);
}

#[divan::bench(args = [0, 8, 32, 128])]
fn cafe_with_idle_rovers_at_one_spot(bencher: Bencher, idle: usize) {
    cafe_with_idle(bencher, idle, 1);
}

/// The café with `idle` more rovers spread over `spots` more places.
fn cafe_with_idle(bencher: Bencher, idle: usize, spots: usize) {
    let text = std::fs::read_to_string(CAFE).expect("the café's file");
    let spots: Vec<String> = (0..spots).map(|i| format!("spot{i}")).collect();
    let mut facts = String::from("\"at(rover, dock)\",");
    let mut robots = String::new();
    for i in 0..idle {
        let spot = &spots[i % spots.len()];
        facts += &format!(" \"at(idle{i}, {spot})\", \"handempty(idle{i})\",");
        robots += &format!("[[robot]]\nname = \"idle{i}\"\nkind = \"quadruped\"\n\n");
    }
    let text = text
        .replace("\"at(rover, dock)\",", &facts)
        .replace(
            "\"human dock entrance counter - place\",",
            &format!("\"human dock entrance counter {} - place\",", spots.join(" ")),
        )
        .replace("[[randomize]]", &format!("{robots}[[randomize]]"));
    let (d, view, planner) = world(Some(text));
    let lit = |p: &str, a: &[&str]| lit(&d, p, a);
    let ancestors = [lit("holding", &["arm", "bottle"])];
    let load = vec![0; d.robots.len()];
    let req = AssignRequest {
        condition: lit("on", &["bottle", "counter"]),
        requester: d.robot("arm"),
        ancestors: &ancestors,
        view: &view,
        load: &load,
        alive: &[],
        protected: &[],
    };
    bencher.bench_local(|| {
        let mut reasoner = SymbolicReasoner::new(planner.clone());
        black_box(reasoner.assign(black_box(&req)).expect("a rover can"))
    });
}
