//! `hbt coordinator`: Alex as its own process.

use super::bus::{Bus, Incoming, Presence, SimChange, SimWatch};
use super::journal::{Entry, Journal};
use super::sim_node::key_robot_is;
use crate::mission::{Event, emit_decisions, planner_for};
use anyhow::{Context, anyhow, bail};
use hbt_coordinator::{Alex, Answer, Recorded, SymbolicReasoner};
use hbt_protocol::message::{AlexDone, AlexSummary, Join, Message, PatchMsg, Roster, TickReport, TreeState};
use hbt_protocol::{PatchId, RobotIdx, Scenario, Tree};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc::Receiver;
use tokio::time::Instant;

/// A patch whose ack has not come within this is sent again (the robot
/// acknowledges a copy of a patch it applied without applying it twice).
pub const RESEND_AFTER: Duration = Duration::from_millis(500);

/// Alex's inputs: messages, tree queries, and the sim's liveliness; which
/// robots the sim said are absent this tick.
struct Inbox {
    rx: Receiver<Incoming>,
    queries: Receiver<zenoh::query::Query>,
    _queryable: zenoh::query::Queryable<()>,
    presence: Receiver<Presence>,
    sim: SimWatch,
    absent: Vec<bool>,
    /// The tick of the newest roster.
    roster_tick: Option<u64>,
    /// Alex's last answer to the sim, sent again if the sim comes back.
    last_done: Option<Message>,
    /// Tree queries answered, per robot (since the last `take_served`).
    served: Vec<bool>,
    names: Vec<String>,
    journal: Option<Journal>,
    /// Per robot, the epoch it last joined with: a join of that epoch or an
    /// older one again is a replay (or a duplicate) and dropped.
    epochs: Vec<Option<u32>>,
    /// The reasoner's answers not journaled yet.
    answers: Option<Arc<Mutex<Vec<Answer>>>>,
    /// How long each decision took (sent with the summary; replays are not
    /// decisions).
    decisions_us: Vec<u32>,
}

impl Inbox {
    /// Makes one of Alex's calls, and times it as a decision if it asked
    /// the reasoner.
    fn timed<T>(&mut self, alex: &mut Alex, call: impl FnOnce(&mut Alex) -> T) -> T {
        let calls = alex.stats().reasoner_calls;
        let t0 = std::time::Instant::now();
        let out = call(alex);
        if alex.stats().reasoner_calls > calls {
            self.decisions_us.push(crate::timing::micros(t0.elapsed()));
        }
        out
    }

    async fn open(
        bus: &mut Bus,
        d: &hbt_protocol::Domain,
        journal: Option<Journal>,
    ) -> anyhow::Result<Inbox> {
        let n = d.robots.len();
        let rx = bus
            .subscribe(&[
                bus.keys.all_robots("report"),
                bus.keys.all_robots("ack"),
                bus.keys.sim_end(),
                bus.keys.sim_roster(),
            ])
            .await?;
        // Bounded as the bus's subscriptions are: a flood of queries loses
        // what does not fit (the robot asks again when it times out).
        let (tx, queries) = tokio::sync::mpsc::channel(super::bus::QUEUE);
        let key = bus.keys.all_robots("tree");
        let queryable = bus
            .session
            .declare_queryable(key.as_str())
            .callback(move |q| {
                let _ = tx.try_send(q);
            })
            .await
            .map_err(|e| anyhow!("{e}"))
            .with_context(|| format!("declaring the tree queryable on {key}"))?;
        let presence = bus.watch_alive().await?;
        Ok(Inbox {
            rx,
            queries,
            _queryable: queryable,
            presence,
            sim: SimWatch::default(),
            absent: vec![false; n],
            roster_tick: None,
            last_done: None,
            served: vec![false; n],
            names: d.robots.iter().map(|r| r.name.clone()).collect(),
            journal,
            epochs: vec![None; n],
            answers: None,
            decisions_us: Vec::new(),
        })
    }

    /// Journals one change (synced) before Alex acts on it, after the
    /// reasoner's answers that came before it.
    fn record(&mut self, e: Entry) -> anyhow::Result<()> {
        self.record_answers()?;
        if let Some(j) = &mut self.journal {
            j.append(&e)?;
        }
        Ok(())
    }

    fn record_answers(&mut self) -> anyhow::Result<()> {
        let (Some(j), Some(a)) = (&mut self.journal, &self.answers) else {
            return Ok(());
        };
        let fresh = std::mem::take(&mut *a.lock().expect("answers"));
        if !fresh.is_empty() {
            j.append(&Entry::Answers(fresh))?;
        }
        Ok(())
    }

    /// The next message for Alex, or a timeout naming `what` it waited for.
    async fn next(
        &mut self,
        bus: &Bus,
        alex: Option<&mut Alex>,
        deadline: Instant,
        what: &dyn Fn() -> String,
    ) -> anyhow::Result<Incoming> {
        match self.next_until(bus, alex, deadline, what).await? {
            Some(inc) => Ok(inc),
            None => Err(anyhow!("timed out waiting for {}", what())),
        }
    }

    /// The next message for Alex before `deadline` (`None` after it),
    /// answering tree queries (from `alex`, or an empty tree before
    /// initialization) and watching the sim meanwhile. A roster's absent list
    /// is taken here; the caller sees the roster too.
    async fn next_until(
        &mut self,
        bus: &Bus,
        mut alex: Option<&mut Alex>,
        deadline: Instant,
        what: &dyn Fn() -> String,
    ) -> anyhow::Result<Option<Incoming>> {
        loop {
            let until = self.sim.until(bus, deadline);
            tokio::select! {
                inc = self.rx.recv() => {
                    let inc = inc.ok_or_else(|| anyhow!("the Zenoh session closed while waiting for {}", what()))?;
                    // The newest roster says who is absent (an older one
                    // replayed late must not make Alex skip a robot now).
                    if let Message::Roster(r) = &inc.msg
                        && inc.key == bus.keys.sim_roster()
                        && self.roster_tick.is_none_or(|t| r.tick >= t)
                    {
                        self.roster_tick = Some(r.tick);
                        for (i, a) in self.absent.iter_mut().enumerate() {
                            *a = r.absent.iter().any(|x| x.index() == i);
                        }
                    }
                    return Ok(Some(inc));
                }
                q = self.queries.recv() => {
                    let Some(q) = q else { bail!("the tree queryable closed") };
                    self.answer(bus, alex.as_deref_mut(), q).await;
                }
                p = self.presence.recv() => {
                    let Some(p) = p else { bail!("the liveliness subscriber closed") };
                    if self.sim.on_presence(bus, &p, "alex") == Some(SimChange::Back) {
                        // The link may have dropped our last answer.
                        println!("alex: the sim is back: sending it our last answer again");
                        if let Some(done) = &self.last_done {
                            bus.put(&bus.keys.alex("done"), done).await?;
                        }
                    }
                }
                _ = tokio::time::sleep_until(until) => {
                    if let Some(why) = self.sim.gone(bus) {
                        bail!("{why} while Alex waited for {}", what());
                    }
                    return Ok(None);
                }
            }
        }
    }

    async fn answer(&mut self, bus: &Bus, alex: Option<&mut Alex>, q: zenoh::query::Query) {
        let key = q.key_expr().as_str().to_string();
        let robot = bus
            .keys
            .robot_of(&key)
            .and_then(|name| self.names.iter().position(|n| n == name))
            .map(|r| RobotIdx(r as u16));
        let state = match (alex, robot) {
            (Some(a), Some(r)) => {
                if let Err(e) = self.record(Entry::Served(r)) {
                    eprintln!("alex: not answering the tree query on {key}: {e:#}");
                    return;
                }
                a.tree_state(r)
            }
            // Before initialization every tree is empty.
            (None, Some(robot)) => Some(TreeState {
                robot,
                version: 0,
                tree: Tree::new().snapshot(),
                includes: vec![],
            }),
            (_, None) => None,
        };
        let Some(state) = state else {
            eprintln!("alex: a tree query on {key} names no robot of this mission: not answered");
            return;
        };
        if let Some(s) = self.served.get_mut(state.robot.index()) {
            *s = true;
        }
        match hbt_protocol::codec::encode(&Message::TreeState(state)) {
            Ok(bytes) => {
                if let Err(e) = q.reply(key.as_str(), bytes).await {
                    eprintln!("alex: cannot answer the tree query on {key}: {e}");
                }
            }
            Err(e) => eprintln!("alex: the tree for {key} does not fit a message: {e}"),
        }
    }

    /// Whether `j` is a new join of its robot (then it is taken as the
    /// robot's epoch).
    fn new_join(&mut self, j: &Join) -> bool {
        let Some(e) = self.epochs.get_mut(j.robot.index()) else {
            return false;
        };
        let new = e.is_none_or(|e| j.epoch > e);
        if new {
            *e = Some(j.epoch);
        }
        new
    }

    fn take_served(&mut self) -> Vec<bool> {
        let n = self.served.len();
        std::mem::replace(&mut self.served, vec![false; n])
    }
}

/// How Alex runs.
#[derive(Clone, Debug, Default)]
pub struct AlexOptions {
    /// Free-running: answer each report as it comes, wait for no ack.
    pub realtime: bool,
    pub llm: Option<crate::mission::LlmOptions>,
    /// Journal the mission here (`alex-<mission>.journal`) and recover from
    /// it after a restart.
    pub state_dir: Option<PathBuf>,
}

/// Where Alex is in the lock-step cycle.
enum Step {
    /// Patches are out: wait for their acks (`halts` counted so far), then
    /// answer `tick` (`None`: task initialization).
    Acks {
        tick: Option<u64>,
        patches: Vec<PatchMsg>,
        halts: Vec<(RobotIdx, u32)>,
    },
    /// The tick cannot go on: answer it with the reason.
    Failed { tick: Option<u64>, reason: String },
    /// This answer was given (and journaled); after a restart, give it again.
    Answered(AlexDone),
}

/// Runs Alex until the sim announces the end; then publishes a summary.
///
/// In lock-step, Alex answers a tick once every robot the sim's roster
/// counts present has reported it, and tells the sim when every patch is
/// acknowledged (sending again those whose ack is late). Free-running
/// (`realtime`), it answers each report as it comes and waits for no ack; a
/// patch refused as stale comes back with the robot's tree, and Alex resyncs
/// and resends.
///
/// With a state directory every change is journaled first (see
/// [`super::journal`]); a restarted Alex replays the journal, sends again
/// what may not have arrived, and goes on where it was.
pub async fn run_alex(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    opts: &AlexOptions,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let d = scn.domain.clone();
    let (journal, old) = match &opts.state_dir {
        Some(dir) => {
            let (j, old) = Journal::open(dir, bus.keys.mission(), &scn.name)?;
            (Some(j), old)
        }
        None => (None, Vec::new()),
    };
    let mut inbox = Inbox::open(bus, &d, journal).await?;
    let _token = bus.alive(&bus.keys.alive("alex")).await?;
    let idle = bus.timeout * 3;

    let recovered = old.iter().find_map(|e| match e {
        Entry::Joins(j) => Some(j.clone()),
        _ => None,
    });
    let (mut alex, mut step) = match recovered {
        Some(joins) => {
            let answers: Vec<Answer> = old
                .iter()
                .filter_map(|e| match e {
                    Entry::Answers(a) => Some(a.clone()),
                    _ => None,
                })
                .flatten()
                .collect();
            let (mut alex, handle) = make_alex(&d, &scn, &opts.llm, &joins, answers)?;
            inbox.answers = Some(handle);
            for e in &old {
                match e {
                    Entry::Joins(js) => js.iter().for_each(|j| {
                        inbox.new_join(j);
                    }),
                    Entry::Rejoined(j) => {
                        inbox.new_join(j);
                    }
                    _ => {}
                }
            }
            let step = replay(&mut alex, &old);
            println!(
                "alex: recovered from {} ({} records): {}",
                inbox
                    .journal
                    .as_ref()
                    .map(|j| j.path().display().to_string())
                    .unwrap_or_default(),
                old.len(),
                match &step {
                    Some(Step::Answered(a)) =>
                        format!("tick {:?} answered, sending the answer again", a.tick),
                    Some(Step::Acks { tick, .. }) =>
                        format!("tick {tick:?}: sending its unacknowledged patches again"),
                    Some(Step::Failed { tick, .. }) => format!("tick {tick:?} failed"),
                    None => "joined, initializing".into(),
                }
            );
            match step {
                Some(Step::Acks { tick, halts, .. }) => {
                    // Every patch not acknowledged goes again (copies of
                    // applied ones are acknowledged, not applied twice).
                    let patches = alex.unacked();
                    (alex, Step::Acks { tick, patches, halts })
                }
                Some(s) => (alex, s),
                None => {
                    let s = initialize(&mut inbox, &mut alex)?;
                    (alex, s)
                }
            }
        }
        None => {
            let joins = collect_joins(bus, &mut inbox, &d, idle).await?;
            let Some(joins) = joins else {
                return Ok(()); // The mission ended before it began.
            };
            inbox.record(Entry::Joins(joins.clone()))?;
            let (mut alex, handle) = make_alex(&d, &scn, &opts.llm, &joins, Vec::new())?;
            inbox.answers = Some(handle);
            let s = initialize(&mut inbox, &mut alex)?;
            (alex, s)
        }
    };
    emit_decisions(&mut alex, 0, print);
    // Free-running and past initialization: send again every patch not
    // acknowledged (copies are acknowledged, not applied twice) and go on.
    // Then probe every robot's tree: the reports lost while Alex was down
    // carried the robots' own extensions.
    if opts.realtime
        && old
            .iter()
            .any(|e| matches!(e, Entry::Done(d) if d.tick.is_none()))
    {
        let names = alex.robot_names();
        publish(bus, &names, &alex.unacked()).await?;
        inbox.record(Entry::Probed)?;
        let probes = alex.probe_trees();
        publish(bus, &names, &probes).await?;
        return free_running(bus, &mut inbox, &mut alex, idle, print).await;
    }

    let mut last_tick: Option<u64> = None;
    loop {
        let done = match step {
            Step::Acks { tick, patches, halts } => {
                let out = Outgoing { tick, patches, halts };
                let halts = send_patches(bus, &mut inbox, &mut alex, out, &d, print).await?;
                AlexDone {
                    tick,
                    failure: None,
                    halts,
                    protect: alex.protections().to_vec(),
                }
            }
            Step::Failed { tick, reason } => AlexDone {
                tick,
                failure: Some(reason),
                halts: vec![],
                protect: vec![],
            },
            Step::Answered(done) => done,
        };
        inbox.record(Entry::Done(done.clone()))?;
        let answer = Message::AlexDone(done.clone());
        bus.put(&bus.keys.alex("done"), &answer).await?;
        inbox.last_done = Some(answer);
        if done.tick.is_some() {
            last_tick = done.tick;
        }
        if opts.realtime {
            return free_running(bus, &mut inbox, &mut alex, idle, print).await;
        }
        step = match collect_tick(bus, &mut inbox, &mut alex, &d, last_tick, idle, print).await? {
            Some(s) => s,
            None => {
                inbox.record(Entry::Ended)?;
                return summarize(bus, &alex, &mut inbox).await;
            }
        };
    }
}

/// Every robot's first join (`None`: the mission ended first).
async fn collect_joins(
    bus: &Bus,
    inbox: &mut Inbox,
    d: &hbt_protocol::Domain,
    idle: Duration,
) -> anyhow::Result<Option<Vec<Join>>> {
    let mut joins: Vec<Option<Join>> = vec![None; d.robots.len()];
    // A robot the sim says went before it joined is not waited for: the task
    // is initialized without it.
    while (0..joins.len()).any(|r| joins[r].is_none() && !inbox.absent[r]) {
        let deadline = Instant::now() + idle;
        let inc = inbox
            .next(bus, None, deadline, &|| missing(bus, d, &joins, "report"))
            .await?;
        match &inc.msg {
            Message::Join(j) if key_robot_is(bus, &inc.key, d, j.robot) && inbox.new_join(j) => {
                joins[j.robot.index()] = Some(j.clone())
            }
            Message::Roster(_) if inc.key == bus.keys.sim_roster() => {}
            Message::End(_) if inc.key == bus.keys.sim_end() => return Ok(None),
            _ => bus.reject(&inc, "not expected by Alex before initialization"),
        }
    }
    for (r, j) in joins.iter().enumerate() {
        if j.is_none() {
            println!(
                "alex: {} went before it joined: initializing without it",
                d.robots[r].name
            );
        }
    }
    Ok(Some(joins.into_iter().flatten().collect()))
}

/// Alex for these joins, its reasoner wrapped so that its answers are
/// journaled (and `replay`'s are given back first).
fn make_alex(
    d: &Arc<hbt_protocol::Domain>,
    scn: &Scenario,
    llm: &Option<crate::mission::LlmOptions>,
    joins: &[Join],
    replay: Vec<Answer>,
) -> anyhow::Result<(Alex, Arc<Mutex<Vec<Answer>>>)> {
    let statics = &joins.first().ok_or_else(|| anyhow!("no robot joined"))?.statics;
    let planner = Arc::new(planner_for(d, statics)?);
    let reasoner: Box<dyn hbt_coordinator::Reasoner> = match llm {
        Some(o) => Box::new(o.reasoner(planner.clone())?),
        None => Box::new(SymbolicReasoner::new(planner.clone())),
    };
    let (reasoner, handle) = Recorded::new(reasoner, replay);
    let mut alex = Alex::new(planner, Box::new(reasoner), scn.goal.clone());
    for j in joins {
        alex.on_join(j);
    }
    Ok((alex, handle))
}

fn initialize(inbox: &mut Inbox, alex: &mut Alex) -> anyhow::Result<Step> {
    inbox.record(Entry::Initialized)?;
    // Task initialization is a decision whether or not it asks the reasoner.
    let t0 = std::time::Instant::now();
    let step = initialized(alex);
    inbox.decisions_us.push(crate::timing::micros(t0.elapsed()));
    inbox.record_answers()?;
    Ok(step)
}

fn initialized(alex: &mut Alex) -> Step {
    match alex.initialize() {
        Ok(patches) => Step::Acks {
            tick: None,
            patches,
            halts: vec![],
        },
        Err(f) => Step::Failed {
            tick: None,
            reason: f.reason,
        },
    }
}

/// Hands on the work of the robots a roster calls lost; the first failure, if any.
fn take_roster(alex: &mut Alex, r: &Roster) -> Option<String> {
    let mut failure = None;
    for lost in &r.lost {
        if let Err(f) = alex.on_robot_lost(*lost) {
            failure.get_or_insert(f.reason);
        }
    }
    failure
}

/// Alex's end of a tick whose reports are in.
fn end_of_tick(alex: &mut Alex, tick: u64, reports: &[TickReport], failure: Option<String>) -> Step {
    for r in reports {
        alex.on_report(r);
    }
    let result = match failure {
        Some(reason) => Err(hbt_coordinator::MissionFailure { reason }),
        None => alex.end_tick(),
    };
    match result {
        Ok(patches) => Step::Acks {
            tick: Some(tick),
            patches,
            halts: vec![],
        },
        Err(f) => Step::Failed {
            tick: Some(tick),
            reason: f.reason,
        },
    }
}

/// Replays a journal into a fresh Alex (decisions dropped: they were
/// printed the first time); returns where it stopped (`None`: joined, not
/// initialized).
fn replay(alex: &mut Alex, entries: &[Entry]) -> Option<Step> {
    let mut step = None;
    let mut failure = None;
    for e in entries {
        match e {
            Entry::Header { .. } | Entry::Joins(_) | Entry::Answers(_) | Entry::Ended => {}
            Entry::Initialized => step = Some(initialized(alex)),
            Entry::Rejoined(j) => alex.on_join(j),
            Entry::Roster(r) => {
                if let Some(f) = take_roster(alex, r) {
                    failure.get_or_insert(f);
                }
            }
            Entry::Tick { tick, reports } => step = Some(end_of_tick(alex, *tick, reports, failure.take())),
            Entry::Acked(a) => {
                alex.on_ack(a);
                if let Some(Step::Acks { halts, .. }) = &mut step
                    && a.sent_commands
                {
                    count_halt(halts, a.robot);
                }
            }
            Entry::Served(r) => {
                alex.tree_state(*r);
            }
            Entry::Probed => {
                alex.probe_trees();
            }
            Entry::Resynced(a) => {
                if let Some((version, tree)) = &a.snapshot {
                    alex.resync(a.robot, *version, tree, a.patch);
                }
            }
            Entry::Done(d) => step = Some(Step::Answered(d.clone())),
            Entry::Round => {
                alex.answer_calls();
            }
        }
    }
    alex.take_decisions();
    step
}

fn count_halt(halts: &mut Vec<(RobotIdx, u32)>, robot: RobotIdx) {
    match halts.iter_mut().find(|(r, _)| *r == robot) {
        Some((_, k)) => *k += 1,
        None => halts.push((robot, 1)),
    }
}

/// The roster of the next tick and the report of every robot it counts
/// present, taken in robot order; then Alex's end of the tick. `None`: the
/// mission ended.
async fn collect_tick(
    bus: &Bus,
    inbox: &mut Inbox,
    alex: &mut Alex,
    d: &hbt_protocol::Domain,
    last_tick: Option<u64>,
    idle: Duration,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<Option<Step>> {
    let n = d.robots.len();
    let mut reports: Vec<Option<TickReport>> = vec![None; n];
    let mut tick: Option<u64> = None;
    let mut roster_in = false;
    let mut last_roster: Option<Roster> = None;
    let mut failure = None;
    loop {
        let complete = roster_in && (0..n).all(|r| inbox.absent[r] || reports[r].is_some());
        if complete {
            break;
        }
        let deadline = Instant::now() + idle;
        let what = || {
            let mut w = missing(bus, d, &reports, "report");
            if !roster_in {
                w.push_str(&format!(" and the roster on {}", bus.keys.sim_roster()));
            }
            w
        };
        let inc = inbox.next(bus, Some(&mut *alex), deadline, &what).await?;
        let fresh = |t: u64| last_tick.is_none_or(|l| t > l) && tick.is_none_or(|x| x == t);
        match &inc.msg {
            Message::Roster(r) if inc.key == bus.keys.sim_roster() && last_roster.as_ref() == Some(r) => {
                bus.reject(&inc, "the same roster again (a duplicate)")
            }
            Message::Roster(r) if inc.key == bus.keys.sim_roster() && fresh(r.tick) => {
                last_roster = Some(r.clone());
                tick = Some(r.tick);
                roster_in = true;
                if !r.lost.is_empty() {
                    inbox.record(Entry::Roster(r.clone()))?;
                    if let Some(f) = take_roster(alex, r) {
                        failure.get_or_insert(f);
                    }
                    inbox.record_answers()?;
                    emit_decisions(alex, r.tick, print);
                }
            }
            Message::Report(r) if key_robot_is(bus, &inc.key, d, r.robot) && fresh(r.tick) => {
                if reports[r.robot.index()].is_some() {
                    bus.reject(&inc, "a second report for this tick (a duplicate)");
                } else {
                    tick = Some(r.tick);
                    reports[r.robot.index()] = Some(r.clone());
                }
            }
            Message::Report(_) => bus.reject(&inc, "a report for a tick already answered (stale)"),
            Message::Join(j) if key_robot_is(bus, &inc.key, d, j.robot) && inbox.new_join(j) => {
                println!(
                    "alex: {} joined again (epoch {})",
                    d.robots[j.robot.index()].name,
                    j.epoch
                );
                inbox.record(Entry::Rejoined(j.clone()))?;
                alex.on_join(j);
            }
            Message::End(_) if inc.key == bus.keys.sim_end() => return Ok(None),
            _ => bus.reject(&inc, "not expected by Alex while it collects reports"),
        }
    }
    let tick = tick.expect("a complete tick has its roster");
    let reports: Vec<TickReport> = reports.into_iter().flatten().collect();
    inbox.record(Entry::Tick {
        tick,
        reports: reports.clone(),
    })?;
    let step = inbox.timed(alex, |a| end_of_tick(a, tick, &reports, failure));
    inbox.record_answers()?;
    emit_decisions(alex, tick, print);
    Ok(Some(step))
}

async fn summarize(bus: &Bus, alex: &Alex, inbox: &mut Inbox) -> anyhow::Result<()> {
    let s = alex.stats();
    let summary = AlexSummary {
        reasoner: alex.reasoner_name().to_string(),
        reasoner_calls: s.reasoner_calls,
        delegations: s.delegations,
        local_extensions: s.local_extensions,
        decisions_us: std::mem::take(&mut inbox.decisions_us),
    };
    bus.put(&bus.keys.alex("summary"), &Message::AlexSummary(summary))
        .await
}

async fn free_running(
    bus: &Bus,
    inbox: &mut Inbox,
    alex: &mut Alex,
    idle: Duration,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let names = alex.robot_names();
    let what = || format!("a report on {}", bus.keys.all_robots("report"));
    loop {
        let deadline = Instant::now() + idle;
        let inc = inbox.next(bus, Some(alex), deadline, &what).await?;
        // Each change is journaled as the lock-step entries whose replay
        // makes the same calls: a report is a tick of one report, a loss is
        // a tick of none.
        match &inc.msg {
            Message::Report(r)
                if bus.keys.robot_of(&inc.key) == names.get(r.robot.index()).map(String::as_str) =>
            {
                let reports = vec![r.clone()];
                inbox.record(Entry::Tick {
                    tick: r.tick,
                    reports: reports.clone(),
                })?;
                let step = inbox.timed(alex, |a| end_of_tick(a, r.tick, &reports, None));
                inbox.record_answers()?;
                answer_now(bus, alex, &names, r.tick, step, print).await?;
            }
            Message::Ack(a)
                if bus.keys.robot_of(&inc.key) == names.get(a.robot.index()).map(String::as_str) =>
            {
                inbox.record(Entry::Acked(a.clone()))?;
                alex.on_ack(a);
                if let Some((version, tree)) = &a.snapshot {
                    inbox.record(Entry::Resynced(a.clone()))?;
                    let again = alex.resync(a.robot, *version, tree, a.patch);
                    publish(bus, &names, &again).await?;
                }
            }
            Message::End(_) if inc.key == bus.keys.sim_end() => {
                inbox.record(Entry::Ended)?;
                return summarize(bus, alex, inbox).await;
            }
            Message::Roster(r) if inc.key == bus.keys.sim_roster() && !r.lost.is_empty() => {
                // A lost robot's work goes to the others now.
                inbox.record(Entry::Roster(r.clone()))?;
                let failure = take_roster(alex, r);
                inbox.record(Entry::Tick {
                    tick: r.tick,
                    reports: vec![],
                })?;
                let step = inbox.timed(alex, |a| end_of_tick(a, r.tick, &[], failure));
                inbox.record_answers()?;
                answer_now(bus, alex, &names, r.tick, step, print).await?;
            }
            Message::Join(j)
                if bus.keys.robot_of(&inc.key) == names.get(j.robot.index()).map(String::as_str) =>
            {
                if inbox.new_join(j) {
                    inbox.record(Entry::Rejoined(j.clone()))?;
                    alex.on_join(j);
                }
            }
            Message::Roster(_) => {}
            _ => bus.reject(&inc, "not expected by Alex"),
        }
    }
}

/// Free-running: sends the patches of Alex's answer at once, or tells the
/// sim why the mission cannot go on.
async fn answer_now(
    bus: &Bus,
    alex: &mut Alex,
    names: &[String],
    tick: u64,
    step: Step,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    emit_decisions(alex, tick, print);
    match step {
        Step::Acks { patches, .. } => publish(bus, names, &patches).await,
        Step::Failed { reason, .. } => {
            let done = AlexDone {
                tick: Some(tick),
                failure: Some(reason),
                halts: vec![],
                protect: vec![],
            };
            bus.put(&bus.keys.alex("done"), &Message::AlexDone(done)).await
        }
        Step::Answered(_) => Ok(()),
    }
}

async fn publish(bus: &Bus, names: &[String], patches: &[PatchMsg]) -> anyhow::Result<()> {
    for p in patches {
        bus.put(
            &bus.keys.robot(&names[p.robot.index()], "patch"),
            &Message::Patch(p.clone()),
        )
        .await?;
    }
    Ok(())
}

/// "hbt/m/robot/a/report, ..." for the robots whose slot is still empty.
fn missing<T>(bus: &Bus, d: &hbt_protocol::Domain, slots: &[Option<T>], leaf: &str) -> String {
    let keys: Vec<String> = d
        .robots
        .iter()
        .zip(slots)
        .filter(|(_, s)| s.is_none())
        .map(|(r, _)| bus.keys.robot(&r.name, leaf))
        .collect();
    format!("a message on {}", keys.join(", "))
}

/// Patches going out within a tick (`None`: task initialization), and per
/// robot the acks so far that said it sent commands to the sim.
struct Outgoing {
    tick: Option<u64>,
    patches: Vec<PatchMsg>,
    halts: Vec<(RobotIdx, u32)>,
}

/// Publishes the patches and waits for every ack of a robot that is there;
/// returns, per robot, how many of its acks said it sent commands to the sim.
///
/// Within a tick, once every ack is in, the calls for help that the acks'
/// passes made are answered too (a further round, journaled as
/// `Entry::Round`; up to `MAX_ROUNDS_PER_TICK`), as the in-process driver
/// does: a chain of helpers starts in the tick.
///
/// A patch whose ack is late is sent again every [`RESEND_AFTER`] until
/// the timeout. A robot that goes (the sim's roster says so) is not waited
/// for: its patches stay in Alex's copy of its tree, which it fetches when it
/// comes back; one that fetched its tree meanwhile has them all.
async fn send_patches(
    bus: &Bus,
    inbox: &mut Inbox,
    alex: &mut Alex,
    out: Outgoing,
    d: &hbt_protocol::Domain,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<Vec<(RobotIdx, u32)>> {
    let Outgoing {
        tick,
        mut patches,
        mut halts,
    } = out;
    let names: Vec<String> = alex.robot_names();
    publish(bus, &names, &patches).await?;
    let mut waiting: Vec<(RobotIdx, PatchId)> = patches.iter().map(|p| (p.robot, p.patch.id)).collect();
    let mut deadline = Instant::now() + bus.timeout;
    let mut resend_at = Instant::now() + RESEND_AFTER;
    let mut rounds = 1;
    inbox.take_served();
    loop {
        let served = inbox.take_served();
        waiting.retain(|(r, _)| !inbox.absent[r.index()] && !served[r.index()]);
        if waiting.is_empty() {
            if let Some(t) = tick
                && rounds < hbt_coordinator::alex::MAX_ROUNDS_PER_TICK
                && alex.queue_len() > 0
            {
                rounds += 1;
                inbox.record(Entry::Round)?;
                patches = inbox.timed(alex, Alex::answer_calls);
                inbox.record_answers()?;
                emit_decisions(alex, t, print);
                publish(bus, &names, &patches).await?;
                waiting = patches.iter().map(|p| (p.robot, p.patch.id)).collect();
                deadline = Instant::now() + bus.timeout;
                resend_at = Instant::now() + RESEND_AFTER;
                continue;
            }
            return Ok(halts);
        }
        if Instant::now() >= resend_at {
            let again: Vec<PatchMsg> = patches
                .iter()
                .filter(|p| waiting.contains(&(p.robot, p.patch.id)))
                .cloned()
                .collect();
            println!("alex: {} acks are late: sending those patches again", again.len());
            publish(bus, &names, &again).await?;
            resend_at = Instant::now() + RESEND_AFTER;
        }
        let what = || {
            let keys: Vec<String> = waiting
                .iter()
                .map(|(r, _)| bus.keys.robot(&names[r.index()], "ack"))
                .collect();
            format!("acks on {}", keys.join(", "))
        };
        let inc = match inbox
            .next_until(bus, Some(alex), deadline.min(resend_at), &what)
            .await?
        {
            Some(inc) => inc,
            None if Instant::now() < deadline => continue,
            None => bail!("timed out waiting for {}", what()),
        };
        match &inc.msg {
            Message::Ack(a) if key_robot_is(bus, &inc.key, d, a.robot) => {
                if !waiting.contains(&(a.robot, a.patch)) {
                    bus.reject(&inc, "an ack for no patch awaited (a duplicate)");
                    continue;
                }
                waiting.retain(|w| *w != (a.robot, a.patch));
                inbox.record(Entry::Acked(a.clone()))?;
                alex.on_ack(a);
                if a.sent_commands {
                    count_halt(&mut halts, a.robot);
                }
            }
            Message::Roster(_) => {}
            Message::Join(j) if key_robot_is(bus, &inc.key, d, j.robot) && inbox.new_join(j) => {
                inbox.record(Entry::Rejoined(j.clone()))?;
                alex.on_join(j);
            }
            _ => bus.reject(&inc, "not expected by Alex while it waits for acks"),
        }
    }
}
