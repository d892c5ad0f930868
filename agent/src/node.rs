//! A robot as a node of the mission: the agent role plus what a robot's
//! process must know of the others, without I/O (the quinn-proto pattern).
//! The driver feeds it messages with their keys, liveliness changes and the
//! time, and carries out what it gives back; `hbt agent` is a pump over it.
//!
//! What the node adds to [`Agent`]: a join of an epoch already joined and a
//! tick already done are refused (replays and duplicates); a join is answered
//! only after Alex's copy of the tree is in (a restarted robot resumes from
//! it); when Alex comes back, the robot asks again for the help it asked for
//! and sends its last message again (a restarted Alex may have missed it);
//! when the sim announces the end, the final tree goes out with the times of
//! the robot's decisions; a silent stretch of three timeouts, or the sim gone
//! past the grace period, ends the robot with the reason.

use crate::adapter::{RobotAdapter, SimCommands};
use crate::agent::Agent;
use hbt_planning::Planner;
use hbt_protocol::keys::Keys;
use hbt_protocol::message::{Commands, FinalTree, Join, Message, Perception, TickReport, TreeState};
use hbt_protocol::note::{Note, NoteKind};
use hbt_protocol::presence::{SimChange, SimWatch, sim_went_note};
use hbt_protocol::{Domain, Event, RobotIdx};
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What the node asks its driver to do.
#[derive(Clone, Debug, PartialEq)]
pub enum AgentOutput {
    /// Publish `msg` on `key` (commands to the sim, reports and acks to Alex,
    /// the final tree).
    Send { key: String, msg: Message },
    /// Ask Alex for this robot's tree on `key` and hand the answer to
    /// [`AgentNode::tree_fetched`] before anything else.
    FetchTree { key: String },
    /// Something the robot did: a failure node and what it did about it
    /// (from its tick's report or the pass after a patch), a patch refused.
    Event(Event),
    /// A note for the operator.
    Note(Note),
    /// Publish `payload` (JSON, `hbt_protocol::exec`) on `key` for the
    /// robot's own executor (`--adapter exec`).
    ToExecutor { key: String, payload: String },
    /// Declare (`up`) or withdraw the robot's liveliness token: a robot on
    /// an executor is there for the team only while its executor is, so
    /// the clock and Alex treat a dead executor as a robot gone (waited for,
    /// then lost and its work handed on) and its return as a rejoin.
    Presence { up: bool },
}

/// How long a robot waits for the others.
#[derive(Clone, Copy, Debug)]
pub struct AgentNodeConfig {
    /// The longest wait for another process.
    pub timeout: Duration,
    /// How long the sim may be gone before the robot gives up.
    pub grace: Duration,
    /// Record which nodes each tick visits (`Agent::last_trace`), for records.
    pub trace: bool,
    /// And publish them after each tick on `robot/<name>/trace` (for the
    /// view or record of a distributed run; implies `trace`).
    pub publish_trace: bool,
}

/// One robot's node.
pub struct AgentNode<A: RobotAdapter + SimCommands> {
    robot: RobotIdx,
    name: String,
    domain: Arc<Domain>,
    keys: Keys,
    cfg: AgentNodeConfig,
    /// The adapter until the first join makes the agent.
    adapter: Option<A>,
    /// A planner to use instead of one made from the join's facts.
    planner: Option<Arc<Planner>>,
    agent: Option<Agent<A>>,
    tick: u64,
    /// The last tick done and the epoch joined: an older or equal one again
    /// is a replay (or a duplicate) and refused.
    last_tick: Option<u64>,
    epoch: Option<u32>,
    /// The robot's join, waiting for Alex's tree.
    joining: Option<Join>,
    /// The join, with Alex's tree taken, waiting for the executor's answer
    /// to `sync` (until `sync_deadline`).
    perceiving: Option<Join>,
    sync_deadline: Option<Instant>,
    /// What Alex last had from this robot: sent again when Alex comes back.
    last_join: Option<Message>,
    last_report: Option<Message>,
    /// This tick's command batches, sent again when the sim comes back (a
    /// restarted sim continues the tick from its journal, without them).
    tick_batches: Vec<Message>,
    alex_gone: bool,
    sim: SimWatch,
    /// The sim waits up to the timeout for each process, so a silent
    /// stretch of three timeouts means the sim itself is gone.
    deadline: Instant,
    /// Decision times (ticks with failures), sent with the final tree.
    decisions_us: Vec<u32>,
    finished: bool,
    out: VecDeque<AgentOutput>,
}

/// Why the node stopped.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AgentNodeError {
    #[error("no robot `{name}` in the scenario (robots: {robots})")]
    NoSuchRobot { name: String, robots: String },
    #[error("planning for {robot}: {error}")]
    Planner { robot: String, error: String },
    #[error("Alex's tree for {robot} does not load: {error}")]
    BadTree { robot: String, error: String },
    #[error("{0}")]
    Silence(String),
}

impl<A: RobotAdapter + SimCommands> AgentNode<A> {
    /// The node of robot `name`, acting through `adapter`.
    pub fn new(
        domain: Arc<Domain>,
        name: &str,
        adapter: A,
        keys: Keys,
        cfg: AgentNodeConfig,
        now: Instant,
    ) -> Result<AgentNode<A>, AgentNodeError> {
        let robot = domain.robot(name).ok_or_else(|| AgentNodeError::NoSuchRobot {
            name: name.to_string(),
            robots: domain
                .robots
                .iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })?;
        Ok(AgentNode {
            robot,
            name: name.to_string(),
            domain,
            keys,
            cfg,
            adapter: Some(adapter),
            planner: None,
            agent: None,
            tick: 0,
            last_tick: None,
            epoch: None,
            joining: None,
            perceiving: None,
            sync_deadline: None,
            last_join: None,
            last_report: None,
            tick_batches: Vec::new(),
            alex_gone: false,
            sim: SimWatch::default(),
            deadline: now + cfg.timeout * 3,
            decisions_us: Vec::new(),
            finished: false,
            out: VecDeque::new(),
        })
    }

    /// Uses `planner` rather than one made from the join's facts: in one
    /// process the team shares one planner and its caches. It must be over
    /// the facts the sim's join carries.
    pub fn share_planner(&mut self, planner: Arc<Planner>) {
        self.planner = Some(planner);
    }

    pub fn robot(&self) -> RobotIdx {
        self.robot
    }

    /// The agent, once the first join made it.
    pub fn agent(&self) -> Option<&Agent<A>> {
        self.agent.as_ref()
    }

    /// The sim announced the end and the final tree is out.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The next thing the driver must do, in order.
    pub fn poll_output(&mut self) -> Option<AgentOutput> {
        self.out.pop_front()
    }

    /// When the node next needs [`AgentNode::handle_timeout`].
    pub fn poll_timeout(&mut self) -> Instant {
        let sim = self.sim.until(self.deadline, self.cfg.grace);
        let sim = self.sync_deadline.map_or(sim, |t| t.min(sim));
        match self.executor().and_then(|x| x.next_deadline()) {
            Some(t) => t.min(sim),
            None => sim,
        }
    }

    /// The time [`AgentNode::poll_timeout`] named has come: an executor
    /// that said nothing in time fails its action; a silent sim ends the
    /// robot.
    pub fn handle_timeout(&mut self, now: Instant) -> Result<(), AgentNodeError> {
        if self.sync_deadline.is_some_and(|t| now >= t) {
            self.sync_deadline = None;
            let line = format!(
                "{}: the executor did not answer `sync` within {:?}: the robot joins with the clock's view alone (an executor answers `sync` with a perception, empty if it perceives nothing)",
                self.name, self.cfg.timeout
            );
            let name = self.name.clone();
            self.note(Note::new(NoteKind::ExecutorSilent, line).about(&name));
            if let Some(x) = self.executor() {
                x.stop_awaiting_sync();
            }
            self.join_when_perceived();
        }
        let late = self.executor().map(|x| x.expire(now)).unwrap_or_default();
        if !late.is_empty() {
            let line = format!(
                "{}: the executor said nothing about run {} in time: the action fails (is the robot's executor running on {}?)",
                self.name,
                late.iter()
                    .map(|h| h.0.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                self.key("exec/command")
            );
            let name = self.name.clone();
            self.note(
                Note::new(NoteKind::ExecutorSilent, line)
                    .at(self.tick)
                    .about(&name),
            );
            self.flush_executor();
        }
        if now < self.sim.until(self.deadline, self.cfg.grace) {
            return Ok(());
        }
        Err(AgentNodeError::Silence(
            self.sim.gone(self.cfg.grace).unwrap_or_else(|| {
                format!(
                    "timed out waiting for the sim on {} (is `hbt sim` running?)",
                    self.key("tick")
                )
            }),
        ))
    }

    /// A liveliness token appeared (`up`) or went on `key`.
    pub fn handle_presence(&mut self, key: &str, up: bool, now: Instant) {
        if key == self.keys.alive_executor(&self.name) {
            let tick = self.tick;
            let name = self.name.clone();
            let Some(x) = self.executor() else { return };
            if up {
                // A restarted executor says again what the robot perceives.
                x.sync();
                self.flush_executor();
                self.out.push_back(AgentOutput::Presence { up: true });
                return;
            }
            let failed = x.fail_running("the robot's executor is gone (its liveliness token went)");
            let line = format!(
                "{name}: the executor's liveliness token is gone; {} running action(s) fail, and the robot leaves the team until it is back",
                failed.len()
            );
            self.note(Note::new(NoteKind::ExecutorSilent, line).at(tick).about(&name));
            self.out.push_back(AgentOutput::Presence { up: false });
        } else if key == self.keys.alive("sim") {
            match self.sim.on_presence(up, now) {
                Some(SimChange::Back) => {
                    let line = match self.tick_batches.len() {
                        0 => format!("{}: the sim is back", self.name),
                        n => format!(
                            "{}: the sim is back: sending it tick {}'s {n} command batch(es) again",
                            self.name, self.tick
                        ),
                    };
                    self.note(Note::new(NoteKind::SimBack, line).at(self.tick));
                    for m in self.tick_batches.clone() {
                        self.send(self.key("cmd"), m);
                    }
                }
                Some(SimChange::Went) => self.note(sim_went_note(&self.name, self.cfg.grace)),
                None => {}
            }
        } else if key == self.keys.alive("alex") {
            if !up {
                self.alex_gone = true;
            } else if std::mem::take(&mut self.alex_gone) {
                // The last report, or the join before the first one (a
                // join's observation is stale after that).
                if let Some(a) = self.agent.as_mut() {
                    a.ask_again_for_help();
                }
                if let Some(m) = self.last_report.clone().or(self.last_join.clone()) {
                    let line = format!("{}: Alex is back: sending it our last message again", self.name);
                    self.note(Note::new(NoteKind::AlexBack, line));
                    self.send(self.key("report"), m);
                }
            }
        }
    }

    /// A message that came on `key`. `Ok(Err(reason))`: it has no place here
    /// (the driver logs, counts and drops it); `Err`: the robot cannot go on.
    pub fn handle_message(
        &mut self,
        key: &str,
        msg: &Message,
        now: Instant,
    ) -> Result<Result<(), &'static str>, AgentNodeError> {
        self.deadline = now + self.cfg.timeout * 3;
        let tick_key = key == self.key("tick");
        let robot = self.robot;
        match msg {
            // The sim passes on that Alex is still deciding: the tick is
            // late, not lost (the wait above starts again).
            Message::AlexBusy(_) if tick_key => Ok(Ok(())),
            Message::Join(j) if j.robot == robot && tick_key && self.epoch.is_none_or(|e| j.epoch > e) => {
                self.epoch = Some(j.epoch);
                if self.agent.is_none() {
                    let planner = match self.planner.clone() {
                        Some(p) => p,
                        None => Arc::new(Planner::with_statics(self.domain.clone(), &j.statics).map_err(
                            |e| AgentNodeError::Planner {
                                robot: self.name.clone(),
                                error: e.to_string(),
                            },
                        )?),
                    };
                    let adapter = self.adapter.take().expect("the adapter waits for the first join");
                    let mut agent = Agent::new(robot, planner, adapter);
                    agent.set_tracing(self.cfg.trace || self.cfg.publish_trace);
                    self.agent = Some(agent);
                }
                let agent = self.agent.as_mut().expect("made above");
                self.joining = Some(agent.join(j));
                // The executor says what the robot perceives now; the join
                // to Alex waits for that (up to the timeout).
                if let Some(x) = agent.adapter_mut().executor() {
                    x.sync();
                    self.sync_deadline = Some(now + self.cfg.timeout);
                }
                self.flush_executor();
                // The tree is Alex's copy: empty the first time, as it was
                // (with every patch sent meanwhile) after a restart.
                self.out.push_back(AgentOutput::FetchTree {
                    key: self.key("tree"),
                });
                Ok(Ok(()))
            }
            Message::Tick(t)
                if t.observation.robot == robot
                    && tick_key
                    && self.agent.is_some()
                    && self.last_tick.is_none_or(|l| t.tick > l) =>
            {
                let agent = self.agent.as_mut().expect("checked above");
                self.tick = t.tick;
                self.last_tick = Some(t.tick);
                let t0 = Instant::now();
                let rep = match agent.adapter_mut().executor() {
                    Some(x) => {
                        // What the robot perceived itself is laid over the
                        // clock's view for its own tree. Alex still gets
                        // the clock's view, as every other robot reports
                        // it: one view for all in a tick, never two that
                        // alternate (free-running, Alex takes each report
                        // as it comes); the perception reaches it through
                        // the clock a tick later.
                        let mut own = t.clone();
                        x.set_now(now);
                        x.overlay(&mut own.observation);
                        let mut rep = agent.on_tick(&own);
                        rep.observation = t.observation.clone();
                        rep
                    }
                    None => agent.on_tick(t),
                };
                if !rep.failures.is_empty() {
                    self.decisions_us
                        .push(hbt_protocol::message::micros(t0.elapsed()));
                }
                let adapter = agent.adapter_mut();
                let batch = Commands {
                    robot,
                    tick: t.tick,
                    after_patch: false,
                    batch: 0,
                    cmds: adapter.take_commands(),
                    embodied: adapter
                        .executor()
                        .map(|x| x.take_embodied(true))
                        .unwrap_or_default(),
                };
                self.flush_executor();
                self.events(&rep);
                let batch = Message::Commands(batch);
                self.tick_batches = vec![batch.clone()];
                self.send(self.key("cmd"), batch);
                let rep = Message::Report(rep);
                self.send(self.key("report"), rep.clone());
                self.last_report = Some(rep);
                if self.cfg.publish_trace
                    && let Some(a) = &self.agent
                {
                    let trace = hbt_protocol::message::TickTrace {
                        robot,
                        tick: t.tick,
                        statuses: a.last_trace().to_vec(),
                    };
                    self.send(self.key("trace"), Message::Trace(trace));
                }
                Ok(Ok(()))
            }
            Message::Patch(p)
                if p.robot == robot
                    && self.keys.robot_of(key) == Some(self.name.as_str())
                    && self.agent.is_some() =>
            {
                let agent = self.agent.as_mut().expect("checked above");
                if let Some(x) = agent.adapter_mut().executor() {
                    x.set_now(now);
                }
                let duplicates = agent.duplicate_patches();
                let ack = agent.on_patch(p);
                let again = agent.duplicate_patches() > duplicates;
                let adapter = agent.adapter_mut();
                let cmds = adapter.take_commands();
                let embodied = adapter
                    .executor()
                    .map(|x| x.take_embodied(false))
                    .unwrap_or_default();
                self.flush_executor();
                if !again && let Some(pass) = &ack.pass {
                    self.events(pass);
                }
                if again {
                    let line = format!(
                        "{}: patch {} came again: acknowledged, not applied twice",
                        self.name, p.patch.id
                    );
                    self.note(Note::new(NoteKind::PatchAgain, line).at(self.tick));
                }
                if let Err(e) = &ack.result {
                    self.out.push_back(AgentOutput::Event(Event::PatchRefused {
                        tick: self.tick,
                        robot,
                        error: e.to_string(),
                    }));
                }
                if !cmds.is_empty() || !embodied.is_empty() {
                    let batch = Commands {
                        robot,
                        tick: self.tick,
                        after_patch: true,
                        batch: self.tick_batches.len().max(1) as u32,
                        cmds,
                        embodied,
                    };
                    let batch = Message::Commands(batch);
                    self.tick_batches.push(batch.clone());
                    self.send(self.key("cmd"), batch);
                }
                self.send(self.key("ack"), Message::Ack(ack));
                Ok(Ok(()))
            }
            Message::End(end) if key == self.keys.sim_end() => {
                if let Some(x) = self.agent.as_mut().and_then(|a| a.adapter_mut().executor()) {
                    x.end(end.success);
                }
                self.flush_executor();
                if let Some(a) = &self.agent {
                    let fin = FinalTree {
                        robot,
                        version: a.tree().version(),
                        tree: a.tree().snapshot(),
                        decisions_us: std::mem::take(&mut self.decisions_us),
                    };
                    self.send(self.key("final"), Message::FinalTree(fin));
                }
                self.finished = true;
                Ok(Ok(()))
            }
            // The sim sends the tick again to a robot whose link went
            // mid-tick: what the robot answered may have gone with the link,
            // so it goes again (the sim and Alex take each once).
            Message::Tick(t)
                if t.observation.robot == robot
                    && tick_key
                    && self.agent.is_some()
                    && self.last_tick == Some(t.tick) =>
            {
                let line = format!(
                    "{}: tick {} came again: sending its {} command batch(es) and report again",
                    self.name,
                    t.tick,
                    self.tick_batches.len()
                );
                self.note(Note::new(NoteKind::TickAgain, line).at(t.tick));
                for m in self.tick_batches.clone() {
                    self.send(self.key("cmd"), m);
                }
                if let Some(rep) = self.last_report.clone() {
                    self.send(self.key("report"), rep);
                }
                Ok(Ok(()))
            }
            // A tick before any join: this process was started again while
            // the sim held the tick for the robot's old one. It says so, and
            // the sim joins it at once.
            Message::Tick(t) if t.observation.robot == robot && tick_key && self.agent.is_none() => {
                let nj = Message::NotJoined(hbt_protocol::message::NotJoined { robot, tick: t.tick });
                self.send(self.key("cmd"), nj);
                Ok(Err("a tick before the robot joined: it asks the sim for a join"))
            }
            Message::Tick(_) => Ok(Err("a tick already done (stale or a duplicate)")),
            Message::Join(_) => Ok(Err("a join of an epoch already joined (a duplicate)")),
            _ => Ok(Err("not expected by this agent now")),
        }
    }

    /// A report of the robot's executor on `robot/<name>/exec/report` (the
    /// raw JSON). `Err` says why it was refused (the driver logs, counts and
    /// drops it); so is any report for a robot without an executor.
    pub fn handle_executor(&mut self, payload: &[u8], now: Instant) -> Result<(), String> {
        let Some(x) = self.executor() else {
            return Err("this robot runs its actions on the sim, not on an executor".into());
        };
        x.on_report(payload, now)?;
        self.join_when_perceived();
        Ok(())
    }

    /// The executor adapter, before or after the first join.
    fn executor(&mut self) -> Option<&mut crate::exec_adapter::ExecAdapter> {
        match self.agent.as_mut() {
            Some(a) => a.adapter_mut().executor(),
            None => self.adapter.as_mut().and_then(|a| a.executor()),
        }
    }

    /// What the adapter has for the executor goes out, in order.
    fn flush_executor(&mut self) {
        let key = self.key("exec/command");
        let cmds = self.executor().map(|x| x.take_outgoing()).unwrap_or_default();
        for c in cmds {
            self.out.push_back(AgentOutput::ToExecutor {
                key: key.clone(),
                payload: c.to_json(),
            });
        }
    }

    /// Alex's copy of this robot's tree, the answer to
    /// [`AgentOutput::FetchTree`]: the robot takes it and sends its join.
    pub fn tree_fetched(&mut self, state: &TreeState) -> Result<(), AgentNodeError> {
        let (Some(agent), Some(join)) = (self.agent.as_mut(), self.joining.take()) else {
            return Ok(());
        };
        agent.restore(state).map_err(|e| AgentNodeError::BadTree {
            robot: self.name.clone(),
            error: e.to_string(),
        })?;
        if join.epoch > 0 {
            let line = format!(
                "{}: joined again (epoch {}), tree version {} from Alex ({} nodes)",
                self.name,
                join.epoch,
                state.version,
                agent.tree().len()
            );
            self.note(Note::new(NoteKind::Rejoined, line).about(&self.name.clone()));
        }
        self.perceiving = Some(join);
        self.join_when_perceived();
        Ok(())
    }

    /// Sends the join waiting in `perceiving` once the executor answered
    /// `sync` or is no longer waited for (or at once, on the sim): on an
    /// executor its perception first to the clock (`Message::Perception`,
    /// empty past the timeout, so the clock does not wait for it as well),
    /// then the join to Alex with it.
    fn join_when_perceived(&mut self) {
        if self.perceiving.is_none() {
            return;
        }
        let answer = match self.executor() {
            Some(x) if x.awaiting_sync() => return,
            Some(x) => Some(x.take_sync_answer().unwrap_or_default()),
            None => None,
        };
        let mut join = self.perceiving.take().expect("checked above");
        self.sync_deadline = None;
        if let Some(atoms) = answer {
            self.send(
                self.key("cmd"),
                Message::Perception(Perception {
                    robot: self.robot,
                    atoms: atoms.clone(),
                }),
            );
            join.perceived = atoms;
        }
        let join = Message::Join(join);
        self.send(self.key("report"), join.clone());
        self.last_join = Some(join);
        self.last_report = None;
    }

    fn key(&self, leaf: &str) -> String {
        self.keys.robot(&self.name, leaf)
    }

    fn send(&mut self, key: String, msg: Message) {
        self.out.push_back(AgentOutput::Send { key, msg });
    }

    fn events(&mut self, rep: &TickReport) {
        self.out
            .extend(Event::of_report(rep).into_iter().map(AgentOutput::Event));
    }

    fn note(&mut self, note: Note) {
        self.out.push_back(AgentOutput::Note(note));
    }
}
