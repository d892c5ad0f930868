//! `hbt sim`, `hbt coordinator`, `hbt agent`: one role in this process.

use super::args::{LlmArgs, RoleArgs};
use clap::Args;
use hbt_deploy::net::AdapterKind;
use hbt_deploy::net::{Bus, NetOptions};
use hbt_protocol::Scenario;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

pub type RoleFuture<'a> = std::pin::Pin<Box<dyn std::future::Future<Output = anyhow::Result<bool>> + 'a>>;

/// Runs one role in this process: opens the session, runs, closes.
pub fn role(
    rt: &tokio::runtime::Runtime,
    a: &RoleArgs,
    label: &str,
    body: impl for<'a> FnOnce(
        &'a mut Bus,
        Arc<Scenario>,
        &'a mut dyn FnMut(&hbt_protocol::Event),
    ) -> RoleFuture<'a>,
) -> anyhow::Result<bool> {
    let mut scn = hbt_deploy::builtin::load(&a.scenario)?;
    if let Some(goal) = &a.goal {
        scn.goal = goal
            .split(';')
            .map(str::trim)
            .filter(|g| !g.is_empty())
            .map(|g| {
                scn.domain
                    .parse_literal(g)
                    .map_err(|e| anyhow::anyhow!("--goal: `{g}`: {e}"))
            })
            .collect::<anyhow::Result<_>>()?;
        if scn.goal.is_empty() {
            anyhow::bail!("--goal {goal:?}: no literal in it");
        }
    }
    let scn = Arc::new(scn);
    if a.stdin_lifeline {
        std::thread::spawn(|| {
            let _ = std::io::copy(&mut std::io::stdin(), &mut std::io::sink());
            std::process::exit(3);
        });
    }
    let cfg = crate::args::zenoh_overrides(&a.zenoh_cfg)?;
    let user = crate::args::zenoh_credentials(a.zenoh_user.as_deref())?;
    let net = NetOptions {
        mission: a.mission.clone(),
        zenoh_config: a.zenoh_config.clone(),
        connect: a.connect.clone(),
        listen: a.listen.clone(),
        mode: a.mode.map(|m| m.name().to_string()),
        cfg,
        user,
        timeout: Duration::from_millis(a.timeout_ms),
        grace: Duration::from_millis(a.grace_ms),
    };
    let d = scn.domain.clone();
    rt.block_on(async {
        let mut bus = Bus::open(&net, label).await?;
        bus.validate_against(d.clone());
        let role = label.to_string();
        let mut print = |e: &hbt_protocol::Event| hbt_deploy::log::event(&role, e, &d);
        let r = body(&mut bus, scn, &mut print).await;
        bus.log_traffic();
        bus.close().await;
        r
    })
}

/// `hbt coordinator`'s options.
#[derive(Args)]
pub struct CoordinatorArgs {
    #[command(flatten)]
    pub role: RoleArgs,
    #[command(flatten)]
    pub llm: LlmArgs,
    /// Journal the mission's state here (alex-<mission>.journal, each
    /// change synced to disk); started again with the same folder, Alex
    /// recovers and the mission goes on.
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// With --state-dir: once the journal holds this many records, it is
    /// compacted at the next answered tick (a snapshot of Alex's state
    /// replaces the records it stands for); 0: never.
    #[arg(long, default_value_t = 10_000, requires = "state_dir")]
    pub compact_every: u64,
    /// Publish every decision on alex/events as it is made (`hbt run`
    /// asks for it when it records or shows the run).
    #[arg(long)]
    pub events: bool,
}

/// `hbt agent`'s options.
#[derive(Args)]
pub struct AgentArgs {
    /// The robot's name in the scenario.
    #[arg(long)]
    pub robot: String,
    /// How actions run: `sim` (commands to the sim), `logging` (the same,
    /// with a line per adapter call in the log: the worked example), or
    /// `exec` (the robot's own executor, JSON on robot/<name>/exec/...).
    #[arg(long, value_enum, default_value_t = AdapterKind::Sim)]
    pub adapter: AdapterKind,
    /// With `--adapter exec`: how long the executor may say nothing about
    /// a running action before the action fails.
    #[arg(long, default_value_t = 3_000)]
    pub exec_timeout_ms: u64,
    /// Fault injection for tests: do not send the first N acks.
    #[arg(long, default_value_t = 0, hide = true)]
    pub drop_acks: u32,
    /// Fault injection for tests: exit when the sim's join arrives.
    #[arg(long, hide = true)]
    pub crash_on_join: bool,
    /// Publish what each node of the tree returned at each tick on
    /// robot/<name>/trace (`hbt run` asks for it when it records or shows
    /// the run).
    #[arg(long)]
    pub trace: bool,
    #[command(flatten)]
    pub role: RoleArgs,
}

/// `hbt sim`'s and `hbt mission`'s options.
#[derive(Args)]
pub struct SimArgs {
    /// Journal the world here (sim-<mission>.journal, each tick synced to
    /// disk); a sim restarted with the same folder, mission and seed
    /// continues the mission where it stopped.
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    #[command(flatten)]
    pub role: RoleArgs,
}

/// `hbt sim`: the world, the mission's clock; `hbt mission` (`simulated`
/// false): the clock and the team's view, no world.
pub fn sim(rt: &tokio::runtime::Runtime, s: SimArgs, simulated: bool) -> anyhow::Result<bool> {
    let a = s.role;
    let clock = hbt_deploy::net::SimClock {
        max_ticks: a.max_ticks,
        realtime: a.realtime.then(|| Duration::from_millis(a.tick_ms)),
        pace: Duration::from_millis(a.pace_ms),
        simulated,
        state_dir: s.state_dir,
    };
    role(rt, &a, clock.role(), |bus, scn, print| {
        Box::pin(async move {
            hbt_deploy::net::run_sim(bus, scn, a.seed, clock, print)
                .await
                .map(|e| e.success)
        })
    })
}

/// `hbt coordinator`: Alex.
pub fn coordinator(rt: &tokio::runtime::Runtime, a: CoordinatorArgs) -> anyhow::Result<bool> {
    let opts = hbt_deploy::net::AlexOptions {
        realtime: a.role.realtime,
        llm: a.llm.options(None)?,
        state_dir: a.state_dir,
        compact_every: (a.compact_every > 0).then_some(a.compact_every),
        publish_events: a.events,
    };
    role(rt, &a.role, "alex", |bus, scn, print| {
        Box::pin(async move {
            hbt_deploy::net::run_alex(bus, scn, &opts, print)
                .await
                .map(|_| true)
        })
    })
}

/// `hbt agent --robot R`: one robot.
pub fn agent(rt: &tokio::runtime::Runtime, a: AgentArgs) -> anyhow::Result<bool> {
    // A wrong robot name is bad input: say so before touching the network.
    let scn = hbt_deploy::builtin::load(&a.role.scenario)?;
    if scn.domain.robot(&a.robot).is_none() {
        let names: Vec<&str> = scn.domain.robots.iter().map(|r| r.name.as_str()).collect();
        anyhow::bail!(
            "no robot `{}` in {} (robots: {})",
            a.robot,
            scn.source.display(),
            names.join(", ")
        );
    }
    let opts = hbt_deploy::net::AgentOptions {
        adapter: a.adapter,
        drop_acks: a.drop_acks,
        crash_on_join: a.crash_on_join,
        exec_timeout: Duration::from_millis(a.exec_timeout_ms),
        trace: a.trace,
    };
    let name = a.robot.clone();
    role(rt, &a.role, &a.robot, move |bus, scn, print| {
        Box::pin(async move {
            hbt_deploy::net::run_agent(bus, scn, &name, &opts, print)
                .await
                .map(|_| true)
        })
    })
}
