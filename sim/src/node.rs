//! The sim as a node of the mission: the clock's state machine, without I/O
//! (the quinn-proto pattern). A driver feeds it what arrives (messages with
//! their keys, liveliness changes, the time) and carries out what it gives
//! back (messages to publish, events, notes, the end); the Zenoh driver
//! (`hbt sim`) is a pump over it, and the roll call, the waits and the end
//! rule are tested here without processes.
//!
//! One tick, in lock-step: the goal and the tick bound are checked; robots
//! whose liveliness token went are waited for up to the grace period, the
//! clock stopped (then they are lost, and Alex hands their work on); the
//! roster goes to Alex and a tick to every robot present; the clock waits
//! for every present robot's commands, Alex's answer and the halts his
//! patches caused (up to the timeout; Alex gone, up to the grace period);
//! then it applies the commands, ends the tick and waits out the pace.
//! Free-running, a tick lasts its period, commands are applied as they come
//! and nobody is waited for.

use crate::Sim;
use hbt_protocol::keys::Keys;
use hbt_protocol::message::{ActionCommand, AlexBusy, AlexDone, Embodied, Message, MissionEnd, Roster};
use hbt_protocol::note::{Note, NoteKind};
use hbt_protocol::{Domain, Event, RobotIdx, Scenario};
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often a stalled clock says what it waits for.
pub const STALL_NOTE: Duration = Duration::from_secs(1);

/// Once the goal holds, how long the clock waits for the last word of runs
/// that robots' executors were told to halt.
pub const HALTED_WAIT: Duration = Duration::from_secs(1);

/// How the node's clock runs and how long it waits.
#[derive(Clone, Debug)]
pub struct SimNodeConfig {
    /// The tick bound (the scenario's unless overridden).
    pub max_ticks: u64,
    /// Free-running: every tick lasts this long and waits for nobody.
    pub free_running: Option<Duration>,
    /// Lock-step: every tick lasts at least this long.
    pub pace: Duration,
    /// The longest wait for another process before the mission fails.
    pub timeout: Duration,
    /// How long a process whose liveliness token went may take to come back.
    pub grace: Duration,
    /// False for a mission with no sim (`hbt mission`): the world is the
    /// team's view, changed only by what the robots' executors perceive
    /// (see `Sim::perceived`).
    pub simulated: bool,
}

/// What the node asks its driver to do.
#[derive(Clone, Debug, PartialEq)]
pub enum SimOutput {
    /// Publish `msg` on `key` (a join or a tick for a robot, the roster).
    Send { key: String, msg: Message },
    /// Something happened in the world.
    Event(Event),
    /// A note for the operator.
    Note(Note),
}

/// How the mission ended, as the node saw it.
#[derive(Clone, Debug, PartialEq)]
pub struct SimOutcome {
    pub success: bool,
    pub reason: String,
    /// Set when the sim itself stopped the mission (a process it waited for
    /// did not come): the driver reports it as its error.
    pub error: Option<String>,
}

/// Who is there, as the sim sees it from the liveliness tokens. The sim is
/// the one authority on presence: it tells Alex with each tick's `Roster`.
struct Roll {
    names: Vec<String>,
    /// Token gone: the robot gets no tick and is waited for by nobody.
    absent: Vec<bool>,
    gone_since: Vec<Option<Instant>>,
    /// Gone past the grace period (told to Alex once).
    lost: Vec<bool>,
    /// Token back while absent: joined again at the next tick.
    back: Vec<bool>,
    alex_gone_since: Option<Instant>,
}

/// What one presence change meant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Change {
    RobotWent(RobotIdx),
    RobotBack(RobotIdx),
    AlexWent,
    AlexBack,
    Other,
}

impl Roll {
    fn new(d: &Domain) -> Roll {
        let n = d.robots.len();
        Roll {
            names: d.robots.iter().map(|r| r.name.clone()).collect(),
            absent: vec![false; n],
            gone_since: vec![None; n],
            lost: vec![false; n],
            back: vec![false; n],
            alex_gone_since: None,
        }
    }

    fn apply(&mut self, keys: &Keys, key: &str, up: bool, now: Instant) -> Change {
        if key == keys.alive("alex") {
            return match (up, self.alex_gone_since) {
                (false, None) => {
                    self.alex_gone_since = Some(now);
                    Change::AlexWent
                }
                (true, Some(_)) => {
                    self.alex_gone_since = None;
                    Change::AlexBack
                }
                _ => Change::Other,
            };
        }
        let Some(r) = self.names.iter().position(|n| keys.alive_robot(n) == key) else {
            return Change::Other;
        };
        match (up, self.absent[r]) {
            (false, false) => {
                self.absent[r] = true;
                self.back[r] = false;
                self.gone_since[r] = Some(now);
                Change::RobotWent(RobotIdx(r as u16))
            }
            (false, true) => {
                self.back[r] = false;
                Change::Other
            }
            (true, true) => {
                self.back[r] = true;
                Change::RobotBack(RobotIdx(r as u16))
            }
            (true, false) => Change::Other,
        }
    }

    /// Robots gone, not back and not lost yet, with the time their grace ends.
    fn awaited(&self, grace: Duration) -> Vec<(usize, Instant)> {
        (0..self.absent.len())
            .filter(|r| self.absent[*r] && !self.back[*r] && !self.lost[*r])
            .filter_map(|r| self.gone_since[r].map(|t| (r, t + grace)))
            .collect()
    }

    fn absent_list(&self) -> Vec<RobotIdx> {
        Self::indices(&self.absent)
    }

    fn lost_list(&self) -> Vec<RobotIdx> {
        Self::indices(&self.lost)
    }

    fn indices(flags: &[bool]) -> Vec<RobotIdx> {
        (0..flags.len())
            .filter(|r| flags[*r])
            .map(|r| RobotIdx(r as u16))
            .collect()
    }
}

/// What one lock-step tick has collected so far.
struct Collect {
    /// Each present robot's command batch for the tick.
    cmds: Vec<Option<Vec<ActionCommand>>>,
    /// The commands robots gave after Alex's patches (halts, starts).
    halts: Vec<Vec<ActionCommand>>,
    /// What robots on their own executors passed on this tick.
    embodied: Vec<Vec<Embodied>>,
    halt_batches: Vec<u32>,
    done: Option<AlexDone>,
    deadline: Instant,
    next_note: Instant,
}

/// Where the clock is.
enum Phase {
    /// Joins sent; waiting for Alex's task initialization.
    Init {
        deadline: Instant,
    },
    /// Between ticks: waiting (the clock stopped) for robots that went.
    Boundary {
        said: bool,
    },
    /// Lock-step: waiting for the tick's commands and Alex's answer.
    Collect(Collect),
    /// Free-running: applying commands as they come until `until`.
    FreeRun {
        until: Instant,
    },
    /// The tick is done; the next begins at `until`.
    Pace {
        until: Instant,
    },
    Ended(SimOutcome),
}

/// The sim's node: the world, the roll call, the clock.
pub struct SimNode {
    sim: Sim,
    scenario: Arc<Scenario>,
    keys: Keys,
    cfg: SimNodeConfig,
    roll: Roll,
    phase: Phase,
    tick_start: Instant,
    /// When the first tick began (the tick rate counts from there).
    started: Option<Instant>,
    /// The tick (`None`: initialization) whose "Alex is still deciding"
    /// was noted: once per tick, however often Alex says it.
    busy_noted: Option<Option<u64>>,
    /// When the goal was first seen to hold while a robot's executor still
    /// ran an action.
    goal_held_since: Option<Instant>,
    out: VecDeque<SimOutput>,
}

impl SimNode {
    /// The node, its world seeded with `seed`. Nothing is sent until
    /// [`SimNode::start`].
    pub fn new(scenario: Arc<Scenario>, seed: u64, keys: Keys, cfg: SimNodeConfig, now: Instant) -> SimNode {
        SimNode {
            sim: if cfg.simulated {
                Sim::new(scenario.clone(), seed)
            } else {
                Sim::perceived(scenario.clone())
            },
            roll: Roll::new(&scenario.domain),
            scenario,
            keys,
            cfg,
            phase: Phase::Init { deadline: now },
            tick_start: now,
            started: None,
            busy_noted: None,
            goal_held_since: None,
            out: VecDeque::new(),
        }
    }

    /// Every process is there: each robot gets its join, and the clock waits
    /// for Alex's task initialization.
    pub fn start(&mut self, now: Instant) {
        for i in 0..self.roll.names.len() {
            let msg = Message::Join(self.sim.join_msg(RobotIdx(i as u16)));
            self.send(self.keys.robot(&self.roll.names[i], "tick"), msg);
        }
        self.phase = Phase::Init {
            deadline: now + self.cfg.timeout,
        };
    }

    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// When the first tick began.
    pub fn started(&self) -> Option<Instant> {
        self.started
    }

    /// The next thing the driver must do, in order.
    pub fn poll_output(&mut self) -> Option<SimOutput> {
        self.out.pop_front()
    }

    /// How the mission ended, once it has.
    pub fn outcome(&self) -> Option<&SimOutcome> {
        match &self.phase {
            Phase::Ended(o) => Some(o),
            _ => None,
        }
    }

    /// The mission's end as announced on `sim/end`.
    pub fn end_message(&self) -> Option<MissionEnd> {
        self.outcome().map(|o| MissionEnd {
            success: o.success,
            reason: o.reason.clone(),
            ticks: self.sim.tick(),
            actions: self.sim.actions_completed(),
            actions_failed: self.sim.actions_failed(),
            completed: self.sim.completed().to_vec(),
        })
    }

    /// When the node next needs [`SimNode::handle_timeout`], if it waits.
    pub fn poll_timeout(&self) -> Option<Instant> {
        match &self.phase {
            Phase::Init { deadline } => Some(*deadline),
            Phase::Boundary { .. } => self.roll.awaited(self.cfg.grace).iter().map(|(_, t)| *t).min(),
            Phase::Collect(c) => Some(c.next_note.min(c.deadline)),
            Phase::FreeRun { until } | Phase::Pace { until } => Some(*until),
            Phase::Ended(_) => None,
        }
    }

    /// The time the node waited for has come.
    pub fn handle_timeout(&mut self, now: Instant) {
        match &mut self.phase {
            Phase::Init { deadline } if now >= *deadline => {
                let why = format!(
                    "timed out waiting for Alex's answer on {}",
                    self.keys.alex("done")
                );
                self.stop_with_error(why);
            }
            Phase::Boundary { .. } => self.boundary(now),
            Phase::Collect(c) => {
                let tick = self.sim.tick();
                if now >= c.deadline {
                    let awaited = awaited(&self.keys, &self.scenario.domain, &self.roll, c);
                    let why = if self.roll.alex_gone_since.is_some() {
                        format!(
                            "tick {tick}: Alex has been gone for {:?} (no liveliness token); waited for {awaited}",
                            self.cfg.grace
                        )
                    } else {
                        format!("timed out waiting for tick {tick}: nothing yet on {awaited}")
                    };
                    self.stop_with_error(why);
                } else if now >= c.next_note {
                    c.next_note += STALL_NOTE;
                    let line = format!(
                        "sim: tick {tick}: the clock has waited {:.1} s for {} (it stops until they come)",
                        now.duration_since(self.tick_start).as_secs_f64(),
                        awaited(&self.keys, &self.scenario.domain, &self.roll, c)
                    );
                    self.note(Note::new(NoteKind::ClockWaiting, line).at(tick));
                }
            }
            Phase::FreeRun { until } if now >= *until => {
                self.end_tick();
                self.begin_tick(now);
            }
            Phase::Pace { until } if now >= *until => self.begin_tick(now),
            _ => {}
        }
    }

    /// A liveliness token appeared (`up`) or went on `key`.
    pub fn handle_presence(&mut self, key: &str, up: bool, now: Instant) {
        if matches!(self.phase, Phase::Ended(_)) {
            return;
        }
        let tick = self.sim.tick();
        let change = self.roll.apply(&self.keys, key, up, now);
        let lockstep = self.cfg.free_running.is_none();
        let grace = self.cfg.grace;
        match change {
            Change::RobotWent(r) => {
                let name = self.roll.names[r.index()].clone();
                let line = format!(
                    "sim: tick {tick}: {name}'s liveliness token is gone (process or link); {} up to {grace:?} for it before it is lost",
                    if lockstep {
                        "the clock waits"
                    } else {
                        "the clock runs on; waiting"
                    },
                );
                self.note(Note::new(NoteKind::RobotGone, line).at(tick).about(&name));
                for e in self.sim.abandon(r) {
                    self.event(e);
                }
                let roster = Roster {
                    tick,
                    absent: self.roll.absent_list(),
                    lost: vec![],
                };
                self.send(self.keys.sim_roster(), Message::Roster(roster));
                if let Phase::Collect(c) = &mut self.phase {
                    c.cmds[r.index()] = None;
                }
            }
            Change::RobotBack(r) => {
                let name = self.roll.names[r.index()].clone();
                let line = format!(
                    "sim: tick {tick}: {name}'s liveliness token is back; it joins again at the next tick"
                );
                self.note(Note::new(NoteKind::RobotBack, line).at(tick).about(&name));
            }
            Change::AlexWent => {
                let line = if lockstep {
                    format!(
                        "sim: tick {tick}: Alex's liveliness token is gone; the clock waits up to {grace:?} for Alex to come back"
                    )
                } else {
                    format!("sim: tick {tick}: Alex's liveliness token is gone; the clock runs on")
                };
                self.note(Note::new(NoteKind::AlexGone, line).at(tick));
                self.set_deadline(now + grace);
            }
            Change::AlexBack => {
                // A restarted Alex may have missed this tick's roster.
                let line = format!("sim: tick {tick}: Alex is back: sending it this tick's roster again");
                self.note(Note::new(NoteKind::AlexBack, line).at(tick));
                let roster = Roster {
                    tick,
                    absent: self.roll.absent_list(),
                    lost: self.roll.lost_list(),
                };
                self.send(self.keys.sim_roster(), Message::Roster(roster));
                self.set_deadline(now + self.cfg.timeout);
            }
            Change::Other => {}
        }
        match &self.phase {
            Phase::Boundary { .. } => self.boundary(now),
            Phase::Collect(_) => self.try_complete(now),
            _ => {}
        }
    }

    /// A message that came on `key`. `Err` says why it has no place here
    /// (the driver logs, counts and drops it).
    pub fn handle_message(&mut self, key: &str, msg: &Message, now: Instant) -> Result<(), String> {
        let tick = self.sim.tick();
        let from_robot = |robot: RobotIdx| {
            self.scenario
                .domain
                .robots
                .get(robot.index())
                .is_some_and(|r| self.keys.robot_of(key) == Some(r.name.as_str()))
        };
        let alex_done = key == self.keys.alex("done");
        match (&mut self.phase, msg) {
            (Phase::Init { .. }, Message::AlexDone(a)) if a.tick.is_none() && alex_done => {
                if !a.halts.is_empty() {
                    self.stop_with_error("Alex reported halts during initialization".into());
                    return Ok(());
                }
                if let Some(f) = &a.failure {
                    self.finish(false, f.clone());
                    return Ok(());
                }
                // Cross-robot protection needs Alex's view of each tick:
                // free-running, the robots keep only what was delegated to them.
                if self.cfg.free_running.is_none() {
                    self.sim.set_protections(&a.protect);
                }
                self.started = Some(now);
                self.begin_tick(now);
                Ok(())
            }
            // Alex is still deciding (a slow reasoner): its wait starts again.
            (Phase::Init { deadline }, Message::AlexBusy(b)) if b.tick.is_none() && alex_done => {
                *deadline = now + self.cfg.timeout;
                self.pass_on(b.clone());
                Ok(())
            }
            (Phase::Init { .. }, _) => Err("not expected by the sim before the first tick".into()),
            // Between ticks nothing is awaited (no tick has been sent yet).
            (Phase::Boundary { .. } | Phase::Pace { .. }, _) => {
                Err(format!("not expected by the sim at tick {tick}"))
            }
            (Phase::Collect(c), Message::Commands(cmd)) if cmd.tick == tick && from_robot(cmd.robot) => {
                let r = cmd.robot.index();
                if self.roll.absent[r] {
                    return Err("commands from a robot that is gone (its action was stopped)".into());
                }
                if cmd.after_patch || c.cmds[r].is_none() {
                    c.embodied[r].extend(cmd.embodied.iter().cloned());
                }
                if cmd.after_patch {
                    c.halts[r].extend(cmd.cmds.iter().cloned());
                    c.halt_batches[r] += 1;
                } else if c.cmds[r].is_none() {
                    c.cmds[r] = Some(cmd.cmds.clone());
                } else {
                    return Err("a second command batch for this tick".into());
                }
                self.try_complete(now);
                Ok(())
            }
            (Phase::Collect(c), Message::AlexDone(a)) if a.tick == Some(tick) && alex_done => {
                if c.done.is_some() {
                    return Err("a second answer from Alex for this tick".into());
                }
                c.done = Some(a.clone());
                self.try_complete(now);
                Ok(())
            }
            (Phase::Collect(c), Message::AlexBusy(b))
                if b.tick == Some(tick) && alex_done && c.done.is_none() =>
            {
                c.deadline = now + self.cfg.timeout;
                self.pass_on(b.clone());
                Ok(())
            }
            (Phase::Collect(_), _) => Err(format!("not expected by the sim at tick {tick}")),
            (Phase::FreeRun { .. }, Message::Commands(cmd)) if from_robot(cmd.robot) => {
                if self.roll.absent[cmd.robot.index()] {
                    return Err("commands from a robot that is gone (its action was stopped)".into());
                }
                for e in self.sim.on_embodied(cmd.robot, &cmd.embodied) {
                    self.event(e);
                }
                for c in cmd.cmds.iter().cloned() {
                    for e in self.sim.on_command(c) {
                        self.event(e);
                    }
                }
                Ok(())
            }
            (Phase::FreeRun { .. }, Message::AlexDone(a)) if alex_done => {
                if let Some(f) = &a.failure {
                    self.finish(false, f.clone());
                }
                Ok(())
            }
            // Free-running, the clock waits for nobody.
            (Phase::FreeRun { .. }, Message::AlexBusy(_)) if alex_done => Ok(()),
            (Phase::FreeRun { .. }, _) => Err("not expected by the sim".into()),
            (Phase::Ended(_), _) => Err("the mission has ended".into()),
        }
    }

    /// The mission ends now, because the driver cannot go on (its session
    /// closed): announced as the sim's error.
    pub fn abort(&mut self, why: String) {
        if !matches!(self.phase, Phase::Ended(_)) {
            self.stop_with_error(why);
        }
    }

    fn begin_tick(&mut self, now: Instant) {
        self.tick_start = now;
        let tick = self.sim.tick();
        for e in self.sim.begin_tick() {
            self.event(e);
        }
        if self.sim.goal_holds() {
            // An action a robot's executor still runs may have done its work
            // (its perception came) before its status: the mission ends once
            // every such run has ended, or a timeout after the goal held
            // (a second for runs that were halted: their last word is
            // optional).
            let since = *self.goal_held_since.get_or_insert(now);
            let wait = match self.sim.embodied_open() {
                (0, 0) => Duration::ZERO,
                (0, _) => HALTED_WAIT.min(self.cfg.timeout),
                _ => self.cfg.timeout,
            };
            if now >= since + wait {
                self.finish(true, format!("every goal condition holds after {tick} ticks"));
                return;
            }
        } else {
            self.goal_held_since = None;
        }
        let max_ticks = self.cfg.max_ticks;
        if tick >= max_ticks {
            self.finish(
                false,
                format!("the tick bound ({max_ticks}) was reached before the goal held"),
            );
            return;
        }
        self.phase = Phase::Boundary { said: false };
        self.boundary(now);
    }

    /// Between ticks: in lock-step, waits (the clock stopped) up to the grace
    /// period for robots that went; then marks lost those whose grace is
    /// over, joins again those that came back, and begins the tick proper.
    fn boundary(&mut self, now: Instant) {
        let Phase::Boundary { said } = &mut self.phase else {
            return;
        };
        let tick = self.sim.tick();
        let awaited = self.roll.awaited(self.cfg.grace);
        if self.cfg.free_running.is_none()
            && let Some(until) = awaited.iter().map(|(_, t)| *t).min()
            && now < until
        {
            if !*said {
                *said = true;
                let names: Vec<&str> = awaited
                    .iter()
                    .map(|(r, _)| self.roll.names[*r].as_str())
                    .collect();
                let line = format!(
                    "sim: tick {tick}: the clock waits for {} to come back",
                    names.join(", ")
                );
                self.note(Note::new(NoteKind::ClockWaitsForReturn, line).at(tick));
            }
            return;
        }
        let mut lost = Vec::new();
        for (r, _) in awaited.into_iter().filter(|(_, until)| *until <= now) {
            self.roll.lost[r] = true;
            lost.push(RobotIdx(r as u16));
            let name = self.roll.names[r].clone();
            let line = format!(
                "sim: tick {tick}: {name} has been gone for {:?}: lost (Alex hands its work on)",
                self.cfg.grace
            );
            self.note(Note::new(NoteKind::RobotGivenUp, line).at(tick).about(&name));
        }
        for r in 0..self.roll.back.len() {
            if self.roll.back[r] {
                self.roll.back[r] = false;
                self.roll.absent[r] = false;
                self.roll.lost[r] = false;
                self.roll.gone_since[r] = None;
                let join = self.sim.rejoin_msg(RobotIdx(r as u16));
                let name = self.roll.names[r].clone();
                let line = format!(
                    "sim: tick {tick}: {name} is back: joined again (epoch {})",
                    join.epoch
                );
                self.note(Note::new(NoteKind::Rejoined, line).at(tick).about(&name));
                self.send(self.keys.robot(&self.roll.names[r], "tick"), Message::Join(join));
            }
        }
        let roster = Roster {
            tick,
            absent: self.roll.absent_list(),
            lost,
        };
        self.send(self.keys.sim_roster(), Message::Roster(roster));
        let n = self.roll.names.len();
        for i in 0..n {
            if !self.roll.absent[i] {
                let msg = Message::Tick(self.sim.tick_msg(RobotIdx(i as u16)));
                self.send(self.keys.robot(&self.roll.names[i], "tick"), msg);
            }
        }
        self.phase = match self.cfg.free_running {
            Some(period) => Phase::FreeRun { until: now + period },
            None => Phase::Collect(Collect {
                cmds: vec![None; n],
                halts: vec![Vec::new(); n],
                embodied: vec![Vec::new(); n],
                halt_batches: vec![0; n],
                done: None,
                deadline: now + self.cfg.timeout,
                next_note: now + STALL_NOTE,
            }),
        };
        self.try_complete(now);
    }

    /// Lock-step: once every present robot's commands, Alex's answer and the
    /// halts it announced are in, applies them and ends the tick.
    fn try_complete(&mut self, now: Instant) {
        let Phase::Collect(c) = &mut self.phase else {
            return;
        };
        let absent = &self.roll.absent;
        let halts_in = c.done.as_ref().is_some_and(|a| {
            a.halts.iter().all(|(r, k)| {
                absent.get(r.index()) != Some(&false) || c.halt_batches.get(r.index()) >= Some(k)
            })
        });
        let cmds_in = (0..absent.len()).all(|r| absent[r] || c.cmds[r].is_some());
        if !(cmds_in && halts_in) {
            return;
        }
        let cmds = std::mem::take(&mut c.cmds);
        let mut halts = std::mem::take(&mut c.halts);
        let mut embodied = std::mem::take(&mut c.embodied);
        let done = c.done.take();
        for (r, batch) in cmds.into_iter().enumerate() {
            if self.roll.absent[r] {
                continue;
            }
            for e in self
                .sim
                .on_embodied(RobotIdx(r as u16), &std::mem::take(&mut embodied[r]))
            {
                self.event(e);
            }
            for cmd in batch.into_iter().flatten().chain(std::mem::take(&mut halts[r])) {
                for e in self.sim.on_command(cmd) {
                    self.event(e);
                }
            }
        }
        if let Some(a) = &done {
            self.sim.set_protections(&a.protect);
        }
        if let Some(f) = done.and_then(|a| a.failure) {
            self.finish(false, f);
            return;
        }
        self.end_tick();
        let until = self.tick_start + self.cfg.pace;
        // Only a pace that has not passed yet waits.
        if now < until {
            self.phase = Phase::Pace { until };
        } else {
            self.begin_tick(now);
        }
    }

    fn end_tick(&mut self) {
        for e in self.sim.end_tick() {
            self.event(e);
        }
    }

    fn set_deadline(&mut self, at: Instant) {
        match &mut self.phase {
            Phase::Init { deadline } => *deadline = at,
            Phase::Collect(c) => c.deadline = at,
            _ => {}
        }
    }

    fn finish(&mut self, success: bool, reason: String) {
        self.phase = Phase::Ended(SimOutcome {
            success,
            reason,
            error: None,
        });
    }

    fn stop_with_error(&mut self, why: String) {
        self.phase = Phase::Ended(SimOutcome {
            success: false,
            reason: format!("the sim stopped the mission: {why}"),
            error: Some(why),
        });
    }

    fn send(&mut self, key: String, msg: Message) {
        self.out.push_back(SimOutput::Send { key, msg });
    }

    fn event(&mut self, event: Event) {
        self.out.push_back(SimOutput::Event(event));
    }

    /// Tells every robot there that Alex is still deciding: they wait for
    /// their next tick, and would give up on a sim that says nothing.
    fn pass_on(&mut self, busy: AlexBusy) {
        if self.busy_noted != Some(busy.tick) {
            self.busy_noted = Some(busy.tick);
            let tick = self.sim.tick();
            let line = match busy.tick {
                None => "sim: Alex is still initializing the task (its reasoner takes its time); the clock waits for it".to_string(),
                Some(t) => format!("sim: tick {t}: Alex is still deciding (its reasoner takes its time); the clock waits for it"),
            };
            self.note(Note::new(NoteKind::AlexDeciding, line).at(tick));
        }
        for r in 0..self.roll.names.len() {
            if !self.roll.absent[r] {
                let key = self.keys.robot(&self.roll.names[r], "tick");
                self.send(key, Message::AlexBusy(busy.clone()));
            }
        }
    }

    fn note(&mut self, note: Note) {
        self.out.push_back(SimOutput::Note(note));
    }
}

/// The keys a stalled tick still waits on.
fn awaited(keys: &Keys, d: &Domain, roll: &Roll, c: &Collect) -> String {
    let missing: Vec<String> = d
        .robots
        .iter()
        .enumerate()
        .filter(|(i, _)| !roll.absent[*i] && c.cmds[*i].is_none())
        .map(|(_, r)| keys.robot(&r.name, "cmd"))
        .chain(c.done.is_none().then(|| keys.alex("done")))
        .collect();
    missing.join(", ")
}
