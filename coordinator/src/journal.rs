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
//!
//! So that the journal does not grow with the mission, it is compacted
//! (see [`compact`]): the entries up to an answered tick are replayed into a
//! fresh Alex and replaced by one [`Snapshot`] of the state they rebuilt;
//! the entries after it replay on top of it.

use crate::alex::AlexState;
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
    /// What every entry before it rebuilt (see [`compact`]).
    Snapshot(Box<Snapshot>),
    /// The mission is over: a new start begins a new journal.
    Ended,
}

/// The state a journal's entries rebuilt, standing for them: Alex's state,
/// where the replay stopped, and what Alex's node takes from the entries
/// (each robot's last join epoch, whether it joined again, whether the task
/// initialization was answered).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub alex: AlexState,
    pub step: Option<Step>,
    /// A roster's losses that failed, for the tick that comes next.
    pub failure: Option<String>,
    pub epochs: Vec<Option<u32>>,
    pub rejoined: Vec<bool>,
    pub initialization_answered: bool,
}

/// Where Alex is in the lock-step cycle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
pub fn replay(alex: &mut Alex, entries: &[Entry]) -> Result<Option<Step>, String> {
    replay_all(alex, entries).map(|r| r.0)
}

/// [`replay`], with a roster's failure not yet taken by a tick.
fn replay_all(alex: &mut Alex, entries: &[Entry]) -> Result<(Option<Step>, Option<String>), String> {
    let mut step = None;
    let mut failure = None;
    for e in entries {
        match e {
            Entry::Snapshot(s) => {
                alex.restore(&s.alex)?;
                step = s.step.clone();
                failure = s.failure.clone();
            }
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
    Ok((step, failure))
}

/// Each robot's last join epoch after `entries` (of a team of `n`), and
/// whether it joined again, as Alex's node takes joins.
pub fn epochs_of(entries: &[Entry], n: usize) -> Result<(Vec<Option<u32>>, Vec<bool>), String> {
    let (mut epochs, mut rejoined) = (vec![None; n], vec![false; n]);
    for e in entries {
        match e {
            Entry::Joins(js) => js.iter().for_each(|j| {
                take_epoch(&mut epochs, &mut rejoined, j);
            }),
            Entry::Rejoined(j) => {
                take_epoch(&mut epochs, &mut rejoined, j);
            }
            Entry::Snapshot(s) => {
                if s.epochs.len() != n || s.rejoined.len() != n {
                    return Err(format!(
                        "a snapshot of {} robots for a team of {n}",
                        s.epochs.len()
                    ));
                }
                epochs.clone_from(&s.epochs);
                rejoined.clone_from(&s.rejoined);
            }
            _ => {}
        }
    }
    Ok((epochs, rejoined))
}

/// Whether `entries` hold Alex's answer to the task initialization.
pub fn initialization_answered(entries: &[Entry]) -> bool {
    entries.iter().any(|e| match e {
        Entry::Done(d) => d.tick.is_none(),
        Entry::Snapshot(s) => s.initialization_answered,
        _ => false,
    })
}

/// A join's epoch, as Alex's node takes it: `true` if it is newer than the
/// robot's last (a join after the first marks the robot as joined again).
pub fn take_epoch(epochs: &mut [Option<u32>], rejoined: &mut [bool], j: &Join) -> bool {
    let Some(e) = epochs.get_mut(j.robot.index()) else {
        return false;
    };
    let new = e.is_none_or(|e| j.epoch > e);
    if new {
        if e.is_some()
            && let Some(r) = rejoined.get_mut(j.robot.index())
        {
            *r = true;
        }
        *e = Some(j.epoch);
    }
    new
}

/// Compacts a journal that ends with an answered tick (its last entry a
/// `Done`, so that every answer its replay asks for is in it): `fresh`, a
/// new Alex of the mission's joins, replays the entries, and the journal
/// becomes its header, the joins and one [`Snapshot`]. `None` if the
/// journal does not end so, or Alex's state cannot be kept now.
pub fn compact(fresh: &mut Alex, entries: &[Entry]) -> Result<Option<Vec<Entry>>, String> {
    if !matches!(entries.last(), Some(Entry::Done(_))) {
        return Ok(None);
    }
    let (Some(header), Some(joins)) = (
        entries.iter().find(|e| matches!(e, Entry::Header { .. })),
        entries.iter().find(|e| matches!(e, Entry::Joins(_))),
    ) else {
        return Ok(None);
    };
    let (step, failure) = replay_all(fresh, entries)?;
    let Some(alex) = fresh.snapshot() else {
        return Ok(None);
    };
    let (epochs, rejoined) = epochs_of(entries, fresh.robots())?;
    let snapshot = Snapshot {
        alex,
        step,
        failure,
        epochs,
        rejoined,
        initialization_answered: initialization_answered(entries),
    };
    Ok(Some(vec![
        header.clone(),
        joins.clone(),
        Entry::Snapshot(Box::new(snapshot)),
    ]))
}

/// One more ack of `robot` that said it sent commands to the sim.
pub fn count_halt(halts: &mut Vec<(RobotIdx, u32)>, robot: RobotIdx) {
    match halts.iter_mut().find(|(r, _)| *r == robot) {
        Some((_, k)) => *k += 1,
        None => halts.push((robot, 1)),
    }
}
