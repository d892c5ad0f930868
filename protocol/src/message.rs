//! Wire messages: everything the roles exchange. Each role is a state machine
//! that takes these in and gives these out; the drivers only move them.

use crate::action::GroundAction;
use crate::atom::{Atom, Literal};
use crate::patch::{Patch, PatchError, PatchId};
use crate::symbols::{ObjId, RobotIdx};
use crate::tree::{DelegationId, NodeId};
use serde::{Deserialize, Serialize};

/// What a node, or a whole tree, returned from a tick.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Status {
    Success,
    Failure,
    Running,
}

/// What one robot sees at the start of a tick: the objects it can see and the
/// dynamic atoms that hold among them. Atoms about objects it cannot see are
/// absent; the robot keeps what it last knew of them (see `hbt_agent::Belief`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Observation {
    pub robot: RobotIdx,
    pub tick: u64,
    pub visible: Vec<ObjId>,
    pub atoms: Vec<Atom>,
}

/// Names one start of an action by one robot, so a late status of an earlier
/// run is never taken for the current one.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ActionHandle(pub u64);

/// Progress of an action.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ActionState {
    Running,
    Success,
    Failure,
}

/// Agent -> sim (or a real robot's adapter): start or halt an action.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActionCommand {
    Start {
        robot: RobotIdx,
        handle: ActionHandle,
        action: GroundAction,
    },
    Halt {
        robot: RobotIdx,
        handle: ActionHandle,
    },
}

/// Sim -> agent: how an action is doing.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActionStatus {
    pub robot: RobotIdx,
    pub handle: ActionHandle,
    pub state: ActionState,
    /// Why it failed, when it did.
    pub reason: Option<String>,
}

/// Sim -> agent: the clock. Tick `tick` starts with this observation and the
/// statuses of the robot's actions since the previous tick.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TickMsg {
    pub tick: u64,
    pub observation: Observation,
    pub statuses: Vec<ActionStatus>,
    /// Conditions other robots' trees rely on right now (as Alex saw them
    /// at the end of the last tick): the robot starts no action that undoes
    /// one, and waits instead (see `Alex::protections`).
    pub protect: Vec<Literal>,
}

/// A failure node: a condition whose failure made the robot's tree fail.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FailureNode {
    pub node: NodeId,
    pub condition: Literal,
}

/// A robot cannot achieve `condition` itself and asks Alex for help.
/// `ancestors` are the conditions its tree is achieving above this one, so that
/// Alex does not pick an achiever that needs one of them undone (a cycle).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CallHelp {
    pub node: NodeId,
    pub condition: Literal,
    pub ancestors: Vec<Literal>,
}

/// A robot extended its own tree: it replaced `node` (a failed `condition`) by
/// `Fallback(condition, Sequence(pre..., action))`, and, when the action would
/// undo a condition checked before it, moved the new branch before that
/// condition (PA-BT's conflict rule): `patches`, applied in order.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LocalExtension {
    pub node: NodeId,
    pub condition: Literal,
    pub action: GroundAction,
    pub patches: Vec<Patch>,
    /// The condition the branch was moved before, if it was.
    pub moved_before: Option<Literal>,
}

/// Agent -> Alex, once per tick: what happened in the robot's tree.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TickReport {
    pub robot: RobotIdx,
    pub tick: u64,
    /// The tree's version after this tick's local extensions.
    pub tree_version: u64,
    pub status: Status,
    pub observation: Observation,
    /// Failure nodes found this tick, each reported once.
    pub failures: Vec<FailureNode>,
    pub local: Vec<LocalExtension>,
    pub call_help: Vec<CallHelp>,
    /// Delegated subtrees that succeeded this tick: their condition holds.
    pub served: Vec<DelegationId>,
    /// Actions started this tick.
    pub started: Vec<GroundAction>,
}

/// Sim -> agent, then agent -> Alex, before the first tick: what the robot
/// sees, and the fixed (static) facts of the world as the sim drew them.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Join {
    pub robot: RobotIdx,
    /// How many times the sim has joined this robot before (0 the first
    /// time; more after the robot's process restarted or its link came
    /// back). The agent makes its action handles unique per epoch, so a
    /// late status from an earlier life is never taken for a new action.
    pub epoch: u32,
    pub observation: Observation,
    pub statics: Vec<Atom>,
    /// The robot's join to Alex, on its own executor: what the executor
    /// answered to `sync`, laid over every join's observation (the clock's
    /// view of a world nobody simulates lacks what only the robots see).
    /// Empty from the sim.
    pub perceived: Vec<(Atom, bool)>,
}

/// Sim -> Alex on `sim/roster`, before the ticks of `tick` go out, and again
/// within the tick when a robot goes: which robots will not report this tick
/// (`absent`: their process or link is gone), and which are newly `lost`
/// (gone past the sim's grace period; Alex gives their work to others).
/// The sim is the one authority on presence, so the clock, Alex and the
/// robots agree on it tick by tick.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Roster {
    pub tick: u64,
    pub absent: Vec<RobotIdx>,
    pub lost: Vec<RobotIdx>,
}

/// Alex -> agent, the answer to a query on `robot/<name>/tree`: Alex's copy of
/// the robot's tree (its version, the tree, and the patches it includes that
/// the robot has not acknowledged). A robot that (re)joins takes this as its
/// tree, so a restart loses no patch and applies none twice.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TreeState {
    pub robot: RobotIdx,
    pub version: u64,
    pub tree: crate::tree::Subtree,
    pub includes: Vec<PatchId>,
}

/// Agent -> sim: the commands of one tick (`after_patch` false, sent once a
/// tick, possibly empty), or the halts and starts a patch caused within the
/// tick (`after_patch` true).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Commands {
    pub robot: RobotIdx,
    pub tick: u64,
    pub after_patch: bool,
    /// Which batch of its tick this is: 0 the tick's own, 1, 2, ... the
    /// after-patch ones in order. A robot sends its tick's batches again
    /// when the sim comes back (a restarted sim has lost them); the sim
    /// takes each (tick, batch) once.
    #[serde(default)]
    pub batch: u32,
    /// Actions for the sim to run.
    pub cmds: Vec<ActionCommand>,
    /// A robot whose own executor runs its actions (`hbt agent --adapter
    /// exec`): what it started and halted, and what its executor reported
    /// since the last batch, in order. The clock keeps the record of the
    /// actions from these and takes the perceptions into the team's view.
    #[serde(default)]
    pub embodied: Vec<Embodied>,
}

/// What happened at a robot whose own executor runs its actions, as its
/// agent passes it on to the clock.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Embodied {
    Started {
        handle: ActionHandle,
        action: GroundAction,
    },
    Halted {
        handle: ActionHandle,
    },
    /// The run ended: by the executor's word, or failed by the agent when
    /// the executor said nothing about it for its timeout.
    Finished {
        handle: ActionHandle,
        ok: bool,
        reason: Option<String>,
    },
    /// Ground atoms the robot observed, each with its truth.
    Perceived(Vec<(Atom, bool)>),
}

/// Alex -> sim: Alex has answered every report of `tick` (`None`: task
/// initialization) and every patch is acknowledged. `halts` lists, per robot,
/// how many `Commands { after_patch: true }` the sim must wait for (one per
/// ack with `sent_commands`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AlexDone {
    pub tick: Option<u64>,
    pub failure: Option<String>,
    pub halts: Vec<(RobotIdx, u32)>,
    /// Per robot, the conditions the others rely on, for its next tick message.
    pub protect: Vec<(RobotIdx, Vec<Literal>)>,
}

/// Alex -> sim, on `alex/done`: Alex is still deciding `tick` (`None`:
/// task initialization); its reasoner takes its time (an LLM). The sim's
/// wait for Alex's answer starts again, so a slow model does not end the
/// mission as a silent Alex would. Sent every third of the timeout while
/// Alex waits.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AlexBusy {
    pub tick: Option<u64>,
}

/// Sim -> all: the mission is over.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissionEnd {
    pub success: bool,
    pub reason: String,
    pub ticks: u64,
    pub actions: u64,
    pub actions_failed: u64,
    /// Completed actions with the tick they completed at, in order.
    pub completed: Vec<(u64, GroundAction)>,
}

/// Agent -> launcher when the mission ends.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FinalTree {
    pub robot: RobotIdx,
    pub version: u64,
    pub tree: crate::tree::Subtree,
    /// How long each of the agent's decisions took (a tick that met a
    /// failure node: it extended its tree or called for help), in
    /// microseconds, as its process measured them.
    pub decisions_us: Vec<u32>,
}

/// What the LLM reasoner did over a mission.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LlmStats {
    /// Requests answered by the model (each retry after an invalid answer counts).
    pub calls: u64,
    /// Questions answered from the cache, without a call.
    pub cache_hits: u64,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    pub latency_ms: f64,
    /// Answers that failed validation (unknown robot or action, wrong
    /// arguments, not an achiever, not JSON).
    pub invalid_answers: u64,
    /// Requests that failed (HTTP error, timeout, unreachable).
    pub errors: u64,
    /// Questions the symbolic reasoner answered instead.
    pub fallbacks: u64,
    /// Questions the model decided (a valid answer), and of those: with
    /// more than one candidate listed, the same ground action as the
    /// symbolic reasoner's choice, the first candidate listed (among those
    /// with more than one), and a reason copied from the prompt's example.
    /// They tell a model's own judgement from copying (issue 34).
    #[serde(default)]
    pub decided: u64,
    #[serde(default)]
    pub among_several: u64,
    #[serde(default)]
    pub same_as_symbolic: u64,
    #[serde(default)]
    pub first_listed: u64,
    #[serde(default)]
    pub reason_copied: u64,
}

/// Alex -> launcher when the mission ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlexSummary {
    pub reasoner: String,
    pub reasoner_calls: u64,
    pub delegations: u64,
    pub local_extensions: u64,
    /// How long each of Alex's decisions took (a task initialization or a
    /// round of a tick that asked the reasoner), in microseconds.
    pub decisions_us: Vec<u32>,
    /// How long each assignment took (a call for help answered: the
    /// protections, the reasoner's choice, the patches), in microseconds;
    /// a tick's decision above holds one per call that came in it.
    #[serde(default)]
    pub assignments_us: Vec<u32>,
    /// With an LLM reasoner: its counters.
    #[serde(default)]
    pub llm: Option<LlmStats>,
}

/// Alex -> agent.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PatchMsg {
    pub robot: RobotIdx,
    pub patch: Patch,
    /// Set on the last patch Alex sends this robot in one answer (a tick's,
    /// or any other batch): once it is applied, the robot acts on its tree
    /// within the tick (see the agent's `on_patch`), starting no action that
    /// undoes one of these conditions (what the other robots' trees rely on
    /// now, as `TickMsg::protect` at the next tick). Earlier patches of the
    /// batch are built on one another; acting between them would change
    /// the tree under the next one.
    pub act_now: Option<Vec<Literal>>,
}

/// Agent -> Alex: a patch applied (the tree's new version) or refused.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PatchAck {
    pub robot: RobotIdx,
    pub patch: PatchId,
    pub result: Result<u64, PatchError>,
    /// Applying the patch halted a running action or its pass started one:
    /// a `Commands { after_patch: true }` went to the sim before this ack.
    pub sent_commands: bool,
    /// With a refusal for a stale version: the robot's tree as it is (version
    /// and snapshot), so that Alex can resync its mirror and send again.
    pub snapshot: Option<(u64, crate::tree::Subtree)>,
    /// A patch applied within a tick: the robot ticked its tree again at
    /// once (see the agent's `on_patch`), and this is what it did then, as
    /// in a tick report (extensions, calls for help, served delegations).
    pub pass: Option<Box<TickReport>>,
}

/// Every message of the protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Message {
    Tick(TickMsg),
    Command(ActionCommand),
    Report(TickReport),
    Join(Join),
    Patch(PatchMsg),
    Ack(PatchAck),
    Commands(Commands),
    AlexDone(AlexDone),
    End(MissionEnd),
    FinalTree(FinalTree),
    AlexSummary(AlexSummary),
    Roster(Roster),
    TreeState(TreeState),
    AlexBusy(AlexBusy),
    Trace(TickTrace),
    /// Alex -> whoever watches: one of Alex's decisions as it is made
    /// (`hbt coordinator --events`, for a distributed run's view or record).
    Event(crate::event::Event),
    Perception(Perception),
    NotJoined(NotJoined),
}

/// Agent -> sim, on `robot/<name>/cmd`: a tick came to a robot process that
/// has not joined (it was started again while its token was gone). The sim
/// held the tick for the robot, hoping its process had kept its tree (a
/// link that went and came back); this says it did not: the sim joins it
/// again at once, a new epoch, from Alex's copy of its tree.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct NotJoined {
    pub robot: RobotIdx,
    pub tick: u64,
}

/// Agent -> sim, on `robot/<name>/cmd`, before the robot's join goes to
/// Alex: what the robot's executor answered to `sync` (everything it
/// perceives). The clock lays it over the team's view before the first
/// tick, and Alex has it in the join's observation, so a mission whose
/// world nobody simulates starts from what the robots see (where the
/// scenario leaves a fact to a draw, nothing else says it).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Perception {
    pub robot: RobotIdx,
    pub atoms: Vec<(Atom, bool)>,
}

/// Agent -> whoever watches (a launcher's view or record): what each node
/// of the robot's tree returned at a tick (`hbt agent --trace`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TickTrace {
    pub robot: RobotIdx,
    pub tick: u64,
    pub statuses: Vec<(crate::tree::NodeId, Status)>,
}

/// `d` in whole microseconds (saturating), as the wire carries decision
/// times (`FinalTree::decisions_us`, `AlexSummary::decisions_us`).
pub fn micros(d: std::time::Duration) -> u32 {
    u32::try_from(d.as_micros()).unwrap_or(u32::MAX)
}
