//! How long the planning of a run took, decision by decision, measured by
//! the in-process driver around the calls of the sans-IO roles (which read
//! no clock themselves).

use serde::{Deserialize, Serialize};
use std::time::Duration;

/// Order statistics of a set of durations, in microseconds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub count: usize,
    pub median_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub total_ms: f64,
}

impl Percentiles {
    /// Nearest-rank percentiles of `samples` (empty: all zero).
    pub fn of(samples: &[Duration]) -> Percentiles {
        if samples.is_empty() {
            return Percentiles::default();
        }
        let mut us: Vec<f64> = samples.iter().map(|d| d.as_secs_f64() * 1e6).collect();
        us.sort_by(f64::total_cmp);
        let rank = |p: f64| us[((p * us.len() as f64).ceil() as usize).clamp(1, us.len()) - 1];
        Percentiles {
            count: us.len(),
            median_us: rank(0.5),
            p99_us: rank(0.99),
            max_us: us[us.len() - 1],
            total_ms: us.iter().sum::<f64>() / 1e3,
        }
    }
}

/// The planning of one run.
///
/// A robot's decision is a tick in which it met a failure node (it extended
/// its tree or called for help: both plan); Alex's is a call of its task
/// initialization, of its end of tick or of a further round of a tick that
/// asked the reasoner. In-process the driver times the calls; distributed,
/// each process times its own and sends the times with its final tree or
/// Alex's summary.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanningTimes {
    pub robot_decisions: Percentiles,
    pub alex_decisions: Percentiles,
    /// Each of Alex's assignments alone (a call for help answered; an
    /// `alex_decisions` entry holds every call of its tick).
    #[serde(default)]
    pub alex_assignments: Percentiles,
    /// In-process: building the team (loading excluded): the sim, the
    /// planner, the agents, Alex. Distributed: `None` (each process builds
    /// its own, and its start-up is in `loop_ms`).
    pub setup_ms: Option<f64>,
    /// In-process: the mission loop, from task initialization to the end.
    /// Distributed: from the launch of the processes to the end.
    pub loop_ms: f64,
    /// `loop_ms` per tick.
    pub per_tick_ms: f64,
    /// Distributed, lock-step: each tick's wall time, from the sim's roster
    /// of one tick to the next as the launcher saw them (the first tick's
    /// start-up left out). In process: none (`count` 0).
    #[serde(default)]
    pub ticks: Percentiles,
}

/// Messages and bytes published on a mission's keys.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Traffic {
    pub messages: u64,
    pub bytes: u64,
}

pub use hbt_protocol::message::micros;

/// This process's peak resident set size (VmHWM), where Linux tells it.
pub fn peak_rss_mb() -> Option<f64> {
    status_mb("/proc/self/status", "VmHWM:")
}

/// This process's resident set size now (VmRSS), where Linux tells it.
pub fn rss_mb() -> Option<f64> {
    status_mb("/proc/self/status", "VmRSS:")
}

/// The peak resident set size of process `pid`, while it runs.
pub fn peak_rss_mb_of(pid: u32) -> Option<f64> {
    status_mb(&format!("/proc/{pid}/status"), "VmHWM:")
}

/// The resident pages of process `pid` that are mapped from files (its
/// binary's code and the shared libraries): shared with every process of
/// the same binary, so a team's memory counts them once.
pub fn file_rss_mb_of(pid: u32) -> Option<f64> {
    status_mb(&format!("/proc/{pid}/status"), "RssFile:")
}

/// A `kB` field of a /proc status file, in MB.
fn status_mb(path: &str, field: &str) -> Option<f64> {
    let status = std::fs::read_to_string(path).ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
