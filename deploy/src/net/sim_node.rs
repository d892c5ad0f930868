//! `hbt sim`: the world as its own process. Its tick is the mission's clock.

use super::bus::{Bus, Presence};
use crate::mission::{Event, emit_sim};
use anyhow::bail;
use hbt_protocol::message::{ActionCommand, AlexDone, Message, MissionEnd, Roster};
use hbt_protocol::{RobotIdx, Scenario};
use hbt_sim::Sim;
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;

/// Runs the world until the mission ends, and announces the end on `sim/end`.
/// A process that stays silent past the timeout ends the mission with an error
/// naming it; the end is announced then too, so every process stops.
///
/// With `realtime`, the clock does not wait for anyone: every tick lasts that
/// long, commands are applied as they arrive, Alex's answers are not awaited.
pub async fn run_sim(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    seed: u64,
    clock: SimClock,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<MissionEnd> {
    let _token = bus.alive(&bus.keys.alive("sim")).await?;
    let mut sim = Sim::new(scn.clone(), seed);
    let mut started = None;
    let result = lockstep(bus, &scn, &mut sim, &clock, &mut started, print).await;
    if let Some(t0) = started {
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "sim: {} ticks in {:.1} ms ({:.0} ticks/s)",
            sim.tick(),
            secs * 1e3,
            sim.tick() as f64 / secs
        );
    }
    let (success, reason) = match &result {
        Ok(outcome) => outcome.clone(),
        Err(e) => (false, format!("the sim stopped the mission: {e:#}")),
    };
    println!(
        "sim: the mission {}: {reason}",
        if success { "succeeded" } else { "failed" }
    );
    let end = MissionEnd {
        success,
        reason,
        ticks: sim.tick(),
        actions: sim.actions_completed(),
        actions_failed: sim.actions_failed(),
        completed: sim.completed().to_vec(),
    };
    bus.put(&bus.keys.sim_end(), &Message::End(end.clone())).await?;
    result.map(|_| end)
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
    /// Whether the clock waits for those that went (else it runs on).
    lockstep: bool,
}

/// What one presence change meant.
enum Change {
    RobotWent(RobotIdx),
    RobotBack(RobotIdx),
    AlexWent,
    AlexBack,
    Other,
}

impl Roll {
    fn new(d: &hbt_protocol::Domain, lockstep: bool) -> Roll {
        let n = d.robots.len();
        Roll {
            names: d.robots.iter().map(|r| r.name.clone()).collect(),
            absent: vec![false; n],
            gone_since: vec![None; n],
            lost: vec![false; n],
            back: vec![false; n],
            alex_gone_since: None,
            lockstep,
        }
    }

    fn apply(&mut self, keys: &hbt_protocol::keys::Keys, p: &Presence) -> Change {
        if p.key == keys.alive("alex") {
            return match (p.up, self.alex_gone_since) {
                (false, None) => {
                    self.alex_gone_since = Some(Instant::now());
                    Change::AlexWent
                }
                (true, Some(_)) => {
                    self.alex_gone_since = None;
                    Change::AlexBack
                }
                _ => Change::Other,
            };
        }
        let Some(r) = self.names.iter().position(|n| keys.alive_robot(n) == p.key) else {
            return Change::Other;
        };
        match (p.up, self.absent[r]) {
            (false, false) => {
                self.absent[r] = true;
                self.back[r] = false;
                self.gone_since[r] = Some(Instant::now());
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
        (0..self.absent.len())
            .filter(|r| self.absent[*r])
            .map(|r| RobotIdx(r as u16))
            .collect()
    }
}

/// Applies a presence change: a robot that went has its action stopped and
/// Alex is told within the tick. Logs every change.
async fn on_presence(
    bus: &Bus,
    roll: &mut Roll,
    sim: &mut Sim,
    p: &Presence,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<Change> {
    let tick = sim.tick();
    let change = roll.apply(&bus.keys, p);
    match &change {
        Change::RobotWent(r) => {
            println!(
                "sim: tick {tick}: {}'s liveliness token is gone (process or link); {} up to {:?} for it before it is lost",
                roll.names[r.index()],
                if roll.lockstep {
                    "the clock waits"
                } else {
                    "the clock runs on; waiting"
                },
                bus.grace
            );
            for e in sim.abandon(*r) {
                emit_sim(e, tick, print);
            }
            let roster = Roster {
                tick,
                absent: roll.absent_list(),
                lost: vec![],
            };
            bus.put(&bus.keys.sim_roster(), &Message::Roster(roster)).await?;
        }
        Change::RobotBack(r) => println!(
            "sim: tick {tick}: {}'s liveliness token is back; it joins again at the next tick",
            roll.names[r.index()]
        ),
        Change::AlexWent if roll.lockstep => println!(
            "sim: tick {tick}: Alex's liveliness token is gone; the clock waits up to {:?} for Alex to come back",
            bus.grace
        ),
        Change::AlexWent => println!("sim: tick {tick}: Alex's liveliness token is gone; the clock runs on"),
        Change::AlexBack => {
            // A restarted Alex may have missed this tick's roster.
            println!("sim: tick {tick}: Alex is back: sending it this tick's roster again");
            let roster = Roster {
                tick,
                absent: roll.absent_list(),
                lost: (0..roll.lost.len())
                    .filter(|r| roll.lost[*r])
                    .map(|r| RobotIdx(r as u16))
                    .collect(),
            };
            bus.put(&bus.keys.sim_roster(), &Message::Roster(roster)).await?;
        }
        Change::Other => {}
    }
    Ok(change)
}

/// How the sim's clock runs.
#[derive(Clone, Debug, Default)]
pub struct SimClock {
    /// Overrides the scenario's tick bound.
    pub max_ticks: Option<u32>,
    /// Free-running: every tick lasts this long and waits for nobody.
    pub realtime: Option<Duration>,
    /// Lock-step: every tick lasts at least this long.
    pub pace: Duration,
}

async fn lockstep(
    bus: &mut Bus,
    scn: &Scenario,
    sim: &mut Sim,
    clock: &SimClock,
    started: &mut Option<std::time::Instant>,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<(bool, String)> {
    let (max_ticks, realtime, pace) = (clock.max_ticks, clock.realtime, clock.pace);
    let d = scn.domain.clone();
    let n = d.robots.len();
    let mut rx = bus
        .subscribe(&[bus.keys.all_robots("cmd"), bus.keys.alex("done")])
        .await?;
    let mut expected = vec![bus.keys.alive("alex")];
    expected.extend(d.robots.iter().map(|r| bus.keys.alive_robot(&r.name)));
    bus.wait_alive(&expected).await?;
    let mut presence = bus.watch_alive().await?;
    let mut roll = Roll::new(&d, realtime.is_none());

    for (i, r) in d.robots.iter().enumerate() {
        let msg = Message::Join(sim.join_msg(RobotIdx(i as u16)));
        bus.put(&bus.keys.robot(&r.name, "tick"), &msg).await?;
    }
    let init = wait_init(bus, &mut rx, &mut roll, sim, &mut presence, print).await?;
    if let Some(f) = init.failure {
        return Ok((false, f));
    }
    // Cross-robot protection needs Alex's view of each tick: free-running,
    // the robots keep only what was delegated to them.
    if realtime.is_none() {
        sim.set_protections(&init.protect);
    }
    let max_ticks = max_ticks.unwrap_or(scn.max_ticks) as u64;
    // The tick rate counts from the first tick: startup and joins are not ticks.
    *started = Some(std::time::Instant::now());
    loop {
        let tick_start = Instant::now();
        let tick = sim.tick();
        for e in sim.begin_tick() {
            emit_sim(e, tick, print);
        }
        if sim.goal_holds() {
            return Ok((true, format!("every goal condition holds after {tick} ticks")));
        }
        if tick >= max_ticks {
            return Ok((
                false,
                format!("the tick bound ({max_ticks}) was reached before the goal held"),
            ));
        }
        let lost = at_tick_boundary(bus, &mut roll, sim, &mut presence, realtime.is_none(), print).await?;
        let roster = Roster {
            tick,
            absent: roll.absent_list(),
            lost,
        };
        bus.put(&bus.keys.sim_roster(), &Message::Roster(roster)).await?;
        for (i, r) in d.robots.iter().enumerate() {
            if !roll.absent[i] {
                let msg = Message::Tick(sim.tick_msg(RobotIdx(i as u16)));
                bus.put(&bus.keys.robot(&r.name, "tick"), &msg).await?;
            }
        }
        if let Some(period) = realtime {
            if let Some(f) = free_running_tick(bus, &d, &mut rx, sim, &roll.absent, period, print).await {
                return Ok((false, f));
            }
            for e in sim.end_tick() {
                emit_sim(e, tick, print);
            }
            continue;
        }
        // Every present robot's commands, the halts the patches caused, and Alex's answer.
        let mut cmds: Vec<Option<Vec<ActionCommand>>> = vec![None; n];
        let mut halts: Vec<Vec<ActionCommand>> = vec![Vec::new(); n];
        let mut halt_batches = vec![0u32; n];
        let mut done: Option<AlexDone> = None;
        let mut deadline = Instant::now() + bus.timeout;
        let mut next_note = Instant::now() + STALL_NOTE;
        loop {
            let halts_in = done.as_ref().is_some_and(|a| {
                a.halts.iter().all(|(r, k)| {
                    roll.absent.get(r.index()) != Some(&false) || halt_batches.get(r.index()) >= Some(k)
                })
            });
            let cmds_in = (0..n).all(|r| roll.absent[r] || cmds[r].is_some());
            if cmds_in && halts_in {
                break;
            }
            let awaited = || {
                let missing: Vec<String> = d
                    .robots
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| !roll.absent[*i] && cmds[*i].is_none())
                    .map(|(_, r)| bus.keys.robot(&r.name, "cmd"))
                    .chain(done.is_none().then(|| bus.keys.alex("done")))
                    .collect();
                missing.join(", ")
            };
            tokio::select! {
                inc = rx.recv() => {
                    let Some(inc) = inc else {
                        bail!("the Zenoh session closed at tick {tick}");
                    };
                    match &inc.msg {
                        Message::Commands(c) if c.tick == tick && key_robot_is(bus, &inc.key, &d, c.robot) => {
                            let r = c.robot.index();
                            if roll.absent[r] {
                                bus.reject(&inc, "commands from a robot that is gone (its action was stopped)");
                            } else if c.after_patch {
                                halts[r].extend(c.cmds.iter().cloned());
                                halt_batches[r] += 1;
                            } else if cmds[r].is_none() {
                                cmds[r] = Some(c.cmds.clone());
                            } else {
                                bus.reject(&inc, "a second command batch for this tick");
                            }
                        }
                        Message::AlexDone(a) if a.tick == Some(tick) && inc.key == bus.keys.alex("done") => {
                            if done.is_none() {
                                done = Some(a.clone());
                            } else {
                                bus.reject(&inc, "a second answer from Alex for this tick");
                            }
                        }
                        _ => bus.reject(&inc, &format!("not expected by the sim at tick {tick}")),
                    }
                }
                p = presence.recv() => {
                    let Some(p) = p else {
                        bail!("the liveliness subscriber closed at tick {tick}");
                    };
                    match on_presence(bus, &mut roll, sim, &p, print).await? {
                        Change::RobotWent(r) => cmds[r.index()] = None,
                        Change::AlexWent => deadline = Instant::now() + bus.grace,
                        Change::AlexBack => deadline = Instant::now() + bus.timeout,
                        _ => {}
                    }
                }
                // One timer for both: the note each second, and the deadline.
                _ = tokio::time::sleep_until(next_note.min(deadline)) => {
                    if Instant::now() >= deadline {
                        if roll.alex_gone_since.is_some() {
                            bail!("tick {tick}: Alex has been gone for {:?} (no liveliness token); waited for {}", bus.grace, awaited());
                        }
                        bail!("timed out waiting for tick {tick}: nothing yet on {}", awaited());
                    }
                    println!(
                        "sim: tick {tick}: the clock has waited {:.1} s for {} (it stops until they come)",
                        tick_start.elapsed().as_secs_f64(),
                        awaited()
                    );
                    next_note += STALL_NOTE;
                }
            }
        }
        for (r, batch) in cmds.into_iter().enumerate() {
            if roll.absent[r] {
                continue;
            }
            for c in batch.into_iter().flatten().chain(std::mem::take(&mut halts[r])) {
                for e in sim.on_command(c) {
                    emit_sim(e, tick, print);
                }
            }
        }
        if let Some(a) = &done {
            sim.set_protections(&a.protect);
        }
        if let Some(f) = done.and_then(|a| a.failure) {
            return Ok((false, f));
        }
        for e in sim.end_tick() {
            emit_sim(e, tick, print);
        }
        // Only a pace that has not passed yet sleeps: the timer would cost
        // up to a millisecond of its resolution even for a past instant.
        if tick_start.elapsed() < pace {
            tokio::time::sleep_until(tick_start + pace).await;
        }
    }
}

/// How often a stalled clock says what it waits for.
const STALL_NOTE: Duration = Duration::from_secs(1);

/// Between two ticks: takes the presence changes, waits (in lock-step, up
/// to the grace period, the clock stopped; free-running, not at all) for
/// robots that went to come back, joins again those that came back, and
/// returns those newly lost.
async fn at_tick_boundary(
    bus: &Bus,
    roll: &mut Roll,
    sim: &mut Sim,
    presence: &mut tokio::sync::mpsc::Receiver<Presence>,
    wait: bool,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<Vec<RobotIdx>> {
    while let Ok(p) = presence.try_recv() {
        on_presence(bus, roll, sim, &p, print).await?;
    }
    let tick = sim.tick();
    let mut said = false;
    loop {
        if !wait {
            break;
        }
        let awaited = roll.awaited(bus.grace);
        let Some(until) = awaited.iter().map(|(_, t)| *t).min() else {
            break;
        };
        if Instant::now() >= until {
            break;
        }
        if !said {
            let names: Vec<&str> = awaited.iter().map(|(r, _)| roll.names[*r].as_str()).collect();
            println!(
                "sim: tick {tick}: the clock waits for {} to come back",
                names.join(", ")
            );
            said = true;
        }
        tokio::select! {
            p = presence.recv() => {
                let Some(p) = p else { bail!("the liveliness subscriber closed at tick {tick}") };
                on_presence(bus, roll, sim, &p, print).await?;
            }
            _ = tokio::time::sleep_until(until) => {}
        }
    }
    let mut lost = Vec::new();
    let now = Instant::now();
    for (r, _) in roll
        .awaited(bus.grace)
        .into_iter()
        .filter(|(_, until)| *until <= now)
    {
        roll.lost[r] = true;
        lost.push(RobotIdx(r as u16));
        println!(
            "sim: tick {tick}: {} has been gone for {:?}: lost (Alex hands its work on)",
            roll.names[r], bus.grace
        );
    }
    for r in 0..roll.back.len() {
        if roll.back[r] {
            roll.back[r] = false;
            roll.absent[r] = false;
            roll.lost[r] = false;
            roll.gone_since[r] = None;
            let join = sim.rejoin_msg(RobotIdx(r as u16));
            println!(
                "sim: tick {tick}: {} is back: joined again (epoch {})",
                roll.names[r], join.epoch
            );
            bus.put(&bus.keys.robot(&roll.names[r], "tick"), &Message::Join(join))
                .await?;
        }
    }
    Ok(lost)
}

/// One free-running tick: for `period`, apply every robot's commands as they
/// come (any tick's: a late robot acts late). Returns Alex's failure, if it
/// reports one.
async fn free_running_tick(
    bus: &Bus,
    d: &hbt_protocol::Domain,
    rx: &mut tokio::sync::mpsc::Receiver<super::Incoming>,
    sim: &mut Sim,
    absent: &[bool],
    period: std::time::Duration,
    print: &mut dyn FnMut(&Event),
) -> Option<String> {
    let tick = sim.tick();
    let deadline = tokio::time::Instant::now() + period;
    while let Ok(Some(inc)) = tokio::time::timeout_at(deadline, rx.recv()).await {
        match &inc.msg {
            Message::Commands(c) if key_robot_is(bus, &inc.key, d, c.robot) && absent[c.robot.index()] => bus
                .reject(
                    &inc,
                    "commands from a robot that is gone (its action was stopped)",
                ),
            Message::Commands(c) if key_robot_is(bus, &inc.key, d, c.robot) => {
                for cmd in c.cmds.iter().cloned() {
                    for e in sim.on_command(cmd) {
                        emit_sim(e, tick, print);
                    }
                }
            }
            Message::AlexDone(a) if inc.key == bus.keys.alex("done") => {
                if let Some(f) = &a.failure {
                    return Some(f.clone());
                }
            }
            _ => bus.reject(&inc, "not expected by the sim"),
        }
    }
    None
}

/// Whether `key` is `robot/<name>/...` of the robot the message claims.
pub(super) fn key_robot_is(bus: &Bus, key: &str, d: &hbt_protocol::Domain, robot: RobotIdx) -> bool {
    d.robots
        .get(robot.index())
        .is_some_and(|r| bus.keys.robot_of(key) == Some(r.name.as_str()))
}

/// Alex's answer to task initialization. A robot that goes meanwhile is
/// absent from the start (Alex initializes without it; the first tick
/// waits for it as for any robot that went).
async fn wait_init(
    bus: &Bus,
    rx: &mut tokio::sync::mpsc::Receiver<super::Incoming>,
    roll: &mut Roll,
    sim: &mut Sim,
    presence: &mut tokio::sync::mpsc::Receiver<Presence>,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<AlexDone> {
    let mut deadline = Instant::now() + bus.timeout;
    loop {
        tokio::select! {
            inc = rx.recv() => {
                let Some(inc) = inc else { bail!("the Zenoh session closed before the first tick") };
                match inc.msg {
                    Message::AlexDone(a) if a.tick.is_none() && inc.key == bus.keys.alex("done") => {
                        if !a.halts.is_empty() {
                            bail!("Alex reported halts during initialization");
                        }
                        return Ok(a);
                    }
                    _ => bus.reject(&inc, "not expected by the sim before the first tick"),
                }
            }
            p = presence.recv() => {
                let Some(p) = p else { bail!("the liveliness subscriber closed before the first tick") };
                match on_presence(bus, roll, sim, &p, print).await? {
                    Change::AlexWent => deadline = Instant::now() + bus.grace,
                    Change::AlexBack => deadline = Instant::now() + bus.timeout,
                    _ => {}
                }
            }
            _ = tokio::time::sleep_until(deadline) => {
                bail!("timed out waiting for Alex's answer on {}", bus.keys.alex("done"));
            }
        }
    }
}
