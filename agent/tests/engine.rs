//! The tick engine's semantics: each composite with Success/Failure/Running
//! children, failure causes, durative actions and halting.

use hbt_agent::{Engine, RobotAdapter};
use hbt_protocol::message::{ActionHandle, ActionState};
use hbt_protocol::tree::NodeTag;
use hbt_protocol::{
    Atom, AtomSet, GroundAction, Literal, NodeId, NodeKind, ObjId, PredId, RobotIdx, Status, Subtree, Tree,
};
use std::collections::HashMap;
use std::sync::Arc;

/// Records what the engine asks of it; polls answer from `states` (Running by default).
#[derive(Default)]
struct Recorder {
    started: Vec<ActionHandle>,
    halted: Vec<ActionHandle>,
    polled: Vec<ActionHandle>,
    states: HashMap<ActionHandle, ActionState>,
}

impl RobotAdapter for Recorder {
    fn start(&mut self, h: ActionHandle, _: &GroundAction) {
        self.started.push(h);
    }
    fn poll(&mut self, h: ActionHandle) -> ActionState {
        self.polled.push(h);
        self.states.get(&h).copied().unwrap_or(ActionState::Running)
    }
    fn halt(&mut self, h: ActionHandle) {
        self.halted.push(h);
    }
}

/// Atoms p(k) for k in 0..8 over a domain with one unary predicate.
fn set(true_atoms: &[u16]) -> AtomSet {
    let ix = hbt_protocol::state::AtomIndexer::new(&[1], 8, 1 << 20).unwrap();
    let mut s = AtomSet::new(Arc::new(ix));
    for &k in true_atoms {
        s.insert(&atom(k));
    }
    s
}

fn atom(k: u16) -> Atom {
    Atom::new(PredId(0), &[ObjId(k)])
}

fn c(id: u64, k: u16) -> Subtree {
    Subtree::leaf(NodeId(id), NodeKind::Condition(Literal::pos(atom(k))))
}

fn act(id: u64) -> Subtree {
    Subtree::leaf(
        NodeId(id),
        NodeKind::Action(GroundAction {
            robot: RobotIdx(0),
            schema: 0,
            args: vec![ObjId(id as u16)],
        }),
    )
}

fn node(id: u64, kind: NodeKind, children: Vec<Subtree>) -> Subtree {
    Subtree {
        id: NodeId(id),
        kind,
        tag: NodeTag::None,
        children,
    }
}

fn tree(children: Vec<Subtree>) -> Tree {
    Tree::from_snapshot(1, &node(0, NodeKind::Sequence, children)).unwrap()
}

fn tick(t: &Tree, s: &AtomSet, a: &mut Recorder, e: &mut Engine) -> (Status, Option<NodeId>, u32) {
    let out = e.tick(t, s, a);
    (
        out.status.unwrap(),
        out.failure.map(|f| t.slot(f).id),
        out.visited,
    )
}

#[test]
fn sequence_fails_at_first_failure_and_skips_the_rest() {
    let t = tree(vec![c(1, 1), c(2, 2), c(3, 3)]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    assert_eq!(
        tick(&t, &set(&[1, 2, 3]), &mut a, &mut e),
        (Status::Success, None, 4)
    );
    assert_eq!(
        tick(&t, &set(&[1, 3]), &mut a, &mut e),
        (Status::Failure, Some(NodeId(2)), 3)
    );
    // An empty root Sequence succeeds.
    assert_eq!(tick(&tree(vec![]), &set(&[]), &mut a, &mut e).0, Status::Success);
}

#[test]
fn sequence_runs_with_a_running_child() {
    let t = tree(vec![c(1, 1), act(2), c(3, 3)]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    // The goal after the running one is planned ahead: visited, and its
    // failed condition given as the lookahead failure.
    let (st, _, visited) = tick(&t, &set(&[1]), &mut a, &mut e);
    assert_eq!((st, visited), (Status::Running, 4));
    assert_eq!(a.started.len(), 1);
}

#[test]
fn fallback_succeeds_on_first_success_and_reports_the_last_cause() {
    let t = tree(vec![node(
        10,
        NodeKind::Fallback,
        vec![c(1, 1), node(11, NodeKind::Sequence, vec![c(2, 2), act(3)])],
    )]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    assert_eq!(tick(&t, &set(&[1]), &mut a, &mut e).0, Status::Success);
    // c1 fails, the sequence fails at c2: the failure node is c2 (the one to extend).
    assert_eq!(
        tick(&t, &set(&[]), &mut a, &mut e),
        (Status::Failure, Some(NodeId(2)), 5)
    );
    // c2 holds: the action runs.
    assert_eq!(tick(&t, &set(&[2]), &mut a, &mut e).0, Status::Running);
}

#[test]
fn parallel_threshold() {
    let par = |k| {
        tree(vec![node(
            10,
            NodeKind::Parallel { success_threshold: k },
            vec![c(1, 1), c(2, 2), act(3)],
        )])
    };
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    // 2 of 3 needed: c1 and c2 hold -> Success, and the running action is halted.
    assert_eq!(tick(&par(2), &set(&[1, 2]), &mut a, &mut e).0, Status::Success);
    assert_eq!(a.halted.len(), 1);
    // 3 of 3 needed, c1 fails: the threshold cannot be met -> Failure with cause c1.
    let (st, cause, _) = tick(&par(3), &set(&[2]), &mut a, &mut e);
    assert_eq!((st, cause), (Status::Failure, Some(NodeId(1))));
    // 2 of 3, one success, the action runs -> Running.
    let mut e = Engine::new(0);
    assert_eq!(tick(&par(2), &set(&[1]), &mut a, &mut e).0, Status::Running);
}

#[test]
fn action_starts_once_then_polls_then_completes() {
    let t = tree(vec![act(1)]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    let s = set(&[]);
    assert_eq!(tick(&t, &s, &mut a, &mut e).0, Status::Running);
    assert_eq!(tick(&t, &s, &mut a, &mut e).0, Status::Running);
    assert_eq!((a.started.len(), a.polled.len()), (1, 1));
    let h = a.started[0];
    a.states.insert(h, ActionState::Success);
    assert_eq!(tick(&t, &s, &mut a, &mut e).0, Status::Success);
    // Finished: the next tick starts a new run under a new handle.
    assert_eq!(tick(&t, &s, &mut a, &mut e).0, Status::Running);
    assert_eq!(a.started.len(), 2);
    assert_ne!(a.started[1], h);
    a.states.insert(a.started[1], ActionState::Failure);
    let out = e.tick(&t, &s, &mut a);
    assert_eq!(out.status, Some(Status::Failure));
    assert_eq!(out.action_failures, vec![NodeId(1)]);
    assert_eq!(out.failure, None, "an action failure is no failure node");
}

#[test]
fn abandoned_branch_halts_its_running_action() {
    // Fallback(c1, act): while c1 is false the action runs; once c1 holds
    // (a disturbance, another robot) the action is no longer reached and halts.
    let t = tree(vec![node(10, NodeKind::Fallback, vec![c(1, 1), act(2)])]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    assert_eq!(tick(&t, &set(&[]), &mut a, &mut e).0, Status::Running);
    assert!(a.halted.is_empty());
    assert_eq!(tick(&t, &set(&[1]), &mut a, &mut e).0, Status::Success);
    assert_eq!(a.halted, a.started);
}

#[test]
fn conditions_are_reevaluated_every_tick() {
    let t = tree(vec![c(1, 1), act(2)]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    assert_eq!(tick(&t, &set(&[1]), &mut a, &mut e).0, Status::Running);
    // c1 was disturbed: the sequence fails there and halts the action.
    assert_eq!(
        tick(&t, &set(&[]), &mut a, &mut e),
        (Status::Failure, Some(NodeId(1)), 2)
    );
    assert_eq!(a.halted.len(), 1);
}

#[test]
fn wait_runs_until_its_condition_holds() {
    let w = Subtree::leaf(
        NodeId(1),
        NodeKind::Wait {
            condition: Literal::pos(atom(1)),
            delegation: hbt_protocol::tree::DelegationId(1),
            helper: RobotIdx(1),
        },
    );
    let t = tree(vec![w, c(2, 2)]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    assert_eq!(tick(&t, &set(&[2]), &mut a, &mut e).0, Status::Running);
    assert_eq!(tick(&t, &set(&[1, 2]), &mut a, &mut e).0, Status::Success);
}

#[test]
fn patch_removing_a_running_action_halts_it() {
    use hbt_protocol::{Patch, PatchId, PatchOp};
    let mut t = tree(vec![act(1)]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    tick(&t, &set(&[]), &mut a, &mut e);
    let applied = t
        .apply(&Patch {
            id: PatchId(9),
            base_version: 1,
            ops: vec![PatchOp::Remove { target: NodeId(1) }],
        })
        .unwrap();
    e.forget(&applied.removed, &mut a);
    assert_eq!(a.halted, a.started);
    assert_eq!(e.running().count(), 0);
}

#[test]
fn later_goals_are_planned_ahead_but_nothing_of_them_starts() {
    // The root Sequence runs its first action; the second, a later goal's,
    // is visited (planned) but not started.
    let t = tree(vec![act(2), act(3)]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    let (st, _, visited) = tick(&t, &set(&[]), &mut a, &mut e);
    assert_eq!((st, visited), (Status::Running, 3));
    assert_eq!(a.started.len(), 1);
}

#[test]
fn the_look_ahead_passes_later_goals_in_progress_up_to_its_depth() {
    // The current goal runs (1); later goals in progress (planned actions)
    // are passed up to `LOOKAHEAD_GOALS` of them; a goal done does not count.
    assert_eq!(hbt_agent::LOOKAHEAD_GOALS, 2);
    let failing = |goals: Vec<Subtree>| {
        let t = tree(goals);
        let (mut a, mut e) = (Recorder::default(), Engine::new(0));
        let out = e.tick(&t, &set(&[5]), &mut a);
        assert_eq!(out.status, Some(Status::Running));
        assert_eq!(a.started.len(), 1, "only the current goal acts");
        out.lookahead_failure.map(|f| t.slot(f).id)
    };
    assert_eq!(failing(vec![act(1), c(3, 3)]), Some(NodeId(3)));
    assert_eq!(failing(vec![act(1), act(2), c(3, 3)]), Some(NodeId(3)));
    assert_eq!(failing(vec![act(1), c(5, 5), act(2), c(3, 3)]), Some(NodeId(3)));
    assert_eq!(failing(vec![act(1), act(2), act(4), c(3, 3)]), None);
}

fn wait(id: u64, k: u16) -> Subtree {
    Subtree::leaf(
        NodeId(id),
        NodeKind::Wait {
            condition: Literal::pos(atom(k)),
            delegation: hbt_protocol::tree::DelegationId(1),
            helper: RobotIdx(1),
        },
    )
}

/// Ticks with work while waiting on: an action past a waiting step starts
/// unless it is in `refuse` (what `StartRules::while_waiting` would refuse);
/// returns the outcome and the conditions the last such check was given.
fn tick_waiting(
    t: &Tree,
    s: &AtomSet,
    a: &mut Recorder,
    e: &mut Engine,
    refuse: &[u16],
) -> (hbt_agent::engine::TickOutcome, Vec<Literal>) {
    let kept = std::cell::RefCell::new(Vec::new());
    let ok = |g: &GroundAction, keep: &[Literal]| {
        *kept.borrow_mut() = keep.to_vec();
        !refuse.contains(&g.args[0].0)
    };
    let rules = hbt_agent::engine::StartRules {
        may_start: &|_, _| true,
        while_waiting: Some(&ok),
    };
    let out = e.tick_with(t, s, a, rules, &Default::default());
    (out, kept.into_inner())
}

#[test]
fn a_step_that_waits_for_another_robot_stops_a_plain_sequence() {
    // Sequence(Wait p1, Fallback(p2, act 3)): the paper's Sequence stops at
    // the Wait; nothing past it is ticked.
    let t = tree(vec![
        wait(1, 1),
        node(10, NodeKind::Fallback, vec![c(2, 2), act(3)]),
    ]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    assert_eq!(tick(&t, &set(&[]), &mut a, &mut e).0, Status::Running);
    assert!(a.started.is_empty());
}

#[test]
fn a_robot_does_its_own_part_while_it_waits() {
    // Inside a goal: Sequence(c5, Wait p1, Fallback(p2, act 3), act 4). While
    // p1 is awaited the robot achieves p2 (act 3 starts), keeping what held
    // before: c5. Act 4, the step's own action, needs p1: it is reached only
    // once the Wait is over (here `refuse` stands for its unmet precondition).
    let inner = node(
        20,
        NodeKind::Sequence,
        vec![
            c(5, 5),
            wait(1, 1),
            node(10, NodeKind::Fallback, vec![c(2, 2), act(3)]),
            act(4),
        ],
    );
    let t = tree(vec![node(30, NodeKind::Fallback, vec![c(6, 6), inner])]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    let (out, kept) = tick_waiting(&t, &set(&[5]), &mut a, &mut e, &[4]);
    assert_eq!(out.status, Some(Status::Running));
    assert_eq!(out.failure, None, "the goal waits; it has not failed");
    assert_eq!(out.started.len(), 1);
    assert_eq!(out.started[0].0, NodeId(3));
    assert_eq!(kept, vec![Literal::pos(atom(5))]);
    // p2 done, still waiting: act 4 is reached and held back, unstarted.
    let (out, _) = tick_waiting(&t, &set(&[5, 2]), &mut a, &mut e, &[4]);
    assert!(out.started.is_empty());
    assert_eq!(
        a.halted, a.started,
        "act 3 is done with: halted as any abandoned branch"
    );
}

#[test]
fn a_condition_failing_past_a_wait_is_the_robots_to_fix_not_a_failure_node() {
    // Inside a goal, Sequence(Wait p1, c2): c2 fails while p1 is awaited. The
    // goal is not failing (it waits); c2 is given as `waiting_failure`, for
    // the robot to extend with its own actions.
    let inner = node(20, NodeKind::Sequence, vec![wait(1, 1), c(2, 2)]);
    let t = tree(vec![node(30, NodeKind::Fallback, vec![c(6, 6), inner])]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    let (out, _) = tick_waiting(&t, &set(&[]), &mut a, &mut e, &[]);
    assert_eq!(out.status, Some(Status::Running));
    assert_eq!(out.failure, None);
    assert_eq!(out.waiting_failure.map(|s| t.slot(s).id), Some(NodeId(2)));
}

#[test]
fn a_later_goal_acts_while_the_first_waits_and_keeps_its_work() {
    // Root: goal A = Fallback(p6, Sequence(Fallback(p7, act 8) [its own
    // extension, done], Wait p1, c5)), goal B = Fallback(p2, act 3). A
    // waits: B acts meanwhile, keeping A's extension (p7), not p5, which A
    // needs only past its wait.
    let mut ext = node(11, NodeKind::Fallback, vec![c(7, 7), act(8)]);
    ext.tag = NodeTag::Expansion {
        condition: Literal::pos(atom(7)),
        by: hbt_protocol::tree::ExpandedBy::Local,
    };
    let a_goal = node(
        30,
        NodeKind::Fallback,
        vec![
            c(6, 6),
            node(20, NodeKind::Sequence, vec![ext, wait(1, 1), c(5, 5)]),
        ],
    );
    let b_goal = node(40, NodeKind::Fallback, vec![c(2, 2), act(3)]);
    let t = tree(vec![a_goal, b_goal]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    let (out, kept) = tick_waiting(&t, &set(&[7, 5]), &mut a, &mut e, &[]);
    assert_eq!(
        out.started.iter().map(|s| s.0).collect::<Vec<_>>(),
        vec![NodeId(3)]
    );
    assert_eq!(kept, vec![Literal::pos(atom(7))]);
    // Refused (it would undo what A keeps): B's action waits, unstarted.
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    let (out, _) = tick_waiting(&t, &set(&[7, 5]), &mut a, &mut e, &[3]);
    assert!(out.started.is_empty());
    assert_eq!(out.status, Some(Status::Running));
}

#[test]
fn the_later_steps_of_a_step_in_progress_are_planned_not_started() {
    // Inside a goal: Sequence(Fallback(p1, act 3), c2, act 4). While act 3
    // runs, c2 (a later step) is checked: it fails, and is given as
    // `step_lookahead` for the robot to plan or ask help for now; act 4 does
    // not start.
    let inner = node(
        20,
        NodeKind::Sequence,
        vec![
            node(10, NodeKind::Fallback, vec![c(1, 1), act(3)]),
            c(2, 2),
            act(4),
        ],
    );
    let t = tree(vec![node(30, NodeKind::Fallback, vec![c(6, 6), inner])]);
    let (mut a, mut e) = (Recorder::default(), Engine::new(0));
    let out = e.tick(&t, &set(&[]), &mut a);
    assert_eq!(out.status, Some(Status::Running));
    assert_eq!(
        out.started.iter().map(|s| s.0).collect::<Vec<_>>(),
        vec![NodeId(3)]
    );
    assert_eq!(out.step_lookahead.map(|s| t.slot(s).id), Some(NodeId(2)));
    assert_eq!(out.failure, None);
}
