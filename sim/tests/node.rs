//! The sim's node without processes: the lock-step tick, the roll call
//! (robots that go are waited for, lost, joined again), the end rule, the
//! timeouts and the messages it refuses. Time is given, never slept.

use hbt_protocol::keys::Keys;
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use hbt_protocol::message::{
    ActionCommand, ActionHandle, AlexBusy, AlexDone, Commands, Message, NotJoined, Perception, Roster,
};
use hbt_protocol::{GroundAction, RobotIdx, Scenario};
use hbt_sim::{SimNode, SimNodeConfig, SimOutput};
use std::sync::Arc;
use std::time::{Duration, Instant};

const KIND: &str = r#"
kind = "walker"
types = ["robot", "place"]
predicates = ["at(robot, place)"]

[[action]]
name = "Walk"
params = ["?from - place", "?to - place"]
pre = ["at(?self, ?from)"]
add = ["at(?self, ?to)"]
del = ["at(?self, ?from)"]
"#;

const SCN: &str = r#"
name = "walk"
objects = ["table sofa - place"]
init = ["at(a, table)", "at(b, sofa)"]
goal = ["at(a, sofa)"]
[[robot]]
name = "a"
kind = "walker"
[[robot]]
name = "b"
kind = "walker"
"#;

const TIMEOUT: Duration = Duration::from_secs(10);
const GRACE: Duration = Duration::from_secs(3);

fn scenario() -> Arc<Scenario> {
    scenario_of(KIND)
}

/// The walk with the walker `kind`.
fn scenario_of(kind: &str) -> Arc<Scenario> {
    Arc::new(
        load_scenario_text(
            "walk.toml".into(),
            SCN.into(),
            LoadOptions {
                builtin_kinds: &[("walker", kind)],
                ..Default::default()
            },
        )
        .unwrap(),
    )
}

fn keys() -> Keys {
    Keys::new("m").unwrap()
}

/// A lock-step clock of 5 ticks, unpaced, seed 0, not started.
fn fresh_node(t0: Instant) -> SimNode {
    fresh_node_of(scenario(), t0)
}

fn fresh_node_of(s: Arc<Scenario>, t0: Instant) -> SimNode {
    let cfg = SimNodeConfig {
        max_ticks: 5,
        free_running: None,
        pace: Duration::ZERO,
        timeout: TIMEOUT,
        grace: GRACE,
        simulated: true,
        journaled: true,
    };
    SimNode::new(s, 0, keys(), cfg, t0)
}

fn node(t0: Instant) -> SimNode {
    let mut n = fresh_node(t0);
    n.start(t0);
    n
}

/// The messages the node gave since the last call, as (key, message).
fn sent(n: &mut SimNode) -> Vec<(String, Message)> {
    let mut out = Vec::new();
    while let Some(o) = n.poll_output() {
        if let SimOutput::Send { key, msg } = o {
            out.push((key, msg));
        }
    }
    out
}

fn done(tick: Option<u64>) -> Message {
    Message::AlexDone(AlexDone {
        tick,
        failure: None,
        halts: vec![],
        protect: vec![],
    })
}

/// Robot `robot` (a = 0, b = 1) does nothing at `tick`.
fn idle(n: &mut SimNode, robot: u16, tick: u64, at: Instant) {
    let key = keys().robot(["a", "b"][robot as usize], "cmd");
    n.handle_message(&key, &cmds(robot, tick, false, vec![]), at)
        .unwrap();
}

/// Alex has answered `tick` (`None`: task initialization).
fn answered(n: &mut SimNode, tick: Option<u64>, at: Instant) {
    n.handle_message(&keys().alex("done"), &done(tick), at).unwrap();
}

fn cmds(robot: u16, tick: u64, after_patch: bool, cmds: Vec<ActionCommand>) -> Message {
    Message::Commands(Commands {
        robot: RobotIdx(robot),
        tick,
        after_patch,
        // One after-patch batch per tick in these tests.
        batch: after_patch as u32,
        cmds,
        embodied: vec![],
    })
}

fn walk(s: &Scenario) -> ActionCommand {
    let d = &s.domain;
    ActionCommand::Start {
        robot: RobotIdx(0),
        handle: ActionHandle(1),
        action: GroundAction {
            robot: RobotIdx(0),
            schema: 0,
            args: vec![
                d.object("a").unwrap(),
                d.object("table").unwrap(),
                d.object("sofa").unwrap(),
            ],
        },
    }
}

fn roster_of(out: &[(String, Message)]) -> Option<Roster> {
    out.iter().find_map(|(_, m)| match m {
        Message::Roster(r) => Some(r.clone()),
        _ => None,
    })
}

/// What `out` sent robot `name` on its tick key, in order.
fn to_robot(out: &[(String, Message)], name: &str) -> Vec<Message> {
    let key = keys().robot(name, "tick");
    out.iter()
        .filter(|(k, _)| *k == key)
        .map(|(_, m)| m.clone())
        .collect()
}

fn ticked(out: &[(String, Message)]) -> Vec<String> {
    out.iter()
        .filter(|(_, m)| matches!(m, Message::Tick(_)))
        .map(|(k, _)| k.clone())
        .collect()
}

#[test]
fn a_lockstep_tick_waits_for_every_robot_and_alex_then_the_goal_ends_it() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    let joins = sent(&mut n);
    assert_eq!(joins.len(), 2, "a join per robot: {joins:?}");
    assert!(joins.iter().all(|(_, m)| matches!(m, Message::Join(_))));
    answered(&mut n, None, t0);
    let out = sent(&mut n);
    assert_eq!(roster_of(&out).unwrap().absent, vec![]);
    assert_eq!(ticked(&out), vec![k.robot("a", "tick"), k.robot("b", "tick")]);

    let s = scenario();
    n.handle_message(&k.robot("a", "cmd"), &cmds(0, 0, false, vec![walk(&s)]), t0)
        .unwrap();
    answered(&mut n, Some(0), t0);
    assert_eq!(n.sim().tick(), 0, "b's commands are not in yet");
    idle(&mut n, 1, 0, t0);
    // The walk lasts one tick: the goal holds when tick 1 begins.
    let o = n.outcome().expect("the goal ends the mission");
    assert!(o.success && o.error.is_none(), "{o:?}");
    assert_eq!(o.reason, "every goal condition holds after 1 ticks");
    let end = n.end_message().unwrap();
    assert_eq!((end.ticks, end.actions), (1, 1));
    assert_eq!(n.poll_timeout(), None, "an ended node waits for nothing");
}

#[test]
fn the_tick_bound_ends_a_mission_whose_goal_never_holds() {
    let t0 = Instant::now();
    let mut n = node(t0);
    answered(&mut n, None, t0);
    for tick in 0..5 {
        idle(&mut n, 0, tick, t0);
        idle(&mut n, 1, tick, t0);
        answered(&mut n, Some(tick), t0);
    }
    let o = n.outcome().unwrap();
    assert!(!o.success && o.error.is_none());
    assert_eq!(o.reason, "the tick bound (5) was reached before the goal held");
}

/// Gives the node a message it must refuse: the reason, and the world and
/// the clock as they were, nothing sent or journaled.
fn refused(n: &mut SimNode, key: &str, msg: &Message, at: Instant) -> String {
    let world = |n: &SimNode| {
        (
            n.sim().state().clone(),
            n.sim().tick(),
            n.sim().actions_completed(),
        )
    };
    let before = world(n);
    let why = n.handle_message(key, msg, at).unwrap_err();
    assert_eq!(world(n), before, "{why}");
    while let Some(o) = n.poll_output() {
        assert!(
            !matches!(o, SimOutput::Send { .. } | SimOutput::Journal(_)),
            "{why}: {o:?}"
        );
    }
    why
}

#[test]
fn messages_out_of_place_are_refused_with_the_reason() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    sent(&mut n);
    let early = refused(&mut n, &k.robot("a", "cmd"), &cmds(0, 0, false, vec![]), t0);
    assert_eq!(early, "not expected by the sim before the first tick");
    answered(&mut n, None, t0);
    sent(&mut n);
    let stale = refused(&mut n, &k.robot("a", "cmd"), &cmds(0, 7, false, vec![]), t0);
    assert_eq!(stale, "not expected by the sim at tick 0");
    // a's commands on b's key
    refused(&mut n, &k.robot("b", "cmd"), &cmds(0, 0, false, vec![]), t0);
    idle(&mut n, 0, 0, t0);
    // A copy (a robot sends its batches again when the sim is back) is
    // taken once, another batch under the same number refused.
    let again = refused(&mut n, &k.robot("a", "cmd"), &cmds(0, 0, false, vec![]), t0);
    assert_eq!(again, "command batch 0 of this tick came again: taken once");
    let s = scenario();
    let other = refused(
        &mut n,
        &k.robot("a", "cmd"),
        &cmds(0, 0, false, vec![walk(&s)]),
        t0,
    );
    assert_eq!(other, "a second, different command batch 0 for this tick");
    let mut failed = done(Some(0));
    if let Message::AlexDone(d) = &mut failed {
        d.failure = Some("no".into());
    }
    answered(&mut n, Some(0), t0);
    let copy = refused(&mut n, &k.alex("done"), &done(Some(0)), t0);
    assert_eq!(copy, "Alex's answer for this tick came again: taken once");
    let twice = refused(&mut n, &k.alex("done"), &failed, t0);
    assert_eq!(twice, "a second, different answer from Alex for this tick");
    assert_eq!(n.sim().tick(), 0, "nothing refused counted for the tick");
}

#[test]
fn the_clock_waits_for_the_halts_alex_announced() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    answered(&mut n, None, t0);
    idle(&mut n, 0, 0, t0);
    idle(&mut n, 1, 0, t0);
    let with_halt = Message::AlexDone(AlexDone {
        tick: Some(0),
        failure: None,
        halts: vec![(RobotIdx(0), 1)],
        protect: vec![],
    });
    n.handle_message(&k.alex("done"), &with_halt, t0).unwrap();
    assert_eq!(n.sim().tick(), 0, "a's commands after the patch are awaited");
    let s = scenario();
    n.handle_message(&k.robot("a", "cmd"), &cmds(0, 0, true, vec![walk(&s)]), t0)
        .unwrap();
    assert_eq!(n.sim().tick(), 1);
    assert!(
        n.outcome().unwrap().success,
        "the walk a started after the patch is done"
    );
}

#[test]
fn a_silent_process_ends_the_mission_after_the_timeout_naming_its_key() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    answered(&mut n, None, t0);
    idle(&mut n, 0, 0, t0);
    let mut notes = 0;
    for _ in 0..20 {
        let Some(at) = n.poll_timeout() else { break };
        n.handle_timeout(at);
        while let Some(o) = n.poll_output() {
            if let SimOutput::Note(n) = o
                && n.kind == hbt_protocol::note::NoteKind::ClockWaiting
            {
                notes += 1;
            }
        }
    }
    let o = n.outcome().expect("the timeout ends the mission");
    let why = o.error.as_deref().unwrap();
    assert_eq!(
        why,
        format!(
            "timed out waiting for tick 0: nothing yet on {}, {}",
            k.robot("b", "cmd"),
            k.alex("done")
        )
    );
    assert!(o.reason.starts_with("the sim stopped the mission: "));
    assert_eq!(notes, 9, "a note each second of the 10 s wait");
}

#[test]
fn alex_is_waited_for_until_init_times_out() {
    let t0 = Instant::now();
    let mut n = node(t0);
    sent(&mut n);
    assert_eq!(n.poll_timeout(), Some(t0 + TIMEOUT));
    n.handle_timeout(t0 + TIMEOUT);
    let why = n.outcome().unwrap().error.clone().unwrap();
    assert_eq!(
        why,
        format!("timed out waiting for Alex's answer on {}", keys().alex("done"))
    );
}

#[test]
fn a_busy_alex_is_waited_for_again_at_each_word() {
    // Initialization: Alex says it is still deciding (a slow reasoner) a
    // moment before the timeout; the wait starts again from then.
    let t0 = Instant::now();
    let mut n = node(t0);
    sent(&mut n);
    let busy = |tick| Message::AlexBusy(AlexBusy { tick });
    let almost = t0 + TIMEOUT - Duration::from_secs(1);
    n.handle_message(&keys().alex("done"), &busy(None), almost)
        .unwrap();
    assert_eq!(n.poll_timeout(), Some(almost + TIMEOUT));
    // It says so, and passes the word on to every robot.
    let mut noted = false;
    let mut passed = Vec::new();
    while let Some(o) = n.poll_output() {
        match o {
            SimOutput::Note(x) => noted |= x.kind == hbt_protocol::note::NoteKind::AlexDeciding,
            SimOutput::Send { key, msg } if msg == busy(None) => passed.push(key),
            _ => {}
        }
    }
    assert!(noted, "the sim says Alex is deciding");
    assert_eq!(passed, vec![keys().robot("a", "tick"), keys().robot("b", "tick")]);
    n.handle_timeout(t0 + TIMEOUT);
    assert!(n.outcome().is_none(), "still waiting for Alex");
    answered(&mut n, None, t0 + TIMEOUT);
    // In a tick too, for that tick only; a word for another tick is refused.
    idle(&mut n, 0, 0, t0 + TIMEOUT);
    idle(&mut n, 1, 0, t0 + TIMEOUT);
    assert!(
        n.handle_message(&keys().alex("done"), &busy(Some(7)), t0 + TIMEOUT)
            .is_err()
    );
    let later = t0 + TIMEOUT * 2 - Duration::from_secs(1);
    n.handle_message(&keys().alex("done"), &busy(Some(0)), later)
        .unwrap();
    n.handle_timeout(t0 + TIMEOUT * 2);
    assert!(n.outcome().is_none(), "the tick waits on");
    sent(&mut n);
    n.handle_message(&keys().alex("done"), &busy(Some(0)), later)
        .unwrap();
    let mut deciding = 0;
    while let Some(o) = n.poll_output() {
        if let SimOutput::Note(x) = o
            && x.kind == hbt_protocol::note::NoteKind::AlexDeciding
        {
            deciding += 1;
        }
    }
    assert_eq!(deciding, 0, "noted once per tick, and tick 0's was");
    answered(&mut n, Some(0), later);
    assert!(n.outcome().is_none(), "tick 0 is done, tick 1 goes");
    assert_eq!(ticked(&sent(&mut n)).len(), 2, "both robots get tick 1");
}

#[test]
fn a_robot_that_goes_is_waited_for_then_lost_and_one_that_comes_back_joins_again() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    answered(&mut n, None, t0);
    sent(&mut n);
    // b goes during tick 0 before its commands came: the tick holds for it
    // up to the grace period, and Alex is not told yet.
    n.handle_presence(&k.alive_robot("b"), false, t0);
    idle(&mut n, 0, 0, t0);
    answered(&mut n, Some(0), t0);
    assert_eq!(n.sim().tick(), 0, "tick 0 holds for b");
    assert!(
        roster_of(&sent(&mut n)).is_none(),
        "Alex is not told while b is held for"
    );
    n.handle_timeout(t0 + GRACE - Duration::from_millis(1));
    assert_eq!(n.sim().tick(), 0, "tick 0 holds for b through its grace");
    sent(&mut n);
    // Its grace over, the tick goes on without it and Alex is told; at
    // tick 1 it is lost, and only a is ticked.
    n.handle_timeout(t0 + GRACE);
    assert_eq!(n.sim().tick(), 1);
    let out = sent(&mut n);
    let rosters: Vec<Roster> = out
        .iter()
        .filter_map(|(_, m)| match m {
            Message::Roster(r) => Some(r.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(rosters.len(), 2, "{out:?}");
    assert_eq!(
        (rosters[0].tick, rosters[0].absent.clone()),
        (0, vec![RobotIdx(1)])
    );
    let r = &rosters[1];
    assert_eq!(
        (r.tick, r.absent.clone(), r.lost.clone()),
        (1, vec![RobotIdx(1)], vec![RobotIdx(1)])
    );
    assert_eq!(ticked(&out), vec![k.robot("a", "tick")], "only a is ticked");
    // b comes back: it joins again (a new epoch) at the next tick.
    let t1 = t0 + GRACE;
    n.handle_presence(&k.alive_robot("b"), true, t1);
    idle(&mut n, 0, 1, t1);
    answered(&mut n, Some(1), t1);
    let out = sent(&mut n);
    let join = out.iter().find_map(|(key, m)| match m {
        Message::Join(j) if *key == k.robot("b", "tick") => Some(j.clone()),
        _ => None,
    });
    assert_eq!(join.expect("b joins again").epoch, 1);
    assert_eq!(roster_of(&out).unwrap().absent, vec![]);
    assert_eq!(ticked(&out).len(), 2);
}

/// A world whose walk takes 3 ticks, at tick 1: a started its walk at
/// tick 0 (b idled), and what was sent so far is taken.
fn walking(t0: Instant) -> (SimNode, Arc<Scenario>) {
    let k = keys();
    let s = scenario_of(&KIND.replace("name = \"Walk\"", "name = \"Walk\"\nduration = 3"));
    let mut n = fresh_node_of(s.clone(), t0);
    n.start(t0);
    answered(&mut n, None, t0);
    n.handle_message(&k.robot("a", "cmd"), &cmds(0, 0, false, vec![walk(&s)]), t0)
        .unwrap();
    idle(&mut n, 1, 0, t0);
    answered(&mut n, Some(0), t0);
    sent(&mut n);
    (n, s)
}

/// A robot whose link goes before its commands of the tick came and is
/// back at once (through another router): it gets the tick again, and once
/// it answers it goes on as if it had not gone: its walk keeps running, no
/// join again, nothing told to Alex.
#[test]
fn a_robot_back_mid_tick_answers_its_tick_again_and_goes_on() {
    let t0 = Instant::now();
    let k = keys();
    let (mut n, _) = walking(t0);
    // Tick 1: a's link goes and comes back before its commands.
    n.handle_presence(&k.alive_robot("a"), false, t0);
    assert!(
        n.handle_message(&k.robot("a", "cmd"), &cmds(0, 0, false, vec![]), t0)
            .is_err(),
        "an old tick's batch is still refused"
    );
    n.handle_presence(&k.alive_robot("a"), true, t0);
    let out = sent(&mut n);
    assert!(
        matches!(to_robot(&out, "a").as_slice(), [Message::Tick(t)] if t.tick == 1),
        "a gets tick 1 again: {out:?}"
    );
    assert!(roster_of(&out).is_none(), "Alex is not told: {out:?}");
    idle(&mut n, 1, 1, t0);
    answered(&mut n, Some(1), t0);
    assert_eq!(n.sim().tick(), 1, "the tick holds for a");
    idle(&mut n, 0, 1, t0);
    assert_eq!(n.sim().tick(), 2, "a answered: the tick is done");
    let out = sent(&mut n);
    assert!(
        out.iter().all(|(_, m)| !matches!(m, Message::Join(_))),
        "no join again: {out:?}"
    );
    assert_eq!(roster_of(&out).unwrap().absent, vec![]);
    assert_eq!(ticked(&out).len(), 2, "both robots get tick 2");
    let failed = events(&mut n)
        .iter()
        .filter(|e| matches!(e, hbt_protocol::Event::ActionFinished { ok: false, .. }))
        .count();
    assert_eq!(failed, 0, "nothing a ran was stopped");
}

/// A robot whose link goes between two ticks and is back by the next: the
/// tick goes to it (no join again), waits for it, and once it answers it
/// goes on as it was, its walk still running.
#[test]
fn a_robot_back_between_ticks_goes_on_as_it_was() {
    let t0 = Instant::now();
    let k = keys();
    let (mut n, s) = walking(t0);
    // Tick 1: a idles while its walk runs; Alex answers last.
    idle(&mut n, 0, 1, t0);
    idle(&mut n, 1, 1, t0);
    // a goes with tick 1 all but done, and is back before tick 2.
    n.handle_presence(&k.alive_robot("a"), false, t0);
    n.handle_presence(&k.alive_robot("a"), true, t0);
    answered(&mut n, Some(1), t0);
    assert_eq!(n.sim().tick(), 2);
    let out = sent(&mut n);
    assert!(
        out.iter().all(|(_, m)| !matches!(m, Message::Join(_))),
        "no join again: {out:?}"
    );
    let roster = out.iter().find_map(|(_, m)| match m {
        Message::Roster(r) if r.tick == 2 => Some(r.clone()),
        _ => None,
    });
    assert_eq!(roster.unwrap().absent, vec![], "Alex waits for a's report");
    assert_eq!(ticked(&out).len(), 2, "a gets tick 2 too");
    idle(&mut n, 1, 2, t0);
    answered(&mut n, Some(2), t0);
    assert_eq!(n.sim().tick(), 2, "tick 2 waits for a");
    idle(&mut n, 0, 2, t0);
    assert_eq!(n.sim().tick(), 3);
    let ev = events(&mut n);
    assert!(
        ev.iter()
            .all(|e| !matches!(e, hbt_protocol::Event::ActionFinished { ok: false, .. })),
        "a's walk was not stopped: {ev:?}"
    );
    let at_sofa = s.domain.parse_literal("at(a, sofa)").unwrap();
    assert!(n.sim().state().contains(&at_sofa.atom), "and it ended: {ev:?}");
}

/// A tick held for a robot still waits in steps: each wake-up lies ahead
/// of the last (a stall note each second), never one already past, until
/// the hold ends with the grace period.
#[test]
fn a_held_tick_wakes_up_ahead_until_the_grace_is_over() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    answered(&mut n, None, t0);
    n.handle_presence(&k.alive_robot("b"), false, t0);
    idle(&mut n, 0, 0, t0);
    answered(&mut n, Some(0), t0);
    notes(&mut n);
    let mut wakes = Vec::new();
    let mut at = t0;
    for _ in 0..20 {
        let Some(next) = n.poll_timeout() else { break };
        assert!(
            next > at,
            "a wake-up at or before the last one: {next:?} after {at:?}"
        );
        at = next;
        n.handle_timeout(at);
        wakes.push(at);
        if n.sim().tick() == 1 {
            break;
        }
    }
    assert_eq!(n.sim().tick(), 1, "the hold ended: {wakes:?}");
    assert_eq!(at, t0 + GRACE, "at the end of b's grace");
    let waiting = notes(&mut n)
        .iter()
        .filter(|x| x.kind == hbt_protocol::note::NoteKind::ClockWaiting)
        .count();
    assert_eq!(waiting, 2, "a stall note at 1 s and 2 s");
}

/// A robot whose token goes before the first tick may have gone before
/// Alex had its join (Alex then starts without it): back, it joins again
/// at the first tick rather than going on.
#[test]
fn a_robot_gone_before_the_first_tick_joins_again() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    sent(&mut n);
    n.handle_presence(&k.alive_robot("b"), false, t0);
    n.handle_presence(&k.alive_robot("b"), true, t0);
    answered(&mut n, None, t0);
    let out = sent(&mut n);
    let to_b = to_robot(&out, "b");
    assert!(
        matches!(to_b.as_slice(), [Message::Join(j), Message::Tick(_)] if j.epoch == 1),
        "{out:?}"
    );
}

/// A robot started again (a new process) whose token is back mid-tick:
/// it gets the tick again, says it has not joined, and joins again at once
/// (a new epoch, its old run stopped); the tick then waits for its commands.
#[test]
fn a_new_process_held_for_joins_again_at_once() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    answered(&mut n, None, t0);
    sent(&mut n);
    n.handle_presence(&k.alive_robot("b"), false, t0);
    n.handle_presence(&k.alive_robot("b"), true, t0);
    sent(&mut n);
    let nj = Message::NotJoined(NotJoined {
        robot: RobotIdx(1),
        tick: 0,
    });
    assert!(
        n.handle_message(&k.robot("a", "cmd"), &nj, t0).is_err(),
        "only from b's own key"
    );
    n.handle_message(&k.robot("b", "cmd"), &nj, t0).unwrap();
    let out = sent(&mut n);
    let to_b = to_robot(&out, "b");
    assert!(
        matches!(to_b.as_slice(), [Message::Join(j), Message::Tick(t)] if j.epoch == 1 && t.tick == 0),
        "{out:?}"
    );
    assert!(
        n.handle_message(&k.robot("b", "cmd"), &nj, t0).is_err(),
        "joined once"
    );
    idle(&mut n, 0, 0, t0);
    answered(&mut n, Some(0), t0);
    assert_eq!(n.sim().tick(), 0, "the tick waits for b's commands");
    idle(&mut n, 1, 0, t0);
    assert_eq!(n.sim().tick(), 1);
}

/// A robot whose link goes mid-tick after its commands are in (its router
/// went): the tick is applied with them, as it would have been without the
/// fault, and the robot is waited for at the next tick as any that went.
#[test]
fn commands_in_before_a_robot_goes_mid_tick_are_applied() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    answered(&mut n, None, t0);
    sent(&mut n);
    let s = scenario();
    // a walks to the sofa (the goal), then its token goes; b idles.
    n.handle_message(&k.robot("a", "cmd"), &cmds(0, 0, false, vec![walk(&s)]), t0)
        .unwrap();
    n.handle_presence(&k.alive_robot("a"), false, t0);
    idle(&mut n, 1, 0, t0);
    answered(&mut n, Some(0), t0);
    let at_sofa = s.domain.parse_literal("at(a, sofa)").unwrap();
    assert!(n.sim().state().contains(&at_sofa.atom), "a's walk was applied");
    assert_eq!(n.sim().tick(), 1);
}

#[test]
fn alex_gone_shortens_the_wait_to_the_grace_period() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = node(t0);
    answered(&mut n, None, t0);
    n.handle_presence(&k.alive("alex"), false, t0);
    idle(&mut n, 0, 0, t0);
    idle(&mut n, 1, 0, t0);
    for _ in 0..10 {
        let Some(at) = n.poll_timeout() else { break };
        n.handle_timeout(at);
    }
    let why = n.outcome().unwrap().error.clone().unwrap();
    assert_eq!(
        why,
        format!(
            "tick 0: Alex has been gone for {GRACE:?} (no liveliness token); waited for {}",
            k.alex("done")
        )
    );
}

/// The node with no simulated world (`hbt mission`).
fn mission(t0: Instant) -> SimNode {
    mission_of(scenario(), t0)
}

/// A mission of `s` with no sim, started.
fn mission_of(s: Arc<Scenario>, t0: Instant) -> SimNode {
    let cfg = SimNodeConfig {
        max_ticks: 5,
        free_running: None,
        pace: Duration::ZERO,
        timeout: TIMEOUT,
        grace: GRACE,
        simulated: false,
        journaled: false,
    };
    let mut n = SimNode::new(s, 0, keys(), cfg, t0);
    n.start(t0);
    n
}

/// Each robot's executor answers `sync` with nothing.
fn perceive_nothing(n: &mut SimNode, at: Instant) {
    for (i, name) in ["a", "b"].iter().enumerate() {
        let p = Message::Perception(Perception {
            robot: RobotIdx(i as u16),
            atoms: vec![],
        });
        n.handle_message(&keys().robot(name, "cmd"), &p, at).unwrap();
    }
}

fn notes(n: &mut SimNode) -> Vec<hbt_protocol::note::Note> {
    std::iter::from_fn(|| n.poll_output())
        .filter_map(|o| match o {
            SimOutput::Note(note) => Some(note),
            _ => None,
        })
        .collect()
}

/// With no sim the first tick waits for what every robot perceives, even
/// when Alex's answer comes first; it starts once the last robot's came
/// (b perceives itself at the table, which the first ticks then show).
#[test]
fn with_no_sim_the_first_tick_waits_for_every_robots_perception() {
    let t0 = Instant::now();
    let k = keys();
    let d = scenario().domain.clone();
    let mut n = mission(t0);
    sent(&mut n);
    answered(&mut n, None, t0);
    assert!(
        sent(&mut n).iter().all(|(_, m)| !matches!(m, Message::Tick(_))),
        "a tick before any perception"
    );
    let at = |r: &str, p: &str| {
        hbt_protocol::Atom::new(
            d.predicate("at").unwrap(),
            &[d.object(r).unwrap(), d.object(p).unwrap()],
        )
    };
    let a = Message::Perception(Perception {
        robot: RobotIdx(0),
        atoms: vec![],
    });
    n.handle_message(&k.robot("a", "cmd"), &a, t0).unwrap();
    assert!(
        sent(&mut n).iter().all(|(_, m)| !matches!(m, Message::Tick(_))),
        "a tick before b's perception"
    );
    let b = Message::Perception(Perception {
        robot: RobotIdx(1),
        atoms: vec![(at("b", "table"), true), (at("b", "sofa"), false)],
    });
    // Only from b's own key.
    assert!(n.handle_message(&k.robot("a", "cmd"), &b, t0).is_err());
    n.handle_message(&k.robot("b", "cmd"), &b, t0).unwrap();
    let ticks: Vec<_> = sent(&mut n)
        .into_iter()
        .filter_map(|(_, m)| match m {
            Message::Tick(t) => Some(t),
            _ => None,
        })
        .collect();
    assert_eq!(ticks.len(), 2, "tick 0 for both robots");
    assert!(
        ticks
            .iter()
            .all(|t| t.tick == 0 && t.observation.atoms.contains(&at("b", "table")))
    );
}

/// A robot whose executor never says what it perceives holds the first
/// tick for the timeout, then the mission starts without it, with a note.
#[test]
fn with_no_sim_a_robot_that_perceives_nothing_holds_the_first_tick_for_the_timeout() {
    let t0 = Instant::now();
    let k = keys();
    let mut n = mission(t0);
    sent(&mut n);
    let a = Message::Perception(Perception {
        robot: RobotIdx(0),
        atoms: vec![],
    });
    n.handle_message(&k.robot("a", "cmd"), &a, t0).unwrap();
    answered(&mut n, None, t0);
    let later = t0 + TIMEOUT;
    assert_eq!(n.poll_timeout(), Some(later));
    n.handle_timeout(later);
    let out: Vec<SimOutput> = std::iter::from_fn(|| n.poll_output()).collect();
    assert!(out.iter().any(|o| matches!(o, SimOutput::Note(note) if note.kind == hbt_protocol::note::NoteKind::ClockWaiting && note.text.contains('b'))));
    assert!(out.iter().any(|o| matches!(
        o,
        SimOutput::Send {
            msg: Message::Tick(_),
            ..
        }
    )));
    assert!(n.outcome().is_none(), "the mission goes on");
}

/// A fact the scenario leaves to a draw that nobody perceived is named,
/// and is the reason given when Alex finds the task impossible for it.
#[test]
fn with_no_sim_a_drawn_fact_nobody_perceived_is_named() {
    let t0 = Instant::now();
    let text = SCN.replace(
        r#"init = ["at(a, table)", "at(b, sofa)"]"#,
        r#"init = ["at(b, sofa)"]"#,
    ) + "[[randomize]]\natom = \"at(a, ?)\"\nchoices = [\"table\", \"sofa\"]\n";
    let s = Arc::new(
        load_scenario_text(
            "walk.toml".into(),
            text,
            LoadOptions {
                builtin_kinds: &[("walker", KIND)],
                ..Default::default()
            },
        )
        .unwrap(),
    );
    let mut n = mission_of(s, t0);
    perceive_nothing(&mut n, t0);
    sent(&mut n);
    let refused = Message::AlexDone(AlexDone {
        tick: None,
        failure: Some("this task cannot be completed".into()),
        halts: vec![],
        protect: vec![],
    });
    n.handle_message(&keys().alex("done"), &refused, t0).unwrap();
    let named: Vec<_> = notes(&mut n)
        .into_iter()
        .filter(|note| note.kind == hbt_protocol::note::NoteKind::NotPerceived)
        .collect();
    assert_eq!(named.len(), 1, "{named:?}");
    assert!(named[0].text.contains("`at(a, ?)`"), "{}", named[0].text);
    let o = n.outcome().expect("the mission ended");
    assert!(!o.success);
    assert!(o.reason.starts_with("nothing says where `a` is"), "{}", o.reason);
}

fn events(n: &mut SimNode) -> Vec<hbt_protocol::Event> {
    std::iter::from_fn(|| n.poll_output())
        .filter_map(|o| match o {
            SimOutput::Event(e) => Some(e),
            _ => None,
        })
        .collect()
}

#[test]
fn with_no_sim_the_robots_executors_change_the_view_and_the_goal_is_checked_on_it() {
    use hbt_protocol::message::Embodied;
    let t0 = Instant::now();
    let k = keys();
    let s = scenario();
    let d = &s.domain;
    let mut n = mission(t0);
    perceive_nothing(&mut n, t0);
    answered(&mut n, None, t0);
    sent(&mut n);
    // A start for the sim: nobody would run it, so it fails, saying why.
    n.handle_message(&k.robot("a", "cmd"), &cmds(0, 0, false, vec![walk(&s)]), t0)
        .unwrap();
    idle(&mut n, 1, 0, t0);
    answered(&mut n, Some(0), t0);
    let failed = events(&mut n);
    assert!(
        failed.iter().any(|e| matches!(e, hbt_protocol::Event::ActionFinished { ok: false, reason: Some(r), .. } if r.contains("no sim"))),
        "{failed:?}"
    );
    // a's executor ran the walk: its start, its perception, its end.
    let ActionCommand::Start { handle, action, .. } = walk(&s) else {
        unreachable!()
    };
    let at = |p: &str| {
        hbt_protocol::Atom::new(
            d.predicate("at").unwrap(),
            &[d.object("a").unwrap(), d.object(p).unwrap()],
        )
    };
    let batch = Message::Commands(Commands {
        robot: RobotIdx(0),
        tick: 1,
        after_patch: false,
        batch: 0,
        cmds: vec![],
        embodied: vec![
            Embodied::Started {
                handle,
                action: action.clone(),
            },
            Embodied::Perceived(vec![(at("sofa"), true), (at("table"), false)]),
            Embodied::Finished {
                handle,
                ok: true,
                reason: None,
            },
        ],
    });
    n.handle_message(&k.robot("a", "cmd"), &batch, t0).unwrap();
    idle(&mut n, 1, 1, t0);
    answered(&mut n, Some(1), t0);
    let ev = events(&mut n);
    let kinds: Vec<&str> = ev.iter().map(|e| e.kind()).collect();
    assert_eq!(
        kinds,
        vec!["action_started", "perceived", "action_finished"],
        "{ev:?}"
    );
    let o = n.outcome().expect("the view has the goal: the mission ends");
    assert!(o.success, "{o:?}");
    assert_eq!(n.end_message().unwrap().completed, vec![(1, action)]);
}

/// What a test feeds the node: a message on its key, or a liveliness change.
#[derive(Clone)]
enum Input {
    Msg(String, Box<Message>),
    Presence(String, bool),
    /// The time is now t0 + this, and the node's wait is over.
    Time(Duration),
}

/// Feeds `i` at `at`, which a `Time` moves on (never back).
fn feed(n: &mut SimNode, i: &Input, at: &mut Instant, t0: Instant) -> Result<(), String> {
    match i {
        Input::Msg(k, m) => n.handle_message(k, m, *at),
        Input::Presence(k, up) => {
            n.handle_presence(k, *up, *at);
            Ok(())
        }
        Input::Time(d) => {
            *at = (*at).max(t0 + *d);
            n.handle_timeout(*at);
            Ok(())
        }
    }
}

/// The journal entries the node gave since the last call.
fn journaled(n: &mut SimNode, into: &mut Vec<hbt_sim::SimEntry>) {
    while let Some(o) = n.poll_output() {
        if let SimOutput::Journal(e) = o {
            into.push(e);
        }
    }
}

#[test]
fn a_restarted_sim_replays_its_journal_and_ends_the_mission_as_it_would_have() {
    let t0 = Instant::now();
    let k = keys();
    let s = scenario();
    let walk_a = walk(&s);
    // At tick 0 b's process is started again (held for, it says it has not
    // joined and joins again); at tick 1 b's link goes and comes back
    // before its commands (the tick is held for it, sent again, and b
    // answers it); at tick 2 a walks while b's link goes for good (held
    // for, then given up once its grace is over); the goal holds at tick 3.
    let mut inputs = vec![Input::Msg(k.alex("done"), Box::new(done(None)))];
    for tick in 0..3u64 {
        inputs.push(Input::Presence(k.alive_robot("b"), false));
        if tick < 2 {
            inputs.push(Input::Presence(k.alive_robot("b"), true));
        }
        if tick == 0 {
            inputs.push(Input::Msg(
                k.robot("b", "cmd"),
                Box::new(Message::NotJoined(NotJoined {
                    robot: RobotIdx(1),
                    tick,
                })),
            ));
        }
        let a_cmds = if tick == 2 { vec![walk_a.clone()] } else { vec![] };
        inputs.push(Input::Msg(
            k.robot("a", "cmd"),
            Box::new(cmds(0, tick, false, a_cmds)),
        ));
        if tick != 2 {
            inputs.push(Input::Msg(
                k.robot("b", "cmd"),
                Box::new(cmds(1, tick, false, vec![])),
            ));
        }
        inputs.push(Input::Msg(k.alex("done"), Box::new(done(Some(tick)))));
        if tick == 2 {
            inputs.push(Input::Time(GRACE));
        }
    }
    // The run without a crash, its journal after every input.
    let mut whole = node(t0);
    let mut journal = vec![hbt_sim::SimEntry::Header {
        mission: "m".into(),
        scenario: "walk".into(),
        seed: 0,
    }];
    let mut after = vec![journal.clone()];
    let mut ticks = vec![0];
    let mut times = vec![t0];
    let mut at = t0;
    for i in &inputs {
        feed(&mut whole, i, &mut at, t0).unwrap();
        times.push(at);
        journaled(&mut whole, &mut journal);
        after.push(journal.clone());
        ticks.push(whole.sim().tick());
    }
    let end = whole.end_message().expect("the mission ended");
    assert!(end.success && end.ticks == 3, "{end:?}");
    assert_eq!(journal.last(), Some(&hbt_sim::SimEntry::Ended));
    let held: Vec<_> = journal
        .iter()
        .filter(|e| {
            matches!(
                e,
                hbt_sim::SimEntry::Resumed { .. }
                    | hbt_sim::SimEntry::HoldEnded { .. }
                    | hbt_sim::SimEntry::Rejoined { .. }
            )
        })
        .collect();
    assert_eq!(
        held,
        vec![
            &hbt_sim::SimEntry::Rejoined { robot: RobotIdx(1) },
            &hbt_sim::SimEntry::Resumed { robot: RobotIdx(1) },
            &hbt_sim::SimEntry::HoldEnded { robot: RobotIdx(1) }
        ]
    );
    // A crash after every input: the new life replays what was journaled,
    // gets again what the others resend (every message so far: copies and
    // what earlier ticks applied are taken once), and then the rest.
    for cut in 0..inputs.len() {
        let mut again = fresh_node(t0);
        let mut at = times[cut];
        again.recover(&after[cut], at).unwrap();
        assert_eq!(
            again.sim().tick(),
            ticks[cut],
            "cut after input {cut}: the tick replayed"
        );
        // What the others send again when the sim is back: the robots
        // their batches of the tick they last had, Alex its last answer.
        let tick = again.sim().tick();
        let resent = inputs[..cut].iter().filter(|i| match i {
            Input::Msg(_, m) => match m.as_ref() {
                Message::Commands(c) => c.tick == tick,
                Message::NotJoined(x) => x.tick == tick,
                Message::AlexDone(d) => d.tick.is_none_or(|t| t + 1 >= tick),
                _ => false,
            },
            _ => false,
        });
        for i in resent {
            // Copies of what the replay applied are refused, the rest taken.
            let _ = feed(&mut again, i, &mut at, t0);
        }
        for i in &inputs[cut..] {
            feed(&mut again, i, &mut at, t0).unwrap_or_else(|e| panic!("cut {cut}: {e}"));
        }
        assert_eq!(again.end_message().as_ref(), Some(&end), "cut after input {cut}");
        assert_eq!(again.sim().state(), whole.sim().state(), "cut after input {cut}");
    }
}

#[test]
fn a_node_without_a_journal_makes_no_entries() {
    let t0 = Instant::now();
    let mut n = mission(t0);
    answered(&mut n, None, t0);
    let mut entries = Vec::new();
    journaled(&mut n, &mut entries);
    assert!(entries.is_empty(), "{entries:?}");
    // With one, the same start is journaled.
    let mut j = node(t0);
    answered(&mut j, None, t0);
    journaled(&mut j, &mut entries);
    assert!(
        matches!(entries[0], hbt_sim::SimEntry::Initialized(_)),
        "{entries:?}"
    );
}
