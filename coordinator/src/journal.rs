//! What Alex's journal holds: every change of Alex's state, in order, and
//! how a fresh coordinator replays them (the file itself, append-only and
//! synced, is the driver's: `deploy/src/net/journal.rs`).
//!
//! Decision: the journal keeps Alex's *inputs* (joins, reports, acks, losses,
//! tree queries answered) and the reasoner's answers, not snapshots of its
//! state. Alex is a deterministic state machine, so replaying its inputs
//! rebuilds every part of its state exactly, with no second serialization of
//! each internal table to keep in step with the code; and the reasoner's
//! recorded answers make the rebuild exact even with an LLM.

use crate::{Alex, Answer, MissionFailure};
use hbt_protocol::RobotIdx;
use hbt_protocol::message::{AlexDone, Join, PatchAck, PatchMsg, Roster, TickReport};
use serde::{Deserialize, Serialize};

/// One change of Alex's state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Entry {
    /// The first record: which mission this journal is of.
    Header {
        mission: String,
        scenario: String,
    },
    /// Every robot's first join; Alex initializes the task next.
    Joins(Vec<Join>),
    Initialized,
    /// A robot joined again (restart or link back).
    Rejoined(Join),
    /// A tick's roster (its losses are handed on).
    Roster(Roster),
    /// A tick's reports, then Alex's end of the tick.
    Tick {
        tick: u64,
        reports: Vec<TickReport>,
    },
    Acked(PatchAck),
    /// Free-running: a patch refused as stale came back with the robot's
    /// tree, and Alex took it (`Alex::resync`).
    Resynced(PatchAck),
    /// Free-running, after a restart: Alex probed every robot's tree
    /// (`Alex::probe_trees`).
    Probed,
    /// A robot's tree query answered (its unacknowledged patches count as delivered).
    Served(RobotIdx),
    /// Answers the reasoner gave since the last such entry.
    Answers(Vec<Answer>),
    /// Alex's answer for a tick, as sent to the sim.
    Done(AlexDone),
    /// Every ack of a round is in, and Alex answered the calls for help
    /// their passes made (`Alex::answer_calls`).
    Round,
    /// The mission is over: a new start begins a new journal.
    Ended,
}

/// Where Alex is in the lock-step cycle.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// Patches are out: wait for their acks (`halts` counted so far), then
    /// answer `tick` (`None`: task initialization).
    Acks {
        tick: Option<u64>,
        patches: Vec<PatchMsg>,
        halts: Vec<(RobotIdx, u32)>,
    },
    /// The tick cannot go on: answer it with the reason.
    Failed { tick: Option<u64>, reason: String },
    /// This answer was given (and journaled); after a restart, give it again.
    Answered(AlexDone),
}

/// Task initialization as a step.
pub fn initialize_task(alex: &mut Alex) -> Step {
    match alex.initialize() {
        Ok(patches) => Step::Acks {
            tick: None,
            patches,
            halts: vec![],
        },
        Err(f) => Step::Failed {
            tick: None,
            reason: f.reason,
        },
    }
}

/// Hands on the work of the robots a roster calls lost; the first failure, if any.
pub fn take_roster(alex: &mut Alex, r: &Roster) -> Option<String> {
    let mut failure = None;
    for lost in &r.lost {
        if let Err(f) = alex.on_robot_lost(*lost) {
            failure.get_or_insert(f.reason);
        }
    }
    failure
}

/// Alex's end of a tick whose reports are in.
pub fn end_of_tick(alex: &mut Alex, tick: u64, reports: &[TickReport], failure: Option<String>) -> Step {
    for r in reports {
        alex.on_report(r);
    }
    let result = match failure {
        Some(reason) => Err(MissionFailure { reason }),
        None => alex.end_tick(),
    };
    match result {
        Ok(patches) => Step::Acks {
            tick: Some(tick),
            patches,
            halts: vec![],
        },
        Err(f) => Step::Failed {
            tick: Some(tick),
            reason: f.reason,
        },
    }
}

/// Replays a journal into a fresh Alex (decisions dropped: they were
/// given the first time); returns where it stopped (`None`: joined, not
/// initialized).
pub fn replay(alex: &mut Alex, entries: &[Entry]) -> Option<Step> {
    let mut step = None;
    let mut failure = None;
    for e in entries {
        match e {
            Entry::Header { .. } | Entry::Joins(_) | Entry::Answers(_) | Entry::Ended => {}
            Entry::Initialized => step = Some(initialize_task(alex)),
            Entry::Rejoined(j) => alex.on_join(j),
            Entry::Roster(r) => {
                if let Some(f) = take_roster(alex, r) {
                    failure.get_or_insert(f);
                }
            }
            Entry::Tick { tick, reports } => step = Some(end_of_tick(alex, *tick, reports, failure.take())),
            Entry::Acked(a) => {
                alex.on_ack(a);
                if let Some(Step::Acks { halts, .. }) = &mut step
                    && a.sent_commands
                {
                    count_halt(halts, a.robot);
                }
            }
            Entry::Served(r) => {
                alex.tree_state(*r);
            }
            Entry::Probed => {
                alex.probe_trees();
            }
            Entry::Resynced(a) => {
                if let Some((version, tree)) = &a.snapshot {
                    alex.resync(a.robot, *version, tree, a.patch);
                }
            }
            Entry::Done(d) => step = Some(Step::Answered(d.clone())),
            Entry::Round => {
                alex.answer_calls();
            }
        }
    }
    alex.take_events(0);
    step
}

/// One more ack of `robot` that said it sent commands to the sim.
pub fn count_halt(halts: &mut Vec<(RobotIdx, u32)>, robot: RobotIdx) {
    match halts.iter_mut().find(|(r, _)| *r == robot) {
        Some((_, k)) => *k += 1,
        None => halts.push((robot, 1)),
    }
}
