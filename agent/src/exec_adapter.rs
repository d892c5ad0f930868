//! The executor adapter (`hbt agent --adapter exec`): the robot's actions
//! run on its own software, its executor, which speaks the JSON protocol of
//! `hbt_protocol::exec` over Zenoh. The tree's starts and halts become
//! commands for the executor; its statuses answer the engine's polls; what
//! it perceives is laid over the tick's observation and passed on to the
//! clock, which keeps the team's view (see [`ExecAdapter::overlay`]).
//!
//! An action whose executor says nothing about it for the timeout fails, as
//! any failure: a failure node, handled like the others. A report that is
//! not valid JSON, not of this protocol's version or names what the
//! mission does not have is refused with the reason (the driver logs,
//! counts and drops it).

use crate::adapter::{RobotAdapter, SimCommands};
use hbt_protocol::exec::{ExecCommand, ExecReport, decode_report};
use hbt_protocol::message::{ActionCommand, ActionHandle, ActionState, Embodied, Observation};
use hbt_protocol::{Atom, Domain, GroundAction};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The default for how long an executor may say nothing about a running action.
pub const EXEC_TIMEOUT: Duration = Duration::from_secs(3);

/// How many ticks a perception is laid over the clock's observations
/// before the team's view must have it (lock-step: the next tick has it).
const OVERLAY_TICKS: u64 = 2;

#[derive(Clone, Debug)]
struct Run {
    state: ActionState,
    /// The executor has until then to say something about it.
    deadline: Instant,
}

/// One perceived atom, laid over the observations until the clock's view
/// agrees or [`OVERLAY_TICKS`] ticks have passed.
#[derive(Clone, Copy, Debug)]
struct Overlay {
    atom: Atom,
    holds: bool,
    /// The first tick it was laid over (`None`: not yet).
    since: Option<u64>,
}

/// A robot adapter whose actions run on the robot's executor.
pub struct ExecAdapter {
    domain: Arc<Domain>,
    timeout: Duration,
    /// The node's clock, set before every call that may start an action.
    now: Instant,
    runs: HashMap<ActionHandle, Run>,
    outgoing: Vec<ExecCommand>,
    /// Starts and halts not yet passed on to the clock.
    actions: Vec<Embodied>,
    /// Ends of runs and perceptions not yet passed on to the clock.
    reports: Vec<Embodied>,
    overlay: Vec<Overlay>,
    /// Runs halted whose executor may still say how they ended (the newest
    /// [`HALTED_KEPT`]).
    halted: Vec<ActionHandle>,
    /// A `sync` went out and its answer (the first perception after it) has
    /// not come (`Some(None)`), or has (`Some(Some(atoms))`).
    sync_answer: Option<Option<Vec<(Atom, bool)>>>,
}

/// How many halted runs an executor's last word is taken for.
const HALTED_KEPT: usize = 16;

impl ExecAdapter {
    pub fn new(domain: Arc<Domain>, timeout: Duration, now: Instant) -> ExecAdapter {
        ExecAdapter {
            domain,
            timeout,
            now,
            runs: HashMap::new(),
            outgoing: Vec::new(),
            actions: Vec::new(),
            reports: Vec::new(),
            overlay: Vec::new(),
            halted: Vec::new(),
            sync_answer: None,
        }
    }

    /// The time, for the deadlines of actions started from now on.
    pub fn set_now(&mut self, now: Instant) {
        self.now = now;
    }

    /// Asks the executor for everything it perceives (when the robot joins).
    pub fn sync(&mut self) {
        self.outgoing.push(ExecCommand::sync());
        self.sync_answer = Some(None);
    }

    /// Whether the last `sync`'s answer is still awaited.
    pub fn awaiting_sync(&self) -> bool {
        matches!(self.sync_answer, Some(None))
    }

    /// The last `sync`'s answer, once, when it has come.
    pub fn take_sync_answer(&mut self) -> Option<Vec<(Atom, bool)>> {
        if matches!(self.sync_answer, Some(Some(_))) {
            return self.sync_answer.take().flatten();
        }
        None
    }

    /// The answer to `sync` is no longer waited for (it came too late).
    pub fn stop_awaiting_sync(&mut self) {
        self.sync_answer = None;
    }

    /// Tells the executor the mission is over.
    pub fn end(&mut self, success: bool) {
        self.outgoing.push(ExecCommand::end(success));
    }

    /// The commands for the executor since the last call, in order.
    pub fn take_outgoing(&mut self) -> Vec<ExecCommand> {
        std::mem::take(&mut self.outgoing)
    }

    /// What to pass on to the clock: the starts and halts, and with
    /// `with_reports` the ends of runs and the perceptions too. A batch
    /// after a patch carries only the former (the clock counts those
    /// batches); the rest goes with the tick's batch.
    pub fn take_embodied(&mut self, with_reports: bool) -> Vec<Embodied> {
        let mut out = std::mem::take(&mut self.actions);
        if with_reports {
            out.append(&mut self.reports);
        }
        out
    }

    /// A report from the executor. `Err` says why it was refused.
    pub fn on_report(&mut self, bytes: &[u8], now: Instant) -> Result<(), String> {
        match decode_report(bytes, &self.domain).map_err(|e| e.to_string())? {
            ExecReport::Status {
                handle,
                state,
                reason,
            } => {
                if let Some(at) = self.halted.iter().position(|h| *h == handle) {
                    // The tree moved on (what the action was for already
                    // holds, as perceived), but the run's end still goes
                    // into the record.
                    if state != ActionState::Running {
                        self.halted.remove(at);
                        self.reports.push(Embodied::Finished {
                            handle,
                            ok: state == ActionState::Success,
                            reason,
                        });
                    }
                    return Ok(());
                }
                let Some(run) = self.runs.get_mut(&handle) else {
                    return Err(format!(
                        "a status of run {}, which this robot did not start",
                        handle.0
                    ));
                };
                if run.state != ActionState::Running {
                    return Err(format!("a status of run {}, which has ended", handle.0));
                }
                run.deadline = now + self.timeout;
                if state != ActionState::Running {
                    run.state = state;
                    self.reports.push(Embodied::Finished {
                        handle,
                        ok: state == ActionState::Success,
                        reason,
                    });
                }
                Ok(())
            }
            ExecReport::Perception(atoms) => {
                if self.awaiting_sync() {
                    self.sync_answer = Some(Some(atoms.clone()));
                }
                for &(atom, holds) in &atoms {
                    self.overlay.retain(|o| o.atom != atom);
                    self.overlay.push(Overlay {
                        atom,
                        holds,
                        since: None,
                    });
                }
                self.reports.push(Embodied::Perceived(atoms));
                Ok(())
            }
        }
    }

    /// When the earliest running action's executor must next say something.
    pub fn next_deadline(&self) -> Option<Instant> {
        self.runs
            .values()
            .filter(|r| r.state == ActionState::Running)
            .map(|r| r.deadline)
            .min()
    }

    /// Fails every running action whose executor has said nothing about it
    /// since its deadline (and tells the executor to halt it). Returns them.
    pub fn expire(&mut self, now: Instant) -> Vec<ActionHandle> {
        let mut late: Vec<ActionHandle> = self
            .runs
            .iter()
            .filter(|(_, r)| r.state == ActionState::Running && r.deadline <= now)
            .map(|(h, _)| *h)
            .collect();
        late.sort();
        for h in &late {
            self.runs.get_mut(h).expect("listed above").state = ActionState::Failure;
            self.outgoing.push(ExecCommand::halt(*h));
            self.reports.push(Embodied::Finished {
                handle: *h,
                ok: false,
                reason: Some(format!(
                    "the executor said nothing about it for {:?}",
                    self.timeout
                )),
            });
        }
        late
    }

    /// Fails every running action at once (the executor's liveliness token
    /// went: whatever it ran is not running any more). Returns them.
    pub fn fail_running(&mut self, reason: &str) -> Vec<ActionHandle> {
        let mut gone: Vec<ActionHandle> = self
            .runs
            .iter()
            .filter(|(_, r)| r.state == ActionState::Running)
            .map(|(h, _)| *h)
            .collect();
        gone.sort();
        for h in &gone {
            self.runs.get_mut(h).expect("listed above").state = ActionState::Failure;
            self.reports.push(Embodied::Finished {
                handle: *h,
                ok: false,
                reason: Some(reason.to_string()),
            });
        }
        gone
    }

    /// Lays what the executor perceived over the clock's observation for
    /// this tick: a perceived atom holds or not as perceived, until the
    /// clock's view (which takes the perceptions in at the end of the tick
    /// they reach it) agrees, or for [`OVERLAY_TICKS`] ticks. So the tick
    /// that sees an action's success also sees what the action did, and a
    /// later change by another robot wins once the clock has it.
    pub fn overlay(&mut self, obs: &mut Observation) {
        lay_over(&mut self.overlay, obs);
    }
}

/// [`ExecAdapter::overlay`] on the list of perceived atoms.
fn lay_over(overlay: &mut Vec<Overlay>, obs: &mut Observation) {
    let tick = obs.tick;
    overlay.retain(|o| {
        let agrees = obs.atoms.contains(&o.atom) == o.holds;
        let since = o.since.unwrap_or(tick);
        !(agrees && o.since.is_some()) && tick < since + OVERLAY_TICKS
    });
    for o in overlay.iter_mut() {
        o.since.get_or_insert(tick);
        let at = obs.atoms.iter().position(|a| *a == o.atom);
        match (o.holds, at) {
            (true, None) => obs.atoms.push(o.atom),
            (false, Some(i)) => {
                obs.atoms.swap_remove(i);
            }
            _ => {}
        }
    }
}

impl RobotAdapter for ExecAdapter {
    fn start(&mut self, handle: ActionHandle, action: &GroundAction) {
        self.runs.insert(
            handle,
            Run {
                state: ActionState::Running,
                deadline: self.now + self.timeout,
            },
        );
        self.outgoing
            .push(ExecCommand::start(handle, action, &self.domain));
        self.actions.push(Embodied::Started {
            handle,
            action: action.clone(),
        });
    }

    fn poll(&mut self, handle: ActionHandle) -> ActionState {
        match self.runs.get(&handle).map(|r| r.state) {
            Some(ActionState::Running) => ActionState::Running,
            Some(done) => {
                self.runs.remove(&handle);
                done
            }
            None => ActionState::Failure,
        }
    }

    fn halt(&mut self, handle: ActionHandle) {
        if self
            .runs
            .remove(&handle)
            .is_some_and(|r| r.state == ActionState::Running)
        {
            self.outgoing.push(ExecCommand::halt(handle));
            self.actions.push(Embodied::Halted { handle });
            if self.halted.len() == HALTED_KEPT {
                self.halted.remove(0);
            }
            self.halted.push(handle);
        }
    }
}

impl SimCommands for ExecAdapter {
    /// Nothing runs on the sim: the executor runs every action.
    fn take_commands(&mut self) -> Vec<ActionCommand> {
        Vec::new()
    }

    fn executor(&mut self) -> Option<&mut ExecAdapter> {
        Some(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hbt_protocol::{ObjId, PredId, RobotIdx};

    fn obs(tick: u64, atoms: Vec<Atom>) -> Observation {
        Observation {
            robot: RobotIdx(0),
            tick,
            visible: vec![],
            atoms,
        }
    }

    #[test]
    fn a_perception_is_laid_over_until_the_view_agrees_or_two_ticks() {
        let a = Atom::new(PredId(0), &[ObjId(1)]);
        let b = Atom::new(PredId(0), &[ObjId(2)]);
        let over = |atom, holds| Overlay {
            atom,
            holds,
            since: None,
        };
        let mut x = vec![over(a, true), over(b, false)];
        let mut o = obs(5, vec![b]);
        lay_over(&mut x, &mut o);
        assert_eq!(o.atoms, vec![a]);
        // Tick 6: the view has `a` and no `b`: nothing left to lay over.
        let mut o = obs(6, vec![a]);
        lay_over(&mut x, &mut o);
        assert!(x.is_empty());
        // A view that never agrees wins after two ticks.
        x.push(over(b, true));
        for t in 7..9 {
            let mut o = obs(t, vec![]);
            lay_over(&mut x, &mut o);
            assert_eq!(o.atoms, vec![b], "tick {t}");
        }
        let mut o = obs(9, vec![]);
        lay_over(&mut x, &mut o);
        assert!(o.atoms.is_empty());
    }
}
