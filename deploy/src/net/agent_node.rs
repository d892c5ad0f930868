//! `hbt agent --robot <name>`: one robot as its own process.

use super::bus::{Bus, recv};
use super::sim_node::key_robot_is;
use crate::mission::{Event, emit_report, planner_for};
use anyhow::anyhow;
use hbt_agent::{Agent, LoggingAdapter, RobotAdapter, SimAdapter, SimCommands};
use hbt_protocol::Scenario;
use hbt_protocol::message::{Commands, FinalTree, Message};
use std::sync::Arc;

/// Which robot adapter an agent process runs its actions through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum AdapterKind {
    /// Commands to the sim.
    #[default]
    Sim,
    /// The same, with a log line per adapter call (the worked example).
    Logging,
}

/// Runs the robot until the sim announces the end of the mission; then
/// publishes its final tree.
pub async fn run_agent(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    robot_name: &str,
    adapter: AdapterKind,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    match adapter {
        AdapterKind::Sim => run_agent_with(bus, scn, robot_name, SimAdapter::new, print).await,
        AdapterKind::Logging => {
            let d = scn.domain.clone();
            let make = |r| LoggingAdapter::new(SimAdapter::new(r), robot_name, d.clone());
            run_agent_with(bus, scn, robot_name, make, print).await
        }
    }
}

async fn run_agent_with<A: RobotAdapter + SimCommands>(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    robot_name: &str,
    make_adapter: impl Fn(hbt_protocol::RobotIdx) -> A,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let d = scn.domain.clone();
    let robot = d.robot(robot_name).ok_or_else(|| {
        let names: Vec<&str> = d.robots.iter().map(|r| r.name.as_str()).collect();
        anyhow!(
            "no robot `{robot_name}` in {} (robots: {})",
            scn.source.display(),
            names.join(", ")
        )
    })?;
    let keys = bus.keys.clone();
    let k = |leaf: &str| keys.robot(robot_name, leaf);
    let (tick_key, patch_key, cmd_key, report_key, ack_key) =
        (k("tick"), k("patch"), k("cmd"), k("report"), k("ack"));
    let mut rx = bus
        .subscribe(&[tick_key.clone(), patch_key.clone(), bus.keys.sim_end()])
        .await?;
    let _token = bus.alive(&bus.keys.alive_robot(robot_name)).await?;
    let mut agent: Option<Agent<A>> = None;
    let mut tick = 0u64;
    // The sim waits up to the timeout for each process, so a silent stretch
    // of three timeouts means the sim itself is gone.
    let idle = bus.timeout * 3;
    loop {
        let deadline = tokio::time::Instant::now() + idle;
        let inc = recv(&mut rx, deadline, || {
            format!("the sim on {tick_key} (is `hbt sim` running?)")
        })
        .await?;
        match (&inc.msg, agent.as_mut()) {
            (Message::Join(j), None) if j.robot == robot && inc.key == tick_key => {
                let planner = Arc::new(planner_for(&d, &j.statics)?);
                let a = agent.insert(Agent::new(robot, planner, make_adapter(robot)));
                let join = a.join(j);
                bus.put(&report_key, &Message::Join(join)).await?;
            }
            (Message::Tick(t), Some(a)) if t.observation.robot == robot && inc.key == tick_key => {
                tick = t.tick;
                let rep = a.on_tick(t);
                emit_report(&rep, print);
                let cmds = a.adapter_mut().take_commands();
                let batch = Commands {
                    robot,
                    tick,
                    after_patch: false,
                    cmds,
                };
                bus.put(&cmd_key, &Message::Commands(batch)).await?;
                bus.put(&report_key, &Message::Report(rep)).await?;
            }
            (Message::Patch(p), Some(a)) if key_robot_is(bus, &inc.key, &d, p.robot) && p.robot == robot => {
                let ack = a.on_patch(p);
                if let Err(e) = &ack.result {
                    print(&Event::PatchRefused {
                        tick,
                        robot,
                        error: e.to_string(),
                    });
                }
                let cmds = a.adapter_mut().take_commands();
                if !cmds.is_empty() {
                    let batch = Commands {
                        robot,
                        tick,
                        after_patch: true,
                        cmds,
                    };
                    bus.put(&cmd_key, &Message::Commands(batch)).await?;
                }
                bus.put(&ack_key, &Message::Ack(ack)).await?;
            }
            (Message::End(_), _) if inc.key == bus.keys.sim_end() => {
                if let Some(a) = &agent {
                    let fin = FinalTree {
                        robot,
                        version: a.tree().version(),
                        tree: a.tree().snapshot(),
                    };
                    bus.put(&k("final"), &Message::FinalTree(fin)).await?;
                }
                return Ok(());
            }
            _ => bus.reject(&inc, "not expected by this agent now"),
        }
    }
}
