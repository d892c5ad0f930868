//! The robot adapter: how the tick engine runs actions. The sim adapter sends
//! them to the sim; a real robot's adapter calls its own stack. See
//! `deploy/README.md` for writing one.

use hbt_protocol::message::{ActionCommand, ActionHandle, ActionState, ActionStatus};
use hbt_protocol::{GroundAction, RobotIdx};
use std::collections::HashMap;

/// Runs durative actions. The engine starts an action once, polls it on every
/// tick that reaches it, and halts it when its branch is abandoned or patched
/// away. Handles are never reused within a mission.
pub trait RobotAdapter {
    fn start(&mut self, handle: ActionHandle, action: &GroundAction);
    fn poll(&mut self, handle: ActionHandle) -> ActionState;
    /// Stops an action; a no-op for one that has already finished.
    fn halt(&mut self, handle: ActionHandle);
    /// A status reported by whatever executes the actions (the sim's status key).
    fn on_status(&mut self, _status: &ActionStatus) {}
}

/// The adapter for the simulated world: start/halt become commands for the sim,
/// and statuses from the sim answer polls.
#[derive(Debug)]
pub struct SimAdapter {
    robot: RobotIdx,
    outbox: Vec<ActionCommand>,
    states: HashMap<ActionHandle, ActionState>,
}

impl SimAdapter {
    pub fn new(robot: RobotIdx) -> SimAdapter {
        SimAdapter {
            robot,
            outbox: Vec::new(),
            states: HashMap::new(),
        }
    }

    /// The commands for the sim since the last call.
    pub fn take_commands(&mut self) -> Vec<ActionCommand> {
        std::mem::take(&mut self.outbox)
    }
}

impl RobotAdapter for SimAdapter {
    fn start(&mut self, handle: ActionHandle, action: &GroundAction) {
        self.states.insert(handle, ActionState::Running);
        self.outbox.push(ActionCommand::Start {
            robot: self.robot,
            handle,
            action: action.clone(),
        });
    }

    fn poll(&mut self, handle: ActionHandle) -> ActionState {
        match self.states.get(&handle).copied() {
            Some(ActionState::Running) => ActionState::Running,
            Some(done) => {
                self.states.remove(&handle);
                done
            }
            // Never started here (or already reported): nothing runs.
            None => ActionState::Failure,
        }
    }

    fn halt(&mut self, handle: ActionHandle) {
        if self.states.remove(&handle) == Some(ActionState::Running) {
            self.outbox.push(ActionCommand::Halt {
                robot: self.robot,
                handle,
            });
        }
    }

    fn on_status(&mut self, status: &ActionStatus) {
        // Only statuses of runs we still track count; a late one for a halted
        // run is dropped.
        if let Some(s) = self.states.get_mut(&status.handle) {
            *s = status.state;
        }
    }
}

/// An adapter whose actions end up as commands for the sim (the sim adapter,
/// and decorators around it).
pub trait SimCommands {
    /// The commands for the sim since the last call.
    fn take_commands(&mut self) -> Vec<ActionCommand>;

    /// The link to the robot's own executor, for an adapter whose actions
    /// run there instead of on the sim (`--adapter exec`).
    fn executor(&mut self) -> Option<&mut crate::exec_adapter::ExecAdapter> {
        None
    }
}

impl SimCommands for SimAdapter {
    fn take_commands(&mut self) -> Vec<ActionCommand> {
        SimAdapter::take_commands(self)
    }
}

/// The worked example of a robot adapter (`hbt agent --adapter logging`):
/// it wraps another adapter and writes one line per call to stderr, with the
/// time since the robot started, the way a real robot's adapter would log
/// the goals it sends to its own stack. Everything else it passes through.
pub struct LoggingAdapter<A> {
    inner: A,
    name: String,
    domain: std::sync::Arc<hbt_protocol::Domain>,
    started: std::time::Instant,
    last: HashMap<ActionHandle, ActionState>,
}

impl<A> LoggingAdapter<A> {
    pub fn new(inner: A, name: &str, domain: std::sync::Arc<hbt_protocol::Domain>) -> LoggingAdapter<A> {
        LoggingAdapter {
            inner,
            name: name.to_string(),
            domain,
            started: std::time::Instant::now(),
            last: HashMap::new(),
        }
    }

    /// One `tracing` event (kind `adapter_call`) per call: the driver's log
    /// shows it with the rest.
    fn log(&self, what: std::fmt::Arguments<'_>) {
        tracing::info!(
            target: "hbt_agent::adapter",
            role = self.name.as_str(),
            kind = "adapter_call",
            "[{:>9.3}s] {} adapter: {what}",
            self.started.elapsed().as_secs_f64(),
            self.name
        );
    }
}

impl<A: RobotAdapter> RobotAdapter for LoggingAdapter<A> {
    fn start(&mut self, handle: ActionHandle, action: &GroundAction) {
        let what = if self.domain.check_action(action).is_ok() {
            self.domain.fmt_action(action)
        } else {
            format!("{action:?}")
        };
        self.log(format_args!("start #{} {what}", handle.0));
        self.inner.start(handle, action);
    }

    fn poll(&mut self, handle: ActionHandle) -> ActionState {
        let s = self.inner.poll(handle);
        // Log changes only: a poll every tick would drown the log.
        if self.last.insert(handle, s) != Some(s) {
            self.log(format_args!("#{} is {s:?}", handle.0));
        }
        if s != ActionState::Running {
            self.last.remove(&handle);
        }
        s
    }

    fn halt(&mut self, handle: ActionHandle) {
        self.log(format_args!("halt #{}", handle.0));
        self.last.remove(&handle);
        self.inner.halt(handle);
    }

    fn on_status(&mut self, status: &ActionStatus) {
        self.inner.on_status(status);
    }
}

impl<A: SimCommands> SimCommands for LoggingAdapter<A> {
    fn take_commands(&mut self) -> Vec<ActionCommand> {
        self.inner.take_commands()
    }

    fn executor(&mut self) -> Option<&mut crate::exec_adapter::ExecAdapter> {
        self.inner.executor()
    }
}
