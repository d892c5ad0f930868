//! What a node tells its operator besides the mission's [`crate::Event`]s:
//! a process that went or came back, a clock that waits, a patch that came
//! twice, a journal recovered. The nodes emit notes as outputs (they do no
//! I/O); the drivers log them as structured `tracing` events whose `kind`
//! is [`NoteKind::name`], so a reader (or a test) filters on the kind and
//! its subject, never on the wording of `text`.

use serde::{Deserialize, Serialize};

/// What a note is about: its stable name in logs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoteKind {
    /// A robot's liveliness token went (sim); the clock waits or runs on.
    RobotGone,
    /// A robot's liveliness token came back (sim): it joins at the next tick.
    RobotBack,
    /// A robot has been gone for the grace period (sim): Alex hands its
    /// work on.
    RobotGivenUp,
    /// A robot that was gone joined again (sim, Alex, the robot itself).
    Rejoined,
    /// A robot that joined again reported a tick Alex had answered: its
    /// report goes with its next one (Alex).
    ReportCarried,
    /// The lock-step clock waits for robots that went to come back (sim).
    ClockWaitsForReturn,
    /// The lock-step clock has waited long for a message (sim, every few s).
    ClockWaiting,
    /// Alex's liveliness token went (sim).
    AlexGone,
    /// Alex says it is still deciding a tick (sim): its reasoner takes its
    /// time, and the clock waits for it.
    AlexDeciding,
    /// Alex came back (sim, robots): what it may have missed goes again.
    AlexBack,
    /// The sim's liveliness token went (robots, Alex).
    SimGone,
    /// The sim came back (robots, Alex).
    SimBack,
    /// A robot went before it joined: the task is initialized without it.
    WentBeforeJoin,
    /// Acks are late: Alex sends those patches again.
    AcksLate,
    /// A patch came again: acknowledged, not applied twice (robot).
    PatchAgain,
    /// Alex or the sim recovered from its journal.
    Recovered,
    /// How the mission ended (sim).
    MissionEnded,
    /// A robot's executor said nothing about a running action for its
    /// timeout: the action failed (robot).
    ExecutorSilent,
    /// A mission with no sim: a fact the scenario leaves to a draw that no
    /// robot's executor perceived (sim, at the first tick).
    NotPerceived,
    /// Lock-step: a robot's link went before its commands of the tick came;
    /// the clock holds the tick for it, up to the grace period (sim).
    TickHeld,
    /// A robot whose link went mid-tick is back and answered the tick: it
    /// goes on as it was, with no join again (sim).
    Resumed,
    /// A tick the robot had done came again (its link went mid-tick): what
    /// it answered goes again (robot).
    TickAgain,
}

impl NoteKind {
    /// The name in logs (`--log-format json`'s `kind`).
    pub fn name(self) -> &'static str {
        match self {
            NoteKind::RobotGone => "robot_gone",
            NoteKind::RobotBack => "robot_back",
            NoteKind::RobotGivenUp => "robot_given_up",
            NoteKind::Rejoined => "rejoined",
            NoteKind::ReportCarried => "report_carried",
            NoteKind::ClockWaitsForReturn => "clock_waits_for_return",
            NoteKind::ClockWaiting => "clock_waiting",
            NoteKind::AlexGone => "alex_gone",
            NoteKind::AlexDeciding => "alex_deciding",
            NoteKind::AlexBack => "alex_back",
            NoteKind::SimGone => "sim_gone",
            NoteKind::SimBack => "sim_back",
            NoteKind::WentBeforeJoin => "went_before_join",
            NoteKind::AcksLate => "acks_late",
            NoteKind::PatchAgain => "patch_again",
            NoteKind::Recovered => "recovered",
            NoteKind::MissionEnded => "mission_ended",
            NoteKind::ExecutorSilent => "executor_silent",
            NoteKind::NotPerceived => "not_perceived",
            NoteKind::TickHeld => "tick_held",
            NoteKind::Resumed => "resumed",
            NoteKind::TickAgain => "tick_again",
        }
    }
}

/// One note: its kind, the tick it was made in (if the node knows the
/// clock), the robot it is about (if any), and the line for a person.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Note {
    pub kind: NoteKind,
    pub tick: Option<u64>,
    /// The robot the note is about, by name.
    pub subject: Option<String>,
    pub text: String,
}

impl Note {
    pub fn new(kind: NoteKind, text: String) -> Note {
        Note {
            kind,
            tick: None,
            subject: None,
            text,
        }
    }

    /// Made at `tick`.
    pub fn at(mut self, tick: u64) -> Note {
        self.tick = Some(tick);
        self
    }

    /// About robot `name`.
    pub fn about(mut self, name: &str) -> Note {
        self.subject = Some(name.to_string());
        self
    }
}

impl std::fmt::Display for Note {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}
