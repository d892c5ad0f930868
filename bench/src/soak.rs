//! `hbt bench soak`: many missions in a row against one Zenoh router (or a
//! mesh of them, `--mesh N`; several missions at a time with
//! `--concurrent K`), each with every role its own process, to show that
//! what lives across missions does not grow: the routers (in this process,
//! as a fleet's long-lived routers would be) and the launcher that opens
//! and closes a session per mission. Samples this process's resident memory and open file
//! descriptors every `every` missions.
//!
//! Measured (1000 café missions, release): open descriptors flat (37);
//! resident memory +12 MB over 1000 missions with the shared router, flat
//! (+0.7 MB over 500) with a router per mission. So the growth is the
//! router's: Zenoh keeps routing state for each key expression ever
//! declared, and every mission's keys carry its own id (zenoh issues #1518
//! and #2393, open).

use hbt_deploy::net::{LaunchOptions, RouterMesh, run_distributed};
use serde::Serialize;
use std::sync::Arc;
use std::time::{Duration, Instant};

pub struct SoakOptions {
    /// A scenario file or a built-in scenario (short ones: the café).
    pub scenario: String,
    pub missions: u32,
    /// Sample after every this many missions (and after the first).
    pub every: u32,
    /// How long a role may stay silent before its mission fails.
    pub timeout: Duration,
    /// The hbt executable that runs the roles.
    pub exe: std::path::PathBuf,
    /// Each mission opens a router of its own (the long-lived one stays
    /// idle): what grows then is this process's, not the shared router's.
    pub router_per_mission: bool,
    /// The long-lived routers: a mesh of this many (in this process, each
    /// dialling every one before it); the sim and Alex of every mission on
    /// the first, the robots spread over the others.
    pub mesh: usize,
    /// Missions at a time (each with its own id, so its own keys).
    pub concurrent: u32,
    /// The routers take TLS (QUIC) only, users and passwords, and rules
    /// per mission: each of the `concurrent` missions at a time has an id
    /// (`s0`, `s1`, ...) and users of its own, and a session with the
    /// first's credentials watches that none of the others' keys reach it.
    pub secure: bool,
}

/// What the first mission's credentials saw of the missions (`--secure`).
#[derive(Clone, Debug, Serialize)]
pub struct Isolation {
    /// Reports of its own mission's robots: > 0 (the watch works).
    pub own_reports: u64,
    /// Anything of the other missions (`hbt/<other>/**`): 0.
    pub others_messages: u64,
    /// The other missions watched.
    pub others: Vec<String>,
}

/// The state of the long-lived process after `missions` missions.
#[derive(Clone, Debug, Serialize)]
pub struct SoakSample {
    pub missions: u32,
    pub succeeded: u32,
    /// Resident memory now (VmRSS), MB.
    pub rss_mb: f64,
    pub open_fds: usize,
    /// Wall time of the missions since the last sample, per mission.
    pub ms_per_mission: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct SoakReport {
    pub scenario: String,
    pub router: String,
    /// Every router of the mesh (the first is `router`).
    pub routers: Vec<String>,
    pub samples: Vec<SoakSample>,
    /// Why missions failed, the first few.
    pub failures: Vec<String>,
    /// With `--secure`: what one mission's credentials saw of the others.
    pub isolation: Option<Isolation>,
}

/// Runs the missions; `progress` is told after each one.
pub async fn run_soak(opts: &SoakOptions, progress: &mut dyn FnMut(u32, u32)) -> anyhow::Result<SoakReport> {
    let scn = Arc::new(hbt_deploy::builtin::load(&opts.scenario)?);
    // With --secure: an id and users per mission slot, and their files.
    let slots: Vec<String> = (0..opts.concurrent.max(1)).map(|k| format!("s{k}")).collect();
    let secure_mesh = match opts.secure {
        true => {
            if opts.router_per_mission {
                anyhow::bail!("--secure and --router-per-mission: a router per mission is not built secure");
            }
            let teams: Vec<(String, &hbt_protocol::Domain)> =
                slots.iter().map(|m| (m.clone(), &*scn.domain)).collect();
            Some(hbt_deploy::net::secure_run::SharedSecure::create(
                &teams,
                opts.mesh.max(1),
                None,
                None,
            )?)
        }
        false => None,
    };
    // The long-lived routers: one session each for every mission.
    let mesh = match &secure_mesh {
        Some(s) => RouterMesh::open_secure(&s.routers, &s.mesh_user, false, opts.timeout).await?,
        None => RouterMesh::open(opts.mesh.max(1), opts.timeout).await?,
    };
    // The first slot's Alex watches its robots' reports and every key of
    // the other slots (refused by the rules: nothing may come).
    let watch = match &secure_mesh {
        Some(s) => Some(
            hbt_deploy::net::secure_run::IsolationWatch::open(s, &slots, &mesh.endpoints()[0], opts.timeout)
                .await?,
        ),
        None => None,
    };
    let routers = mesh.endpoints().to_vec();
    let router = routers[0].clone();
    let mut report = SoakReport {
        scenario: scn.name.clone(),
        router: router.clone(),
        routers: routers.clone(),
        samples: Vec::new(),
        failures: Vec::new(),
        isolation: None,
    };
    let shared = !opts.router_per_mission;
    let launch = LaunchOptions {
        scenario_arg: opts.scenario.clone(),
        exe: Some(opts.exe.clone()),
        router: shared.then_some(router),
        mesh_routers: if shared { routers[1..].to_vec() } else { vec![] },
        ..LaunchOptions::new("", opts.timeout)
    };
    let (mut succeeded, mut since) = (0u32, Instant::now());
    let mut last_sampled = 0u32;
    let mut m = 0u32;
    while m < opts.missions {
        // A batch of missions at once, each its own id (run_distributed
        // makes one per run).
        let batch = opts.concurrent.max(1).min(opts.missions - m);
        let mut runs = tokio::task::JoinSet::new();
        for k in 0..batch {
            let (scn, mut launch) = (scn.clone(), launch.clone());
            launch.credentials = secure_mesh
                .as_ref()
                .and_then(|s| s.credentials(&slots[k as usize]));
            runs.spawn(async move { run_distributed(scn, &launch).await });
        }
        while let Some(r) = runs.join_next().await {
            let r = r.map_err(anyhow::Error::from).and_then(|r| r);
            m += 1;
            match r {
                Ok(r) if r.success => succeeded += 1,
                Ok(r) => note_failure(&mut report, m, r.reason),
                Err(e) => note_failure(&mut report, m, format!("{e:#}")),
            }
        }
        progress(m, opts.missions);
        // After the first batch, then whenever a multiple of `every` was
        // passed, and at the end.
        let every = opts.every.max(1);
        if report.samples.is_empty() || m / every > last_sampled / every || m == opts.missions {
            report.samples.push(SoakSample {
                missions: m,
                succeeded,
                rss_mb: hbt_deploy::timing::rss_mb().unwrap_or(f64::NAN),
                open_fds: open_fds(),
                ms_per_mission: since.elapsed().as_secs_f64() * 1e3 / f64::from(m - last_sampled),
            });
            since = Instant::now();
            last_sampled = m;
        }
    }
    if let Some(w) = watch {
        let (own_reports, others_messages) = w.close().await?;
        report.isolation = Some(Isolation {
            own_reports,
            others_messages,
            others: slots[1..].to_vec(),
        });
    }
    mesh.close().await?;
    Ok(report)
}

fn note_failure(report: &mut SoakReport, mission: u32, why: String) {
    if report.failures.len() < 10 {
        report.failures.push(format!("mission {mission}: {why}"));
    }
}

/// File descriptors this process holds open (0 where /proc is missing).
fn open_fds() -> usize {
    std::fs::read_dir("/proc/self/fd").map(|d| d.count()).unwrap_or(0)
}

/// The samples as a table, and the growth from the first to the last.
pub fn table(r: &SoakReport) -> String {
    let mut out = format!(
        "{:>8} {:>9} {:>8} {:>8} {:>10}\n",
        "missions", "succeeded", "RSS MB", "open fds", "ms/mission"
    );
    for s in &r.samples {
        out += &format!(
            "{:>8} {:>9} {:>8.1} {:>8} {:>10.0}\n",
            s.missions, s.succeeded, s.rss_mb, s.open_fds, s.ms_per_mission
        );
    }
    if let (Some(a), Some(b)) = (r.samples.first(), r.samples.last()) {
        out += &format!(
            "from mission {} to {}: RSS {:+.1} MB, open fds {:+}\n",
            a.missions,
            b.missions,
            b.rss_mb - a.rss_mb,
            b.open_fds as i64 - a.open_fds as i64
        );
    }
    if let Some(i) = &r.isolation {
        out += &format!(
            "isolation: s0's credentials read {} reports of its own robots and {} messages of {} (refused)\n",
            i.own_reports,
            i.others_messages,
            i.others.join(", ")
        );
    }
    for f in &r.failures {
        out += &format!("failed: {f}\n");
    }
    out
}

/// The samples as CSV.
pub fn csv(r: &SoakReport) -> anyhow::Result<String> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    for s in &r.samples {
        w.serialize(s)?;
    }
    Ok(String::from_utf8(w.into_inner()?)?)
}
