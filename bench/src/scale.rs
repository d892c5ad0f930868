//! `hbt bench scale`: teams from 1 to 100 robots on generated warehouses
//! ([`super::warehouse`]) and staged depots ([`super::depot`]). Each size is written as a scenario file and run
//! by a child `hbt run FILE --json` (in-process, and for the smaller teams
//! also one process per role over Zenoh), so that every run has its own
//! memory (peak RSS is the child's) and can be repeated by hand.

use super::depot::DepotSpec;
use super::warehouse::WarehouseSpec;
use anyhow::{Context, bail};
use hbt_deploy::timing::{Percentiles, PlanningTimes, Traffic};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The sizes `hbt bench scale` runs by default: robots x items.
pub const DEFAULT_SIZES: &[(u32, u32)] = &[(1, 10), (3, 10), (10, 30), (30, 100), (100, 500)];

#[derive(Clone, Debug)]
pub struct ScaleOptions {
    pub sizes: Vec<(u32, u32)>,
    /// Staged depots to run after the warehouses.
    pub depots: Vec<DepotSpec>,
    /// Packing stations with an arm (0: quadrupeds only).
    pub arms: u32,
    pub seed: u64,
    /// Also run distributed (one process per role) up to this many robots.
    pub distributed_up_to: u32,
    /// The hbt executable for the child runs.
    pub exe: PathBuf,
    /// Where the generated scenario files go.
    pub scenario_dir: PathBuf,
    /// A child run that takes longer is ended and recorded as failed.
    pub timeout: Duration,
    /// Each distributed run again on a mesh of this many routers (`hbt run
    /// --mesh N`), the same run against one router and against the mesh.
    pub mesh: Option<usize>,
}

/// How a run was spread over processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    InProcess,
    Distributed,
    /// Distributed, on a mesh of routers (`ScaleOptions::mesh`).
    Mesh,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::InProcess => "in-process",
            Mode::Distributed => "distributed",
            Mode::Mesh => "mesh",
        }
    }
}

/// One generated world of the bench.
#[derive(Clone, Copy, Debug)]
enum Layout {
    Warehouse(WarehouseSpec),
    Depot(DepotSpec),
}

impl Layout {
    /// (name, scenario text, makespan lower bound)
    fn generate(&self) -> (String, String, u64) {
        match self {
            Layout::Warehouse(w) => {
                let g = w.generate();
                (g.name, g.text, g.makespan_bound)
            }
            Layout::Depot(d) => {
                let g = d.generate();
                (g.name, g.text, g.makespan_bound)
            }
        }
    }

    /// (robots, items, arms) as the table shows them.
    fn counts(&self) -> (u32, u32, u32) {
        match self {
            Layout::Warehouse(w) => (w.robots, w.items, w.arms),
            Layout::Depot(d) => (d.quadrupeds + d.drones, d.items + d.drones, d.stations),
        }
    }
}

/// One size, one mode.
#[derive(Clone, Debug, Serialize)]
pub struct ScaleRun {
    /// The generated scenario's name (`warehouse_...`, `depot_...`).
    pub layout: String,
    pub robots: u32,
    pub items: u32,
    pub arms: u32,
    pub mode: Mode,
    pub scenario: PathBuf,
    pub success: bool,
    pub reason: String,
    /// Ticks until every goal held (the makespan).
    pub ticks: Option<u64>,
    pub makespan_bound: u64,
    /// ticks / bound, for successful runs.
    pub ratio: Option<f64>,
    pub actions: u64,
    /// Robots that completed at least one action.
    pub robots_working: usize,
    pub delegations: u64,
    pub local_extensions: u64,
    pub robot_decisions: Option<Percentiles>,
    pub alex_decisions: Option<Percentiles>,
    /// Each of Alex's assignments alone (a call for help answered).
    #[serde(default)]
    pub alex_assignments: Option<Percentiles>,
    pub per_tick_ms: Option<f64>,
    /// Distributed: each tick's wall time (p50, p99, max), as the launcher
    /// saw the sim's rosters.
    #[serde(default)]
    pub tick_times: Option<Percentiles>,
    pub wall_s: f64,
    /// Peak resident memory: in-process the child's; distributed the sum of
    /// every process's own peak (an upper bound on the team's at any one time).
    pub peak_rss_mb: Option<f64>,
    /// Distributed: the team's memory with the binary's shared code
    /// counted once (`hbt_deploy::mission::team_memory_mb`); in-process
    /// the same as `peak_rss_mb`.
    #[serde(default)]
    pub memory_mb: Option<f64>,
    /// Distributed: the largest peak of one process, and whose it is.
    pub largest_process_rss_mb: Option<(String, f64)>,
    /// Distributed runs: messages and bytes on the mission's keys per tick.
    pub messages_per_tick: Option<f64>,
    pub bytes_per_tick: Option<f64>,
}

/// What the child's `--json` line holds that we read.
#[derive(serde::Deserialize)]
struct ChildResult {
    success: bool,
    #[serde(default)]
    reason: String,
    /// Set instead of the rest when the run could not start (a bad file).
    #[serde(default)]
    error: Option<String>,
    #[serde(default)]
    ticks: u64,
    #[serde(default)]
    actions: u64,
    #[serde(default)]
    delegations: u64,
    #[serde(default)]
    local_extensions: u64,
    #[serde(default)]
    actions_by_robot: std::collections::BTreeMap<String, u64>,
    #[serde(default)]
    timing: Option<PlanningTimes>,
    #[serde(default)]
    peak_rss_mb: Option<f64>,
    #[serde(default)]
    traffic: Option<Traffic>,
    #[serde(default)]
    process_rss_mb: std::collections::BTreeMap<String, f64>,
    #[serde(default)]
    process_file_rss_mb: std::collections::BTreeMap<String, f64>,
}

/// Runs every size (and mode), calling `progress(done, total, record)`.
pub fn run_scale(
    opts: &ScaleOptions,
    progress: &mut dyn FnMut(usize, usize, &ScaleRun),
) -> anyhow::Result<Vec<ScaleRun>> {
    std::fs::create_dir_all(&opts.scenario_dir)
        .with_context(|| format!("cannot create {}", opts.scenario_dir.display()))?;
    let mut layouts: Vec<Layout> = opts
        .sizes
        .iter()
        .map(|&(robots, items)| {
            Layout::Warehouse(WarehouseSpec {
                robots,
                items,
                arms: opts.arms,
                seed: opts.seed,
            })
        })
        .collect();
    layouts.extend(opts.depots.iter().map(|d| Layout::Depot(*d)));
    let mut jobs: Vec<(Layout, Mode)> = Vec::new();
    for l in layouts {
        jobs.push((l, Mode::InProcess));
        let (robots, _, arms) = l.counts();
        if robots + arms <= opts.distributed_up_to {
            jobs.push((l, Mode::Distributed));
            if opts.mesh.is_some_and(|n| n > 1) {
                jobs.push((l, Mode::Mesh));
            }
        }
    }
    let mut out = Vec::new();
    for (i, (layout, mode)) in jobs.iter().enumerate() {
        let (name, text, bound) = layout.generate();
        let file = opts.scenario_dir.join(format!("{name}.toml"));
        std::fs::write(&file, &text).with_context(|| format!("cannot write {}", file.display()))?;
        let r = run_one(opts, layout, name, *mode, &file, bound)?;
        progress(i + 1, jobs.len(), &r);
        out.push(r);
    }
    Ok(out)
}

fn run_one(
    opts: &ScaleOptions,
    layout: &Layout,
    name: String,
    mode: Mode,
    file: &Path,
    bound: u64,
) -> anyhow::Result<ScaleRun> {
    let mut cmd = Command::new(&opts.exe);
    cmd.arg("run").arg(file).args(["--json", "-q", "--seed", "0"]);
    cmd.env("HBT_DECISION_BUDGET", hbt_planning::default_budget().to_string());
    if mode == Mode::InProcess {
        cmd.arg("--in-process");
    } else {
        // A tick of a big team waits for every robot's report: give the
        // processes room on a busy machine.
        cmd.args(["--timeout-ms", "60000"]);
    }
    if let (Mode::Mesh, Some(n)) = (mode, opts.mesh) {
        cmd.args(["--mesh".to_string(), n.to_string()]);
    }
    let t0 = Instant::now();
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {}", opts.exe.display()))?;
    let output = wait_bounded(child, opts.timeout)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let (robots, items, arms) = layout.counts();
    let mut rec = ScaleRun {
        layout: name,
        robots,
        items,
        arms,
        mode,
        scenario: file.to_path_buf(),
        success: false,
        reason: String::new(),
        ticks: None,
        makespan_bound: bound,
        ratio: None,
        actions: 0,
        robots_working: 0,
        delegations: 0,
        local_extensions: 0,
        robot_decisions: None,
        alex_decisions: None,
        alex_assignments: None,
        per_tick_ms: None,
        tick_times: None,
        wall_s,
        peak_rss_mb: None,
        memory_mb: None,
        largest_process_rss_mb: None,
        messages_per_tick: None,
        bytes_per_tick: None,
    };
    let Some(output) = output else {
        rec.reason = format!("ended after the time limit of {} s", opts.timeout.as_secs());
        return Ok(rec);
    };
    let stdout = String::from_utf8_lossy(&output.stdout);
    let last = stdout.lines().rev().find(|l| l.starts_with('{'));
    let parsed = last.map(serde_json::from_str::<ChildResult>);
    let c = match parsed {
        Some(Ok(c)) => c,
        Some(Err(e)) => bail!("{}: the run's JSON line cannot be read: {e}", file.display()),
        None => {
            let err = String::from_utf8_lossy(&output.stderr);
            rec.reason = format!(
                "exit {}: {}",
                output.status.code().unwrap_or(-1),
                err.lines()
                    .rev()
                    .find(|l| !l.trim().is_empty())
                    .unwrap_or("no output")
            );
            return Ok(rec);
        }
    };
    rec.success = c.success;
    rec.reason = c.error.unwrap_or(c.reason);
    rec.actions = c.actions;
    rec.delegations = c.delegations;
    rec.local_extensions = c.local_extensions;
    rec.robots_working = c.actions_by_robot.values().filter(|n| **n > 0).count();
    if c.success {
        rec.ticks = Some(c.ticks);
        rec.ratio = Some(c.ticks as f64 / bound.max(1) as f64);
    }
    if let Some(t) = c.timing {
        rec.robot_decisions = Some(t.robot_decisions);
        rec.alex_decisions = Some(t.alex_decisions);
        rec.alex_assignments = Some(t.alex_assignments);
        rec.per_tick_ms = Some(t.per_tick_ms);
        rec.tick_times = (t.ticks.count > 0).then_some(t.ticks);
    }
    rec.peak_rss_mb = c.peak_rss_mb;
    rec.memory_mb = c.peak_rss_mb;
    if !c.process_rss_mb.is_empty() {
        rec.peak_rss_mb = Some(c.process_rss_mb.values().sum());
        rec.memory_mb = Some(hbt_deploy::mission::team_memory_mb(
            &c.process_rss_mb,
            &c.process_file_rss_mb,
        ));
        rec.largest_process_rss_mb = c
            .process_rss_mb
            .iter()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(role, mb)| (role.clone(), *mb));
    }
    if let Some(t) = c.traffic {
        let ticks = c.ticks.max(1) as f64;
        rec.messages_per_tick = Some(t.messages as f64 / ticks);
        rec.bytes_per_tick = Some(t.bytes as f64 / ticks);
    }
    if rec.per_tick_ms.is_none() && c.ticks > 0 {
        rec.per_tick_ms = Some(wall_s * 1e3 / c.ticks as f64);
    }
    Ok(rec)
}

/// Waits for the child, at most `limit`; ends it past that (`None`).
fn wait_bounded(
    mut child: std::process::Child,
    limit: Duration,
) -> anyhow::Result<Option<std::process::Output>> {
    use std::io::Read;
    // Drain both pipes on threads so a chatty child cannot block on a full pipe.
    let mut so = child.stdout.take().expect("piped");
    let mut se = child.stderr.take().expect("piped");
    let out_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = so.read_to_end(&mut v);
        v
    });
    let err_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = se.read_to_end(&mut v);
        v
    });
    let deadline = Instant::now() + limit;
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break Some(s);
        }
        if Instant::now() >= deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stdout = out_t.join().unwrap_or_default();
    let stderr = err_t.join().unwrap_or_default();
    Ok(status.map(|status| std::process::Output {
        status,
        stdout,
        stderr,
    }))
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map(|x| format!("{x:.prec$}")).unwrap_or_else(|| "-".into())
}

/// The table `hbt bench scale` prints.
pub fn table(records: &[ScaleRun]) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "{:<28} {:>6} {:>6} {:<11} {:<4} {:>6} {:>6} {:>6} {:>8} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8} {:>9}",
        "world",
        "robots",
        "items",
        "mode",
        "ok",
        "ticks",
        "bound",
        "ratio",
        "working",
        "actions",
        "plan p50us",
        "plan p99us",
        "plan maxus",
        "alex p99us",
        "alex maxus",
        "asgn p99us",
        "asgn maxus",
        "tick ms",
        "tick p50",
        "tick p99",
        "wall s",
        "RSS MB",
        "mem MB",
        "msgs/tick"
    );
    for r in records {
        let plan: Vec<&Percentiles> = [&r.robot_decisions, &r.alex_decisions]
            .into_iter()
            .flatten()
            .collect();
        // The robots' decisions are the many; Alex's are shown in the JSON.
        let p = plan.first();
        let _ = writeln!(
            t,
            "{:<28} {:>6} {:>6} {:<11} {:<4} {:>6} {:>6} {:>6} {:>8} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>9} {:>9} {:>9} {:>8.1} {:>8} {:>8} {:>9}",
            r.layout,
            r.robots,
            r.items,
            r.mode.name(),
            if r.success { "yes" } else { "NO" },
            r.ticks.map(|t| t.to_string()).unwrap_or_else(|| "-".into()),
            r.makespan_bound,
            opt(r.ratio, 2),
            format!("{}/{}", r.robots_working, r.robots + r.arms),
            r.actions,
            opt(p.map(|p| p.median_us), 0),
            opt(p.map(|p| p.p99_us), 0),
            opt(p.map(|p| p.max_us), 0),
            opt(r.alex_decisions.as_ref().map(|p| p.p99_us), 0),
            opt(r.alex_decisions.as_ref().map(|p| p.max_us), 0),
            opt(r.alex_assignments.as_ref().map(|p| p.p99_us), 0),
            opt(r.alex_assignments.as_ref().map(|p| p.max_us), 0),
            opt(r.per_tick_ms, 2),
            opt(r.tick_times.as_ref().map(|p| p.median_us / 1e3), 2),
            opt(r.tick_times.as_ref().map(|p| p.p99_us / 1e3), 2),
            r.wall_s,
            opt(r.peak_rss_mb, 0),
            opt(r.memory_mb, 0),
            opt(r.messages_per_tick, 0),
        );
    }
    if records.iter().any(|r| r.layout.starts_with("warehouse")) {
        let _ = writeln!(t, "warehouse bound: {}", super::warehouse::BOUND_NOTE);
    }
    if records.iter().any(|r| r.layout.starts_with("depot")) {
        let _ = writeln!(t, "depot bound: {}", super::depot::BOUND_NOTE);
    }
    let _ = writeln!(
        t,
        "plan us: a robot's decisions in a tick (each process times its own); alex us: Alex's per tick; asgn us: \
         each of Alex's assignments (a call for help answered); tick p50/p99: ms, distributed, from one tick's roster to the next; RSS: in-process the process's peak, \
         distributed the sum of every process's peak; mem: the same with hbt's code (shared by the processes) counted once"
    );
    for r in records.iter().filter(|r| !r.success) {
        let _ = writeln!(t, "{} {}: {}", r.layout, r.mode.name(), r.reason);
    }
    t
}

/// CSV, one row per record.
pub fn csv(records: &[ScaleRun]) -> String {
    let f = |v: Option<f64>| v.map(|x| format!("{x:.3}")).unwrap_or_default();
    let header = "world,robots,items,arms,mode,success,ticks,bound,ratio,robots_working,actions,delegations,local_extensions,\
                  robot_plan_median_us,robot_plan_p99_us,alex_plan_median_us,alex_plan_p99_us,alex_assignment_p99_us,alex_assignment_max_us,per_tick_ms,tick_p50_ms,tick_p99_ms,wall_s,peak_rss_mb,memory_mb,\
                  largest_process_rss_mb,messages_per_tick,bytes_per_tick";
    let header: Vec<&str> = header.split(',').collect();
    let rows = records.iter().map(|r| {
        vec![
            r.layout.clone(),
            r.robots.to_string(),
            r.items.to_string(),
            r.arms.to_string(),
            r.mode.name().to_string(),
            r.success.to_string(),
            r.ticks.map(|t| t.to_string()).unwrap_or_default(),
            r.makespan_bound.to_string(),
            f(r.ratio),
            r.robots_working.to_string(),
            r.actions.to_string(),
            r.delegations.to_string(),
            r.local_extensions.to_string(),
            f(r.robot_decisions.as_ref().map(|p| p.median_us)),
            f(r.robot_decisions.as_ref().map(|p| p.p99_us)),
            f(r.alex_decisions.as_ref().map(|p| p.median_us)),
            f(r.alex_decisions.as_ref().map(|p| p.p99_us)),
            f(r.alex_assignments.as_ref().map(|p| p.p99_us)),
            f(r.alex_assignments.as_ref().map(|p| p.max_us)),
            f(r.per_tick_ms),
            f(r.tick_times.as_ref().map(|p| p.median_us / 1e3)),
            f(r.tick_times.as_ref().map(|p| p.p99_us / 1e3)),
            format!("{:.3}", r.wall_s),
            f(r.peak_rss_mb),
            f(r.memory_mb),
            f(r.largest_process_rss_mb.as_ref().map(|(_, mb)| *mb)),
            f(r.messages_per_tick),
            f(r.bytes_per_tick),
        ]
    });
    super::output::csv_text(&header, rows)
}

/// One line chart: `value(record)` against the team size, a line per mode,
/// x on a log scale.
pub fn svg_plot(records: &[ScaleRun], title: &str, value: &dyn Fn(&ScaleRun) -> Option<f64>) -> String {
    let (w, h, pad) = (420.0f64, 240.0f64, 50.0f64);
    let pts: Vec<(Mode, f64, f64)> = records
        .iter()
        .filter_map(|r| value(r).map(|v| (r.mode, r.robots.max(1) as f64, v)))
        .collect();
    let max_n = pts.iter().map(|p| p.1).fold(1.0, f64::max);
    let max_v = pts.iter().map(|p| p.2).fold(0.0, f64::max).max(1e-9) * 1.1;
    let x = |n: f64| pad + w * (n.ln() / max_n.ln().max(1e-9)).clamp(0.0, 1.0);
    let y = |v: f64| pad + h - h * v / max_v;
    let mut out = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" font-family="sans-serif" font-size="11">"#,
        w + 2.0 * pad,
        h + 2.0 * pad + 20.0
    );
    let _ = write!(out, r#"<text x="{pad}" y="20" font-size="13">{title}</text>"#);
    let _ = write!(
        out,
        r#"<line x1="{pad}" y1="{}" x2="{}" y2="{}" stroke="black"/><line x1="{pad}" y1="{pad}" x2="{pad}" y2="{}" stroke="black"/>"#,
        pad + h,
        pad + w,
        pad + h,
        pad + h
    );
    let mut ns: Vec<f64> = pts.iter().map(|p| p.1).collect();
    ns.sort_by(f64::total_cmp);
    ns.dedup();
    for n in &ns {
        let _ = write!(
            out,
            r#"<text x="{:.1}" y="{}" text-anchor="middle">{n}</text>"#,
            x(*n),
            pad + h + 15.0
        );
    }
    let _ = write!(
        out,
        r#"<text x="{}" y="{}" text-anchor="middle">robots (log scale)</text>"#,
        pad + w / 2.0,
        pad + h + 32.0
    );
    for k in 0..=4 {
        let v = max_v * k as f64 / 4.0;
        let _ = write!(
            out,
            r#"<text x="{}" y="{:.1}" text-anchor="end">{v:.2}</text>"#,
            pad - 4.0,
            y(v) + 4.0
        );
    }
    let modes = [
        (Mode::InProcess, "#4e79a7"),
        (Mode::Distributed, "#f28e2b"),
        (Mode::Mesh, "#59a14f"),
    ];
    for (i, (mode, color)) in modes.iter().enumerate() {
        let mut line: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| p.0 == *mode)
            .map(|p| (x(p.1), y(p.2)))
            .collect();
        if line.is_empty() {
            continue;
        }
        line.sort_by(|a, b| a.0.total_cmp(&b.0));
        let path: Vec<String> = line.iter().map(|(a, b)| format!("{a:.1},{b:.1}")).collect();
        let _ = write!(
            out,
            r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="2"/>"#,
            path.join(" ")
        );
        for (a, b) in &line {
            let _ = write!(out, r#"<circle cx="{a:.1}" cy="{b:.1}" r="3" fill="{color}"/>"#);
        }
        let lx = pad + 10.0 + i as f64 * 110.0;
        let _ = write!(
            out,
            r#"<rect x="{lx}" y="30" width="10" height="10" fill="{color}"/><text x="{}" y="39">{}</text>"#,
            lx + 14.0,
            mode.name()
        );
    }
    out.push_str("</svg>\n");
    out
}

/// Parses `10x30,30x100`.
pub fn parse_sizes(s: &str) -> Result<Vec<(u32, u32)>, String> {
    s.split(',')
        .map(|p| {
            let p = p.trim();
            let (a, b) = p
                .split_once('x')
                .ok_or_else(|| format!("size `{p}`: write robots x items, e.g. 10x30"))?;
            let n: u32 = a
                .parse()
                .map_err(|_| format!("size `{p}`: `{a}` is not a number of robots"))?;
            let m: u32 = b
                .parse()
                .map_err(|_| format!("size `{p}`: `{b}` is not a number of items"))?;
            if n == 0 || m == 0 {
                return Err(format!("size `{p}`: robots and items must be at least 1"));
            }
            Ok((n, m))
        })
        .collect()
}

/// Parses `5/10/5/40,10/30/10/150` (stations/quadrupeds/drones/items; a
/// trailing `/shelf` parks the drones on a landable shelf).
pub fn parse_depots(s: &str, seed: u64) -> Result<Vec<DepotSpec>, String> {
    s.split(',')
        .map(|p| {
            let p = p.trim();
            let mut parts: Vec<&str> = p.split('/').collect();
            let on_shelf = parts.last() == Some(&"shelf");
            if on_shelf {
                parts.pop();
            }
            let [a, b, c, d] = parts[..] else {
                return Err(format!(
                    "depot `{p}`: write stations/quadrupeds/drones/items[/shelf], e.g. 5/10/5/40"
                ));
            };
            let num = |x: &str, what: &str| {
                x.parse::<u32>()
                    .map_err(|_| format!("depot `{p}`: `{x}` is not a number of {what}"))
            };
            let spec = DepotSpec {
                stations: num(a, "stations")?,
                quadrupeds: num(b, "quadrupeds")?,
                drones: num(c, "drones")?,
                items: num(d, "items")?,
                drones_on_shelf: on_shelf,
                seed,
            };
            if spec.stations == 0 {
                return Err(format!("depot `{p}`: at least one station"));
            }
            if spec.items > 0 && spec.quadrupeds == 0 {
                return Err(format!(
                    "depot `{p}`: items on shelves need a quadruped to fetch them"
                ));
            }
            if spec.items + spec.drones == 0 {
                return Err(format!("depot `{p}`: nothing to put away (no items, no drones)"));
            }
            Ok(spec)
        })
        .collect()
}
