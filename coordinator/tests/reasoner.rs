//! The symbolic reasoner's choice on the shipped robot files: the right robot
//! and action, the queued-work rule, and a clear reason when nobody can.

use hbt_coordinator::{AssignRequest, Reasoner, SymbolicReasoner};
use hbt_planning::Planner;
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use hbt_protocol::{Literal, Scenario};
use std::path::PathBuf;
use std::sync::Arc;

fn load(text: String) -> Scenario {
    // Anchored in deploy/scenarios so the shipped robot files are found on disk.
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/test.toml");
    load_scenario_text(path, text, LoadOptions::default()).unwrap()
}

fn cafe() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/cafe.toml"
    ))
    .unwrap()
}

fn lit(s: &Scenario, text: &str) -> Literal {
    s.domain.parse_literal(text).unwrap()
}

fn setup(s: &Scenario) -> (SymbolicReasoner, hbt_protocol::AtomSet) {
    let mut state = s.domain.empty_set();
    for a in &s.init {
        state.insert(a);
    }
    let planner = Arc::new(Planner::with_statics(s.domain.clone(), &s.init).unwrap());
    (SymbolicReasoner::new(planner), state)
}

#[test]
fn cafe_hand_over_goes_to_the_rover() {
    let s = load(cafe());
    let (mut r, view) = setup(&s);
    let anc = [
        lit(&s, "holding(arm, bottle)"),
        lit(&s, "on(bottle, counter_spot)"),
    ];
    let req = AssignRequest {
        condition: lit(&s, "on(bottle, counter)"),
        requester: s.domain.robot("arm"),
        ancestors: &anc,
        view: &view,
        load: &[0, 0],
        alive: &[],
        protected: &[],
    };
    let a = r.assign(&req).unwrap();
    assert_eq!(s.domain.fmt_action(&a.action), "rover.PutOn(bottle, counter)");
    // Grab, move with the bottle, put on; the move to the human first: 4 actions.
    assert_eq!(a.cost, 4);
    assert_eq!(s.domain.fmt_lit(&a.pre[0]), "holding(rover, bottle)");
    // The goal itself is the arm's: only it reaches the spot.
    let req = AssignRequest {
        condition: lit(&s, "on(bottle, counter_spot)"),
        requester: None,
        ancestors: &[],
        ..req
    };
    assert_eq!(s.domain.robots[r.assign(&req).unwrap().robot.index()].name, "arm");
}

#[test]
fn a_robot_with_queued_work_is_passed_over() {
    let text = cafe()
        .replace(
            "\"at(rover, dock)\",",
            "\"at(rover, dock)\", \"at(rover2, dock)\", \"handempty(rover2)\",",
        )
        .replace(
            "[[randomize]]",
            "[[robot]]\nname = \"rover2\"\nkind = \"quadruped\"\n\n[[randomize]]",
        );
    let s = load(text);
    let (mut r, view) = setup(&s);
    let anc = [lit(&s, "holding(arm, bottle)")];
    let mut req = AssignRequest {
        condition: lit(&s, "on(bottle, counter)"),
        requester: s.domain.robot("arm"),
        ancestors: &anc,
        view: &view,
        load: &[0, 0, 0],
        alive: &[],
        protected: &[],
    };
    // Equal cost: the earlier robot.
    assert_eq!(
        s.domain.robots[r.assign(&req).unwrap().robot.index()].name,
        "rover"
    );
    req.load = &[0, 3, 0];
    assert_eq!(
        s.domain.robots[r.assign(&req).unwrap().robot.index()].name,
        "rover2"
    );
}

#[test]
fn nobody_can_gives_the_reason() {
    let s = load(cafe().replace("\"reaches(arm, counter_spot)\",", ""));
    let (mut r, view) = setup(&s);
    let req = AssignRequest {
        condition: lit(&s, "on(bottle, counter_spot)"),
        requester: None,
        ancestors: &[],
        view: &view,
        load: &[0, 0],
        alive: &[],
        protected: &[],
    };
    let e = r.assign(&req).unwrap_err().to_string();
    assert!(
        e.contains("on(bottle, counter_spot) could only come from arm.PutOn"),
        "{e}"
    );
    assert!(e.contains("reaches(arm, counter_spot)"), "{e}");
    // A predicate no action changes at all.
    let req = AssignRequest {
        condition: lit(&s, "reaches(arm, human)"),
        ..req
    };
    let e = r.assign(&req).unwrap_err().to_string();
    assert!(
        e.contains("no action of any robot has reaches(arm, human) among its effects"),
        "{e}"
    );
}

/// The café with `extra` more rovers, idle at the entrance and the dock in
/// turn (neither nearer the bottle, at the human, than the first rover).
fn cafe_with_rovers(extra: usize) -> Scenario {
    let places = ["entrance", "dock"];
    let mut facts = String::from("\"at(rover, dock)\",");
    let mut robots = String::new();
    for i in 0..extra {
        facts += &format!(" \"at(rover{i}, {})\", \"handempty(rover{i})\",", places[i % 2]);
        robots += &format!("[[robot]]\nname = \"rover{i}\"\nkind = \"quadruped\"\n\n");
    }
    load(
        cafe()
            .replace("\"at(rover, dock)\",", &facts)
            .replace("[[randomize]]", &format!("{robots}[[randomize]]")),
    )
}

#[test]
fn idle_robots_change_neither_the_choice_nor_its_cost() {
    let base = cafe_with_rovers(0);
    let (mut r, view) = setup(&base);
    let anc = [lit(&base, "holding(arm, bottle)")];
    let req = AssignRequest {
        condition: lit(&base, "on(bottle, counter)"),
        requester: base.domain.robot("arm"),
        ancestors: &anc,
        view: &view,
        load: &[0, 0],
        alive: &[],
        protected: &[],
    };
    let alone = r.assign(&req).unwrap();
    // The arm's remainder after any helper's put is at least its grab.
    assert_eq!(
        hbt_coordinator::remainder::remainder_lower_bound(
            &Planner::with_statics(base.domain.clone(), &base.init).unwrap(),
            &req
        ),
        1
    );
    for extra in [3, 12] {
        let s = cafe_with_rovers(extra);
        let (mut r, view) = setup(&s);
        let anc = [lit(&s, "holding(arm, bottle)")];
        let idle = vec![0; s.domain.robots.len()];
        let mut busy = idle.clone();
        busy[s.domain.robot("rover").unwrap().index()] = 5;
        let mut req = AssignRequest {
            condition: lit(&s, "on(bottle, counter)"),
            requester: s.domain.robot("arm"),
            ancestors: &anc,
            view: &view,
            load: &idle,
            alive: &[],
            protected: &[],
        };
        let a = r.assign(&req).unwrap();
        assert_eq!(
            s.domain.robots[a.robot.index()].name,
            "rover",
            "{extra} more rovers"
        );
        assert_eq!(
            s.domain.fmt_action(&a.action),
            base.domain.fmt_action(&alone.action)
        );
        assert_eq!(a.cost, alone.cost);
        // The first rover busy: the earliest idle one that finishes as early,
        // and none is left unvalued that would have finished earlier.
        req.load = &busy;
        let b = r.assign(&req).unwrap();
        assert_eq!(
            s.domain.robots[b.robot.index()].name,
            "rover0",
            "{extra} more rovers"
        );
        assert_eq!(b.cost, alone.cost);
    }
}
