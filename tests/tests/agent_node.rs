//! A robot's node without processes: joins and ticks taken once, a patch that
//! comes again acknowledged but not applied twice, the last message sent
//! again when Alex comes back, the final tree at the end, and the silence
//! that ends a robot. Time is given, never slept.

use hbt_agent::{AgentNode, AgentNodeConfig, AgentNodeError, AgentOutput, SimAdapter};
use hbt_protocol::keys::Keys;
use hbt_protocol::message::{Message, MissionEnd, TreeState};
use hbt_protocol::{RobotIdx, Tree};
use std::time::{Duration, Instant};

const TIMEOUT: Duration = Duration::from_secs(10);
const GRACE: Duration = Duration::from_secs(3);

fn keys() -> Keys {
    Keys::new("m").unwrap()
}

/// The café's arm on a node, its world and Alex beside it (in-process).
fn arm_node(t0: Instant) -> (AgentNode<SimAdapter>, hbt_deploy::mission::Team) {
    let (scn, team) = hbt_tests::cafe_initialized();
    (node_for(&scn, t0), team)
}

fn node_for(scn: &hbt_protocol::Scenario, t0: Instant) -> AgentNode<SimAdapter> {
    let cfg = AgentNodeConfig {
        timeout: TIMEOUT,
        grace: GRACE,
        trace: false,
        publish_trace: false,
    };
    AgentNode::new(
        scn.domain.clone(),
        "arm",
        SimAdapter::new(RobotIdx(0)),
        keys(),
        cfg,
        t0,
    )
    .unwrap()
}

fn outputs(n: &mut AgentNode<SimAdapter>) -> Vec<AgentOutput> {
    std::iter::from_fn(|| n.poll_output()).collect()
}

/// The (key, message) pairs among `out`.
fn sends(out: &[AgentOutput]) -> Vec<(String, Message)> {
    out.iter()
        .filter_map(|o| match o {
            AgentOutput::Send { key, msg } => Some((key.clone(), msg.clone())),
            _ => None,
        })
        .collect()
}

fn empty_tree() -> TreeState {
    TreeState {
        robot: RobotIdx(0),
        version: 0,
        tree: Tree::new().snapshot(),
        includes: vec![],
    }
}

/// The arm joined: its join went to Alex on its report key.
fn joined(n: &mut AgentNode<SimAdapter>, team: &hbt_deploy::mission::Team, t: Instant) {
    let k = keys();
    let join = Message::Join(team.sim.join_msg(RobotIdx(0)));
    n.handle_message(&k.robot("arm", "tick"), &join, t)
        .unwrap()
        .unwrap();
    let out = outputs(n);
    assert_eq!(
        out,
        vec![AgentOutput::FetchTree {
            key: k.robot("arm", "tree")
        }],
        "the join waits for Alex's tree"
    );
    n.tree_fetched(&empty_tree()).unwrap();
    let out = sends(&outputs(n));
    assert_eq!(out.len(), 1);
    assert!(out[0].0 == k.robot("arm", "report") && matches!(out[0].1, Message::Join(_)));
}

#[test]
fn a_join_and_a_tick_are_taken_once() {
    let t0 = Instant::now();
    let k = keys();
    let (mut n, mut team) = arm_node(t0);
    joined(&mut n, &team, t0);
    let join = Message::Join(team.sim.join_msg(RobotIdx(0)));
    let again = n.handle_message(&k.robot("arm", "tick"), &join, t0).unwrap();
    assert_eq!(again, Err("a join of an epoch already joined (a duplicate)"));

    let tick = Message::Tick(team.sim.tick_msg(RobotIdx(0)));
    n.handle_message(&k.robot("arm", "tick"), &tick, t0)
        .unwrap()
        .unwrap();
    let out = outputs(&mut n);
    // Its tree is whole (no failure node): the tick gives a command batch and a report, nothing more.
    assert_eq!(out.len(), 2, "{out:?}");
    let first = sends(&out);
    let keys_sent: Vec<String> = first.iter().map(|(key, _)| key.clone()).collect();
    assert_eq!(keys_sent, vec![k.robot("arm", "cmd"), k.robot("arm", "report")]);
    // The same tick again (the sim sends it again to a robot whose link
    // went mid-tick): the same answer goes again, the tree not ticked twice.
    n.handle_message(&k.robot("arm", "tick"), &tick, t0)
        .unwrap()
        .unwrap();
    let out = outputs(&mut n);
    assert_eq!(sends(&out), first, "the same batch and report again");
    assert!(
        out.iter()
            .any(|o| matches!(o, AgentOutput::Note(x) if x.kind == hbt_protocol::note::NoteKind::TickAgain)),
        "{out:?}"
    );
    // Once the next tick is done, this one is a replay: refused.
    team.sim.end_tick();
    let next = Message::Tick(team.sim.tick_msg(RobotIdx(0)));
    n.handle_message(&k.robot("arm", "tick"), &next, t0)
        .unwrap()
        .unwrap();
    outputs(&mut n);
    let replay = n.handle_message(&k.robot("arm", "tick"), &tick, t0).unwrap();
    assert_eq!(replay, Err("a tick already done (stale or a duplicate)"));
    let elsewhere = n.handle_message(&k.robot("rover", "tick"), &tick, t0).unwrap();
    assert!(elsewhere.is_err(), "the arm's tick on another key is refused");
}

#[test]
fn a_patch_that_comes_again_is_acknowledged_not_applied_twice() {
    let t0 = Instant::now();
    let k = keys();
    let (scn, _) = hbt_tests::cafe_initialized();
    let mut team = hbt_deploy::mission::Team::assemble(&scn, 0).unwrap();
    let patches = team.alex.initialize().unwrap();
    let mut n = node_for(&scn, t0);
    joined(&mut n, &team, t0);
    let p = patches
        .iter()
        .find(|p| p.robot == RobotIdx(0))
        .expect("a patch for the arm");
    let msg = Message::Patch(p.clone());
    let mut acks = Vec::new();
    for _ in 0..2 {
        n.handle_message(&k.robot("arm", "patch"), &msg, t0)
            .unwrap()
            .unwrap();
        for (key, m) in sends(&outputs(&mut n)) {
            if let Message::Ack(a) = m {
                assert_eq!(key, k.robot("arm", "ack"));
                acks.push(a);
            }
        }
    }
    assert_eq!(acks.len(), 2, "both copies are acknowledged");
    assert_eq!(acks[0].result, acks[1].result, "with the same version");
    assert_eq!(n.agent().unwrap().duplicate_patches(), 1);
    let version = n.agent().unwrap().tree().version();
    let forged = n.handle_message(&k.robot("rover", "patch"), &msg, t0).unwrap();
    assert!(forged.is_err(), "the arm's patch on the rover's key is refused");
    assert_eq!(n.agent().unwrap().tree().version(), version);
}

#[test]
fn when_alex_comes_back_the_robot_sends_its_last_message_again() {
    let t0 = Instant::now();
    let k = keys();
    let (mut n, mut team) = arm_node(t0);
    joined(&mut n, &team, t0);
    n.handle_presence(&k.alive("alex"), true, t0);
    assert!(
        outputs(&mut n).is_empty(),
        "Alex seen for the first time: nothing again"
    );
    n.handle_presence(&k.alive("alex"), false, t0);
    n.handle_presence(&k.alive("alex"), true, t0);
    let again = sends(&outputs(&mut n));
    assert!(
        matches!(again.as_slice(), [(key, Message::Join(_))] if *key == k.robot("arm", "report")),
        "before a tick, the join again: {again:?}"
    );
    let tick = Message::Tick(team.sim.tick_msg(RobotIdx(0)));
    n.handle_message(&k.robot("arm", "tick"), &tick, t0)
        .unwrap()
        .unwrap();
    outputs(&mut n);
    n.handle_presence(&k.alive("alex"), false, t0);
    n.handle_presence(&k.alive("alex"), true, t0);
    let again = sends(&outputs(&mut n));
    assert!(
        matches!(again.as_slice(), [(_, Message::Report(r))] if r.tick == 0),
        "after a tick, its report: {again:?}"
    );
}

#[test]
fn the_end_sends_the_final_tree_and_finishes() {
    let t0 = Instant::now();
    let k = keys();
    let (mut n, team) = arm_node(t0);
    joined(&mut n, &team, t0);
    let end = Message::End(MissionEnd {
        success: true,
        reason: "done".into(),
        ticks: 0,
        actions: 0,
        actions_failed: 0,
        completed: vec![],
    });
    let wrong = n.handle_message(&k.robot("arm", "tick"), &end, t0).unwrap();
    assert!(wrong.is_err() && !n.finished(), "the end counts only on sim/end");
    n.handle_message(&k.sim_end(), &end, t0).unwrap().unwrap();
    assert!(n.finished());
    let out = sends(&outputs(&mut n));
    assert!(
        matches!(out.as_slice(), [(key, Message::FinalTree(f))] if *key == k.robot("arm", "final") && f.robot == RobotIdx(0))
    );
}

#[test]
fn silence_or_the_sim_gone_ends_the_robot_with_the_reason() {
    let t0 = Instant::now();
    let k = keys();
    let (mut n, _) = arm_node(t0);
    assert_eq!(n.poll_timeout(), t0 + TIMEOUT * 3);
    assert!(n.handle_timeout(t0 + TIMEOUT).is_ok(), "not yet");
    let e = n.handle_timeout(t0 + TIMEOUT * 3).unwrap_err();
    assert_eq!(
        e,
        AgentNodeError::Silence(format!(
            "timed out waiting for the sim on {} (is `hbt sim` running?)",
            k.robot("arm", "tick")
        ))
    );

    let (mut n, _) = arm_node(t0);
    n.handle_presence(&k.alive("sim"), true, t0);
    n.handle_presence(&k.alive("sim"), false, t0);
    assert_eq!(
        n.poll_timeout(),
        t0 + GRACE,
        "the sim's grace, sooner than the silence"
    );
    let e = n.handle_timeout(t0 + GRACE).unwrap_err().to_string();
    assert!(e.starts_with("the sim has been gone for 3s"), "{e}");
}
