//! `hbt bench failover`: a router of the mesh killed mid-mission, again and
//! again. Each run is the mission on a mesh of routers (`hbt run --mesh N`:
//! the sim and Alex behind the first, the robots spread over the others,
//! each with the rest as fallbacks) with the second router killed at a
//! seeded moment of the run; its robots dial the next router of their
//! list. Against the same mission in process: did it succeed, and with the
//! same actions at the same ticks?

use hbt_deploy::mission::{MissionOptions, run_in_process};
use hbt_deploy::net::{LaunchOptions, Mesh, run_distributed};
use hbt_sim::SplitMix64;
use serde::Serialize;
use std::sync::Arc;
use std::time::Duration;

pub struct FailoverOptions {
    pub scenario: String,
    pub runs: u32,
    pub seed: u64,
    /// Routers in the mesh (at least 3: the killed one's robots need
    /// another besides the first).
    pub routers: usize,
    /// Each lock-step tick lasts at least this long, so that the kill
    /// lands while the mission runs.
    pub pace: Duration,
    pub timeout: Duration,
    pub exe: std::path::PathBuf,
    /// A secure mesh: its routers in the launcher, the second closed.
    pub secure: bool,
}

/// One run: when the router went, and how the mission ended.
#[derive(Clone, Debug, Serialize)]
pub struct FailoverRun {
    pub kill_after_ms: u64,
    pub success: bool,
    pub reason: String,
    pub ticks: u64,
    /// The same actions at the same ticks as in process (no fault).
    pub same_as_in_process: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct FailoverReport {
    pub scenario: String,
    pub routers: usize,
    pub secure: bool,
    pub pace_ms: u64,
    /// The mission in process: its ticks.
    pub reference_ticks: u64,
    pub runs: Vec<FailoverRun>,
}

pub async fn run_failover(
    opts: &FailoverOptions,
    progress: &mut dyn FnMut(u32, u32),
) -> anyhow::Result<FailoverReport> {
    anyhow::ensure!(opts.routers >= 3, "--routers {}: at least 3", opts.routers);
    let scn = Arc::new(hbt_deploy::builtin::load(&opts.scenario)?);
    let mopts = MissionOptions {
        seed: 0,
        max_ticks: None,
        record: false,
        llm: None,
    };
    let reference = run_in_process(scn.clone(), &mopts, &mut |_| {})?;
    anyhow::ensure!(
        reference.success,
        "the mission fails in process: {}",
        reference.reason
    );
    // The kill falls anywhere in the run's paced ticks.
    let span_ms = reference.ticks.max(1) * opts.pace.as_millis().max(1) as u64;
    let mut rng = SplitMix64::new(opts.seed ^ 0xfa11_0fe5);
    let mut report = FailoverReport {
        scenario: scn.name.clone(),
        routers: opts.routers,
        secure: opts.secure,
        pace_ms: opts.pace.as_millis() as u64,
        reference_ticks: reference.ticks,
        runs: Vec::new(),
    };
    for i in 0..opts.runs {
        let kill_after_ms = rng.below(span_ms);
        let launch = LaunchOptions {
            exe: Some(opts.exe.clone()),
            pace: opts.pace,
            mesh: Some(Mesh {
                routers: opts.routers,
                line: false,
                kill_after: Some(Duration::from_millis(kill_after_ms)),
            }),
            secure: opts.secure.then(hbt_deploy::net::SecureLaunch::default),
            ..LaunchOptions::new(&opts.scenario, opts.timeout)
        };
        let run = match run_distributed(scn.clone(), &launch).await {
            Ok(r) => FailoverRun {
                kill_after_ms,
                success: r.success,
                same_as_in_process: r.success
                    && r.ticks == reference.ticks
                    && r.completed == reference.completed,
                ticks: r.ticks,
                reason: r.reason,
            },
            Err(e) => FailoverRun {
                kill_after_ms,
                success: false,
                reason: format!("{e:#}"),
                ticks: 0,
                same_as_in_process: false,
            },
        };
        report.runs.push(run);
        progress(i + 1, opts.runs);
    }
    Ok(report)
}

/// The runs as a table, then the counts.
pub fn table(r: &FailoverReport) -> String {
    let mut out = format!(
        "{:>4} {:>9} {:>8} {:>6} {:>5}  reason\n",
        "run", "killed ms", "success", "ticks", "same"
    );
    for (i, x) in r.runs.iter().enumerate() {
        out += &format!(
            "{:>4} {:>9} {:>8} {:>6} {:>5}  {}\n",
            i + 1,
            x.kill_after_ms,
            if x.success { "yes" } else { "NO" },
            x.ticks,
            if x.same_as_in_process { "yes" } else { "no" },
            x.reason
        );
    }
    let ok = r.runs.iter().filter(|x| x.success).count();
    let same = r.runs.iter().filter(|x| x.same_as_in_process).count();
    out += &format!(
        "{} of {} runs succeeded with router 1 of {} killed mid-mission; {} with the same actions at the same ticks as in process ({} ticks, each at least {} ms)\n",
        ok,
        r.runs.len(),
        r.routers,
        same,
        r.reference_ticks,
        r.pace_ms
    );
    out
}
