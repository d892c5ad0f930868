//! `hbt sim`: the world as its own process. Its tick is the mission's clock.

use super::bus::{Bus, recv};
use crate::mission::{Event, emit_sim};
use anyhow::bail;
use hbt_protocol::message::{ActionCommand, AlexDone, Message, MissionEnd};
use hbt_protocol::{RobotIdx, Scenario};
use hbt_sim::Sim;
use std::sync::Arc;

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
    max_ticks: Option<u32>,
    realtime: Option<std::time::Duration>,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<MissionEnd> {
    let _token = bus.alive(&bus.keys.alive("sim")).await?;
    let mut sim = Sim::new(scn.clone(), seed);
    let mut clock = None;
    let result = lockstep(bus, &scn, &mut sim, max_ticks, realtime, &mut clock, print).await;
    if let Some(t0) = clock {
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

async fn lockstep(
    bus: &mut Bus,
    scn: &Scenario,
    sim: &mut Sim,
    max_ticks: Option<u32>,
    realtime: Option<std::time::Duration>,
    clock: &mut Option<std::time::Instant>,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<(bool, String)> {
    let d = scn.domain.clone();
    let n = d.robots.len();
    let mut rx = bus
        .subscribe(&[bus.keys.all_robots("cmd"), bus.keys.alex("done")])
        .await?;
    let mut expected = vec![bus.keys.alive("alex")];
    expected.extend(d.robots.iter().map(|r| bus.keys.alive_robot(&r.name)));
    bus.wait_alive(&expected).await?;

    for (i, r) in d.robots.iter().enumerate() {
        let msg = Message::Join(sim.join_msg(RobotIdx(i as u16)));
        bus.put(&bus.keys.robot(&r.name, "tick"), &msg).await?;
    }
    let init = wait_alex(bus, &mut rx, None).await?;
    if let Some(f) = init.failure {
        return Ok((false, f));
    }
    sim.set_protections(&init.protect);
    let max_ticks = max_ticks.unwrap_or(scn.max_ticks) as u64;
    // The tick rate counts from the first tick: startup and joins are not ticks.
    *clock = Some(std::time::Instant::now());
    loop {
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
        for (i, r) in d.robots.iter().enumerate() {
            let msg = Message::Tick(sim.tick_msg(RobotIdx(i as u16)));
            bus.put(&bus.keys.robot(&r.name, "tick"), &msg).await?;
        }
        if let Some(period) = realtime {
            if let Some(f) = free_running_tick(bus, &d, &mut rx, sim, tick, period, print).await {
                return Ok((false, f));
            }
            for e in sim.end_tick() {
                emit_sim(e, tick, print);
            }
            continue;
        }
        // Every robot's commands, the halts the patches caused, and Alex's answer.
        let mut cmds: Vec<Option<Vec<ActionCommand>>> = vec![None; n];
        let mut halts: Vec<Vec<ActionCommand>> = vec![Vec::new(); n];
        let mut halt_batches = vec![0u32; n];
        let mut done: Option<AlexDone> = None;
        let deadline = tokio::time::Instant::now() + bus.timeout;
        loop {
            let halts_in = done.as_ref().is_some_and(|a| {
                a.halts
                    .iter()
                    .all(|(r, k)| halt_batches.get(r.index()) >= Some(k))
            });
            if cmds.iter().all(Option::is_some) && halts_in {
                break;
            }
            let inc = recv(&mut rx, deadline, || {
                let missing: Vec<String> = d
                    .robots
                    .iter()
                    .zip(&cmds)
                    .filter(|(_, c)| c.is_none())
                    .map(|(r, _)| bus.keys.robot(&r.name, "cmd"))
                    .chain(done.is_none().then(|| bus.keys.alex("done")))
                    .collect();
                format!("tick {tick}: nothing yet on {}", missing.join(", "))
            })
            .await?;
            match &inc.msg {
                Message::Commands(c) if c.tick == tick && key_robot_is(bus, &inc.key, &d, c.robot) => {
                    let r = c.robot.index();
                    if c.after_patch {
                        halts[r].extend(c.cmds.iter().cloned());
                        halt_batches[r] += 1;
                    } else if cmds[r].is_none() {
                        cmds[r] = Some(c.cmds.clone());
                    } else {
                        bus.reject(&inc, "a second command batch for this tick");
                    }
                }
                Message::AlexDone(a) if a.tick == Some(tick) && inc.key == bus.keys.alex("done") => {
                    done = Some(a.clone())
                }
                _ => bus.reject(&inc, &format!("not expected by the sim at tick {tick}")),
            }
        }
        for batch in cmds.into_iter().flatten().chain(halts) {
            for c in batch {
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
    }
}

/// One free-running tick: for `period`, apply every robot's commands as they
/// come (any tick's: a late robot acts late). Returns Alex's failure, if it
/// reports one.
async fn free_running_tick(
    bus: &Bus,
    d: &hbt_protocol::Domain,
    rx: &mut tokio::sync::mpsc::UnboundedReceiver<super::Incoming>,
    sim: &mut Sim,
    tick: u64,
    period: std::time::Duration,
    print: &mut dyn FnMut(&Event),
) -> Option<String> {
    let deadline = tokio::time::Instant::now() + period;
    while let Ok(Some(inc)) = tokio::time::timeout_at(deadline, rx.recv()).await {
        match &inc.msg {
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

async fn wait_alex(
    bus: &Bus,
    rx: &mut tokio::sync::mpsc::UnboundedReceiver<super::Incoming>,
    tick: Option<u64>,
) -> anyhow::Result<AlexDone> {
    let deadline = tokio::time::Instant::now() + bus.timeout;
    loop {
        let inc = recv(rx, deadline, || {
            format!("Alex's answer on {}", bus.keys.alex("done"))
        })
        .await?;
        match inc.msg {
            Message::AlexDone(a) if a.tick == tick => {
                if !a.halts.is_empty() {
                    bail!("Alex reported halts during initialization");
                }
                return Ok(a);
            }
            _ => bus.reject(&inc, "not expected by the sim before the first tick"),
        }
    }
}
