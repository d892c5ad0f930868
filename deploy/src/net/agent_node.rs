//! `hbt agent --robot <name>`: one robot as its own process, a pump over
//! [`hbt_agent::AgentNode`] (dedup, epochs, resends and the end are there).

use super::bus::Bus;
use anyhow::anyhow;
use hbt_agent::{
    AgentNode, AgentNodeConfig, AgentOutput, ExecAdapter, LoggingAdapter, RobotAdapter, SimAdapter,
    SimCommands,
};
use hbt_protocol::Event;
use hbt_protocol::Scenario;
use hbt_protocol::codec::decode;
use hbt_protocol::message::{Message, TreeState};
use std::sync::Arc;
use tokio::time::Instant;

/// Which robot adapter an agent process runs its actions through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum AdapterKind {
    /// Commands to the sim.
    #[default]
    Sim,
    /// The same, with a log line per adapter call (the worked example).
    Logging,
    /// The robot's own executor, over the JSON protocol on
    /// `robot/<name>/exec/...` (`hbt_protocol::exec`).
    Exec,
}

/// How an agent process runs.
#[derive(Clone, Debug)]
pub struct AgentOptions {
    pub adapter: AdapterKind,
    /// Fault injection for tests: the first this many acks are not sent
    /// (as if lost on the way), so that Alex's resend is exercised.
    pub drop_acks: u32,
    /// Fault injection for tests: the process exits at once when the sim's
    /// join arrives, as a robot that dies during task initialization.
    pub crash_on_join: bool,
    /// With the executor adapter: how long the executor may say nothing
    /// about a running action before it fails.
    pub exec_timeout: std::time::Duration,
    /// Publish what each node returned at each tick (`robot/<name>/trace`).
    pub trace: bool,
}

impl Default for AgentOptions {
    fn default() -> AgentOptions {
        AgentOptions {
            adapter: AdapterKind::default(),
            drop_acks: 0,
            crash_on_join: false,
            exec_timeout: hbt_agent::EXEC_TIMEOUT,
            trace: false,
        }
    }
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
    let d = scn.domain.clone();
    let robot = d.robot(robot_name).ok_or_else(|| {
        let names: Vec<&str> = d.robots.iter().map(|r| r.name.as_str()).collect();
        anyhow!(
            "no robot `{robot_name}` in {} (robots: {})",
            scn.source.display(),
            names.join(", ")
        )
    })?;
    match opts.adapter {
        AdapterKind::Sim => run_agent_with(bus, scn, robot_name, SimAdapter::new(robot), opts, print).await,
        AdapterKind::Logging => {
            let adapter = LoggingAdapter::new(SimAdapter::new(robot), robot_name, d.clone());
            run_agent_with(bus, scn, robot_name, adapter, opts, print).await
        }
        AdapterKind::Exec => {
            let adapter = ExecAdapter::new(d.clone(), opts.exec_timeout, std::time::Instant::now());
            run_agent_with(bus, scn, robot_name, adapter, opts, print).await
        }
    }
}

/// A pump over [`AgentNode`]: what arrives goes in, what it gives goes out.
async fn run_agent_with<A: RobotAdapter + SimCommands>(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    robot_name: &str,
    adapter: A,
    opts: &AgentOptions,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let cfg = AgentNodeConfig {
        timeout: bus.timeout,
        grace: bus.grace,
        trace: false,
        publish_trace: opts.trace,
    };
    let now = std::time::Instant::now;
    let mut node = AgentNode::new(
        scn.domain.clone(),
        robot_name,
        adapter,
        bus.keys.clone(),
        cfg,
        now(),
    )?;
    let robot = node.robot();
    let mut drop_acks = opts.drop_acks;
    let tick_key = bus.keys.robot(robot_name, "tick");
    let patch_key = bus.keys.robot(robot_name, "patch");
    let mut rx = bus
        .subscribe(&[tick_key.clone(), patch_key, bus.keys.sim_end()])
        .await?;
    // The executor's reports (JSON); nothing comes there for a robot on the sim.
    let mut exec_rx = bus
        .subscribe_raw(
            &bus.keys.robot(robot_name, "exec/report"),
            hbt_protocol::exec::EXEC_MAX_BYTES,
        )
        .await?;
    let mut presence = bus.watch_alive().await?;
    if opts.adapter == AdapterKind::Exec {
        // The robot is there once its executor is: the sim starts the
        // mission only when every robot's token is up.
        let key = bus.keys.alive_executor(robot_name);
        bus.wait_alive(std::slice::from_ref(&key)).await.map_err(|_| {
            anyhow!(
                "{robot_name}'s executor is not there: no liveliness token on {key} within {:?} (start the robot's executor, e.g. with hbt run --executor {robot_name}=COMMAND)",
                bus.timeout
            )
        })?;
    }
    let mut token = Some(bus.alive(&bus.keys.alive_robot(robot_name)).await?);
    loop {
        while let Some(out) = node.poll_output() {
            match out {
                AgentOutput::Send { key, msg } => {
                    if let Message::Ack(ack) = &msg
                        && drop_acks > 0
                    {
                        drop_acks -= 1;
                        tracing::info!(
                            target: "hbt::note",
                            role = robot_name,
                            kind = "ack_withheld",
                            patch = ack.patch.0,
                            "{robot_name}: not sending the ack of patch {} (--drop-acks)",
                            ack.patch
                        );
                        continue;
                    }
                    bus.put(&key, &msg).await?;
                }
                AgentOutput::FetchTree { key } => {
                    if opts.crash_on_join {
                        tracing::warn!(target: "hbt::note", role = robot_name, kind = "crash_on_join", "{robot_name}: exiting on the sim's join (--crash-on-join)");
                        std::process::exit(9);
                    }
                    let state = fetch_tree(bus, &key, robot).await?;
                    node.tree_fetched(&state)?;
                }
                AgentOutput::Event(e) => print(&e),
                AgentOutput::Note(n) => crate::log::note(robot_name, &n),
                AgentOutput::ToExecutor { key, payload } => bus.put_raw(&key, payload.into_bytes()).await?,
                AgentOutput::Presence { up: false } => token = None,
                AgentOutput::Presence { up: true } => {
                    if token.is_none() {
                        token = Some(bus.alive(&bus.keys.alive_robot(robot_name)).await?);
                    }
                }
            }
        }
        if node.finished() {
            return Ok(());
        }
        tokio::select! {
            inc = rx.recv() => {
                let inc = inc.ok_or_else(|| anyhow!("the Zenoh session closed while waiting on {tick_key}"))?;
                if let Err(why) = node.handle_message(&inc.key, &inc.msg, now())? {
                    bus.reject(&inc, why);
                }
            }
            raw = exec_rx.recv() => {
                let raw = raw.ok_or_else(|| anyhow!("the Zenoh session closed while waiting on the executor"))?;
                if let Err(why) = node.handle_executor(&raw.payload, now()) {
                    bus.reject_raw(&raw, &why);
                }
            }
            p = presence.recv() => {
                let Some(p) = p else { anyhow::bail!("the liveliness subscriber closed") };
                node.handle_presence(&p.key, p.up, now());
            }
            _ = super::sleep_until_or_never(Some(node.poll_timeout())) => node.handle_timeout(now())?,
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
                    Ok(_) => crate::log::refused("robot", key, "an answer that is no tree of this robot"),
                    Err(e) => crate::log::refused("robot", key, &e.to_string()),
                },
                Err(e) => crate::log::refused("robot", key, &format!("an error answer: {e:?}")),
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
