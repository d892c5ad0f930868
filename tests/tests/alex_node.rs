//! Alex's node without processes: the lock-step cycle on the café with real
//! agents answering (joins, initialization, acks, reports, the answer to the
//! sim), the journal written before what it covers goes out, late acks sent
//! again and then a timeout, duplicates refused, and a node restarted from
//! the journal that goes on where the first stopped; a reasoner that takes
//! its time asked from outside while Alex goes on. Time is given, never
//! slept.

use hbt_coordinator::journal::Entry;
use hbt_coordinator::node::{AlexNode, AlexNodeConfig, AlexNodeError, AlexOutput, RESEND_AFTER};
use hbt_coordinator::{AskJob, AssignRequest, Assignment, NoAchiever, Reasoner, SymbolicReasoner};
use hbt_deploy::mission::Team;
use hbt_protocol::keys::Keys;
use hbt_protocol::message::{AlexDone, Message, MissionEnd, PatchMsg, Roster};
use hbt_protocol::{RobotIdx, Scenario};
use std::sync::Arc;
use std::time::{Duration, Instant};

const TIMEOUT: Duration = Duration::from_secs(10);

fn keys() -> Keys {
    Keys::new("m").unwrap()
}

/// A node and the café's world and agents around it; what the node gave.
struct Harness {
    node: AlexNode,
    team: Team,
    scn: Arc<Scenario>,
    journal: Vec<Entry>,
    sent: Vec<(String, Message)>,
    /// Journal entries and sends, in the order given.
    order: Vec<Result<Entry, Message>>,
    /// Questions for the reasoner the node gave out, not run yet.
    asks: Vec<AskJob>,
}

/// The symbolic reasoner's answers, from a reasoner that says they do not
/// follow from the question alone (as an LLM's): Alex's node asks it from
/// outside.
struct Slow(SymbolicReasoner);

impl Reasoner for Slow {
    fn name(&self) -> &str {
        "slow"
    }

    fn assign(&mut self, req: &AssignRequest<'_>) -> Result<Assignment, NoAchiever> {
        self.0.assign(req)
    }
}

impl Harness {
    fn new(old: &[Entry], t0: Instant) -> Harness {
        Harness::with(old, t0, false)
    }

    fn with(old: &[Entry], t0: Instant, slow: bool) -> Harness {
        let scn = Arc::new(hbt_deploy::builtin::load("cafe").unwrap());
        let team = Team::assemble(&scn, 0).unwrap();
        let cfg = AlexNodeConfig {
            free_running: false,
            timeout: TIMEOUT,
            grace: Duration::from_secs(3),
        };
        let make = Box::new(move |p| {
            let symbolic = SymbolicReasoner::new(p);
            Ok(match slow {
                true => Box::new(Slow(symbolic)) as Box<dyn Reasoner>,
                false => Box::new(symbolic) as Box<dyn Reasoner>,
            })
        });
        let mut node = AlexNode::new(scn.clone(), keys(), cfg, make);
        node.start(old, "journal", t0).unwrap();
        let mut h = Harness {
            node,
            team,
            scn,
            journal: Vec::new(),
            sent: Vec::new(),
            order: Vec::new(),
            asks: Vec::new(),
        };
        h.drain();
        h
    }

    /// Runs the questions given out so far and hands their answers back.
    fn answer_all(&mut self, now: Instant) {
        while !self.asks.is_empty() {
            let job = self.asks.remove(0);
            self.node.handle_answer(job.run(), now).unwrap();
            self.drain();
        }
    }

    fn drain(&mut self) {
        while let Some(o) = self.node.poll_output() {
            match o {
                AlexOutput::Journal(e) => {
                    self.order.push(Ok(e.clone()));
                    self.journal.push(e);
                }
                AlexOutput::Send { key, msg } => {
                    self.order.push(Err(msg.clone()));
                    self.sent.push((key, msg));
                }
                AlexOutput::Ask(job) => self.asks.push(job),
                AlexOutput::Event(_) | AlexOutput::Note(_) | AlexOutput::Refused { .. } => {}
            }
        }
    }

    /// Gives the node a message; one it refuses leaves it as it was (the
    /// same Alex, nothing journaled, nothing sent).
    fn give(&mut self, key: &str, msg: &Message, now: Instant) -> Result<(), &'static str> {
        let state = |h: &Harness| h.node.alex().map(|a| a.snapshot());
        let before = (state(self), self.journal.len(), self.sent.len());
        let r = self.node.handle_message(key, msg, now).unwrap();
        self.drain();
        if r.is_err() {
            assert_eq!(
                (state(self), self.journal.len(), self.sent.len()),
                before,
                "a refused message on {key} changed the node: {msg:?}"
            );
        }
        r
    }

    fn name(&self, r: RobotIdx) -> String {
        self.scn.domain.robots[r.index()].name.clone()
    }

    /// A node whose task is initialized: every robot joined, every patch
    /// acknowledged.
    fn initialized(t0: Instant) -> Harness {
        let mut h = Harness::new(&[], t0);
        h.join_all(t0);
        let patches = h.patches_since(0);
        h.ack(&patches, t0);
        h
    }

    /// The sim's roster of `tick`, with `absent` counted absent.
    fn roster_with_absent(&mut self, tick: u64, absent: Vec<RobotIdx>, now: Instant) {
        let roster = Roster {
            tick,
            absent,
            lost: vec![],
        };
        self.give(&keys().sim_roster(), &Message::Roster(roster), now)
            .unwrap();
    }

    /// Every robot joins.
    fn join_all(&mut self, now: Instant) {
        for r in 0..self.scn.domain.robots.len() as u16 {
            let j = self.team.agents[r as usize].join(&self.team.sim.join_msg(RobotIdx(r)));
            let key = keys().robot(&self.name(RobotIdx(r)), "report");
            self.give(&key, &Message::Join(j), now).unwrap();
        }
    }

    /// The patches sent since `from`.
    fn patches_since(&self, from: usize) -> Vec<PatchMsg> {
        self.sent[from..]
            .iter()
            .filter_map(|(_, m)| match m {
                Message::Patch(p) => Some(p.clone()),
                _ => None,
            })
            .collect()
    }

    /// The agents apply `patches` and acknowledge them.
    fn ack(&mut self, patches: &[PatchMsg], now: Instant) {
        for p in patches {
            let ack = self.team.agents[p.robot.index()].on_patch(p);
            let key = keys().robot(&self.name(p.robot), "ack");
            self.give(&key, &Message::Ack(ack), now).unwrap();
        }
    }

    fn answers(&self) -> Vec<AlexDone> {
        self.sent
            .iter()
            .filter_map(|(k, m)| match m {
                Message::AlexDone(d) if *k == keys().alex("done") => Some(d.clone()),
                _ => None,
            })
            .collect()
    }

    /// Tick `tick`: the roster, then every robot's report.
    fn tick(&mut self, tick: u64, now: Instant) {
        let roster = Roster {
            tick,
            absent: vec![],
            lost: vec![],
        };
        self.give(&keys().sim_roster(), &Message::Roster(roster), now)
            .unwrap();
        for r in 0..self.scn.domain.robots.len() as u16 {
            let msg = self.team.sim.tick_msg(RobotIdx(r));
            let rep = self.team.agents[r as usize].on_tick(&msg);
            let key = keys().robot(&self.name(RobotIdx(r)), "report");
            self.give(&key, &Message::Report(rep), now).unwrap();
        }
    }
}

#[test]
fn initialization_is_answered_once_every_patch_is_acknowledged_and_journaled_first() {
    let t0 = Instant::now();
    let mut h = Harness::new(&[], t0);
    assert!(h.sent.is_empty(), "nothing before the joins");
    h.join_all(t0);
    assert!(matches!(h.journal[..2], [Entry::Joins(_), Entry::Initialized]));
    let patches = h.patches_since(0);
    assert!(!patches.is_empty(), "the café's goals go out as patches");
    assert!(h.answers().is_empty(), "the acks are awaited");
    h.ack(&patches, t0);
    let answers = h.answers();
    assert_eq!(answers.len(), 1);
    assert_eq!(answers[0].tick, None);
    assert_eq!(
        h.journal.last(),
        Some(&Entry::Done(answers[0].clone())),
        "the answer is journaled"
    );
    // Write-ahead: the answer's journal entry comes right before the answer.
    let at = h
        .order
        .iter()
        .position(|o| matches!(o, Err(Message::AlexDone(_))))
        .unwrap();
    assert_eq!(h.order[at - 1], Ok(Entry::Done(answers[0].clone())));
    // And every ack taken is journaled before the answer it led to.
    let acked = h.order[..at]
        .iter()
        .filter(|o| matches!(o, Ok(Entry::Acked(_))))
        .count();
    assert_eq!(acked, patches.len());

    h.tick(0, t0);
    assert!(
        matches!(h.journal.iter().rev().find(|e| matches!(e, Entry::Tick { .. })), Some(Entry::Tick { tick: 0, reports }) if reports.len() == 2),
        "the tick and both reports are journaled"
    );
}

#[test]
fn late_acks_are_sent_again_and_a_silent_robot_times_out_naming_its_key() {
    let t0 = Instant::now();
    let mut h = Harness::new(&[], t0);
    h.join_all(t0);
    let first = h.patches_since(0);
    let sent = h.sent.len();
    assert_eq!(h.node.poll_timeout(), Some(t0 + RESEND_AFTER));
    h.node.handle_timeout(t0 + RESEND_AFTER).unwrap();
    h.drain();
    assert_eq!(h.patches_since(sent), first, "every unacknowledged patch again");
    let mut resends = 1;
    let mut err = None;
    for _ in 0..100 {
        let at = h.node.poll_timeout().unwrap();
        match h.node.handle_timeout(at) {
            Ok(()) => resends += 1,
            Err(e) => {
                err = Some(e);
                break;
            }
        }
        h.drain();
    }
    assert_eq!(resends, 19, "every 500 ms of the 10 s timeout");
    let AlexNodeError::Silence(why) = err.expect("the timeout") else {
        panic!("not a timeout")
    };
    let awaited: Vec<String> = first
        .iter()
        .map(|p| keys().robot(&h.name(p.robot), "ack"))
        .collect();
    assert_eq!(
        why,
        format!("timed out waiting for acks on {}", awaited.join(", "))
    );
}

#[test]
fn duplicates_and_stale_messages_are_refused() {
    let t0 = Instant::now();
    let mut h = Harness::new(&[], t0);
    h.join_all(t0);
    let j = h.team.agents[0].join(&h.team.sim.join_msg(RobotIdx(0)));
    let arm = keys().robot("arm", "report");
    assert_eq!(
        h.give(&arm, &Message::Join(j), t0),
        Err("not expected by Alex while it waits for acks"),
        "a join of an epoch already joined"
    );
    let patches = h.patches_since(0);
    h.ack(&patches, t0);
    let ack = h.team.agents[0].on_patch(&patches[0]);
    let key = keys().robot(&h.name(patches[0].robot), "ack");
    // The node now collects tick 0's reports: an ack has no place there.
    assert!(h.give(&key, &Message::Ack(ack), t0).is_err());
    let before = h.sent.len();
    h.tick(0, t0);
    let answered = h.patches_since(before);
    h.ack(&answered, t0);
    assert!(h.answers().iter().any(|d| d.tick == Some(0)), "tick 0 answered");
    let roster = Roster {
        tick: 0,
        absent: vec![],
        lost: vec![],
    };
    let again = h.give(&keys().sim_roster(), &Message::Roster(roster), t0);
    assert_eq!(
        again,
        Err("not expected by Alex while it collects reports"),
        "a roster of a tick answered"
    );
    let msg = h.team.sim.tick_msg(RobotIdx(0));
    let rep = h.team.agents[0].on_tick(&msg);
    assert_eq!(
        h.give(&arm, &Message::Report(rep), t0),
        Err("a report for a tick already answered (stale)")
    );
}

#[test]
fn a_restarted_node_replays_the_journal_and_sends_again_what_was_not_acknowledged() {
    let t0 = Instant::now();
    let mut h = Harness::new(&[], t0);
    h.join_all(t0);
    let patches = h.patches_since(0);
    // Alex dies before any ack: a new life from the journal sends the same
    // patches again, with the same ids, and waits for their acks.
    let old = h.journal.clone();
    let mut again = Harness::new(&old, t0);
    let resent = again.patches_since(0);
    assert_eq!(
        resent.iter().map(|p| p.patch.id).collect::<Vec<_>>(),
        patches.iter().map(|p| p.patch.id).collect::<Vec<_>>()
    );
    again.ack(&resent, t0);
    assert_eq!(
        again.answers().len(),
        1,
        "initialization answered in the new life"
    );

    // Past an answer: the new life gives the same answer again.
    let old = again.journal.iter().cloned().fold(old, |mut v, e| {
        v.push(e);
        v
    });
    let third = Harness::new(&old, t0);
    assert_eq!(third.answers(), again.answers());
}

#[test]
fn a_robot_the_roster_calls_absent_is_not_waited_for() {
    let t0 = Instant::now();
    let mut h = Harness::initialized(t0);
    h.roster_with_absent(0, vec![RobotIdx(1)], t0);
    let msg = h.team.sim.tick_msg(RobotIdx(0));
    let rep = h.team.agents[0].on_tick(&msg);
    h.give(&keys().robot("arm", "report"), &Message::Report(rep), t0)
        .unwrap();
    assert!(
        matches!(h.journal.iter().rev().find(|e| matches!(e, Entry::Tick { .. })), Some(Entry::Tick { tick: 0, reports }) if reports.len() == 1)
    );
}

#[test]
fn the_end_sends_the_summary() {
    let t0 = Instant::now();
    let mut h = Harness::new(&[], t0);
    h.join_all(t0);
    let patches = h.patches_since(0);
    h.ack(&patches, t0);
    let end = MissionEnd {
        success: true,
        reason: "done".into(),
        ticks: 1,
        actions: 0,
        actions_failed: 0,
        completed: vec![],
    };
    h.give(&keys().sim_end(), &Message::End(end), t0).unwrap();
    assert!(h.node.finished());
    assert_eq!(h.journal.last(), Some(&Entry::Ended));
    let summary = h.sent.iter().find_map(|(k, m)| match m {
        Message::AlexSummary(s) if *k == keys().alex("summary") => Some(s.clone()),
        _ => None,
    });
    assert_eq!(
        summary.expect("a summary").decisions_us.len(),
        1,
        "initialization, timed"
    );
}

#[test]
fn a_slow_reasoner_is_asked_from_outside_and_alex_goes_on_meanwhile() {
    let t0 = Instant::now();
    let mut quick = Harness::new(&[], t0);
    quick.join_all(t0);
    let mut h = Harness::with(&[], t0, true);
    h.join_all(t0);
    // Initialization asks the reasoner: the question goes out, no patch yet.
    assert_eq!(h.asks.len(), 1, "one question out");
    assert!(h.patches_since(0).is_empty(), "nothing decided before the answer");
    assert_eq!(h.node.awaited(), "the reasoner's answer");
    // Meanwhile Alex is not stuck: time passes without an error (the
    // reasoner has its own limits), and messages are held, not lost.
    let later = t0 + TIMEOUT * 10;
    h.node.handle_timeout(later).unwrap();
    h.drain();
    assert!(h.node.poll_timeout().is_some());
    // And it tells the sim, which waits for its answer, that it is at it.
    assert!(
        h.sent.iter().any(|(k, m)| *k == keys().alex("done")
            && *m == Message::AlexBusy(hbt_protocol::message::AlexBusy { tick: None })),
        "Alex says it is busy: {:?}",
        h.sent
    );
    let roster = Message::Roster(Roster {
        tick: 0,
        absent: vec![],
        lost: vec![],
    });
    assert_eq!(h.give(&keys().sim_roster(), &roster, later), Ok(()));
    h.answer_all(later);
    // The same patches as the symbolic reasoner asked in Alex's own call.
    assert_eq!(h.patches_since(0), quick.patches_since(0));
    // Write-ahead: the answer is journaled before the first patch goes out.
    let answered = h
        .order
        .iter()
        .position(|o| matches!(o, Ok(Entry::Answers(_))))
        .expect("the answer is journaled");
    let first_patch = h
        .order
        .iter()
        .position(|o| matches!(o, Err(Message::Patch(_))))
        .unwrap();
    assert!(answered < first_patch);
    // A whole tick goes as it goes with the quick reasoner.
    for x in [&mut quick, &mut h] {
        let patches = x.patches_since(0);
        x.ack(&patches, later);
        let from = x.sent.len();
        x.tick(0, later);
        x.answer_all(later);
        let more = x.patches_since(from);
        x.ack(&more, later);
    }
    assert_eq!(h.answers(), quick.answers(), "the same answers to the sim");
    assert_eq!(h.patches_since(0), quick.patches_since(0));
}

/// Everyone's token went at tick 0 and came back (a link's hiccup): the sim
/// counted both robots absent, Alex answered tick 0 without them, and the
/// robots joined again and reported tick 0. That report holds the arm's
/// call for help, which it makes once: refused as stale, the mission
/// stalled (CI saw 60 ticks and no action). It goes with the arm's next
/// report instead, and the rover is sent to help.
#[test]
fn a_rejoined_robots_report_of_an_answered_tick_is_not_lost() {
    let t0 = Instant::now();
    let mut h = Harness::initialized(t0);
    h.roster_with_absent(0, vec![RobotIdx(0), RobotIdx(1)], t0);
    assert_eq!(
        h.answers().last().unwrap().tick,
        Some(0),
        "tick 0 answered without reports"
    );
    for r in 0..2u16 {
        let again = h.team.sim.rejoin_msg(RobotIdx(r));
        let j = h.team.agents[r as usize].join(&again);
        assert_eq!(j.epoch, 1);
        let key = keys().robot(&h.name(RobotIdx(r)), "report");
        h.give(&key, &Message::Join(j), t0).unwrap();
    }
    let sent = h.sent.len();
    let msg = h.team.sim.tick_msg(RobotIdx(0));
    let late = h.team.agents[0].on_tick(&msg);
    assert_eq!(late.tick, 0);
    assert!(
        !late.call_help.is_empty(),
        "the arm calls for help at its first tick"
    );
    h.give(&keys().robot("arm", "report"), &Message::Report(late), t0)
        .unwrap();
    let msg = h.team.sim.tick_msg(RobotIdx(1));
    let late = h.team.agents[1].on_tick(&msg);
    h.give(&keys().robot("rover", "report"), &Message::Report(late), t0)
        .unwrap();
    h.team.sim.end_tick();
    h.tick(1, t0);
    let tick1 = h.journal.iter().rev().find_map(|e| match e {
        Entry::Tick { tick: 1, reports } => Some(reports.clone()),
        _ => None,
    });
    let arm = tick1
        .expect("tick 1 complete")
        .into_iter()
        .find(|r| r.robot == RobotIdx(0))
        .unwrap();
    assert!(
        !arm.call_help.is_empty(),
        "the call for help went with the next report"
    );
    assert!(
        h.patches_since(sent).iter().any(|p| p.robot == RobotIdx(1)),
        "the rover is sent to help"
    );
}

#[test]
fn a_compacted_journal_recovers_the_same_alex_as_the_whole_one() {
    let t0 = Instant::now();
    let mut h = Harness::initialized(t0);
    let header = Entry::Header {
        mission: "m".into(),
        scenario: "cafe".into(),
    };
    let mut compactions = 0;
    let mut compacted: Option<Vec<Entry>> = None;
    for tick in 0..4 {
        let from = h.sent.len();
        h.tick(tick, t0);
        let patches = h.patches_since(from);
        h.ack(&patches, t0);
        assert!(matches!(h.journal.last(), Some(Entry::Done(d)) if d.tick == Some(tick)));
        // The world moves on with what the robots started.
        for a in h.team.agents.iter_mut() {
            for c in a.adapter_mut().take_commands() {
                h.team.sim.on_command(c);
            }
        }
        h.team.sim.end_tick();
        h.team.sim.begin_tick();
        let mut whole = vec![header.clone()];
        whole.extend(h.journal.iter().cloned());
        // Compacted from the whole journal, and from the last compaction
        // and the entries after it: both stand for the same state.
        let tail: Vec<Entry> = match &compacted {
            Some(c) => {
                let done_before = h.journal.iter().filter(|e| matches!(e, Entry::Done(_))).count() - 1;
                let mut seen = 0;
                let at = h
                    .journal
                    .iter()
                    .position(|e| {
                        seen += matches!(e, Entry::Done(_)) as usize;
                        seen == done_before
                    })
                    .unwrap();
                c.iter()
                    .cloned()
                    .chain(h.journal[at + 1..].iter().cloned())
                    .collect()
            }
            None => whole.clone(),
        };
        let from_whole = h
            .node
            .compact(&whole)
            .unwrap()
            .expect("a journal ending in an answer compacts");
        let from_tail = h.node.compact(&tail).unwrap().expect("so does a compacted one");
        assert_eq!(from_whole, from_tail, "tick {tick}");
        assert_eq!(from_whole.len(), 3, "header, joins, snapshot");
        assert!(matches!(&from_whole[2], Entry::Snapshot(_)));
        let (a, b) = (Harness::new(&whole, t0), Harness::new(&from_whole, t0));
        let state = |h: &Harness| h.node.alex().unwrap().snapshot().unwrap();
        assert_eq!(state(&a), state(&b), "tick {tick}: the same Alex");
        assert_eq!(state(&a), state(&h), "tick {tick}: the Alex that ran");
        assert_eq!(
            a.answers(),
            b.answers(),
            "tick {tick}: the same answer sent again"
        );
        compacted = Some(from_whole);
        compactions += 1;
    }
    assert_eq!(compactions, 4);
    assert!(
        h.node.alex().unwrap().stats().delegations >= 1,
        "the snapshots held a delegation"
    );
    // A journal that does not end with an answer is left as it is.
    let mut open = vec![header];
    open.extend(h.journal.iter().cloned());
    open.push(Entry::Probed);
    assert_eq!(h.node.compact(&open).unwrap(), None);
}
