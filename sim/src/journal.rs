//! What the sim's journal holds: the clock's inputs that changed the world,
//! in order, so that a restarted sim replays them into a fresh world of the
//! same seed and continues the same mission (the file itself, append-only
//! and synced, is the driver's: `deploy/src/net/journal.rs`).
//!
//! Decision: as Alex's journal, the inputs and not snapshots. The world is
//! a deterministic state machine of its seed and the calls made on it, so
//! replaying the calls rebuilds it exactly (state, running actions and their
//! progress, statuses not yet told, random draws, epochs), with no second
//! serialization of the world to keep in step with the code. What the clock
//! decided by the time of day (a robot given up after the grace period) is
//! journaled as the decision, so that the replay does not decide it again.
//!
//! Each tick writes one `Applied` entry with everything the tick applied, so
//! a crash cuts between ticks or inside one never half-applied: a tick whose
//! entry is not in the journal is done again from its start, with the
//! robots' and Alex's messages, which they send again when the sim is back.

use hbt_protocol::RobotIdx;
use hbt_protocol::message::{ActionCommand, AlexDone, Commands, Embodied, Perception};
use serde::{Deserialize, Serialize};

/// One change of the sim's world or roll call.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum SimEntry {
    /// The first record: which mission and which seed's world.
    Header {
        mission: String,
        scenario: String,
        seed: u64,
    },
    /// Alex's task initialization was taken: the first tick begins.
    Initialized(AlexDone),
    /// A robot's liveliness token went (`up` false) or came back.
    Presence { robot: RobotIdx, up: bool },
    /// A tick's boundary went on, these robots lost (their grace was over).
    Boundary { tick: u64, lost: Vec<RobotIdx> },
    /// Lock-step: what tick `tick` applied, per robot (its tick's batch and
    /// its after-patch ones, `None`: absent), and Alex's answer.
    Applied {
        tick: u64,
        batches: Vec<Option<Vec<Commands>>>,
        done: Option<AlexDone>,
    },
    /// Free-running: one batch, applied as it came.
    FreeBatch(Commands),
    /// Free-running: a tick's period ended.
    FreeTickEnded,
    /// A robot's executor's answer to `sync`, taken into the view.
    Perceived(Perception),
    /// The mission is over: a new start begins a new journal.
    Ended,
    /// Lock-step: the tick held for a robot whose link went before its
    /// commands came was held for the grace period: it goes on without
    /// them (the robot's running action stopped).
    HoldEnded { robot: RobotIdx },
    /// Lock-step: a robot whose link went mid-tick came back and answered
    /// the tick: present again, as if it had never gone.
    Resumed { robot: RobotIdx },
    /// Lock-step: a robot held for said its process had not joined (a new
    /// one): it joined again mid-tick, a new epoch.
    Rejoined { robot: RobotIdx },
}

impl SimEntry {
    /// The commands of one robot's batches of a tick, in the order the sim
    /// applies them: the tick's batch, then the after-patch ones.
    pub(crate) fn commands(batches: &[Commands]) -> (Vec<Embodied>, Vec<ActionCommand>) {
        let mut sorted: Vec<&Commands> = batches.iter().collect();
        sorted.sort_by_key(|b| (b.after_patch, b.batch));
        let embodied = sorted.iter().flat_map(|b| b.embodied.iter().cloned()).collect();
        let cmds = sorted.iter().flat_map(|b| b.cmds.iter().cloned()).collect();
        (embodied, cmds)
    }
}
