//! Sight: rooms, closed containers, carried things; and the sim's clock,
//! action checks and randomization.

use hbt_protocol::load::{LoadOptions, load_scenario_text};
use hbt_protocol::message::{ActionCommand, ActionHandle, ActionState};
use hbt_protocol::{Atom, GroundAction, RobotIdx, Scenario};
use hbt_sim::Sim;
use std::sync::Arc;

const KIND: &str = r#"
kind = "walker"
types = ["robot", "place", "item", "room"]
predicates = ["at(robot, place)", "on(item, place)", "closed(place)", "in_room(place, room)", "holding(robot, item)"]

[[action]]
name = "Open"
params = ["?c - place"]
pre = ["at(?self, ?c)", "closed(?c)"]
del = ["closed(?c)"]
duration = 2

[[action]]
name = "Drop"
params = ["?o - item", "?p - place"]
pre = ["holding(?self, ?o)", "at(?self, ?p)"]
add = ["on(?o, ?p)"]
del = ["holding(?self, ?o)"]

[[action]]
name = "Walk"
params = ["?from - place", "?to - place"]
pre = ["at(?self, ?from)"]
add = ["at(?self, ?to)"]
del = ["at(?self, ?from)"]
"#;

const SCN: &str = r#"
name = "sight"
objects = ["kitchen hall - room", "fridge table - place", "sofa - place", "apple milk - item", "ball - item"]
init = ["in_room(fridge, kitchen)", "in_room(table, kitchen)", "in_room(sofa, hall)",
        "at(a, table)", "at(b, sofa)", "on(milk, fridge)", "closed(fridge)", "on(apple, table)", "holding(b, ball)"]
goal = ["on(apple, table)"]
[[robot]]
name = "a"
kind = "walker"
[[robot]]
name = "b"
kind = "walker"
[observation]
located = ["on", "at"]
carried = ["holding"]
closed = "closed"
room = "in_room"
"#;

fn load(text: &str) -> Arc<Scenario> {
    Arc::new(
        load_scenario_text(
            "s.toml".into(),
            text.into(),
            LoadOptions {
                builtin_kinds: &[("walker", KIND)],
                ..Default::default()
            },
        )
        .unwrap(),
    )
}

fn names(s: &Scenario, sim: &Sim, r: u16) -> Vec<String> {
    sim.observe(RobotIdx(r))
        .visible
        .iter()
        .map(|o| s.domain.obj_name(*o).to_string())
        .collect()
}

#[test]
fn robots_see_their_room_but_not_inside_closed_things() {
    let s = load(SCN);
    let sim = Sim::new(s.clone(), 0);
    assert_eq!(
        names(&s, &sim, 0),
        vec!["a", "kitchen", "fridge", "table", "apple"]
    );
    assert_eq!(names(&s, &sim, 1), vec!["b", "hall", "sofa", "ball"]);
    let obs = sim.observe(RobotIdx(0));
    let txt: Vec<String> = obs.atoms.iter().map(|a| s.domain.fmt_atom(a)).collect();
    assert!(
        txt.contains(&"closed(fridge)".to_string()) && txt.contains(&"on(apple, table)".to_string()),
        "{txt:?}"
    );
    assert!(
        !txt.iter().any(|t| t.contains("milk") || t.contains("in_room")),
        "hidden and static atoms stay out: {txt:?}"
    );
}

#[test]
fn opening_reveals_and_actions_take_their_duration() {
    let s = load(&SCN.replace("\"at(a, table)\"", "\"at(a, fridge)\""));
    let mut sim = Sim::new(s.clone(), 0);
    let open = GroundAction {
        robot: RobotIdx(0),
        schema: 0,
        args: vec![s.domain.object("a").unwrap(), s.domain.object("fridge").unwrap()],
    };
    sim.on_command(ActionCommand::Start {
        robot: RobotIdx(0),
        handle: ActionHandle(1),
        action: open.clone(),
    });
    sim.end_tick();
    assert!(
        sim.tick_msg(RobotIdx(0)).statuses.is_empty(),
        "2 ticks: still running"
    );
    assert!(!names(&s, &sim, 0).contains(&"milk".to_string()));
    sim.end_tick();
    let st = sim.tick_msg(RobotIdx(0)).statuses;
    assert_eq!(st.len(), 1);
    assert_eq!(st[0].state, ActionState::Success);
    assert!(names(&s, &sim, 0).contains(&"milk".to_string()));
    // Opening it again: the precondition no longer holds, checked at start.
    sim.on_command(ActionCommand::Start {
        robot: RobotIdx(0),
        handle: ActionHandle(2),
        action: open,
    });
    let st = sim.tick_msg(RobotIdx(0)).statuses;
    assert_eq!(st[0].state, ActionState::Failure);
    assert!(
        st[0]
            .reason
            .as_deref()
            .unwrap()
            .contains("closed(fridge) does not hold")
    );
}

#[test]
fn randomization_is_seeded_and_replaces_the_atom() {
    let text = format!("{SCN}\n[[randomize]]\natom = \"on(apple, ?)\"\nchoices = [\"table\", \"sofa\"]\n");
    let s = load(&text);
    let on = |sim: &Sim| {
        sim.state()
            .iter()
            .filter(|a: &Atom| s.domain.fmt_atom(a).starts_with("on(apple"))
            .map(|a| s.domain.fmt_atom(&a))
            .collect::<Vec<_>>()
    };
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..16 {
        let a = on(&Sim::new(s.clone(), seed));
        assert_eq!(a.len(), 1, "exactly one position: {a:?}");
        assert_eq!(a, on(&Sim::new(s.clone(), seed)), "same seed, same draw");
        seen.insert(a[0].clone());
    }
    assert_eq!(seen.len(), 2, "both choices drawn over 16 seeds");
}
