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
//! A robot whose token goes mid-tick before its commands came holds the
//! tick for it (up to the grace period); one back (mid-tick, or by the next
//! tick) gets the tick and, answering it, goes on as it was, its running
//! action never stopped; a new process says `NotJoined` and joins again at
//! once (decision 30, docs/decisions/0030-a-robot-back-goes-on-as-it-was.md).
//! Free-running, a tick lasts its period, commands are applied as they come
//! and nobody is waited for.

use crate::Sim;
use crate::journal::SimEntry;
use hbt_protocol::keys::Keys;
use hbt_protocol::message::{
    ActionStatus, AlexBusy, AlexDone, Commands, Embodied, Message, MissionEnd, Perception, Roster,
};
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
    /// The driver keeps a journal (`SimOutput::Journal`): only then are
    /// entries made, and what a boundary sends kept for a restart (work a
    /// run without a journal need not do every tick).
    pub journaled: bool,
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
    /// Append to the journal and sync, before carrying out what comes after.
    Journal(SimEntry),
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
    /// Token back while absent: at the next tick it goes on (lock-step,
    /// held for) or joins again.
    back: Vec<bool>,
    /// Back, but held for a whole grace period without an answer to its
    /// tick: it joins again at the next tick.
    must_join: Vec<bool>,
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
            must_join: vec![false; n],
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
    /// Each present robot's batches for the tick as they came: the tick's
    /// own (commands, and what its executor passed on) and those its
    /// patches caused (halts, starts).
    batches: Vec<Vec<Commands>>,
    done: Option<AlexDone>,
    deadline: Instant,
    next_note: Instant,
    /// Per robot, until when the tick waits for it though its token is
    /// gone or just back: its link went before its commands of the tick
    /// came (until the grace period from its going ends), or it came back
    /// between ticks (a grace period from the boundary). A link that comes
    /// back (another router) and a process that kept its tree answer the
    /// tick, and the tick is as it would have been without the fault.
    held: Vec<Option<Instant>>,
    /// Robots joined again in this tick (a new process said `NotJoined`).
    rejoined: Vec<bool>,
    /// The statuses each robot's tick told (taken from the world when it
    /// went), for the tick sent again to a robot back mid-tick.
    told: Vec<Vec<ActionStatus>>,
}

impl Collect {
    /// Whether robot `r`'s own batch of the tick (not one a patch caused) is in.
    fn tick_batch_in(&self, r: usize) -> bool {
        self.batches[r].iter().any(|b| !b.after_patch)
    }

    /// When the first hold ends.
    fn hold_ends(&self) -> Option<Instant> {
        self.held.iter().flatten().min().copied()
    }

    fn is_held(&self, r: usize) -> bool {
        self.held[r].is_some()
    }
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
    /// What the last boundary sent (the roster, the ticks): sent again by
    /// a sim restarted inside that tick.
    tick_sends: Vec<(String, Message)>,
    /// Free-running: per robot, the last (tick, batch) taken.
    free_taken: Vec<Option<(u64, u32)>>,
    /// Replaying a journal: nothing is journaled again, and no decision is
    /// made by the time (see [`SimNode::recover`]).
    replaying: bool,
    /// Per robot, whether its executor's answer to `sync` came
    /// (`Message::Perception`): with no sim, the first tick waits for it.
    perceived: Vec<bool>,
    /// Alex's task initialization, held (with no sim) until every robot
    /// present has said what it perceives, or the timeout.
    held_init: Option<AlexDone>,
    out: VecDeque<SimOutput>,
}

impl SimNode {
    /// The node, its world seeded with `seed`. Nothing is sent until
    /// [`SimNode::start`].
    pub fn new(scenario: Arc<Scenario>, seed: u64, keys: Keys, cfg: SimNodeConfig, now: Instant) -> SimNode {
        let n = scenario.domain.robots.len();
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
            tick_sends: Vec::new(),
            free_taken: vec![None; n],
            replaying: false,
            perceived: vec![false; n],
            held_init: None,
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

    /// Continues the mission of a journal instead of [`SimNode::start`]:
    /// replays its entries into this fresh world (of the journal's seed),
    /// then takes up where the last life stopped. Inside a tick, what its
    /// boundary sent (the roster, the ticks) goes again, and the tick is
    /// collected again from its start (the robots send their batches and
    /// Alex its answer again when the sim's token is back; copies of
    /// what a robot already had are dropped on its side).
    pub fn recover(&mut self, entries: &[SimEntry], now: Instant) -> Result<(), String> {
        let n = self.roll.names.len();
        self.replaying = true;
        for (i, e) in entries.iter().enumerate() {
            let bad = |why: String| format!("journal record {i}: {why}");
            let tick = self.sim.tick();
            match e {
                SimEntry::Header { .. } | SimEntry::Ended => {}
                SimEntry::Perceived(p) => {
                    if p.robot.index() >= n {
                        return Err(bad(format!("robot index {} of {n}", p.robot.index())));
                    }
                    self.take_perception(p, now);
                }
                SimEntry::Initialized(a) => {
                    if !matches!(self.phase, Phase::Init { .. }) {
                        return Err(bad("a second task initialization".into()));
                    }
                    self.take_initialization(a, now);
                }
                SimEntry::Presence { robot, up } => {
                    let Some(name) = self.roll.names.get(robot.index()) else {
                        return Err(bad(format!("robot index {} of {n}", robot.index())));
                    };
                    let key = self.keys.alive_robot(name);
                    self.handle_presence(&key, *up, now);
                }
                SimEntry::Boundary { tick: t, lost } => {
                    if !matches!(self.phase, Phase::Boundary { .. }) || *t != tick {
                        return Err(bad(format!("the boundary of tick {t}, at tick {tick}")));
                    }
                    if let Some(r) = lost.iter().find(|r| r.index() >= n) {
                        return Err(bad(format!("robot index {} of {n}", r.index())));
                    }
                    self.cross_boundary(lost.clone(), now);
                }
                SimEntry::Applied {
                    tick: t,
                    batches,
                    done,
                } => {
                    if !matches!(self.phase, Phase::Collect(_)) || *t != tick || batches.len() != n {
                        return Err(bad(format!(
                            "tick {t}'s commands ({} robots), at tick {tick} of {n} robots",
                            batches.len()
                        )));
                    }
                    self.apply_tick(batches, done.clone(), now);
                }
                SimEntry::FreeBatch(cmd) => {
                    if !matches!(self.phase, Phase::FreeRun { .. }) || cmd.robot.index() >= n {
                        return Err(bad("a free-running batch out of place".into()));
                    }
                    self.take_free_batch(cmd);
                }
                SimEntry::FreeTickEnded => {
                    if !matches!(self.phase, Phase::FreeRun { .. }) {
                        return Err(bad("a free-running tick's end out of place".into()));
                    }
                    self.end_tick();
                    self.begin_tick(now);
                }
                SimEntry::HoldEnded { robot }
                | SimEntry::Resumed { robot }
                | SimEntry::Rejoined { robot } => {
                    if !matches!(self.phase, Phase::Collect(_)) || robot.index() >= n {
                        return Err(bad("a held tick's end out of place".into()));
                    }
                    match e {
                        SimEntry::Resumed { .. } => self.resume(*robot),
                        SimEntry::Rejoined { .. } => self.join_now(*robot),
                        _ => self.end_hold(*robot, now),
                    }
                }
            }
        }
        self.replaying = false;
        // What the replay said was said by the last life.
        self.out.clear();
        let tick = self.sim.tick();
        let line = format!(
            "sim: recovered from the journal ({} records): {}",
            entries.len(),
            match &self.phase {
                Phase::Init { .. } => "waiting for Alex's task initialization".to_string(),
                Phase::Ended(_) => "the mission had ended".to_string(),
                _ => format!(
                    "at tick {tick}, {} actions completed",
                    self.sim.actions_completed()
                ),
            }
        );
        self.note(Note::new(NoteKind::Recovered, line).at(tick));
        match &mut self.phase {
            Phase::Init { .. } => self.start(now),
            Phase::Boundary { .. } => self.boundary(now),
            Phase::Collect(c) => {
                c.deadline = now + self.cfg.timeout;
                c.next_note = now + STALL_NOTE;
                self.tick_start = now;
                for (key, msg) in self.tick_sends.clone() {
                    self.send(key, msg);
                }
            }
            Phase::FreeRun { until } => {
                *until = now + self.cfg.free_running.unwrap_or_default();
                for (key, msg) in self.tick_sends.clone() {
                    self.send(key, msg);
                }
            }
            Phase::Pace { .. } | Phase::Ended(_) => {}
        }
        Ok(())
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
            // While a robot is held for, the tick waits for nothing else.
            Phase::Collect(c) => Some(c.hold_ends().unwrap_or(c.deadline).min(c.next_note)),
            Phase::FreeRun { until } | Phase::Pace { until } => Some(*until),
            Phase::Ended(_) => None,
        }
    }

    /// The time the node waited for has come.
    pub fn handle_timeout(&mut self, now: Instant) {
        match &mut self.phase {
            Phase::Init { deadline } if now >= *deadline && self.held_init.is_some() => {
                let silent: Vec<&str> = (0..self.perceived.len())
                    .filter(|r| !self.perceived[*r] && !self.roll.absent[*r])
                    .map(|r| self.roll.names[r].as_str())
                    .collect();
                let line = format!(
                    "sim: no perception from {} within {:?}: the first tick starts from what the others perceive",
                    silent.join(", "),
                    self.cfg.timeout
                );
                self.note(Note::new(NoteKind::ClockWaiting, line));
                let a = self.held_init.take().expect("checked above");
                self.take_initialization(&a, now);
            }
            Phase::Init { deadline } if now >= *deadline => {
                let why = format!(
                    "timed out waiting for Alex's answer on {}",
                    self.keys.alex("done")
                );
                self.stop_with_error(why);
            }
            Phase::Boundary { .. } => self.boundary(now),
            Phase::Collect(c) => {
                let ended: Vec<usize> = (0..c.held.len())
                    .filter(|r| c.held[*r].is_some_and(|t| t <= now))
                    .collect();
                if !ended.is_empty() {
                    for r in ended {
                        let robot = RobotIdx(r as u16);
                        self.journal(|| SimEntry::HoldEnded { robot });
                        self.end_hold(robot, now);
                    }
                    self.try_complete(now);
                    return;
                }
                let tick = self.sim.tick();
                // While a robot is held for, its hold ends the wait, not the
                // timeout (see `poll_timeout`).
                if now >= c.deadline && c.hold_ends().is_none() {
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
                self.journal(|| SimEntry::FreeTickEnded);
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
        let robot = self
            .roll
            .names
            .iter()
            .position(|n| self.keys.alive_robot(n) == key);
        let before = robot.map(|r| (self.roll.absent[r], self.roll.back[r]));
        let change = self.roll.apply(&self.keys, key, up, now);
        if let Some(r) = robot
            && before != Some((self.roll.absent[r], self.roll.back[r]))
        {
            self.journal(|| SimEntry::Presence {
                robot: RobotIdx(r as u16),
                up,
            });
        }
        let lockstep = self.cfg.free_running.is_none();
        let grace = self.cfg.grace;
        match change {
            Change::RobotWent(r) => {
                let name = self.roll.names[r.index()].clone();
                // Lock-step, mid-tick, its commands not in yet: the tick
                // waits for it (its link may be back at once, through
                // another router); nobody is told it went until the hold
                // ends (`end_hold`).
                if let Phase::Collect(c) = &mut self.phase
                    && lockstep
                    && !c.tick_batch_in(r.index())
                {
                    c.held[r.index()] = Some(now + grace);
                    let line = format!(
                        "sim: tick {tick}: {name}'s liveliness token is gone (process or link) before its commands came"
                    );
                    self.note(Note::new(NoteKind::RobotGone, line).at(tick).about(&name));
                    let line = format!(
                        "sim: tick {tick}: the clock holds the tick up to {grace:?} for {name}: a link back by then leaves it as without the fault"
                    );
                    self.note(Note::new(NoteKind::TickHeld, line).at(tick).about(&name));
                    self.try_complete(now);
                    return;
                }
                let line = format!(
                    "sim: tick {tick}: {name}'s liveliness token is gone (process or link); {} up to {grace:?} for it before it is lost",
                    if lockstep {
                        "the clock waits"
                    } else {
                        "the clock runs on; waiting"
                    },
                );
                self.note(Note::new(NoteKind::RobotGone, line).at(tick).about(&name));
                // In lock-step what it runs goes on while it is waited for:
                // it stops once the robot is lost or joins again (a new
                // process), and runs on if the robot comes back as it was.
                if !lockstep || matches!(self.phase, Phase::Init { .. }) {
                    for e in self.sim.abandon(r) {
                        self.event(e);
                    }
                }
                // Gone before the first tick, it may have gone before Alex
                // had its join (Alex then starts without it): it joins again.
                if matches!(self.phase, Phase::Init { .. }) {
                    self.roll.must_join[r.index()] = true;
                }
                // Mid-tick, Alex stops waiting for its report. Between two
                // lock-step ticks no roster goes: one named after the next
                // tick would tell Alex that tick began (with everyone gone,
                // Alex would answer it before it did); the next tick's own
                // roster says who is absent.
                if !self.between_ticks() {
                    self.tell_absent();
                }
                // Its commands of this tick that are in already stay: a
                // link lost after the robot spoke (its router went) leaves
                // the tick as it would have been (see `try_complete`).
            }
            Change::RobotBack(r) => {
                let name = self.roll.names[r.index()].clone();
                // Held for: it gets the tick again (the first may have gone
                // with its link), and goes on once it answers (`resume`).
                if let Phase::Collect(c) = &mut self.phase
                    && c.is_held(r.index())
                {
                    let told = c.told[r.index()].clone();
                    let line = format!(
                        "sim: tick {tick}: {name}'s liveliness token is back mid-tick: sending it the tick again"
                    );
                    self.note(Note::new(NoteKind::RobotBack, line).at(tick).about(&name));
                    let msg = Message::Tick(self.sim.tick_msg_again(r, told));
                    self.send(self.keys.robot(&name, "tick"), msg);
                    return;
                }
                let line = format!(
                    "sim: tick {tick}: {name}'s liveliness token is back; it goes on (or joins again) at the next tick"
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
                // (Between two lock-step ticks there is none yet: the next
                // tick's comes with it.)
                let between = self.between_ticks();
                let line = if between {
                    format!("sim: tick {tick}: Alex is back; the next tick's roster goes with it")
                } else {
                    format!("sim: tick {tick}: Alex is back: sending it this tick's roster again")
                };
                self.note(Note::new(NoteKind::AlexBack, line).at(tick));
                if !between {
                    let roster = Roster {
                        tick,
                        absent: self.roll.absent_list(),
                        lost: self.roll.lost_list(),
                    };
                    self.send(self.keys.sim_roster(), Message::Roster(roster));
                }
                self.set_deadline(now + self.cfg.timeout);
            }
            Change::Other => {}
        }
        match &self.phase {
            Phase::Boundary { .. } => self.boundary(now),
            Phase::Collect(_) => self.try_complete(now),
            // A robot that went is not waited for.
            Phase::Init { .. } => self.release_held_init(now),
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
        // (Lock-step only: free-running, a batch may be of an older tick,
        // and is taken once by its (tick, batch) below.)
        let started = self.started.is_some() && self.cfg.free_running.is_none();
        // What was applied already comes again after the sim came back (a
        // robot sends its tick's batches again, Alex its last answer): taken
        // once, the copies dropped and counted as every refused message.
        let stale = match msg {
            Message::Commands(cmd) if from_robot(cmd.robot) => started && cmd.tick < tick,
            Message::AlexDone(a) if alex_done => started && a.tick.is_none_or(|t| t < tick),
            _ => false,
        };
        if stale && !matches!(self.phase, Phase::Ended(_)) {
            return Err(format!(
                "a copy of what an earlier tick applied (now tick {tick}): not applied twice"
            ));
        }
        let all_perceived = self.all_perceived();
        match (&mut self.phase, msg) {
            (Phase::Init { deadline }, Message::AlexDone(a)) if a.tick.is_none() && alex_done => {
                if !a.halts.is_empty() {
                    self.stop_with_error("Alex reported halts during initialization".into());
                    return Ok(());
                }
                if !self.cfg.simulated && !all_perceived {
                    // What a robot perceives may come after Alex's answer
                    // (another path through the network): the first tick
                    // waits for it, up to the timeout.
                    *deadline = now + self.cfg.timeout;
                    self.held_init = Some(a.clone());
                    return Ok(());
                }
                self.take_initialization(a, now);
                Ok(())
            }
            (_, Message::Perception(p))
                if from_robot(p.robot)
                    && key == self.keys.robot(&self.roll.names[p.robot.index()], "cmd") =>
            {
                if matches!(self.phase, Phase::Ended(_)) {
                    return Err("the mission has ended".into());
                }
                self.journal(|| SimEntry::Perceived(p.clone()));
                self.take_perception(p, now);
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
                if self.roll.absent[r] && !c.is_held(r) {
                    return Err("commands from a robot that is gone (its action was stopped)".into());
                }
                let taken = |b: &&Commands| (b.after_patch, b.batch) == (cmd.after_patch, cmd.batch);
                if let Some(b) = c.batches[r].iter().find(taken) {
                    return Err(if b != cmd {
                        format!("a second, different command batch {} for this tick", cmd.batch)
                    } else {
                        format!("command batch {} of this tick came again: taken once", cmd.batch)
                    });
                }
                c.batches[r].push(cmd.clone());
                if c.is_held(r) && !cmd.after_patch {
                    let robot = cmd.robot;
                    if self.roll.back[r] {
                        self.journal(|| SimEntry::Resumed { robot });
                        self.resume(robot);
                    } else {
                        // In before its token is back (another path): the
                        // tick has its commands, and it is gone as any
                        // robot whose link went after they came.
                        c.held[r] = None;
                        self.tell_absent();
                    }
                }
                self.try_complete(now);
                Ok(())
            }
            (Phase::Collect(c), Message::NotJoined(nj)) if nj.tick == tick && from_robot(nj.robot) => {
                let r = nj.robot.index();
                let present = !self.roll.absent[r] && !c.tick_batch_in(r);
                if c.rejoined[r] || !(c.is_held(r) || present) {
                    return Err(
                        "a robot not joined that the sim does not wait for (or joined again already)".into(),
                    );
                }
                let robot = nj.robot;
                self.journal(|| SimEntry::Rejoined { robot });
                self.join_now(robot);
                Ok(())
            }
            (Phase::Collect(c), Message::AlexDone(a)) if a.tick == Some(tick) && alex_done => {
                if let Some(d) = &c.done {
                    return Err(if d != a {
                        "a second, different answer from Alex for this tick".into()
                    } else {
                        "Alex's answer for this tick came again: taken once".into()
                    });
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
                if self.free_taken[cmd.robot.index()].is_some_and(|t| (cmd.tick, cmd.batch) <= t) {
                    return Err(format!(
                        "command batch {} of tick {} came again (or late): taken once",
                        cmd.batch, cmd.tick
                    ));
                }
                self.journal(|| SimEntry::FreeBatch(cmd.clone()));
                self.take_free_batch(cmd);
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

    /// Lock-step, between two ticks: the last one applied, the next not
    /// begun (its pace, or its boundary's wait for robots gone).
    fn between_ticks(&self) -> bool {
        matches!(self.phase, Phase::Boundary { .. } | Phase::Pace { .. })
    }

    /// Whether every robot present has said what it perceives.
    fn all_perceived(&self) -> bool {
        (0..self.perceived.len()).all(|r| self.perceived[r] || self.roll.absent[r])
    }

    /// What a robot's executor answered to `sync`, laid over the team's
    /// view; the first tick, held for it, begins once every robot's came.
    fn take_perception(&mut self, p: &Perception, now: Instant) {
        let r = p.robot.index();
        for e in self
            .sim
            .on_embodied(p.robot, &[Embodied::Perceived(p.atoms.clone())])
        {
            self.event(e);
        }
        if let Some(seen) = self.perceived.get_mut(r) {
            *seen = true;
        }
        self.release_held_init(now);
    }

    /// Alex's initialization, held for the robots' perceptions, once every
    /// robot present has given its own (or gone).
    fn release_held_init(&mut self, now: Instant) {
        if matches!(self.phase, Phase::Init { .. })
            && self.all_perceived()
            && !self.replaying
            && let Some(a) = self.held_init.take()
        {
            self.take_initialization(&a, now);
        }
    }

    /// Alex's task initialization: the first tick begins.
    fn take_initialization(&mut self, a: &AlexDone, now: Instant) {
        self.journal(|| SimEntry::Initialized(a.clone()));
        // A world nobody simulates has only what the scenario and the
        // robots say: a fact the scenario leaves to a draw that nobody
        // perceived is named (and is why Alex found the task impossible,
        // if it did).
        let undrawn = if self.cfg.simulated {
            Vec::new()
        } else {
            self.sim.undrawn()
        };
        for line in &undrawn {
            self.note(Note::new(NoteKind::NotPerceived, format!("sim: {line}")));
        }
        if let Some(f) = &a.failure {
            let why = match undrawn.is_empty() {
                true => f.clone(),
                false => format!("{}; so {f}", undrawn.join("; ")),
            };
            self.finish(false, why);
            return;
        }
        // Cross-robot protection needs Alex's view of each tick:
        // free-running, the robots keep only what was delegated to them.
        if self.cfg.free_running.is_none() {
            self.sim.set_protections(&a.protect);
        }
        self.started = Some(now);
        self.begin_tick(now);
    }

    /// Free-running: one robot's batch, applied as it came.
    fn take_free_batch(&mut self, cmd: &Commands) {
        self.free_taken[cmd.robot.index()] = Some((cmd.tick, cmd.batch));
        for e in self.sim.on_embodied(cmd.robot, &cmd.embodied) {
            self.event(e);
        }
        for c in cmd.cmds.iter().cloned() {
            for e in self.sim.on_command(c) {
                self.event(e);
            }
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
        // A replay crosses a boundary where the journal says it did.
        if self.replaying {
            return;
        }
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
        let lost: Vec<RobotIdx> = awaited
            .into_iter()
            .filter(|(_, until)| *until <= now)
            .map(|(r, _)| RobotIdx(r as u16))
            .collect();
        self.cross_boundary(lost, now);
    }

    /// The tick proper begins: `lost` are given up, robots that came back
    /// get the tick (lock-step: held for, to go on as they were if their
    /// process kept its tree) or join again, the roster goes to Alex and a
    /// tick to every robot there.
    fn cross_boundary(&mut self, lost: Vec<RobotIdx>, now: Instant) {
        let tick = self.sim.tick();
        self.journal(|| SimEntry::Boundary {
            tick,
            lost: lost.clone(),
        });
        self.tick_sends.clear();
        for r in lost.iter().map(|r| r.index()) {
            self.roll.lost[r] = true;
            let name = self.roll.names[r].clone();
            let line = format!(
                "sim: tick {tick}: {name} has been gone for {:?}: lost (Alex hands its work on)",
                self.cfg.grace
            );
            self.note(Note::new(NoteKind::RobotGivenUp, line).at(tick).about(&name));
            for e in self.sim.abandon(RobotIdx(r as u16)) {
                self.event(e);
            }
        }
        let n = self.roll.names.len();
        let lockstep = self.cfg.free_running.is_none();
        let mut held = vec![None; n];
        for (r, held) in held.iter_mut().enumerate() {
            if !self.roll.back[r] {
                continue;
            }
            // Back before it was lost, and not after a hold it left
            // unanswered: its process may have kept its tree (a link that
            // went, not a restart). The tick goes to it, and waits for it.
            if lockstep && !self.roll.lost[r] && !self.roll.must_join[r] {
                *held = Some(now + self.cfg.grace);
            } else {
                let join = self.join_again(RobotIdx(r as u16));
                self.send_for_tick(self.keys.robot(&self.roll.names[r], "tick"), join);
            }
        }
        // Alex waits for the reports of robots held for, as of any there.
        let mut absent = self.roll.absent_list();
        absent.retain(|r| held[r.index()].is_none());
        let roster = Roster { tick, absent, lost };
        self.send_for_tick(self.keys.sim_roster(), Message::Roster(roster));
        let mut told = vec![Vec::new(); n];
        for (i, told) in told.iter_mut().enumerate() {
            if !self.roll.absent[i] || held[i].is_some() {
                let t = self.sim.tick_msg(RobotIdx(i as u16));
                told.clone_from(&t.statuses);
                self.send_for_tick(self.keys.robot(&self.roll.names[i], "tick"), Message::Tick(t));
            }
        }
        self.phase = match self.cfg.free_running {
            Some(period) => Phase::FreeRun { until: now + period },
            None => Phase::Collect(Collect {
                batches: vec![Vec::new(); n],
                done: None,
                deadline: now + self.cfg.timeout,
                next_note: now + STALL_NOTE,
                held,
                rejoined: vec![false; n],
                told,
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
        // Gone and not held for: not waited for.
        let away = |r: usize| absent[r] && !c.is_held(r);
        let after_patch = |r: usize| c.batches[r].iter().filter(|b| b.after_patch).count() as u32;
        let halts_in = c.done.as_ref().is_some_and(|a| {
            a.halts.iter().all(|(r, k)| {
                let r = r.index();
                r >= absent.len() || away(r) || after_patch(r) >= *k
            })
        });
        let cmds_in = (0..absent.len()).all(|r| away(r) || c.tick_batch_in(r));
        if !(cmds_in && halts_in) {
            return;
        }
        // A robot that went mid-tick after its commands were in: they are
        // applied (what it would have done without the fault); one that
        // went before, or whose commands were only halts, has none.
        let batches: Vec<Option<Vec<Commands>>> = std::mem::take(&mut c.batches)
            .into_iter()
            .enumerate()
            .map(|(r, b)| (!absent[r] || b.iter().any(|x| !x.after_patch)).then_some(b))
            .collect();
        let done = c.done.take();
        let tick = self.sim.tick();
        self.journal(|| SimEntry::Applied {
            tick,
            batches: batches.clone(),
            done: done.clone(),
        });
        self.apply_tick(&batches, done, now);
    }

    /// Applies a lock-step tick's batches (`None`: the robot is absent) and
    /// Alex's answer, and ends the tick.
    fn apply_tick(&mut self, batches: &[Option<Vec<Commands>>], done: Option<AlexDone>, now: Instant) {
        for (r, b) in batches.iter().enumerate() {
            let Some(b) = b else { continue };
            let (embodied, cmds) = SimEntry::commands(b);
            for e in self.sim.on_embodied(RobotIdx(r as u16), &embodied) {
                self.event(e);
            }
            for cmd in cmds {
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
        // Only a pace that has not passed yet waits (a replay waits for none).
        if now < until && !self.replaying {
            self.phase = Phase::Pace { until };
        } else {
            self.begin_tick(now);
        }
    }

    /// A robot held for (its link went before its commands came) is given
    /// up for the tick: what it ran stops, and Alex is told it is gone; it
    /// is waited for no more (it is lost at the next boundary unless back).
    fn end_hold(&mut self, robot: RobotIdx, now: Instant) {
        let Phase::Collect(c) = &mut self.phase else {
            return;
        };
        c.held[robot.index()] = None;
        // Back but silent: it joins again at the next tick.
        if self.roll.back[robot.index()] {
            self.roll.must_join[robot.index()] = true;
        }
        // Alex's answer, told only now, may take its time.
        c.deadline = c.deadline.max(now + self.cfg.timeout);
        let tick = self.sim.tick();
        let name = self.roll.names[robot.index()].clone();
        let line = format!(
            "sim: tick {tick}: {name} did not come back within {:?}: the tick goes on without its commands",
            self.cfg.grace
        );
        self.note(Note::new(NoteKind::RobotGone, line).at(tick).about(&name));
        for e in self.sim.abandon(robot) {
            self.event(e);
        }
        self.tell_absent();
    }

    /// A robot that came back joins again, a new epoch, from Alex's copy of
    /// its tree: what it ran stops. Returns the join to send it.
    fn join_again(&mut self, robot: RobotIdx) -> Message {
        let r = robot.index();
        for e in self.sim.abandon(robot) {
            self.event(e);
        }
        self.roll.back[r] = false;
        self.roll.must_join[r] = false;
        self.roll.absent[r] = false;
        self.roll.lost[r] = false;
        self.roll.gone_since[r] = None;
        let join = self.sim.rejoin_msg(robot);
        let tick = self.sim.tick();
        let name = self.roll.names[r].clone();
        let line = format!(
            "sim: tick {tick}: {name} is back: joined again (epoch {})",
            join.epoch
        );
        self.note(Note::new(NoteKind::Rejoined, line).at(tick).about(&name));
        Message::Join(join)
    }

    /// Mid-tick, a robot's new process (`NotJoined`): it joins again now and
    /// gets the tick again, and the tick waits for it as for any robot there.
    fn join_now(&mut self, robot: RobotIdx) {
        let r = robot.index();
        let join = self.join_again(robot);
        if let Phase::Collect(c) = &mut self.phase {
            c.held[r] = None;
            c.rejoined[r] = true;
            c.batches[r].clear();
        }
        // Kept with the boundary's, for a sim restarted inside this tick.
        let key = self.keys.robot(&self.roll.names[r], "tick");
        self.send_for_tick(key.clone(), join);
        let tick = Message::Tick(self.sim.tick_msg_again(robot, Vec::new()));
        self.send_for_tick(key, tick);
    }

    /// A robot held for came back and answered the tick: present again as
    /// if it had not gone (no join again: its process kept its tree and the
    /// world its running action).
    fn resume(&mut self, robot: RobotIdx) {
        let r = robot.index();
        if let Phase::Collect(c) = &mut self.phase {
            c.held[r] = None;
        }
        self.roll.absent[r] = false;
        self.roll.back[r] = false;
        self.roll.gone_since[r] = None;
        let tick = self.sim.tick();
        let name = self.roll.names[r].clone();
        let line = format!("sim: tick {tick}: {name} answered its tick again: it goes on, nothing lost");
        self.note(Note::new(NoteKind::Resumed, line).at(tick).about(&name));
    }

    /// Mid-tick: Alex stops waiting for the reports of robots gone (not
    /// those the tick still holds for).
    fn tell_absent(&mut self) {
        let mut absent = self.roll.absent_list();
        if let Phase::Collect(c) = &self.phase {
            absent.retain(|r| !c.is_held(r.index()));
        }
        let roster = Roster {
            tick: self.sim.tick(),
            absent,
            lost: vec![],
        };
        self.send(self.keys.sim_roster(), Message::Roster(roster));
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
        self.journal(|| SimEntry::Ended);
        self.phase = Phase::Ended(SimOutcome {
            success,
            reason,
            error: None,
        });
    }

    fn stop_with_error(&mut self, why: String) {
        self.journal(|| SimEntry::Ended);
        self.phase = Phase::Ended(SimOutcome {
            success: false,
            reason: format!("the sim stopped the mission: {why}"),
            error: Some(why),
        });
    }

    fn send(&mut self, key: String, msg: Message) {
        self.out.push_back(SimOutput::Send { key, msg });
    }

    /// Sends what a boundary sends, and keeps it for a restart in the tick.
    fn send_for_tick(&mut self, key: String, msg: Message) {
        if self.cfg.journaled {
            self.tick_sends.push((key.clone(), msg.clone()));
        }
        self.send(key, msg);
    }

    /// Journals what `entry` makes, if the driver keeps a journal and this
    /// is not its replay.
    fn journal(&mut self, entry: impl FnOnce() -> SimEntry) {
        if self.cfg.journaled && !self.replaying {
            self.out.push_back(SimOutput::Journal(entry()));
        }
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
        .filter(|(i, _)| (!roll.absent[*i] || c.is_held(*i)) && !c.tick_batch_in(*i))
        .map(|(_, r)| keys.robot(&r.name, "cmd"))
        .chain(c.done.is_none().then(|| keys.alex("done")))
        .collect();
    missing.join(", ")
}
