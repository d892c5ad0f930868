//! `hbt agent --robot <name>`: one robot as its own process.

use super::bus::{Bus, SimChange, SimWatch};
use super::sim_node::key_robot_is;
use crate::mission::{Event, emit_report, planner_for};
use anyhow::anyhow;
use hbt_agent::{Agent, LoggingAdapter, RobotAdapter, SimAdapter, SimCommands};
use hbt_protocol::Scenario;
use hbt_protocol::codec::decode;
use hbt_protocol::message::{Commands, FinalTree, Message, TreeState};
use std::sync::Arc;
use tokio::time::Instant;

/// Which robot adapter an agent process runs its actions through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum AdapterKind {
    /// Commands to the sim.
    #[default]
    Sim,
    /// The same, with a log line per adapter call (the worked example).
    Logging,
}

/// How an agent process runs.
#[derive(Clone, Debug, Default)]
pub struct AgentOptions {
    pub adapter: AdapterKind,
    /// Fault injection for tests: the first this many acks are not sent
    /// (as if lost on the way), so that Alex's resend is exercised.
    pub drop_acks: u32,
    /// Fault injection for tests: the process exits at once when the sim's
    /// join arrives, as a robot that dies during task initialization.
    pub crash_on_join: bool,
}

/// Runs the robot until the sim announces the end of the mission; then
/// publishes its final tree.
pub async fn run_agent(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    robot_name: &str,
    opts: &AgentOptions,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    match opts.adapter {
        AdapterKind::Sim => run_agent_with(bus, scn, robot_name, SimAdapter::new, opts, print).await,
        AdapterKind::Logging => {
            let d = scn.domain.clone();
            let make = |r| LoggingAdapter::new(SimAdapter::new(r), robot_name, d.clone());
            run_agent_with(bus, scn, robot_name, make, opts, print).await
        }
    }
}

async fn run_agent_with<A: RobotAdapter + SimCommands>(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    robot_name: &str,
    make_adapter: impl Fn(hbt_protocol::RobotIdx) -> A,
    opts: &AgentOptions,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let mut drop_acks = opts.drop_acks;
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
    let mut presence = bus.watch_alive().await?;
    let _token = bus.alive(&bus.keys.alive_robot(robot_name)).await?;
    let mut agent: Option<Agent<A>> = None;
    let mut tick = 0u64;
    // The last tick done and the epoch joined: an older or equal one again is
    // a replay (or a duplicate) and dropped.
    let mut last_tick: Option<u64> = None;
    // Decision times, sent with the final tree (`hbt bench scale`).
    let mut decisions_us: Vec<u32> = Vec::new();
    let mut epoch: Option<u32> = None;
    // What Alex last had from this robot: sent again when Alex comes back
    // (restarted, it may have missed them).
    let mut last_join: Option<Message> = None;
    let mut last_report: Option<Message> = None;
    let mut sim = SimWatch::default();
    let mut alex_gone = false;
    // The sim waits up to the timeout for each process, so a silent stretch
    // of three timeouts means the sim itself is gone.
    let idle = bus.timeout * 3;
    let mut deadline = Instant::now() + idle;
    loop {
        let until = sim.until(bus, deadline);
        let inc = tokio::select! {
            inc = rx.recv() => inc.ok_or_else(|| anyhow!("the Zenoh session closed while waiting on {tick_key}"))?,
            p = presence.recv() => {
                let Some(p) = p else { anyhow::bail!("the liveliness subscriber closed") };
                if sim.on_presence(bus, &p, robot_name) == Some(SimChange::Back) {
                    println!("{robot_name}: the sim is back");
                } else if p.key == bus.keys.alive("alex") {
                    if !p.up {
                        alex_gone = true;
                    } else if std::mem::take(&mut alex_gone) {
                        // The last report, or the join before the first
                        // one (a join's observation is stale after that).
                        if let Some(a) = agent.as_mut() {
                            a.ask_again_for_help();
                        }
                        if let Some(m) = last_report.as_ref().or(last_join.as_ref()) {
                            println!("{robot_name}: Alex is back: sending it our last message again");
                            bus.put(&report_key, m).await?;
                        }
                    }
                }
                continue;
            }
            _ = tokio::time::sleep_until(until) => {
                if let Some(why) = sim.gone(bus) {
                    anyhow::bail!(why);
                }
                anyhow::bail!("timed out waiting for the sim on {tick_key} (is `hbt sim` running?)");
            }
        };
        deadline = Instant::now() + idle;
        match (&inc.msg, agent.as_mut()) {
            (Message::Join(j), a)
                if j.robot == robot && inc.key == tick_key && epoch.is_none_or(|e| j.epoch > e) =>
            {
                if opts.crash_on_join {
                    eprintln!("{robot_name}: exiting on the sim's join (--crash-on-join)");
                    std::process::exit(9);
                }
                epoch = Some(j.epoch);
                let a = match a {
                    Some(a) => a,
                    None => {
                        let planner = Arc::new(planner_for(&d, &j.statics)?);
                        agent.insert(Agent::new(robot, planner, make_adapter(robot)))
                    }
                };
                let join = a.join(j);
                // The tree is Alex's copy: empty the first time, as it was
                // (with every patch sent meanwhile) after a restart.
                let state = fetch_tree(bus, &k("tree"), robot).await?;
                a.restore(&state)
                    .map_err(|e| anyhow!("Alex's tree for {robot_name} does not load: {e}"))?;
                if j.epoch > 0 {
                    println!(
                        "{robot_name}: joined again (epoch {}), tree version {} from Alex ({} nodes)",
                        j.epoch,
                        state.version,
                        a.tree().len()
                    );
                }
                let join = Message::Join(join);
                bus.put(&report_key, &join).await?;
                last_join = Some(join);
                last_report = None;
            }
            (Message::Tick(t), Some(a))
                if t.observation.robot == robot
                    && inc.key == tick_key
                    && last_tick.is_none_or(|l| t.tick > l) =>
            {
                tick = t.tick;
                last_tick = Some(t.tick);
                let t0 = std::time::Instant::now();
                let rep = a.on_tick(t);
                if !rep.failures.is_empty() {
                    decisions_us.push(crate::timing::micros(t0.elapsed()));
                }
                emit_report(&rep, print);
                let cmds = a.adapter_mut().take_commands();
                let batch = Commands {
                    robot,
                    tick,
                    after_patch: false,
                    cmds,
                };
                bus.put(&cmd_key, &Message::Commands(batch)).await?;
                let rep = Message::Report(rep);
                bus.put(&report_key, &rep).await?;
                last_report = Some(rep);
            }
            (Message::Patch(p), Some(a)) if key_robot_is(bus, &inc.key, &d, p.robot) && p.robot == robot => {
                let duplicates = a.duplicate_patches();
                let ack = a.on_patch(p);
                if a.duplicate_patches() == duplicates
                    && let Some(pass) = &ack.pass
                {
                    emit_report(pass, print);
                }
                if a.duplicate_patches() > duplicates {
                    println!(
                        "{robot_name}: patch {} came again: acknowledged, not applied twice",
                        p.patch.id
                    );
                }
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
                if drop_acks > 0 {
                    drop_acks -= 1;
                    println!(
                        "{robot_name}: not sending the ack of patch {} (--drop-acks)",
                        p.patch.id
                    );
                    continue;
                }
                bus.put(&ack_key, &Message::Ack(ack)).await?;
            }
            (Message::End(_), _) if inc.key == bus.keys.sim_end() => {
                if let Some(a) = &agent {
                    let fin = FinalTree {
                        robot,
                        version: a.tree().version(),
                        tree: a.tree().snapshot(),
                        decisions_us: std::mem::take(&mut decisions_us),
                    };
                    bus.put(&k("final"), &Message::FinalTree(fin)).await?;
                }
                return Ok(());
            }
            (Message::Tick(_), _) => bus.reject(&inc, "a tick already done (stale or a duplicate)"),
            (Message::Join(_), _) => bus.reject(&inc, "a join of an epoch already joined (a duplicate)"),
            _ => bus.reject(&inc, "not expected by this agent now"),
        }
    }
}

/// Asks Alex for this robot's tree (the `robot/<name>/tree` queryable),
/// again each second until the timeout: a query or its answer can be lost
/// when a link drops and comes back.
async fn fetch_tree(bus: &Bus, key: &str, robot: hbt_protocol::RobotIdx) -> anyhow::Result<TreeState> {
    const ASK_EVERY: std::time::Duration = std::time::Duration::from_secs(1);
    let deadline = Instant::now() + bus.timeout;
    loop {
        let replies = bus
            .session
            .get(key)
            .timeout(ASK_EVERY.min(bus.timeout))
            .await
            .map_err(|e| anyhow!("querying {key}: {e}"))?;
        while let Ok(reply) = replies.recv_async().await {
            match reply.result() {
                Ok(sample) => match decode(&sample.payload().to_bytes()) {
                    Ok(Message::TreeState(t)) if t.robot == robot => return Ok(t),
                    Ok(other) => {
                        eprintln!("dropped an answer on {key} that is no tree of this robot: {other:?}")
                    }
                    Err(e) => eprintln!("dropped an answer on {key}: {e}"),
                },
                Err(e) => eprintln!("an error answer on {key}: {e:?}"),
            }
        }
        if Instant::now() >= deadline {
            return Err(anyhow!(
                "Alex did not answer the tree query on {key} within {:?} (is `hbt coordinator` running?)",
                bus.timeout
            ));
        }
    }
}
