//! Alex as a node of the mission: the coordinator plus what its process must
//! know of the others, without I/O (the quinn-proto pattern). The driver
//! feeds it messages with their keys, tree queries, liveliness changes and
//! the time, and carries out what it gives back in order: journal entries
//! (written and synced before anything after them is done: the write-ahead
//! rule), messages to publish, events, notes. `hbt coordinator` is a
//! pump over it.
//!
//! In lock-step, Alex answers a tick once every robot the sim's roster
//! counts present has reported it, and tells the sim when every patch is
//! acknowledged (sending again those whose ack is late, every
//! [`RESEND_AFTER`]; a robot that went, or fetched its tree meanwhile, is
//! not waited for). Within a tick, once every ack is in, the calls for help
//! the acks' passes made are answered too (up to
//! [`crate::alex::MAX_ROUNDS_PER_TICK`] rounds): a chain of helpers starts
//! in the tick. Free-running, it answers each report as it comes and waits
//! for no ack; a patch refused as stale comes back with the robot's tree,
//! and Alex resyncs and resends.
//!
//! A restarted node is given the journal's entries: it replays them into a
//! fresh Alex (see [`crate::journal`]), sends again what may not have
//! arrived, and goes on where it was.

use crate::journal::{
    Entry, Step, count_halt, end_of_tick, epochs_of, initialization_answered, initialize_task, replay,
    take_epoch, take_roster,
};
use crate::{Alex, Answer, AskJob, JournaledReasoner, Reasoner};
use hbt_planning::Planner;
use hbt_protocol::keys::Keys;
use hbt_protocol::message::{
    AlexBusy, AlexDone, AlexSummary, Join, Message, PatchMsg, Roster, TickReport, TreeState,
};
use hbt_protocol::note::{Note, NoteKind};
use hbt_protocol::presence::{SimChange, SimWatch, sim_went_note};
use hbt_protocol::{Domain, Event, PatchId, RobotIdx, Scenario, Tree};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A patch whose ack has not come within this is sent again (the robot
/// acknowledges a copy of a patch it applied without applying it twice).
pub const RESEND_AFTER: Duration = Duration::from_millis(500);

/// How the node runs.
#[derive(Clone, Copy, Debug)]
pub struct AlexNodeConfig {
    /// Free-running: answer each report as it comes, wait for no ack.
    pub free_running: bool,
    /// The longest wait for an ack; three of them without a message is the
    /// longest wait for anything.
    pub timeout: Duration,
    /// How long the sim may be gone before Alex gives up.
    pub grace: Duration,
}

/// Makes the reasoner once the joins have given the planner its facts.
pub type MakeReasoner = Box<dyn FnMut(Arc<Planner>) -> Result<Box<dyn Reasoner>, String>>;

/// What the node asks its driver to do, in order.
#[derive(Debug)]
pub enum AlexOutput {
    /// Publish `msg` on `key`.
    Send { key: String, msg: Message },
    /// Append to the journal and sync, before doing what comes after.
    Journal(Entry),
    /// Something Alex decided.
    Event(Event),
    /// A note for the operator.
    Note(Note),
    /// Ask the reasoner (an LLM: it takes its time) where waiting does not
    /// stop the node, and hand the answer to [`AlexNode::handle_answer`].
    Ask(AskJob),
    /// A message that arrived while Alex waited for its reasoner, taken
    /// since and refused (the driver logs, counts and drops it).
    Refused { key: String, reason: &'static str },
}

/// Why the node stopped.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AlexNodeError {
    /// Nobody sent what Alex waited for, or the sim is gone.
    #[error("{0}")]
    Silence(String),
    /// The planner or the reasoner could not be made.
    #[error("{0}")]
    Setup(String),
}

/// What a lock-step tick has collected so far.
struct Collecting {
    reports: Vec<Option<TickReport>>,
    tick: Option<u64>,
    roster_in: bool,
    last_roster: Option<Roster>,
    failure: Option<String>,
    deadline: Instant,
}

/// Patches out within a tick (`None`: task initialization), waiting for acks.
struct Acking {
    tick: Option<u64>,
    patches: Vec<PatchMsg>,
    /// Per robot, the acks so far that said it sent commands to the sim.
    halts: Vec<(RobotIdx, u32)>,
    waiting: Vec<(RobotIdx, PatchId)>,
    deadline: Instant,
    resend_at: Instant,
    rounds: usize,
}

enum Phase {
    NotStarted,
    /// Every robot's first join.
    Joining {
        joins: Vec<Option<Join>>,
        deadline: Instant,
    },
    Collect(Collecting),
    Acks(Acking),
    FreeRun {
        deadline: Instant,
    },
    /// A step waits for the reasoner's answer (see [`Work`]); `back` is the
    /// phase it was taken in, and comes back once the step is done.
    Asking {
        work: Work,
        back: Box<Phase>,
        since: Instant,
        deadline: Instant,
        /// Lock-step: the tick the sim waits on, and when to tell it again
        /// that Alex is still deciding it ([`AlexBusy`]).
        busy: Option<(Option<u64>, Instant)>,
    },
    Ended,
}

/// A step of Alex's that may ask the reasoner, with what follows it. With
/// a reasoner that takes its time, a step runs on a copy of Alex; if it
/// stops at a question, Alex stays as it was, the question goes to the
/// driver, and once the answer is in the step is taken again from the same
/// state (Alex is deterministic given its inputs and the answers). Its
/// journal entry was written before the first try.
#[derive(Clone, Debug)]
enum Work {
    /// Task initialization, then its patches out.
    Initialize,
    /// A lock-step tick's end, then its patches out or its failure told.
    EndTick {
        tick: u64,
        reports: Vec<TickReport>,
        failure: Option<String>,
    },
    /// A lock-step roster's losses handed on, while the tick's reports come.
    Losses { roster: Roster },
    /// A further round of answers within tick `tick`, once every ack is in.
    Round { tick: u64 },
    /// Free-running: a report (or a roster's losses) answered at once.
    FreeTick {
        tick: u64,
        reports: Vec<TickReport>,
        losses: Option<Roster>,
    },
}

/// Alex's node.
pub struct AlexNode {
    keys: Keys,
    domain: Arc<Domain>,
    scenario: Arc<Scenario>,
    cfg: AlexNodeConfig,
    make_reasoner: MakeReasoner,
    /// A planner to use instead of one made from the joins' facts.
    planner: Option<Arc<Planner>>,
    alex: Option<Alex>,
    /// The reasoner's answers not journaled yet.
    answers: Option<Arc<Mutex<Vec<Answer>>>>,
    sim: SimWatch,
    /// Which robots the newest roster says are absent.
    absent: Vec<bool>,
    roster_tick: Option<u64>,
    /// Alex's last answer to the sim, sent again if the sim comes back.
    last_done: Option<Message>,
    /// Tree queries answered, per robot (since the last `take_served`).
    served: Vec<bool>,
    /// Per robot, the epoch it last joined with: a join of that epoch or an
    /// older one again is a replay (or a duplicate) and refused.
    epochs: Vec<Option<u32>>,
    /// Per robot, whether it joined again since Alex last answered a tick:
    /// its first report may then be for a tick already answered (the sim
    /// counted it absent and went on), and what that report says of the
    /// robot's tree (local extensions, calls for help) is not to be lost.
    rejoined_since_answer: Vec<bool>,
    /// Such a report, kept to go with the robot's next one.
    carried: Vec<Option<TickReport>>,
    /// How long each decision took (sent with the summary; replays are not
    /// decisions).
    decisions_us: Vec<u32>,
    last_tick: Option<u64>,
    phase: Phase,
    /// Messages that came while Alex waited for its reasoner, taken once
    /// the step is done.
    held: VecDeque<(String, Message)>,
    finished: bool,
    out: VecDeque<AlexOutput>,
}

impl AlexNode {
    pub fn new(
        scenario: Arc<Scenario>,
        keys: Keys,
        cfg: AlexNodeConfig,
        make_reasoner: MakeReasoner,
    ) -> AlexNode {
        let n = scenario.domain.robots.len();
        AlexNode {
            keys,
            domain: scenario.domain.clone(),
            scenario,
            cfg,
            make_reasoner,
            planner: None,
            alex: None,
            answers: None,
            sim: SimWatch::default(),
            absent: vec![false; n],
            roster_tick: None,
            last_done: None,
            served: vec![false; n],
            epochs: vec![None; n],
            rejoined_since_answer: vec![false; n],
            carried: vec![None; n],
            decisions_us: Vec::new(),
            last_tick: None,
            phase: Phase::NotStarted,
            held: VecDeque::new(),
            finished: false,
            out: VecDeque::new(),
        }
    }

    /// Uses `planner` rather than one made from the joins' facts: in one
    /// process the team shares one planner and its caches. It must be over
    /// the facts the sim's joins carry.
    pub fn share_planner(&mut self, planner: Arc<Planner>) {
        self.planner = Some(planner);
    }

    /// Alex, once the joins have made it.
    pub fn alex(&self) -> Option<&Alex> {
        self.alex.as_ref()
    }

    /// The mission is over (the summary is out, or it ended before it began).
    pub fn finished(&self) -> bool {
        self.finished
    }

    pub fn poll_output(&mut self) -> Option<AlexOutput> {
        self.out.pop_front()
    }

    /// Begins: from `old`, a journal's entries (`journal` names it in the
    /// log), where the last life stopped; with none, by waiting for joins.
    pub fn start(&mut self, old: &[Entry], journal: &str, now: Instant) -> Result<(), AlexNodeError> {
        let recovered = old.iter().find_map(|e| match e {
            Entry::Joins(j) => Some(j.clone()),
            _ => None,
        });
        let Some(joins) = recovered else {
            self.phase = Phase::Joining {
                joins: vec![None; self.domain.robots.len()],
                deadline: now + self.idle(),
            };
            return Ok(());
        };
        self.make_alex(&joins, recorded_answers(old))?;
        (self.epochs, self.rejoined_since_answer) =
            epochs_of(old, self.epochs.len()).map_err(|e| AlexNodeError::Setup(format!("{journal}: {e}")))?;
        let step =
            replay(self.alex_mut(), old).map_err(|e| AlexNodeError::Setup(format!("{journal}: {e}")))?;
        let line = format!(
            "alex: recovered from {journal} ({} records): {}",
            old.len(),
            match &step {
                Some(Step::Answered(a)) => format!("tick {:?} answered, sending the answer again", a.tick),
                Some(Step::Acks { tick, .. }) =>
                    format!("tick {tick:?}: sending its unacknowledged patches again"),
                Some(Step::Failed { tick, .. }) => format!("tick {tick:?} failed"),
                None => "joined, initializing".into(),
            }
        );
        self.note(Note::new(NoteKind::Recovered, line));
        // The replay asked the reasoner in its calls (its answers were in
        // the journal); from now on a slow one is asked from outside.
        self.ask_outside_if_slow();
        let step = match step {
            // Every patch not acknowledged goes again (copies of applied
            // ones are acknowledged, not applied twice).
            Some(Step::Acks { tick, halts, .. }) => Step::Acks {
                tick,
                patches: self.alex_mut().unacked(),
                halts,
            },
            Some(s) => s,
            None => {
                self.record(Entry::Initialized);
                self.work(Work::Initialize, now);
                return Ok(());
            }
        };
        self.stamp_events(0);
        // Free-running and past initialization: send again every patch not
        // acknowledged and go on. Then probe every robot's tree: the reports
        // lost while Alex was down carried the robots' own extensions.
        if self.cfg.free_running && initialization_answered(old) {
            let unacked = self.alex_mut().unacked();
            self.publish(&unacked);
            self.record(Entry::Probed);
            let probes = self.alex_mut().probe_trees();
            self.publish(&probes);
            self.phase = Phase::FreeRun {
                deadline: now + self.idle(),
            };
            return Ok(());
        }
        self.run_step(step, now);
        Ok(())
    }

    /// When the node next needs [`AlexNode::handle_timeout`].
    pub fn poll_timeout(&self) -> Option<Instant> {
        let at = match &self.phase {
            Phase::Joining { deadline, .. } | Phase::FreeRun { deadline } => *deadline,
            Phase::Collect(c) => c.deadline,
            Phase::Acks(a) => a.deadline.min(a.resend_at),
            Phase::Asking { deadline, busy, .. } => busy.map_or(*deadline, |(_, at)| at.min(*deadline)),
            Phase::NotStarted | Phase::Ended => return None,
        };
        Some(self.sim.until(at, self.cfg.grace))
    }

    /// The time the node waited for has come: late patches go again; a wait
    /// past its deadline, or the sim gone past its grace, is an error.
    pub fn handle_timeout(&mut self, now: Instant) -> Result<(), AlexNodeError> {
        let Some(at) = self.poll_timeout() else {
            return Ok(());
        };
        if now < at {
            return Ok(());
        }
        let what = self.awaited();
        if self.sim.grace_over(now, self.cfg.grace)
            && let Some(why) = self.sim.gone(self.cfg.grace)
        {
            return Err(AlexNodeError::Silence(format!(
                "{why} while Alex waited for {what}"
            )));
        }
        let keys = self.keys.clone();
        let names: Vec<String> = self.domain.robots.iter().map(|r| r.name.clone()).collect();
        let idle = self.idle();
        match &mut self.phase {
            // The reasoner has its own time limits (an LLM's timeout, then
            // its fallback): only a sim gone past its grace ends the wait.
            Phase::Asking { deadline, busy, .. } => {
                *deadline = now + idle;
                if let Some((tick, at)) = busy
                    && now >= *at
                {
                    *at = now + self.cfg.timeout / 3;
                    let msg = Message::AlexBusy(AlexBusy { tick: *tick });
                    self.out.push_back(AlexOutput::Send {
                        key: keys.alex("done"),
                        msg,
                    });
                }
                Ok(())
            }
            Phase::Acks(a) if now < a.deadline => {
                let again: Vec<PatchMsg> = a
                    .patches
                    .iter()
                    .filter(|p| a.waiting.contains(&(p.robot, p.patch.id)))
                    .cloned()
                    .collect();
                a.resend_at = now + RESEND_AFTER;
                let line = format!("alex: {} acks are late: sending those patches again", again.len());
                let tick = a.tick;
                let note = Note::new(NoteKind::AcksLate, line);
                self.out
                    .push_back(AlexOutput::Note(tick.map_or(note.clone(), |t| note.at(t))));
                for p in again {
                    let key = keys.robot(&names[p.robot.index()], "patch");
                    self.out.push_back(AlexOutput::Send {
                        key,
                        msg: Message::Patch(p),
                    });
                }
                Ok(())
            }
            _ => Err(AlexNodeError::Silence(format!("timed out waiting for {what}"))),
        }
    }

    /// A liveliness token appeared (`up`) or went on `key`.
    pub fn handle_presence(&mut self, key: &str, up: bool, now: Instant) {
        if key != self.keys.alive("sim") {
            return;
        }
        match self.sim.on_presence(up, now) {
            Some(SimChange::Back) => {
                // The link may have dropped our last answer.
                let line = "alex: the sim is back: sending it our last answer again".to_string();
                self.note(Note::new(NoteKind::SimBack, line));
                if let Some(done) = self.last_done.clone() {
                    self.send(self.keys.alex("done"), done);
                }
            }
            Some(SimChange::Went) => self.note(sim_went_note("alex", self.cfg.grace)),
            None => {}
        }
    }

    /// A robot asks for its tree on `key` (joining or rejoining): Alex's copy,
    /// or an empty tree before initialization. `None`: the key names no
    /// robot of this mission. The answer goes after the outputs queued now.
    pub fn handle_tree_query(&mut self, key: &str, now: Instant) -> Option<TreeState> {
        let robot = self
            .keys
            .robot_of(key)
            .and_then(|name| self.domain.robots.iter().position(|r| r.name == name))
            .map(|r| RobotIdx(r as u16))?;
        let state = if self.alex.is_some() {
            self.record(Entry::Served(robot));
            self.alex_mut().tree_state(robot)?
        } else {
            TreeState {
                robot,
                version: 0,
                tree: Tree::new().snapshot(),
                includes: vec![],
            }
        };
        if let Some(s) = self.served.get_mut(state.robot.index()) {
            *s = true;
        }
        if matches!(self.phase, Phase::Acks(_)) {
            self.check_acks(now);
        }
        Some(state)
    }

    /// A message that came on `key`. `Ok(Err(reason))`: it has no place here
    /// (the driver logs, counts and drops it); `Err`: Alex cannot go on.
    pub fn handle_message(
        &mut self,
        key: &str,
        msg: &Message,
        now: Instant,
    ) -> Result<Result<(), &'static str>, AlexNodeError> {
        // The newest roster says who is absent (an older one replayed late
        // must not make Alex skip a robot now).
        if let Message::Roster(r) = msg
            && key == self.keys.sim_roster()
            && self.roster_tick.is_none_or(|t| r.tick >= t)
        {
            self.roster_tick = Some(r.tick);
            for (i, a) in self.absent.iter_mut().enumerate() {
                *a = r.absent.iter().any(|x| x.index() == i);
            }
        }
        let idle = self.idle();
        match &mut self.phase {
            Phase::Asking { .. } => {
                self.held.push_back((key.to_string(), msg.clone()));
                Ok(Ok(()))
            }
            Phase::NotStarted | Phase::Ended => Ok(Err("not expected by Alex now")),
            Phase::Joining { deadline, .. } => {
                *deadline = now + idle;
                self.joining(key, msg, now)
            }
            Phase::Collect(c) => {
                c.deadline = now + idle;
                Ok(self.collect(key, msg, now))
            }
            Phase::Acks(_) => Ok(self.acks(key, msg, now)),
            Phase::FreeRun { deadline } => {
                *deadline = now + idle;
                Ok(self.free_run(key, msg, now))
            }
        }
    }

    /// Before initialization: every robot's first join.
    fn joining(
        &mut self,
        key: &str,
        msg: &Message,
        now: Instant,
    ) -> Result<Result<(), &'static str>, AlexNodeError> {
        match msg {
            Message::Join(j) if self.sent_by(key, j.robot) && self.new_join(j) => {
                if let Phase::Joining { joins, .. } = &mut self.phase {
                    joins[j.robot.index()] = Some(j.clone());
                }
            }
            Message::Roster(_) if key == self.keys.sim_roster() => {}
            Message::End(_) if key == self.keys.sim_end() => {
                // The mission ended before it began.
                self.phase = Phase::Ended;
                self.finished = true;
                return Ok(Ok(()));
            }
            _ => return Ok(Err("not expected by Alex before initialization")),
        }
        self.check_joins(now)?;
        Ok(Ok(()))
    }

    fn idle(&self) -> Duration {
        self.cfg.timeout * 3
    }

    fn alex_mut(&mut self) -> &mut Alex {
        self.alex.as_mut().expect("Alex exists once the robots joined")
    }

    /// Whether `key` is `robot/<name>/...` of `robot`.
    fn sent_by(&self, key: &str, robot: RobotIdx) -> bool {
        self.domain
            .robots
            .get(robot.index())
            .is_some_and(|r| self.keys.robot_of(key) == Some(r.name.as_str()))
    }

    /// Whether `j` is a new join of its robot (then it is taken as the
    /// robot's epoch).
    fn new_join(&mut self, j: &Join) -> bool {
        take_epoch(&mut self.epochs, &mut self.rejoined_since_answer, j)
    }

    /// The journal `entries` (as they are on disk) compacted to a snapshot
    /// of what they rebuild, replayed into a fresh Alex of the same joins
    /// and planner; `None` if they cannot be now (see
    /// [`crate::journal::compact`]).
    pub fn compact(&mut self, entries: &[Entry]) -> Result<Option<Vec<Entry>>, AlexNodeError> {
        let (Some(alex), Some(joins)) = (
            self.alex.as_ref(),
            entries.iter().find_map(|e| match e {
                Entry::Joins(j) => Some(j),
                _ => None,
            }),
        ) else {
            return Ok(None);
        };
        let planner = alex.planner().clone();
        let answers = recorded_answers(entries);
        // Every answer the replay asks for is in the journal, but a
        // deterministic reasoner's choices at initialization, which are
        // asked again (see `JournaledReasoner`).
        let inner: Box<dyn Reasoner> = if alex.reasoner().deterministic() {
            (self.make_reasoner)(planner.clone()).map_err(AlexNodeError::Setup)?
        } else {
            Box::new(crate::reasoner::Unrecorded)
        };
        let (reasoner, asked) = JournaledReasoner::new(inner, answers);
        let mut fresh = Alex::new(planner, Box::new(reasoner), self.scenario.goal.clone());
        for j in joins {
            fresh.on_join(j);
        }
        fresh.perceived_at_joins(joins);
        let compacted = crate::journal::compact(&mut fresh, entries).map_err(AlexNodeError::Setup)?;
        // An answer the journal lacked was asked for: the replay is not the
        // state the entries stand for, so they stay as they are.
        if !asked.lock().expect("answers").is_empty() {
            return Ok(None);
        }
        Ok(compacted)
    }

    /// Once every robot not absent has joined: the task is initialized. A
    /// robot the sim says went before it joined is not waited for.
    fn check_joins(&mut self, now: Instant) -> Result<(), AlexNodeError> {
        let Phase::Joining { joins, .. } = &self.phase else {
            return Ok(());
        };
        if (0..joins.len()).any(|r| joins[r].is_none() && !self.absent[r]) {
            return Ok(());
        }
        let joins = joins.clone();
        for (r, j) in joins.iter().enumerate() {
            if j.is_none() {
                let name = self.domain.robots[r].name.clone();
                let line = format!("alex: {name} went before it joined: initializing without it");
                self.note(Note::new(NoteKind::WentBeforeJoin, line).about(&name));
            }
        }
        let joins: Vec<Join> = joins.into_iter().flatten().collect();
        self.record(Entry::Joins(joins.clone()));
        self.make_alex(&joins, Vec::new())?;
        self.ask_outside_if_slow();
        self.record(Entry::Initialized);
        self.work(Work::Initialize, now);
        Ok(())
    }

    /// A reasoner that takes its time (not deterministic: an LLM) is asked
    /// from outside, so that Alex never waits on it.
    fn ask_outside_if_slow(&mut self) {
        let alex = self.alex_mut();
        if !alex.reasoner().deterministic() {
            alex.answer_from_outside();
        }
    }

    /// The answer of the job the node gave out ([`AlexOutput::Ask`]):
    /// journaled, then the step that waited for it is taken again, and the
    /// messages held meanwhile are taken.
    pub fn handle_answer(&mut self, answer: Answer, now: Instant) -> Result<(), AlexNodeError> {
        let Phase::Asking { work, .. } = &self.phase else {
            return Ok(()); // No question is out: nothing waits for it.
        };
        let work = work.clone();
        // The job's answer went through the journaled reasoner: it is
        // written before anything it decides goes out.
        self.record_answers();
        self.alex_mut().give_answer(answer);
        self.work(work, now);
        while !matches!(self.phase, Phase::Asking { .. })
            && let Some((key, msg)) = self.held.pop_front()
        {
            if let Err(reason) = self.handle_message(&key, &msg, now)? {
                self.out.push_back(AlexOutput::Refused { key, reason });
            }
        }
        Ok(())
    }

    /// Takes a step and what follows it (see [`Work`]).
    fn work(&mut self, w: Work, now: Instant) {
        match &w {
            Work::Initialize => {
                let Some(step) = self.attempt(&w, now, initialize_task) else {
                    return;
                };
                self.record_answers();
                self.stamp_events(0);
                self.run_step(step, now);
            }
            Work::EndTick {
                tick,
                reports,
                failure,
            } => {
                let tick = *tick;
                let Some(step) = self.attempt(&w, now, |a| end_of_tick(a, tick, reports, failure.clone()))
                else {
                    return;
                };
                self.record_answers();
                self.stamp_events(tick);
                self.run_step(step, now);
            }
            Work::Losses { roster } => {
                let Some(failure) = self.attempt(&w, now, |a| take_roster(a, roster)) else {
                    return;
                };
                if let Phase::Collect(c) = &mut self.phase
                    && let Some(f) = failure
                {
                    c.failure.get_or_insert(f);
                }
                self.record_answers();
                self.stamp_events(roster.tick);
                self.check_complete(now);
            }
            Work::Round { tick } => {
                let tick = *tick;
                let Some(patches) = self.attempt(&w, now, Alex::answer_calls) else {
                    return;
                };
                self.record_answers();
                self.stamp_events(tick);
                self.publish(&patches);
                if let Phase::Acks(a) = &mut self.phase {
                    a.waiting = patches.iter().map(|p| (p.robot, p.patch.id)).collect();
                    a.patches = patches;
                    a.deadline = now + self.cfg.timeout;
                    a.resend_at = now + RESEND_AFTER;
                }
                self.check_acks(now);
            }
            Work::FreeTick {
                tick,
                reports,
                losses,
            } => {
                let tick = *tick;
                let Some(step) = self.attempt(&w, now, |a| {
                    let failure = losses.as_ref().and_then(|r| take_roster(a, r));
                    end_of_tick(a, tick, reports, failure)
                }) else {
                    return;
                };
                self.record_answers();
                self.answer_now(tick, step);
            }
        }
    }

    /// Makes one of Alex's calls for `w`. With a reasoner asked from
    /// outside, on a copy: if the copy stops at a question, Alex stays as
    /// it was, the question goes out, and the node waits for the answer
    /// (`None`); else the copy is Alex now, and the phase the step was
    /// taken in comes back.
    fn attempt<T>(&mut self, w: &Work, now: Instant, call: impl FnOnce(&mut Alex) -> T) -> Option<T> {
        let alex = self.alex.as_ref().expect("Alex exists once the robots joined");
        if !alex.answers_from_outside() {
            return Some(self.timed(call));
        }
        let mut copy = alex.clone();
        let out = call(&mut copy);
        if let Some(q) = copy.waiting_question().cloned() {
            let job = alex.reasoner().job(q);
            let (back, since, busy) = match std::mem::replace(&mut self.phase, Phase::NotStarted) {
                Phase::Asking {
                    back, since, busy, ..
                } => (back, since, busy),
                other => {
                    // Lock-step, the sim waits for this step's answer:
                    // tell it, a third of its timeout from now and then
                    // again each third, that Alex is still at it.
                    let waits_on = match w {
                        _ if self.cfg.free_running => None,
                        Work::Initialize => Some(None),
                        Work::EndTick { tick, .. } | Work::Round { tick } => Some(Some(*tick)),
                        Work::Losses { roster } => Some(Some(roster.tick)),
                        Work::FreeTick { .. } => None,
                    };
                    let busy = waits_on.map(|t| (t, now + self.cfg.timeout / 3));
                    (Box::new(other), now, busy)
                }
            };
            self.phase = Phase::Asking {
                work: w.clone(),
                back,
                since,
                deadline: now + self.idle(),
                busy,
            };
            self.out.push_back(AlexOutput::Ask(job));
            return None;
        }
        let asked = copy.stats().reasoner_calls > alex.stats().reasoner_calls;
        self.alex = Some(copy);
        let since = match std::mem::replace(&mut self.phase, Phase::NotStarted) {
            Phase::Asking { back, since, .. } => {
                self.phase = *back;
                Some(since)
            }
            other => {
                self.phase = other;
                asked.then_some(now)
            }
        };
        // A decision lasts from its first try until its last answer.
        if let Some(t0) = since {
            self.decisions_us
                .push(hbt_protocol::message::micros(now.saturating_duration_since(t0)));
        }
        Some(out)
    }

    /// Alex for these joins, its reasoner wrapped so that its answers are
    /// journaled (and `replay`'s are given back first).
    fn make_alex(&mut self, joins: &[Join], replay: Vec<Answer>) -> Result<(), AlexNodeError> {
        let statics = &joins
            .first()
            .ok_or_else(|| AlexNodeError::Setup("no robot joined".into()))?
            .statics;
        let planner = match self.planner.clone() {
            Some(p) => p,
            None => Arc::new(
                Planner::with_statics(self.domain.clone(), statics)
                    .map_err(|e| AlexNodeError::Setup(e.to_string()))?,
            ),
        };
        let reasoner = (self.make_reasoner)(planner.clone()).map_err(AlexNodeError::Setup)?;
        let (reasoner, handle) = JournaledReasoner::new(reasoner, replay);
        let mut alex = Alex::new(planner, Box::new(reasoner), self.scenario.goal.clone());
        for j in joins {
            alex.on_join(j);
        }
        alex.perceived_at_joins(joins);
        self.alex = Some(alex);
        self.answers = Some(handle);
        Ok(())
    }

    /// Makes one of Alex's calls, and times it as a decision if it asked
    /// the reasoner.
    fn timed<T>(&mut self, call: impl FnOnce(&mut Alex) -> T) -> T {
        let alex = self.alex.as_mut().expect("Alex exists once the robots joined");
        let calls = alex.stats().reasoner_calls;
        let t0 = Instant::now();
        let out = call(alex);
        if alex.stats().reasoner_calls > calls {
            self.decisions_us
                .push(hbt_protocol::message::micros(t0.elapsed()));
        }
        out
    }

    /// Carries out a step: patches out (and their acks awaited), or the
    /// tick's answer to the sim.
    fn run_step(&mut self, step: Step, now: Instant) {
        match step {
            Step::Acks { tick, patches, halts } => {
                self.publish(&patches);
                let waiting = patches.iter().map(|p| (p.robot, p.patch.id)).collect();
                self.take_served();
                self.phase = Phase::Acks(Acking {
                    tick,
                    patches,
                    halts,
                    waiting,
                    deadline: now + self.cfg.timeout,
                    resend_at: now + RESEND_AFTER,
                    rounds: 1,
                });
                self.check_acks(now);
            }
            Step::Failed { tick, reason } => self.answer(
                AlexDone {
                    tick,
                    failure: Some(reason),
                    halts: vec![],
                    protect: vec![],
                },
                now,
            ),
            Step::Answered(done) => self.answer(done, now),
        }
    }

    /// Tells the sim the tick is answered; then the next tick's reports.
    fn answer(&mut self, done: AlexDone, now: Instant) {
        self.record(Entry::Done(done.clone()));
        let msg = Message::AlexDone(done.clone());
        self.send(self.keys.alex("done"), msg.clone());
        self.last_done = Some(msg);
        if done.tick.is_some() {
            self.last_tick = done.tick;
            self.rejoined_since_answer.iter_mut().for_each(|r| *r = false);
        }
        self.phase = if self.cfg.free_running {
            Phase::FreeRun {
                deadline: now + self.idle(),
            }
        } else {
            Phase::Collect(Collecting {
                reports: vec![None; self.domain.robots.len()],
                tick: None,
                roster_in: false,
                last_roster: None,
                failure: None,
                deadline: now + self.idle(),
            })
        };
    }

    /// Once no ack is awaited (acked, absent, or the tree fetched): a
    /// further round for the calls the passes made, or the tick's answer.
    fn check_acks(&mut self, now: Instant) {
        let served = self.take_served();
        let Phase::Acks(a) = &mut self.phase else {
            return;
        };
        let absent = &self.absent;
        a.waiting
            .retain(|(r, _)| !absent[r.index()] && !served[r.index()]);
        if !a.waiting.is_empty() {
            return;
        }
        let tick = a.tick;
        if let Some(t) = tick
            && a.rounds < crate::alex::MAX_ROUNDS_PER_TICK
            && self.alex.as_ref().is_some_and(|x| x.queue_len() > 0)
        {
            a.rounds += 1;
            self.record(Entry::Round);
            return self.work(Work::Round { tick: t }, now);
        }
        let halts = std::mem::take(&mut a.halts);
        let protect = self.alex_mut().protections();
        self.answer(
            AlexDone {
                tick,
                failure: None,
                halts,
                protect,
            },
            now,
        );
    }

    fn acks(&mut self, key: &str, msg: &Message, now: Instant) -> Result<(), &'static str> {
        match msg {
            Message::Ack(a) if self.sent_by(key, a.robot) => {
                let Phase::Acks(w) = &mut self.phase else {
                    unreachable!("called in the ack phase")
                };
                if !w.waiting.contains(&(a.robot, a.patch)) {
                    return Err("an ack for no patch awaited (a duplicate)");
                }
                w.waiting.retain(|x| *x != (a.robot, a.patch));
                if a.sent_commands {
                    count_halt(&mut w.halts, a.robot);
                }
                self.record(Entry::Acked(a.clone()));
                self.alex_mut().on_ack(a);
            }
            Message::Roster(_) => {}
            Message::Join(j) if self.sent_by(key, j.robot) && self.new_join(j) => {
                self.record(Entry::Rejoined(j.clone()));
                self.alex_mut().on_join(j);
            }
            _ => return Err("not expected by Alex while it waits for acks"),
        }
        self.check_acks(now);
        Ok(())
    }

    /// Lock-step: the roster of the next tick and the report of every
    /// robot it counts present, taken in robot order; then Alex's end of
    /// the tick.
    fn collect(&mut self, key: &str, msg: &Message, now: Instant) -> Result<(), &'static str> {
        let last_tick = self.last_tick;
        let from_sender = match msg {
            Message::Report(r) => self.sent_by(key, r.robot),
            Message::Join(j) => self.sent_by(key, j.robot),
            _ => false,
        };
        let fresh_join = match msg {
            Message::Join(j) if from_sender => self.new_join(j),
            _ => false,
        };
        let Phase::Collect(c) = &mut self.phase else {
            unreachable!("called in the collect phase")
        };
        let fresh = |t: u64| last_tick.is_none_or(|l| t > l) && c.tick.is_none_or(|x| x == t);
        let roster_key = key == self.keys.sim_roster();
        match msg {
            Message::Roster(r) if roster_key && c.last_roster.as_ref() == Some(r) => {
                return Err("the same roster again (a duplicate)");
            }
            Message::Roster(r) if roster_key && fresh(r.tick) => {
                c.last_roster = Some(r.clone());
                c.tick = Some(r.tick);
                c.roster_in = true;
                if !r.lost.is_empty() {
                    self.record(Entry::Roster(r.clone()));
                    self.work(Work::Losses { roster: r.clone() }, now);
                    return Ok(());
                }
            }
            Message::Report(r) if from_sender && fresh(r.tick) => {
                if c.reports[r.robot.index()].is_some() {
                    return Err("a second report for this tick (a duplicate)");
                }
                c.tick = Some(r.tick);
                let i = r.robot.index();
                let mut r = r.clone();
                if let Some(old) = self.carried[i].take() {
                    r = carry_into(old, r);
                }
                c.reports[i] = Some(r);
            }
            Message::Report(r) if from_sender && self.rejoined_since_answer[r.robot.index()] => {
                let i = r.robot.index();
                let kept = match self.carried[i].take() {
                    Some(old) => carry_into(old, r.clone()),
                    None => r.clone(),
                };
                self.carried[i] = Some(kept);
                let name = self.domain.robots[i].name.clone();
                let line = format!(
                    "alex: {name} joined again and reported tick {}, already answered: its failures, \
                     extensions and calls for help go with its next report",
                    r.tick
                );
                self.note(Note::new(NoteKind::ReportCarried, line).about(&name));
                return Ok(());
            }
            Message::Report(_) => return Err("a report for a tick already answered (stale)"),
            Message::Join(j) if fresh_join => {
                let name = self.domain.robots[j.robot.index()].name.clone();
                let line = format!("alex: {name} joined again (epoch {})", j.epoch);
                self.note(Note::new(NoteKind::Rejoined, line).about(&name));
                self.record(Entry::Rejoined(j.clone()));
                self.alex_mut().on_join(j);
            }
            Message::End(_) if key == self.keys.sim_end() => {
                self.end();
                return Ok(());
            }
            _ => return Err("not expected by Alex while it collects reports"),
        }
        self.check_complete(now);
        Ok(())
    }

    /// Once the roster and the report of every robot it counts present are
    /// in: Alex's end of the tick.
    fn check_complete(&mut self, now: Instant) {
        let Phase::Collect(c) = &mut self.phase else {
            return;
        };
        let absent = &self.absent;
        let complete = c.roster_in && (0..absent.len()).all(|r| absent[r] || c.reports[r].is_some());
        if complete {
            let tick = c.tick.expect("a complete tick has its roster");
            let reports: Vec<TickReport> = std::mem::take(&mut c.reports).into_iter().flatten().collect();
            let failure = c.failure.take();
            self.record(Entry::Tick {
                tick,
                reports: reports.clone(),
            });
            self.work(
                Work::EndTick {
                    tick,
                    reports,
                    failure,
                },
                now,
            );
        }
    }

    /// Free-running: each change is journaled as the lock-step entries
    /// whose replay makes the same calls (a report is a tick of one report,
    /// a loss is a tick of none).
    fn free_run(&mut self, key: &str, msg: &Message, now: Instant) -> Result<(), &'static str> {
        match msg {
            Message::Report(r) if self.sent_by(key, r.robot) => {
                let reports = vec![r.clone()];
                self.record(Entry::Tick {
                    tick: r.tick,
                    reports: reports.clone(),
                });
                let work = Work::FreeTick {
                    tick: r.tick,
                    reports,
                    losses: None,
                };
                self.work(work, now);
            }
            Message::Ack(a) if self.sent_by(key, a.robot) => {
                self.record(Entry::Acked(a.clone()));
                self.alex_mut().on_ack(a);
                if let Some((version, tree)) = &a.snapshot {
                    self.record(Entry::Resynced(a.clone()));
                    let again = self.alex_mut().resync(a.robot, *version, tree, a.patch);
                    self.publish(&again);
                }
            }
            Message::End(_) if key == self.keys.sim_end() => self.end(),
            Message::Roster(r) if key == self.keys.sim_roster() && !r.lost.is_empty() => {
                // A lost robot's work goes to the others now.
                self.record(Entry::Roster(r.clone()));
                self.record(Entry::Tick {
                    tick: r.tick,
                    reports: vec![],
                });
                let work = Work::FreeTick {
                    tick: r.tick,
                    reports: vec![],
                    losses: Some(r.clone()),
                };
                self.work(work, now);
            }
            Message::Join(j) if self.sent_by(key, j.robot) => {
                if self.new_join(j) {
                    self.record(Entry::Rejoined(j.clone()));
                    self.alex_mut().on_join(j);
                }
            }
            Message::Roster(_) => {}
            _ => return Err("not expected by Alex"),
        }
        Ok(())
    }

    /// Free-running: the patches of Alex's answer go at once, or the sim
    /// is told why the mission cannot go on.
    fn answer_now(&mut self, tick: u64, step: Step) {
        self.stamp_events(tick);
        match step {
            Step::Acks { patches, .. } => self.publish(&patches),
            Step::Failed { reason, .. } => {
                let done = AlexDone {
                    tick: Some(tick),
                    failure: Some(reason),
                    halts: vec![],
                    protect: vec![],
                };
                self.send(self.keys.alex("done"), Message::AlexDone(done));
            }
            Step::Answered(_) => {}
        }
    }

    /// The sim announced the end: the journal says so, the summary goes out.
    fn end(&mut self) {
        self.record(Entry::Ended);
        let assignments_us = self
            .alex
            .as_mut()
            .map(Alex::take_assignment_times)
            .unwrap_or_default();
        let alex = self.alex.as_ref().expect("Alex exists once the robots joined");
        let s = alex.stats();
        let summary = AlexSummary {
            reasoner: alex.reasoner_name().to_string(),
            reasoner_calls: s.reasoner_calls,
            delegations: s.delegations,
            local_extensions: s.local_extensions,
            decisions_us: std::mem::take(&mut self.decisions_us),
            assignments_us,
            llm: alex.llm_stats(),
        };
        self.send(self.keys.alex("summary"), Message::AlexSummary(summary));
        self.phase = Phase::Ended;
        self.finished = true;
    }

    /// What the current wait is for, as named in a timeout.
    pub fn awaited(&self) -> String {
        let missing = |slots: Vec<bool>| {
            let keys: Vec<String> = self
                .domain
                .robots
                .iter()
                .zip(slots)
                .filter(|(_, s)| !*s)
                .map(|(r, _)| self.keys.robot(&r.name, "report"))
                .collect();
            format!("a message on {}", keys.join(", "))
        };
        match &self.phase {
            Phase::Joining { joins, .. } => missing(joins.iter().map(Option::is_some).collect()),
            Phase::Collect(c) => {
                let mut w = missing(c.reports.iter().map(Option::is_some).collect());
                if !c.roster_in {
                    w.push_str(&format!(" and the roster on {}", self.keys.sim_roster()));
                }
                w
            }
            Phase::Acks(a) => {
                let keys: Vec<String> = a
                    .waiting
                    .iter()
                    .map(|(r, _)| self.keys.robot(&self.domain.robots[r.index()].name, "ack"))
                    .collect();
                format!("acks on {}", keys.join(", "))
            }
            Phase::FreeRun { .. } => format!("a report on {}", self.keys.all_robots("report")),
            Phase::Asking { .. } => "the reasoner's answer".into(),
            Phase::NotStarted | Phase::Ended => "nothing".into(),
        }
    }

    fn take_served(&mut self) -> Vec<bool> {
        let n = self.served.len();
        std::mem::replace(&mut self.served, vec![false; n])
    }

    /// Journals one change, after the reasoner's answers that came before it.
    fn record(&mut self, e: Entry) {
        self.record_answers();
        self.out.push_back(AlexOutput::Journal(e));
    }

    fn record_answers(&mut self) {
        let Some(a) = &self.answers else {
            return;
        };
        let fresh = std::mem::take(&mut *a.lock().expect("answers"));
        if !fresh.is_empty() {
            self.out.push_back(AlexOutput::Journal(Entry::Answers(fresh)));
        }
    }

    /// Alex's events since the last call, stamped with `tick`.
    fn stamp_events(&mut self, tick: u64) {
        let Some(alex) = self.alex.as_mut() else {
            return;
        };
        for e in alex.take_events(tick) {
            self.out.push_back(AlexOutput::Event(e));
        }
    }

    fn publish(&mut self, patches: &[PatchMsg]) {
        for p in patches {
            let key = self
                .keys
                .robot(&self.domain.robots[p.robot.index()].name, "patch");
            self.send(key, Message::Patch(p.clone()));
        }
    }

    fn send(&mut self, key: String, msg: Message) {
        self.out.push_back(AlexOutput::Send { key, msg });
    }

    fn note(&mut self, note: Note) {
        self.out.push_back(AlexOutput::Note(note));
    }
}

/// `old`'s account of the robot's tree put before `new`'s: a report for a
/// tick Alex had answered (the robot joined again) and the robot's next one,
/// as if the first had come in time. Status, observation and version are
/// the newer report's.
fn carry_into(old: TickReport, mut new: TickReport) -> TickReport {
    fn before<T>(mut old: Vec<T>, new: &mut Vec<T>) {
        old.append(new);
        *new = old;
    }
    before(old.failures, &mut new.failures);
    before(old.local, &mut new.local);
    before(old.call_help, &mut new.call_help);
    before(old.served, &mut new.served);
    before(old.started, &mut new.started);
    new
}

/// Every answer of the reasoner a journal holds, in order.
fn recorded_answers(entries: &[Entry]) -> Vec<Answer> {
    entries
        .iter()
        .filter_map(|e| match e {
            Entry::Answers(a) => Some(a.clone()),
            _ => None,
        })
        .flatten()
        .collect()
}
