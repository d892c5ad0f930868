//! Independent extension and call_help through the agent role, on a real
//! (inline) domain: failure nodes are extended with the robot's own actions,
//! reported once, and what it cannot do becomes a call for help.

use hbt_agent::{Agent, SimAdapter};
use hbt_planning::Planner;
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use hbt_protocol::message::{Observation, PatchMsg, TickMsg};
use hbt_protocol::tree::NodeTag;
use hbt_protocol::{
    NodeId, NodeKind, Patch, PatchError, PatchId, PatchOp, RobotIdx, Scenario, Status, Subtree,
};
use std::sync::Arc;

const MOVER: &str = r#"
kind = "mover"
types = ["robot", "place", "item"]
predicates = ["at(robot, place)", "on(item, place)", "holding(robot, item)", "handempty(robot)", "lit(place)"]

[[action]]
name = "Move"
params = ["?from - place", "?to - place"]
pre = ["at(?self, ?from)"]
add = ["at(?self, ?to)"]
del = ["at(?self, ?from)"]

[[action]]
name = "Grab"
params = ["?o - item", "?p - place"]
pre = ["at(?self, ?p)", "on(?o, ?p)", "handempty(?self)"]
add = ["holding(?self, ?o)"]
del = ["on(?o, ?p)", "handempty(?self)"]
"#;

const SCN: &str = r#"
name = "t"
objects = ["a b - place", "box - item"]
init = ["at(r1, a)", "on(box, b)", "handempty(r1)"]
goal = ["holding(r1, box)"]
[[robot]]
name = "r1"
kind = "mover"
"#;

fn setup() -> (Scenario, Agent<SimAdapter>) {
    let s = load_scenario_text(
        "t.toml".into(),
        SCN.into(),
        LoadOptions {
            builtin_kinds: &[("mover", MOVER)],
            ..Default::default()
        },
    )
    .unwrap();
    let planner = Arc::new(Planner::new(s.domain.clone(), s.domain.empty_set()).unwrap());
    let agent = Agent::new(RobotIdx(0), planner, SimAdapter::new(RobotIdx(0)));
    (s, agent)
}

fn tick_msg(s: &Scenario, tick: u64, atoms: &[&str]) -> TickMsg {
    let d = &s.domain;
    let atoms = atoms
        .iter()
        .map(|t| {
            let (p, rest) = t.split_once('(').unwrap();
            let args: Vec<_> = rest
                .trim_end_matches(')')
                .split(", ")
                .map(|a| d.object(a).unwrap())
                .collect();
            hbt_protocol::Atom::new(d.predicate(p).unwrap(), &args)
        })
        .collect();
    TickMsg {
        tick,
        observation: Observation {
            robot: RobotIdx(0),
            tick,
            visible: (0..d.objects.len() as u16).map(hbt_protocol::ObjId).collect(),
            atoms,
        },
        statuses: vec![],
        protect: vec![],
    }
}

fn goal_patch(s: &Scenario, goal: &str) -> PatchMsg {
    let g = s.goal[0];
    let _ = goal;
    PatchMsg {
        robot: RobotIdx(0),
        act_now: None,
        patch: Patch {
            id: PatchId(1),
            base_version: 0,
            ops: vec![PatchOp::Insert {
                parent: NodeId::ROOT,
                index: 0,
                subtree: Subtree {
                    id: NodeId(1),
                    kind: NodeKind::Condition(g),
                    tag: NodeTag::Goal,
                    children: vec![],
                },
            }],
        },
    }
}

#[test]
fn extends_locally_until_an_action_runs() {
    let (s, mut agent) = setup();
    assert!(agent.on_patch(&goal_patch(&s, "holding(r1, box)")).result.is_ok());
    let rep = agent.on_tick(&tick_msg(&s, 0, &["at(r1, a)", "on(box, b)", "handempty(r1)"]));
    let d = &s.domain;
    let failures: Vec<String> = rep.failures.iter().map(|f| d.fmt_lit(&f.condition)).collect();
    assert_eq!(failures, vec!["holding(r1, box)", "at(r1, b)"]);
    let actions: Vec<String> = rep.local.iter().map(|l| d.fmt_action(&l.action)).collect();
    assert_eq!(actions, vec!["r1.Grab(box, b)", "r1.Move(a, b)"]);
    assert!(rep.call_help.is_empty());
    assert_eq!(rep.status, Status::Running);
    assert_eq!(rep.started.len(), 1);
    assert_eq!(d.fmt_action(&rep.started[0]), "r1.Move(a, b)");
    // Version: goal patch + two local extensions.
    assert_eq!(rep.tree_version, 3);
    // Same world next tick: nothing new to report (each failure node once).
    let rep = agent.on_tick(&tick_msg(&s, 1, &["at(r1, a)", "on(box, b)", "handempty(r1)"]));
    assert!(rep.failures.is_empty() && rep.local.is_empty());
    assert_eq!(
        agent.adapter_mut().take_commands().len(),
        1,
        "one start, no restart"
    );
}

#[test]
fn cannot_achieve_means_call_help_once() {
    let (s, mut agent) = setup();
    agent.on_patch(&goal_patch(&s, "holding(r1, box)"));
    // The box is nowhere the robot knows of, and no robot of the team can put
    // it anywhere: every Grab has an unreachable precondition, so the robot
    // does not extend and asks for help with the goal itself.
    let rep = agent.on_tick(&tick_msg(&s, 0, &["at(r1, a)", "handempty(r1)"]));
    assert_eq!(rep.call_help.len(), 1);
    let d = &s.domain;
    assert_eq!(d.fmt_lit(&rep.call_help[0].condition), "holding(r1, box)");
    assert!(rep.call_help[0].ancestors.is_empty());
    assert!(rep.local.is_empty());
    assert_eq!(rep.status, Status::Failure);
    let rep = agent.on_tick(&tick_msg(&s, 1, &["at(r1, a)", "handempty(r1)"]));
    assert!(rep.call_help.is_empty(), "asked once");
}

#[test]
fn refuses_foreign_actions_and_stale_patches() {
    let (s, mut agent) = setup();
    let bad = PatchMsg {
        robot: RobotIdx(0),
        act_now: None,
        patch: Patch {
            id: PatchId(5),
            base_version: 0,
            ops: vec![PatchOp::Insert {
                parent: NodeId::ROOT,
                index: 0,
                subtree: Subtree::leaf(
                    NodeId(7),
                    NodeKind::Action(hbt_protocol::GroundAction {
                        robot: RobotIdx(0),
                        schema: 9,
                        args: vec![],
                    }),
                ),
            }],
        },
    };
    assert!(matches!(
        agent.on_patch(&bad).result,
        Err(PatchError::ForeignAction { .. })
    ));
    assert_eq!(agent.tree().version(), 0);
    let mut stale = goal_patch(&s, "");
    stale.patch.base_version = 3;
    assert!(matches!(
        agent.on_patch(&stale).result,
        Err(PatchError::Stale { .. })
    ));
}
