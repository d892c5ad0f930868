//! `hbt sim`: the world as its own process. Its tick is the mission's clock.
//!
//! A pump over [`hbt_sim::SimNode`], which holds the roll call, the waits
//! and the end rule: this file only carries messages, liveliness changes and
//! the time between the node and Zenoh, and writes the journal.

use super::bus::Bus;
use super::journal::{Journal, SimEntry};
use anyhow::{Context, anyhow, bail};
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
    let (journal, old) = match &clock.state_dir {
        Some(dir) => {
            let header = SimEntry::Header {
                mission: bus.keys.mission().to_string(),
                scenario: scn.name.clone(),
                seed,
            };
            let (j, old) = Journal::open(dir, bus.keys.mission(), header)?;
            if let Some(SimEntry::Header { seed: s, .. }) = old.first()
                && *s != seed
            {
                bail!(
                    "{}: the journal's world is of seed {s}, not {seed}: restart the sim with --seed {s}",
                    j.path().display()
                );
            }
            (Some(j), old)
        }
        None => (None, Vec::new()),
    };
    let cfg = SimNodeConfig {
        max_ticks: clock.max_ticks.unwrap_or(scn.max_ticks) as u64,
        free_running: clock.realtime,
        pace: clock.pace,
        timeout: bus.timeout,
        grace: bus.grace,
        simulated: clock.simulated,
        journaled: journal.is_some(),
    };
    let mut node = SimNode::new(
        scn.clone(),
        seed,
        bus.keys.clone(),
        cfg,
        std::time::Instant::now(),
    );
    let role = clock.role();
    let mut journal = journal;
    // Held to the end of this function: the sim's token goes last, after
    // the end is announced and the others have left (see `linger`).
    let mut listening = match start(bus, &scn, &mut node, &old, journal.as_ref()).await {
        Ok(l) => Some(l),
        Err(e) => {
            node.abort(format!("{e:#}"));
            None
        }
    };
    if let Some(l) = listening.as_mut()
        && let Err(e) = pump(bus, &mut node, l, &mut journal, role, print).await
    {
        node.abort(format!("{e:#}"));
    }
    // The end is journaled too (a restart then begins a new mission).
    if let Some(j) = journal.as_mut() {
        while let Some(out) = node.poll_output() {
            if let SimOutput::Journal(e) = out {
                j.append(&e)?;
            }
        }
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
    let end_msg = Message::End(end.clone());
    bus.put(&bus.keys.sim_end(), &end_msg).await?;
    let robots: Vec<String> = scn
        .domain
        .robots
        .iter()
        .map(|r| bus.keys.alive(&format!("robot/{}", r.name)))
        .collect();
    linger(bus, &robots, &end_msg).await;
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
///
/// A robot of the team (`robots`: their tokens' keys) whose token is not
/// there when the mission ends may be between routers (its own went down
/// just then): the clock waits for it too, and announces the end again
/// (`end`) to each robot whose token comes up, so that the robot that
/// missed it learns it once it is back. A robot lost for good costs the
/// wait, no more.
async fn linger(bus: &mut Bus, robots: &[String], end: &Message) {
    let Ok(mut presence) = bus.watch_alive().await else {
        return;
    };
    let mine = bus.keys.alive("sim");
    let mut up: std::collections::BTreeSet<String> = std::collections::BTreeSet::new();
    // Robots that have left after the end (or were there and then left).
    let mut left: std::collections::BTreeSet<String> = std::collections::BTreeSet::new();
    let deadline = tokio::time::Instant::now() + LINGER;
    // The tokens there now come first (history), then their changes.
    let mut settled = false;
    let done = |up: &std::collections::BTreeSet<String>, left: &std::collections::BTreeSet<String>| {
        up.is_empty() && robots.iter().all(|r| left.contains(r))
    };
    loop {
        let wait = if settled {
            tokio::time::timeout_at(deadline, presence.recv()).await
        } else {
            // Nothing within a short while: the history is all in.
            match tokio::time::timeout(Duration::from_millis(50), presence.recv()).await {
                Err(_) => {
                    settled = true;
                    if done(&up, &left) {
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
                    // Back after the end was announced: it may have missed it.
                    if settled && robots.contains(&p.key) {
                        let _ = bus.put(&bus.keys.sim_end(), end).await;
                    }
                    left.remove(&p.key);
                    up.insert(p.key);
                } else {
                    up.remove(&p.key);
                    left.insert(p.key);
                }
                if settled && done(&up, &left) {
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
    /// Journal the world here (`sim-<mission>.journal`) and continue the
    /// mission it holds after a restart.
    pub state_dir: Option<std::path::PathBuf>,
}

impl SimClock {
    /// The role's name in logs: `sim`, or `mission` when nothing is simulated.
    pub fn role(&self) -> &'static str {
        if self.simulated { "sim" } else { "mission" }
    }
}

/// What the sim listens to, and its liveliness token once it listens.
struct Listening {
    rx: tokio::sync::mpsc::Receiver<super::bus::Incoming>,
    presence: tokio::sync::mpsc::Receiver<super::bus::Presence>,
    _token: zenoh::liveliness::LivelinessToken,
}

/// A fresh mission: the token, the roll call, the joins. A journal's
/// mission: replayed, then the token once the sim listens (the robots and
/// Alex send again what it lost when they see the token back), and the
/// robots whose token went while the sim was down are told as gone.
async fn start(
    bus: &mut Bus,
    scn: &Scenario,
    node: &mut SimNode,
    old: &[SimEntry],
    journal: Option<&Journal<SimEntry>>,
) -> anyhow::Result<Listening> {
    let now = std::time::Instant::now;
    if old.is_empty() {
        let token = bus.alive(&bus.keys.alive("sim")).await?;
        let rx = bus
            .subscribe(&[bus.keys.all_robots("cmd"), bus.keys.alex("done")])
            .await?;
        let mut expected = vec![bus.keys.alive("alex")];
        expected.extend(scn.domain.robots.iter().map(|r| bus.keys.alive_robot(&r.name)));
        bus.wait_alive(&expected).await?;
        let presence = bus.watch_alive().await?;
        node.start(now());
        return Ok(Listening {
            rx,
            presence,
            _token: token,
        });
    }
    let path = journal
        .map(|j| j.path().display().to_string())
        .unwrap_or_default();
    node.recover(old, now())
        .map_err(|e| anyhow!("{path}: {e}"))
        .context("recovering the sim from its journal")?;
    let rx = bus
        .subscribe(&[bus.keys.all_robots("cmd"), bus.keys.alex("done")])
        .await?;
    let alive = bus.alive_now().await?;
    let presence = bus.watch_alive().await?;
    for r in &scn.domain.robots {
        let key = bus.keys.alive_robot(&r.name);
        if !alive.contains(&key) {
            node.handle_presence(&key, false, now());
        }
    }
    let token = bus.alive(&bus.keys.alive("sim")).await?;
    Ok(Listening {
        rx,
        presence,
        _token: token,
    })
}

/// Carries the node's outputs out (each journal entry written before what
/// follows it) and what arrives in, until it has ended.
async fn pump(
    bus: &mut Bus,
    node: &mut SimNode,
    listening: &mut Listening,
    journal: &mut Option<Journal<SimEntry>>,
    role: &str,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let Listening { rx, presence, .. } = listening;
    loop {
        while let Some(out) = node.poll_output() {
            match out {
                SimOutput::Send { key, msg } => bus.put(&key, &msg).await?,
                SimOutput::Event(e) => print(&e),
                SimOutput::Note(n) => crate::log::note(role, &n),
                SimOutput::Journal(e) => {
                    if let Some(j) = journal.as_mut() {
                        j.append(&e)?;
                    }
                }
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
