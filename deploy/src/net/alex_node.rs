//! `hbt coordinator`: Alex as its own process.

use super::bus::{Bus, Incoming, recv};
use super::sim_node::key_robot_is;
use crate::mission::{Event, emit_decisions, planner_for};
use hbt_coordinator::{Alex, SymbolicReasoner};
use hbt_protocol::message::{AlexDone, AlexSummary, Join, Message, PatchMsg, TickReport};
use hbt_protocol::{RobotIdx, Scenario};
use std::sync::Arc;
use tokio::sync::mpsc::UnboundedReceiver;

/// Runs Alex until the sim announces the end; then publishes a summary.
///
/// In lock-step, Alex answers a tick once every robot has reported it, and
/// tells the sim when every patch is acknowledged. Free-running (`realtime`),
/// it answers each report as it comes and waits for no ack; a patch refused
/// as stale comes back with the robot's tree, and Alex resyncs and resends.
pub async fn run_alex(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    realtime: bool,
    llm: Option<crate::mission::LlmOptions>,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let d = scn.domain.clone();
    let n = d.robots.len();
    let mut rx = bus
        .subscribe(&[
            bus.keys.all_robots("report"),
            bus.keys.all_robots("ack"),
            bus.keys.sim_end(),
        ])
        .await?;
    let _token = bus.alive(&bus.keys.alive("alex")).await?;
    let idle = bus.timeout * 3;

    // Every robot's join, then task initialization.
    let mut joins: Vec<Option<Join>> = vec![None; n];
    while joins.iter().any(Option::is_none) {
        let deadline = tokio::time::Instant::now() + idle;
        let inc = recv(&mut rx, deadline, || missing(bus, &d, &joins, "report")).await?;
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
            let halts = send_patches(bus, &mut rx, &mut alex, &patches).await?;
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
        return free_running(bus, &mut rx, &mut alex, idle, print).await;
    }

    loop {
        // Every robot's report of one tick, taken in robot order.
        let mut reports: Vec<Option<TickReport>> = vec![None; n];
        let mut tick = None;
        while reports.iter().any(Option::is_none) {
            let deadline = tokio::time::Instant::now() + idle;
            let inc = recv(&mut rx, deadline, || missing(bus, &d, &reports, "report")).await?;
            match &inc.msg {
                Message::Report(r)
                    if key_robot_is(bus, &inc.key, &d, r.robot) && tick.is_none_or(|t| t == r.tick) =>
                {
                    tick = Some(r.tick);
                    reports[r.robot.index()] = Some(r.clone());
                }
                Message::End(_) if inc.key == bus.keys.sim_end() => return summarize(bus, &alex).await,
                _ => bus.reject(&inc, "not expected by Alex while it collects reports"),
            }
        }
        let tick = tick.expect("reports carry their tick");
        for r in reports.iter().flatten() {
            alex.on_report(r);
        }
        let result = alex.end_tick();
        emit_decisions(&mut alex, tick, print);
        let done = match result {
            Ok(patches) => {
                let halts = send_patches(bus, &mut rx, &mut alex, &patches).await?;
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
    rx: &mut UnboundedReceiver<Incoming>,
    alex: &mut Alex,
    idle: std::time::Duration,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let names = alex.robot_names();
    loop {
        let deadline = tokio::time::Instant::now() + idle;
        let inc = recv(rx, deadline, || {
            format!("a report on {}", bus.keys.all_robots("report"))
        })
        .await?;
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

/// Publishes the patches and waits for every ack; returns, per robot, how
/// many of its acks said it sent halts to the sim.
async fn send_patches(
    bus: &Bus,
    rx: &mut UnboundedReceiver<Incoming>,
    alex: &mut Alex,
    patches: &[PatchMsg],
) -> anyhow::Result<Vec<(RobotIdx, u32)>> {
    let d: Vec<String> = alex.robot_names();
    for p in patches {
        bus.put(
            &bus.keys.robot(&d[p.robot.index()], "patch"),
            &Message::Patch(p.clone()),
        )
        .await?;
    }
    let mut waiting: Vec<_> = patches.iter().map(|p| (p.robot, p.patch.id)).collect();
    let mut halts: Vec<(RobotIdx, u32)> = Vec::new();
    let deadline = tokio::time::Instant::now() + bus.timeout;
    while !waiting.is_empty() {
        let inc = recv(rx, deadline, || {
            let keys: Vec<String> = waiting
                .iter()
                .map(|(r, _)| bus.keys.robot(&d[r.index()], "ack"))
                .collect();
            format!("acks on {}", keys.join(", "))
        })
        .await?;
        match &inc.msg {
            Message::Ack(a)
                if waiting.contains(&(a.robot, a.patch))
                    && bus.keys.robot_of(&inc.key) == Some(d[a.robot.index()].as_str()) =>
            {
                waiting.retain(|w| *w != (a.robot, a.patch));
                alex.on_ack(a);
                if a.halted {
                    match halts.iter_mut().find(|(r, _)| *r == a.robot) {
                        Some((_, k)) => *k += 1,
                        None => halts.push((a.robot, 1)),
                    }
                }
            }
            _ => bus.reject(&inc, "not expected by Alex while it waits for acks"),
        }
    }
    Ok(halts)
}
