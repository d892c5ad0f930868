//! `hbt sim`: the world as its own process. Its tick is the mission's clock.
//!
//! A pump over [`hbt_sim::SimNode`], which holds the roll call, the waits
//! and the end rule: this file only carries messages, liveliness changes and
//! the time between the node and Zenoh.

use super::bus::Bus;
use anyhow::{anyhow, bail};
use hbt_protocol::Event;
use hbt_protocol::Scenario;
use hbt_protocol::message::{Message, MissionEnd};
use hbt_sim::{SimNode, SimNodeConfig, SimOutput};
use std::sync::Arc;
use std::time::Duration;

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
    let cfg = SimNodeConfig {
        max_ticks: clock.max_ticks.unwrap_or(scn.max_ticks) as u64,
        free_running: clock.realtime,
        pace: clock.pace,
        timeout: bus.timeout,
        grace: bus.grace,
        simulated: clock.simulated,
    };
    let mut node = SimNode::new(
        scn.clone(),
        seed,
        bus.keys.clone(),
        cfg,
        std::time::Instant::now(),
    );
    let role = clock.role();
    if let Err(e) = pump(bus, &scn, &mut node, role, print).await {
        node.abort(format!("{e:#}"));
    }
    let sim = node.sim();
    if let Some(t0) = node.started() {
        let secs = t0.elapsed().as_secs_f64();
        tracing::info!(
            target: "hbt::note",
            role,
            kind = "clock_rate",
            ticks = sim.tick(),
            ms = secs * 1e3,
            "{role}: {} ticks in {:.1} ms ({:.0} ticks/s)",
            sim.tick(),
            secs * 1e3,
            sim.tick() as f64 / secs
        );
    }
    let outcome = node
        .outcome()
        .expect("the pump returns once the mission has ended")
        .clone();
    tracing::info!(
        target: "hbt::note",
        role,
        kind = "mission_ended",
        success = outcome.success,
        reason = outcome.reason.as_str(),
        "{role}: the mission {}: {}",
        if outcome.success { "succeeded" } else { "failed" },
        outcome.reason
    );
    let end = node.end_message().expect("the mission has ended");
    bus.put(&bus.keys.sim_end(), &Message::End(end.clone())).await?;
    linger(bus).await;
    match outcome.error {
        Some(e) => Err(anyhow!(e)),
        None => Ok(end),
    }
}

/// After the end, the clock leaves last (waiting at most [`LINGER`]): the
/// other roles take the end, send their last messages (final trees, an
/// executor's `end`) and exit, and none of them sees the clock's token go
/// before the end has reached it (which it would note as the sim gone). A
/// router in this process (`hbt sim --mode router`) carries those last
/// messages too.
async fn linger(bus: &mut Bus) {
    let Ok(mut presence) = bus.watch_alive().await else {
        return;
    };
    let mine = bus.keys.alive("sim");
    let mut up: std::collections::BTreeSet<String> = std::collections::BTreeSet::new();
    let deadline = tokio::time::Instant::now() + LINGER;
    // The tokens there now come first (history), then their changes.
    let mut settled = false;
    loop {
        let wait = if settled {
            tokio::time::timeout_at(deadline, presence.recv()).await
        } else {
            // Nothing within a short while: the history is all in.
            match tokio::time::timeout(Duration::from_millis(50), presence.recv()).await {
                Err(_) => {
                    settled = true;
                    if up.is_empty() {
                        return;
                    }
                    continue;
                }
                Ok(p) => Ok(p),
            }
        };
        match wait {
            Ok(Some(p)) => {
                // The launcher watches from the start and leaves when all is done.
                if p.key == mine || p.key.ends_with("/alive/launcher") {
                    continue;
                }
                if p.up {
                    up.insert(p.key);
                } else {
                    up.remove(&p.key);
                }
                if settled && up.is_empty() {
                    return;
                }
            }
            Ok(None) | Err(_) => return,
        }
    }
}

/// The longest the clock waits, after the end, for the others to leave.
const LINGER: Duration = Duration::from_secs(3);

/// How the sim's clock runs.
#[derive(Clone, Debug, Default)]
pub struct SimClock {
    /// Overrides the scenario's tick bound.
    pub max_ticks: Option<u32>,
    /// Free-running: every tick lasts this long and waits for nobody.
    pub realtime: Option<Duration>,
    /// Lock-step: every tick lasts at least this long.
    pub pace: Duration,
    /// False for `hbt mission`: no world is simulated; the clock keeps the
    /// team's view from what the robots' executors perceive.
    pub simulated: bool,
}

impl SimClock {
    /// The role's name in logs: `sim`, or `mission` when nothing is simulated.
    pub fn role(&self) -> &'static str {
        if self.simulated { "sim" } else { "mission" }
    }
}

/// Carries the node's outputs out and what arrives in, until it has ended.
async fn pump(
    bus: &mut Bus,
    scn: &Scenario,
    node: &mut SimNode,
    role: &str,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let mut rx = bus
        .subscribe(&[bus.keys.all_robots("cmd"), bus.keys.alex("done")])
        .await?;
    let mut expected = vec![bus.keys.alive("alex")];
    expected.extend(scn.domain.robots.iter().map(|r| bus.keys.alive_robot(&r.name)));
    bus.wait_alive(&expected).await?;
    let mut presence = bus.watch_alive().await?;
    node.start(std::time::Instant::now());
    loop {
        while let Some(out) = node.poll_output() {
            match out {
                SimOutput::Send { key, msg } => bus.put(&key, &msg).await?,
                SimOutput::Event(e) => print(&e),
                SimOutput::Note(n) => crate::log::note(role, &n),
            }
        }
        if node.outcome().is_some() {
            return Ok(());
        }
        let when = || match node.started() {
            Some(_) => format!("at tick {}", node.sim().tick()),
            None => "before the first tick".to_string(),
        };
        tokio::select! {
            inc = rx.recv() => {
                let Some(inc) = inc else { bail!("the Zenoh session closed {}", when()) };
                if let Err(why) = node.handle_message(&inc.key, &inc.msg, std::time::Instant::now()) {
                    bus.reject(&inc, &why);
                }
            }
            p = presence.recv() => {
                let Some(p) = p else { bail!("the liveliness subscriber closed {}", when()) };
                node.handle_presence(&p.key, p.up, std::time::Instant::now());
            }
            _ = super::sleep_until_or_never(node.poll_timeout()) => node.handle_timeout(std::time::Instant::now()),
        }
    }
}
