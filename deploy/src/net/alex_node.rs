//! `hbt coordinator`: Alex as its own process.

use super::bus::{Bus, Incoming, Presence};
use super::sim_node::key_robot_is;
use crate::mission::{Event, emit_decisions, planner_for};
use anyhow::{Context, anyhow, bail};
use hbt_coordinator::{Alex, SymbolicReasoner};
use hbt_protocol::message::{AlexDone, AlexSummary, Join, Message, PatchMsg, TickReport, TreeState};
use hbt_protocol::{PatchId, RobotIdx, Scenario, Tree};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc::UnboundedReceiver;
use tokio::time::Instant;

/// A patch whose ack has not come within this is sent again (the robot
/// acknowledges a copy of a patch it applied without applying it twice).
pub const RESEND_AFTER: Duration = Duration::from_millis(500);

/// Alex's inputs: messages, tree queries, and the sim's liveliness; which
/// robots the sim said are absent this tick.
struct Inbox {
    rx: UnboundedReceiver<Incoming>,
    queries: UnboundedReceiver<zenoh::query::Query>,
    _queryable: zenoh::query::Queryable<()>,
    presence: UnboundedReceiver<Presence>,
    sim_seen: bool,
    sim_gone_since: Option<Instant>,
    absent: Vec<bool>,
    /// Tree queries answered, per robot (since the last `take_served`).
    served: Vec<bool>,
    names: Vec<String>,
}

impl Inbox {
    async fn open(bus: &mut Bus, d: &hbt_protocol::Domain) -> anyhow::Result<Inbox> {
        let n = d.robots.len();
        let rx = bus
            .subscribe(&[
                bus.keys.all_robots("report"),
                bus.keys.all_robots("ack"),
                bus.keys.sim_end(),
                bus.keys.sim_roster(),
            ])
            .await?;
        let (tx, queries) = tokio::sync::mpsc::unbounded_channel();
        let key = bus.keys.all_robots("tree");
        let queryable = bus
            .session
            .declare_queryable(key.as_str())
            .callback(move |q| {
                let _ = tx.send(q);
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
            sim_seen: false,
            sim_gone_since: None,
            absent: vec![false; n],
            served: vec![false; n],
            names: d.robots.iter().map(|r| r.name.clone()).collect(),
        })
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
            let until = match self.sim_gone_since {
                Some(t) => deadline.min(t + bus.grace),
                None => deadline,
            };
            tokio::select! {
                inc = self.rx.recv() => {
                    let inc = inc.ok_or_else(|| anyhow!("the Zenoh session closed while waiting for {}", what()))?;
                    if let Message::Roster(r) = &inc.msg
                        && inc.key == bus.keys.sim_roster()
                    {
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
                    if p.key == bus.keys.alive("sim") {
                        if p.up {
                            self.sim_seen = true;
                            if self.sim_gone_since.take().is_some() {
                                println!("alex: the sim is back");
                            }
                        } else if self.sim_seen && self.sim_gone_since.is_none() {
                            println!("alex: the sim's liveliness token is gone; waiting up to {:?} for it", bus.grace);
                            self.sim_gone_since = Some(Instant::now());
                        }
                    }
                }
                _ = tokio::time::sleep_until(until) => {
                    if self.sim_gone_since.is_some() {
                        bail!(
                            "the sim has been gone for {:?} (its liveliness token went: the sim died or the link to it broke) while Alex waited for {}",
                            bus.grace,
                            what()
                        );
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
            (Some(a), Some(r)) => a.tree_state(r),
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

    fn take_served(&mut self) -> Vec<bool> {
        let n = self.served.len();
        std::mem::replace(&mut self.served, vec![false; n])
    }
}

/// Runs Alex until the sim announces the end; then publishes a summary.
///
/// In lock-step, Alex answers a tick once every robot the sim's roster
/// counts present has reported it, and tells the sim when every patch is
/// acknowledged (sending again those whose ack is late). Free-running
/// (`realtime`), it answers each report as it comes and waits for no ack; a
/// patch refused as stale comes back with the robot's tree, and Alex resyncs
/// and resends.
pub async fn run_alex(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    realtime: bool,
    llm: Option<crate::mission::LlmOptions>,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let d = scn.domain.clone();
    let n = d.robots.len();
    let mut inbox = Inbox::open(bus, &d).await?;
    let _token = bus.alive(&bus.keys.alive("alex")).await?;
    let idle = bus.timeout * 3;

    // Every robot's join, then task initialization.
    let mut joins: Vec<Option<Join>> = vec![None; n];
    while joins.iter().any(Option::is_none) {
        let deadline = Instant::now() + idle;
        let inc = inbox
            .next(bus, None, deadline, &|| missing(bus, &d, &joins, "report"))
            .await?;
        match &inc.msg {
            Message::Join(j) if key_robot_is(bus, &inc.key, &d, j.robot) => {
                joins[j.robot.index()] = Some(j.clone())
            }
            Message::End(_) if inc.key == bus.keys.sim_end() => return Ok(()),
            _ => bus.reject(&inc, "not expected by Alex before initialization"),
        }
    }
    let joins: Vec<Join> = joins.into_iter().flatten().collect();
    let planner = Arc::new(planner_for(&d, &joins[0].statics)?);
    let reasoner: Box<dyn hbt_coordinator::Reasoner> = match &llm {
        Some(o) => Box::new(o.reasoner(planner.clone())?),
        None => Box::new(SymbolicReasoner::new(planner.clone())),
    };
    let mut alex = Alex::new(planner, reasoner, scn.goal.clone());
    for j in &joins {
        alex.on_join(j);
    }
    let init = alex.initialize();
    emit_decisions(&mut alex, 0, print);
    let done = match init {
        Ok(patches) => {
            let halts = send_patches(bus, &mut inbox, &mut alex, &patches, &d).await?;
            AlexDone {
                tick: None,
                failure: None,
                halts,
                protect: alex.protections().to_vec(),
            }
        }
        Err(f) => AlexDone {
            tick: None,
            failure: Some(f.reason),
            halts: vec![],
            protect: vec![],
        },
    };
    bus.put(&bus.keys.alex("done"), &Message::AlexDone(done)).await?;
    if realtime {
        return free_running(bus, &mut inbox, &mut alex, idle, print).await;
    }

    let mut last_tick: Option<u64> = None;
    loop {
        // The roster of the next tick and the report of every robot it
        // counts present, taken in robot order.
        let mut reports: Vec<Option<TickReport>> = vec![None; n];
        let mut tick: Option<u64> = None;
        let mut roster_in = false;
        let mut failure = None;
        loop {
            let complete = roster_in && (0..n).all(|r| inbox.absent[r] || reports[r].is_some());
            if complete {
                break;
            }
            let deadline = Instant::now() + idle;
            let what = || {
                let mut w = missing(bus, &d, &reports, "report");
                if !roster_in {
                    w.push_str(&format!(" and the roster on {}", bus.keys.sim_roster()));
                }
                w
            };
            let inc = inbox.next(bus, Some(&mut alex), deadline, &what).await?;
            let fresh = |t: u64| last_tick.is_none_or(|l| t > l) && tick.is_none_or(|x| x == t);
            match &inc.msg {
                Message::Roster(r) if inc.key == bus.keys.sim_roster() && fresh(r.tick) => {
                    tick = Some(r.tick);
                    roster_in = true;
                    for lost in &r.lost {
                        if let Err(f) = alex.on_robot_lost(*lost) {
                            failure.get_or_insert(f.reason);
                        }
                    }
                    emit_decisions(&mut alex, r.tick, print);
                }
                Message::Report(r) if key_robot_is(bus, &inc.key, &d, r.robot) && fresh(r.tick) => {
                    if reports[r.robot.index()].is_some() {
                        bus.reject(&inc, "a second report for this tick (a duplicate)");
                    } else {
                        tick = Some(r.tick);
                        reports[r.robot.index()] = Some(r.clone());
                    }
                }
                Message::Report(_) => bus.reject(&inc, "a report for a tick already answered (stale)"),
                Message::Join(j) if key_robot_is(bus, &inc.key, &d, j.robot) => {
                    println!(
                        "alex: {} joined again (epoch {})",
                        d.robots[j.robot.index()].name,
                        j.epoch
                    );
                    alex.on_join(j);
                }
                Message::End(_) if inc.key == bus.keys.sim_end() => return summarize(bus, &alex).await,
                _ => bus.reject(&inc, "not expected by Alex while it collects reports"),
            }
        }
        let tick = tick.expect("a complete tick has its roster");
        last_tick = Some(tick);
        for r in reports.iter().flatten() {
            alex.on_report(r);
        }
        let result = match failure {
            Some(reason) => Err(hbt_coordinator::MissionFailure { reason }),
            None => alex.end_tick(),
        };
        emit_decisions(&mut alex, tick, print);
        let done = match result {
            Ok(patches) => {
                let halts = send_patches(bus, &mut inbox, &mut alex, &patches, &d).await?;
                AlexDone {
                    tick: Some(tick),
                    failure: None,
                    halts,
                    protect: alex.protections().to_vec(),
                }
            }
            Err(f) => AlexDone {
                tick: Some(tick),
                failure: Some(f.reason),
                halts: vec![],
                protect: vec![],
            },
        };
        bus.put(&bus.keys.alex("done"), &Message::AlexDone(done)).await?;
    }
}

async fn summarize(bus: &Bus, alex: &Alex) -> anyhow::Result<()> {
    let s = alex.stats();
    let summary = AlexSummary {
        reasoner: alex.reasoner_name().to_string(),
        reasoner_calls: s.reasoner_calls,
        delegations: s.delegations,
        local_extensions: s.local_extensions,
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
        match &inc.msg {
            Message::Report(r)
                if bus.keys.robot_of(&inc.key) == names.get(r.robot.index()).map(String::as_str) =>
            {
                alex.on_report(r);
                let result = alex.end_tick();
                emit_decisions(alex, r.tick, print);
                match result {
                    Ok(patches) => publish(bus, &names, &patches).await?,
                    Err(f) => {
                        let done = AlexDone {
                            tick: Some(r.tick),
                            failure: Some(f.reason),
                            halts: vec![],
                            protect: vec![],
                        };
                        bus.put(&bus.keys.alex("done"), &Message::AlexDone(done)).await?;
                    }
                }
            }
            Message::Ack(a)
                if bus.keys.robot_of(&inc.key) == names.get(a.robot.index()).map(String::as_str) =>
            {
                alex.on_ack(a);
                if let Some((version, tree)) = &a.snapshot {
                    let again = alex.resync(a.robot, *version, tree, a.patch);
                    publish(bus, &names, &again).await?;
                }
            }
            Message::End(_) if inc.key == bus.keys.sim_end() => return summarize(bus, alex).await,
            Message::Roster(_) | Message::Join(_) => {}
            _ => bus.reject(&inc, "not expected by Alex"),
        }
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

/// Publishes the patches and waits for every ack of a robot that is there;
/// returns, per robot, how many of its acks said it sent halts to the sim.
///
/// A patch whose ack is late is sent again every [`RESEND_AFTER`] until
/// the timeout. A robot that goes (the sim's roster says so) is not waited
/// for: its patches stay in Alex's copy of its tree, which it fetches when it
/// comes back; one that fetched its tree meanwhile has them all.
async fn send_patches(
    bus: &Bus,
    inbox: &mut Inbox,
    alex: &mut Alex,
    patches: &[PatchMsg],
    d: &hbt_protocol::Domain,
) -> anyhow::Result<Vec<(RobotIdx, u32)>> {
    let names: Vec<String> = alex.robot_names();
    publish(bus, &names, patches).await?;
    let mut waiting: Vec<(RobotIdx, PatchId)> = patches.iter().map(|p| (p.robot, p.patch.id)).collect();
    let mut halts: Vec<(RobotIdx, u32)> = Vec::new();
    let deadline = Instant::now() + bus.timeout;
    let mut resend_at = Instant::now() + RESEND_AFTER;
    inbox.take_served();
    loop {
        let served = inbox.take_served();
        waiting.retain(|(r, _)| !inbox.absent[r.index()] && !served[r.index()]);
        if waiting.is_empty() {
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
                alex.on_ack(a);
                if a.halted {
                    match halts.iter_mut().find(|(r, _)| *r == a.robot) {
                        Some((_, k)) => *k += 1,
                        None => halts.push((a.robot, 1)),
                    }
                }
            }
            Message::Roster(_) => {}
            Message::Join(j) if key_robot_is(bus, &inc.key, d, j.robot) => alex.on_join(j),
            _ => bus.reject(&inc, "not expected by Alex while it waits for acks"),
        }
    }
}
