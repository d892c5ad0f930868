//! A robot on its executor (`ExecAdapter`) as a node, without processes:
//! the start goes out as the protocol's JSON, the executor's status and
//! perception come back into the robot's tick and on to the clock, a report that is
//! not valid is refused with the field at fault, and an executor that says
//! nothing fails the action. Time is given, never slept.

use hbt_agent::{AgentNode, AgentNodeConfig, AgentOutput, ExecAdapter};
use hbt_protocol::keys::Keys;
use hbt_protocol::message::{Embodied, Message, TreeState};
use hbt_protocol::{GroundAction, NodeId, NodeKind, RobotIdx, Subtree, Tree};
use std::time::{Duration, Instant};

const EXEC_TIMEOUT: Duration = Duration::from_secs(3);

fn keys() -> Keys {
    Keys::new("m").unwrap()
}

fn outputs(n: &mut AgentNode<ExecAdapter>) -> Vec<AgentOutput> {
    std::iter::from_fn(|| n.poll_output()).collect()
}

/// The JSON objects the node gave for the executor, with their keys.
fn to_executor(out: &[AgentOutput]) -> Vec<(String, serde_json::Value)> {
    out.iter()
        .filter_map(|o| match o {
            AgentOutput::ToExecutor { key, payload } => Some((
                key.clone(),
                serde_json::from_str(payload).expect("JSON for the executor"),
            )),
            _ => None,
        })
        .collect()
}

/// What the node's tick batch passed on to the clock.
fn embodied(out: &[AgentOutput]) -> Vec<Embodied> {
    out.iter()
        .find_map(|o| match o {
            AgentOutput::Send {
                msg: Message::Commands(c),
                ..
            } => Some(c.embodied.clone()),
            _ => None,
        })
        .expect("a command batch")
}

/// The café's rover on its executor, joined, with a tree of one action:
/// `rover.MoveToNoObject(human)`.
fn rover(t0: Instant) -> (AgentNode<ExecAdapter>, hbt_deploy::mission::Team) {
    let (scn, team) = hbt_tests::cafe_initialized();
    let d = scn.domain.clone();
    let cfg = AgentNodeConfig {
        timeout: Duration::from_secs(10),
        grace: Duration::from_secs(3),
        trace: false,
        publish_trace: false,
    };
    let adapter = ExecAdapter::new(d.clone(), EXEC_TIMEOUT, t0);
    let mut n = AgentNode::new(d.clone(), "rover", adapter, keys(), cfg, t0).unwrap();
    let join = Message::Join(team.sim.join_msg(RobotIdx(1)));
    n.handle_message(&keys().robot("rover", "tick"), &join, t0)
        .unwrap()
        .unwrap();
    let out = outputs(&mut n);
    let sync = to_executor(&out);
    assert_eq!(sync.len(), 1, "{out:?}");
    assert_eq!(sync[0].0, "hbt/m/robot/rover/exec/command");
    assert_eq!(sync[0].1, serde_json::json!({"v": 1, "type": "sync"}));
    let kind = d.robot_kind(RobotIdx(1));
    let schema = kind
        .actions
        .iter()
        .position(|a| a.name == "MoveToNoObject")
        .unwrap() as u16;
    let me = d.robots[1].object;
    let action = GroundAction {
        robot: RobotIdx(1),
        schema,
        args: vec![me, d.object("human").unwrap()],
    };
    // Sequence(Fallback(at(rover, human), rover.MoveToNoObject(human))).
    let mut tree = Tree::new().snapshot();
    let there = hbt_protocol::Literal::pos(hbt_protocol::Atom::new(
        d.predicate("at").unwrap(),
        &[me, d.object("human").unwrap()],
    ));
    let base = tree.id.0;
    tree.children.push(Subtree {
        id: NodeId(base + 1),
        kind: NodeKind::Fallback,
        tag: hbt_protocol::tree::NodeTag::None,
        children: vec![
            Subtree::leaf(NodeId(base + 2), NodeKind::Condition(there)),
            Subtree::leaf(NodeId(base + 3), NodeKind::Action(action)),
        ],
    });
    let state = TreeState {
        robot: RobotIdx(1),
        version: 1,
        tree,
        includes: vec![],
    };
    n.tree_fetched(&state).unwrap();
    outputs(&mut n);
    (n, team)
}

fn tick(
    n: &mut AgentNode<ExecAdapter>,
    team: &mut hbt_deploy::mission::Team,
    at: Instant,
) -> Vec<AgentOutput> {
    team.sim.end_tick();
    let t = Message::Tick(team.sim.tick_msg(RobotIdx(1)));
    n.handle_message(&keys().robot("rover", "tick"), &t, at)
        .unwrap()
        .unwrap();
    outputs(n)
}

#[test]
fn a_start_goes_to_the_executor_and_its_words_come_back_into_the_tick() {
    let t0 = Instant::now();
    let (mut n, mut team) = rover(t0);
    let out = tick(&mut n, &mut team, t0);
    let sent = to_executor(&out);
    assert_eq!(sent.len(), 1, "{out:?}");
    let start = &sent[0].1;
    assert_eq!(start["type"], "start");
    assert_eq!(start["v"], 1);
    assert_eq!(start["action"], "MoveToNoObject");
    assert_eq!(start["args"], serde_json::json!(["human"]));
    let handle = start["handle"].as_u64().unwrap();
    assert!(matches!(embodied(&out)[..], [Embodied::Started { .. }]));

    // The executor perceives the robot at the human before the move's
    // status comes: the robot's own tree sees it at once (the condition
    // holds, the move's branch is abandoned and halted).
    let perception = br#"{"v":1,"type":"perception","atoms":[{"atom":"at(rover, human)","holds":true},{"atom":"at(rover, dock)","holds":false},{"atom":"at(rover, entrance)","holds":false}]}"#;
    n.handle_executor(perception, t0).unwrap();
    let out = tick(&mut n, &mut team, t0 + Duration::from_millis(10));
    let d = hbt_tests::cafe_domain();
    let report = out
        .iter()
        .find_map(|o| match o {
            AgentOutput::Send {
                msg: Message::Report(r),
                ..
            } => Some(r.clone()),
            _ => None,
        })
        .expect("a report");
    assert_eq!(
        report.status,
        hbt_protocol::Status::Success,
        "the perceived condition holds for the robot's tree"
    );
    let halt = to_executor(&out);
    assert_eq!(halt.len(), 1, "{out:?}");
    assert_eq!(halt[0].1["type"], "halt");
    // Alex gets the clock's view, as every robot reports it (the
    // perception reaches it through the clock).
    let seen: Vec<String> = report.observation.atoms.iter().map(|a| d.fmt_atom(a)).collect();
    assert!(!seen.contains(&"at(rover, human)".to_string()), "{seen:?}");
    match &embodied(&out)[..] {
        [Embodied::Halted { .. }, Embodied::Perceived(atoms)] => assert_eq!(atoms.len(), 3),
        other => panic!("{other:?}"),
    }
    // The move's success, after the halt: the run did its work, and the
    // clock's record hears it.
    let done = format!(r#"{{"v":1,"type":"status","handle":{handle},"state":"success"}}"#);
    n.handle_executor(done.as_bytes(), t0).unwrap();
    let out = tick(&mut n, &mut team, t0 + Duration::from_millis(20));
    assert!(
        matches!(&embodied(&out)[..], [Embodied::Finished { ok: true, .. }]),
        "{out:?}"
    );
    // A status of a run that is over, and reports that are not valid.
    let again = n.handle_executor(done.as_bytes(), t0).unwrap_err();
    assert!(again.contains("did not start"), "{again}");
    for (bytes, field) in [
        (
            &br#"{"v":1,"type":"perception","atoms":[{"atom":"at(rover, moon)","holds":true}]}"#[..],
            "atoms[0].atom",
        ),
        (
            br#"{"v":7,"type":"status","handle":1,"state":"success"}"#,
            "version 7",
        ),
        (b"\xff\xfe", "not a JSON report"),
    ] {
        let e = n.handle_executor(bytes, t0).unwrap_err();
        assert!(e.contains(field), "{e} should name {field}");
    }
}

#[test]
fn an_executor_that_says_nothing_fails_the_action() {
    let t0 = Instant::now();
    let (mut n, mut team) = rover(t0);
    let out = tick(&mut n, &mut team, t0);
    let handle = to_executor(&out)[0].1["handle"].as_u64().unwrap();
    // A heartbeat moves the deadline on.
    let t1 = t0 + Duration::from_secs(2);
    let running = format!(r#"{{"v":1,"type":"status","handle":{handle},"state":"running"}}"#);
    n.handle_executor(running.as_bytes(), t1).unwrap();
    assert_eq!(n.poll_timeout(), t1 + EXEC_TIMEOUT);
    n.handle_timeout(t1 + EXEC_TIMEOUT - Duration::from_millis(1))
        .unwrap();
    assert!(outputs(&mut n).is_empty(), "not late yet");
    n.handle_timeout(t1 + EXEC_TIMEOUT).unwrap();
    let out = outputs(&mut n);
    let halt = to_executor(&out);
    assert_eq!(halt.len(), 1);
    assert_eq!(
        halt[0].1,
        serde_json::json!({"v": 1, "type": "halt", "handle": handle})
    );
    assert!(out.iter().any(
        |o| matches!(o, AgentOutput::Note(note) if note.kind == hbt_protocol::note::NoteKind::ExecutorSilent)
    ));
    // The next tick: the action failed (a failure, as any), and the clock
    // hears why.
    let out = tick(&mut n, &mut team, t1 + EXEC_TIMEOUT);
    let finished = embodied(&out);
    assert!(
        finished.iter().any(|e| matches!(e, Embodied::Finished { ok: false, reason: Some(r), .. } if r.contains("said nothing"))),
        "{finished:?}"
    );
}

/// What the node sent, by key and kind, in order: `(key, "Perception")`.
fn sent(out: &[AgentOutput]) -> Vec<(String, Message)> {
    out.iter()
        .filter_map(|o| match o {
            AgentOutput::Send { key, msg } => Some((key.clone(), msg.clone())),
            _ => None,
        })
        .collect()
}

/// The join to Alex waits for the executor's answer to `sync`: the
/// perception goes to the clock first, then the join with it. An executor
/// that never answers holds it for the timeout; then an empty perception
/// goes to the clock (which would otherwise wait for it too), the join,
/// and an `executor_silent` note.
#[test]
fn the_join_waits_for_the_executors_answer_to_sync() {
    let t0 = Instant::now();
    let (mut n, _team) = rover(t0);
    // Answered: the perception, then the join carrying it.
    let answer = br#"{"v":1,"type":"perception","atoms":[{"atom":"on(bottle, human)","holds":true}]}"#;
    n.handle_executor(answer, t0).unwrap();
    let out = sent(&outputs(&mut n));
    assert_eq!(out.len(), 2, "{out:?}");
    assert_eq!(out[0].0, "hbt/m/robot/rover/cmd");
    let Message::Perception(p) = &out[0].1 else {
        panic!("the perception first: {out:?}")
    };
    assert_eq!(p.atoms.len(), 1);
    assert_eq!(out[1].0, "hbt/m/robot/rover/report");
    let Message::Join(j) = &out[1].1 else {
        panic!("then the join: {out:?}")
    };
    assert_eq!(j.perceived, p.atoms);

    // Never answered: held until the timeout.
    let t0 = Instant::now();
    let (mut n, _team) = rover(t0);
    let deadline = n.poll_timeout();
    assert!(deadline <= t0 + Duration::from_secs(10), "the wait is bounded");
    n.handle_timeout(t0 + Duration::from_secs(1)).unwrap();
    assert!(sent(&outputs(&mut n)).is_empty(), "nothing before the timeout");
    n.handle_timeout(t0 + Duration::from_secs(10)).unwrap();
    let out = outputs(&mut n);
    assert!(out.iter().any(|o| matches!(o, AgentOutput::Note(note)
        if note.kind == hbt_protocol::note::NoteKind::ExecutorSilent)));
    let out = sent(&out);
    assert!(
        matches!(&out[..], [(_, Message::Perception(p)), (_, Message::Join(j))] if p.atoms.is_empty() && j.perceived.is_empty()),
        "{out:?}"
    );
}
