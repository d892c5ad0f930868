//! What happened during a mission, in order: one type for every role's
//! events (the sim's action starts, ends and disturbances, a robot's
//! failure nodes, extensions and calls for help, Alex's decisions). The
//! nodes emit them, records keep them, the web view and the log show them;
//! `describe` gives the terminal's line and `kind` the stable name a log
//! reader filters on.

use crate::message::TickReport;
use crate::{Domain, GroundAction, Literal, RobotIdx};
use serde::{Deserialize, Serialize};

/// `$with` on the tick of an event that has one (bound to `$tick`), else
/// `$without`: the one list of the variants that carry a tick.
macro_rules! ticked {
    ($e:expr, $tick:ident => $with:expr, $without:expr) => {
        match $e {
            Event::Initialized { .. } => $without,
            Event::Disturbance { $tick, .. }
            | Event::FailureNode { $tick, .. }
            | Event::LocalExtension { $tick, .. }
            | Event::CallHelp { $tick, .. }
            | Event::Delegated { $tick, .. }
            | Event::HelpOffered { $tick, .. }
            | Event::Retired { $tick, .. }
            | Event::ActionStarted { $tick, .. }
            | Event::ActionFinished { $tick, .. }
            | Event::PatchRefused { $tick, .. }
            | Event::GoalMoved { $tick, .. }
            | Event::GoalDeferred { $tick, .. }
            | Event::GoalReleased { $tick, .. }
            | Event::RobotLost { $tick, .. }
            | Event::Perceived { $tick, .. } => $with,
        }
    };
}

/// Something that happened during a run, in order.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Event {
    Initialized {
        robot: RobotIdx,
        goals: Vec<Literal>,
        /// The goals' estimated cost in ticks (what the allocation balanced).
        #[serde(default)]
        load: u32,
    },
    Disturbance {
        tick: u64,
        description: String,
    },
    FailureNode {
        tick: u64,
        robot: RobotIdx,
        condition: Literal,
    },
    LocalExtension {
        tick: u64,
        robot: RobotIdx,
        condition: Literal,
        action: GroundAction,
        /// The condition the new branch was moved before (PA-BT's conflict rule).
        moved_before: Option<Literal>,
    },
    CallHelp {
        tick: u64,
        robot: RobotIdx,
        condition: Literal,
    },
    Delegated {
        tick: u64,
        requester: RobotIdx,
        helper: RobotIdx,
        condition: Literal,
        action: GroundAction,
        reason: String,
    },
    /// A robot with nothing left to do took a precondition that `requester`
    /// had extended its own tree for and not started, sooner done so (see
    /// `hbt_coordinator::offering`): a delegation nobody called for.
    HelpOffered {
        tick: u64,
        requester: RobotIdx,
        helper: RobotIdx,
        condition: Literal,
        action: GroundAction,
        reason: String,
    },
    Retired {
        tick: u64,
        helper: RobotIdx,
        requester: RobotIdx,
        condition: Literal,
    },
    ActionStarted {
        tick: u64,
        action: GroundAction,
    },
    ActionFinished {
        tick: u64,
        action: GroundAction,
        ok: bool,
        reason: Option<String>,
    },
    PatchRefused {
        tick: u64,
        robot: RobotIdx,
        error: String,
    },
    /// A goal a busy robot had not started went to a robot with nothing
    /// left to do, which gets it done sooner.
    GoalMoved {
        tick: u64,
        goal: Literal,
        from: RobotIdx,
        to: RobotIdx,
        reason: String,
    },
    /// A goal held back at task initialization until the goals it waits
    /// for hold: it moves a thing that they put something on or in (the
    /// tray goes to the counter once the cup is on it; see
    /// `hbt_coordinator::stacking`), or achieving them would undo it or
    /// achieve it on the way (the brisket goes to the board once cooked;
    /// see `hbt_coordinator::ordering`).
    GoalDeferred {
        tick: u64,
        goal: Literal,
        after: Vec<Literal>,
    },
    /// A goal held back is given out: what it waited for holds, and
    /// `robot` bid best for it then.
    GoalReleased {
        tick: u64,
        goal: Literal,
        robot: RobotIdx,
        /// The robot's estimated cost of it.
        cost: u32,
    },
    /// Alex was told a robot is lost and handed its work on.
    RobotLost {
        tick: u64,
        robot: RobotIdx,
        goals_to: Vec<(Literal, RobotIdx)>,
        redelegated: Vec<Literal>,
    },
    /// A robot's executor perceived the world other than the team's view
    /// had it: what changed (a positive literal now holds, a negative one
    /// no longer does), as the clock took it in.
    Perceived {
        tick: u64,
        robot: RobotIdx,
        changed: Vec<Literal>,
    },
}

impl Event {
    /// One line for the terminal.
    pub fn describe(&self, d: &Domain) -> String {
        let name = |r: &RobotIdx| {
            d.robots
                .get(r.index())
                .map_or_else(|| format!("robot #{}", r.0), |x| x.name.clone())
        };
        match self {
            Event::Initialized { robot, goals, load } => format!(
                "[init] {} <- goals: {} (estimated {load} ticks)",
                name(robot),
                goals.iter().map(|g| d.fmt_lit(g)).collect::<Vec<_>>().join(", ")
            ),
            Event::Disturbance { tick, description } => {
                format!("[t={tick}] world: disturbance: {description}")
            }
            Event::FailureNode {
                tick,
                robot,
                condition,
            } => {
                format!(
                    "[t={tick}] {}: failure node {}",
                    name(robot),
                    d.fmt_lit(condition)
                )
            }
            Event::LocalExtension {
                tick,
                robot,
                condition,
                action,
                moved_before,
            } => format!(
                "[t={tick}] {}: local extension {} <- {}{}",
                name(robot),
                d.fmt_lit(condition),
                d.fmt_action(action),
                moved_before
                    .map(|l| format!(" (it would undo {}: moved before it)", d.fmt_lit(&l)))
                    .unwrap_or_default()
            ),
            Event::CallHelp {
                tick,
                robot,
                condition,
            } => {
                format!("[t={tick}] {}: call_help {}", name(robot), d.fmt_lit(condition))
            }
            Event::Delegated {
                tick,
                requester,
                helper,
                condition,
                action,
                reason,
            } => format!(
                "[t={tick}] alex: delegated {} from {} to {}: {} ({reason})",
                d.fmt_lit(condition),
                name(requester),
                name(helper),
                d.fmt_action(action)
            ),
            Event::HelpOffered {
                tick,
                requester,
                helper,
                condition,
                action,
                reason,
            } => format!(
                "[t={tick}] alex: {} offered to take {} from {}: {} ({reason})",
                name(helper),
                d.fmt_lit(condition),
                name(requester),
                d.fmt_action(action)
            ),
            Event::Retired {
                tick,
                helper,
                requester,
                condition,
            } => format!(
                "[t={tick}] alex: {} has served; retired {}'s subtree, {} checks it again",
                d.fmt_lit(condition),
                name(helper),
                name(requester)
            ),
            Event::ActionStarted { tick, action } => {
                format!("[t={tick}] start {}", d.fmt_action(action))
            }
            Event::ActionFinished {
                tick,
                action,
                ok: true,
                ..
            } => format!("[t={tick}] done {}", d.fmt_action(action)),
            Event::ActionFinished {
                tick, action, reason, ..
            } => format!(
                "[t={tick}] FAILED {}: {}",
                d.fmt_action(action),
                reason.as_deref().unwrap_or("failed")
            ),
            Event::PatchRefused { tick, robot, error } => {
                format!("[t={tick}] {}: patch refused: {error}", name(robot))
            }
            Event::GoalMoved {
                tick,
                goal,
                from,
                to,
                reason,
            } => format!(
                "[t={tick}] alex: moved goal {} from {} to {} ({reason})",
                d.fmt_lit(goal),
                name(from),
                name(to)
            ),
            Event::GoalDeferred { tick, goal, after } => format!(
                "[t={tick}] alex: goal {} waits for {} (it moves what they put something on, or they would undo it or do it on their way)",
                d.fmt_lit(goal),
                after.iter().map(|l| d.fmt_lit(l)).collect::<Vec<_>>().join(", ")
            ),
            Event::GoalReleased {
                tick,
                goal,
                robot,
                cost,
            } => format!(
                "[t={tick}] alex: goal {} to {} (what it waited for holds; estimated cost {cost})",
                d.fmt_lit(goal),
                name(robot)
            ),
            Event::RobotLost {
                tick,
                robot,
                goals_to,
                redelegated,
            } => {
                let mut handed: Vec<String> = goals_to
                    .iter()
                    .map(|(g, r)| format!("goal {} to {}", d.fmt_lit(g), name(r)))
                    .collect();
                handed.extend(
                    redelegated
                        .iter()
                        .map(|c| format!("{} back to the failure queue", d.fmt_lit(c))),
                );
                let handed = if handed.is_empty() {
                    "it had no work to hand on".to_string()
                } else {
                    handed.join(", ")
                };
                format!("[t={tick}] alex: {} is lost; {handed}", name(robot))
            }
            Event::Perceived { tick, robot, changed } => format!(
                "[t={tick}] {} perceived: {}",
                name(robot),
                changed
                    .iter()
                    .map(|l| d.fmt_lit(l))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    }
}

impl Event {
    /// The event's stable name in logs (`--log-format json`'s `kind`).
    pub fn kind(&self) -> &'static str {
        match self {
            Event::Initialized { .. } => "initialized",
            Event::Disturbance { .. } => "disturbance",
            Event::FailureNode { .. } => "failure_node",
            Event::LocalExtension { .. } => "local_extension",
            Event::CallHelp { .. } => "call_help",
            Event::Delegated { .. } => "delegated",
            Event::HelpOffered { .. } => "help_offered",
            Event::Retired { .. } => "retired",
            Event::ActionStarted { .. } => "action_started",
            Event::ActionFinished { ok: true, .. } => "action_finished",
            Event::ActionFinished { ok: false, .. } => "action_failed",
            Event::PatchRefused { .. } => "patch_refused",
            Event::GoalMoved { .. } => "goal_moved",
            Event::GoalDeferred { .. } => "goal_deferred",
            Event::GoalReleased { .. } => "goal_released",
            Event::RobotLost { .. } => "robot_lost",
            Event::Perceived { .. } => "perceived",
        }
    }

    /// The tick it happened in (task initialization: before the first, 0).
    pub fn tick(&self) -> u64 {
        ticked!(self, tick => *tick, 0)
    }

    /// The same event at `tick`: a role that decides without knowing the
    /// mission's clock (Alex) has its events stamped by its node.
    pub fn at(mut self, at: u64) -> Event {
        ticked!(&mut self, tick => *tick = at, ());
        self
    }

    /// What a robot's report says happened: each failure node, followed by
    /// what the robot did about it (a local extension or a call for help).
    pub fn of_report(rep: &TickReport) -> Vec<Event> {
        let (tick, robot) = (rep.tick, rep.robot);
        let mut out = Vec::new();
        for f in &rep.failures {
            out.push(Event::FailureNode {
                tick,
                robot,
                condition: f.condition,
            });
            if let Some(l) = rep.local.iter().find(|l| l.node == f.node) {
                out.push(Event::LocalExtension {
                    tick,
                    robot,
                    condition: l.condition,
                    action: l.action.clone(),
                    moved_before: l.moved_before,
                });
            }
            if let Some(h) = rep.call_help.iter().find(|h| h.node == f.node) {
                out.push(Event::CallHelp {
                    tick,
                    robot,
                    condition: h.condition,
                });
            }
        }
        out
    }
}
