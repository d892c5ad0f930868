//! `hbt bench behavior`: every BEHAVIOR-1K activity converted for each of
//! the paper's teams, the expressible ones run by hbt and solved by the
//! optimal search over seeded trials (MCTS on a seeded sample of 20 per
//! team), with the paper's Tables III and IV for that sample and the whole
//! set in records, per-team figures and the reasons the rest cannot be
//! expressed.

use super::{ActivityError, Knowledge, Team, activities, read_problem, scenario};
use crate::paper::{BenchOptions, Method, PaperRun, run_paper};
use hbt_protocol::Scenario;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// One activity for one team: converted, or why not.
#[derive(Clone, Debug, Serialize)]
pub struct Conversion {
    pub activity: String,
    pub team: String,
    /// `None` when converted.
    pub not_expressible: Option<String>,
    /// The reason's class (`predicate covered`, `nesting`, ...).
    pub class: Option<String>,
    /// Goal literals after expansion.
    pub goal_literals: usize,
    /// The families of household work its goal asks for (see [`families`]).
    pub families: Vec<String>,
}

/// The families of household work a goal asks for, from its literals:
/// cleaning (`not covered`), spreading (`covered`), cooking (`cooked`,
/// `hot`), freezing, filling (`filled`, `contains`, `saturated`),
/// switching (`toggled_on`), folding, hanging (`attached`, `draped`,
/// `overlaid`); a goal of places alone (`on`, `closed`) is pick and place.
/// (Recipes, what a recipe of several inputs makes, are told by the
/// scenario's objects: see `convert_all`.)
pub fn families(goal: &[String]) -> Vec<String> {
    let mut out: Vec<&str> = Vec::new();
    for g in goal {
        let (positive, atom) = match g.strip_prefix("not ") {
            Some(a) => (false, a),
            None => (true, g.as_str()),
        };
        let pred = atom.split('(').next().unwrap_or("");
        let family = match pred {
            "covered" if positive => "spreading",
            "covered" => "cleaning",
            "cooked" | "hot" => "cooking",
            "frozen" => "freezing",
            "filled" | "contains" | "saturated" => "filling",
            "toggled_on" => "switching",
            "folded" => "folding",
            "attached" | "draped" | "overlaid" => "hanging",
            _ => continue,
        };
        if !out.contains(&family) {
            out.push(family);
        }
    }
    if out.is_empty() {
        out.push("pick and place");
    }
    out.sort();
    out.into_iter().map(str::to_string).collect()
}

/// The activities each team can run, and every conversion's outcome.
pub struct Converted {
    pub suites: BTreeMap<Team, Vec<Scenario>>,
    pub conversions: Vec<Conversion>,
}

/// Converts the activities of `dir` (an `activity_definitions/` folder), all
/// or those named in `only`, for each team.
pub fn convert_all(dir: &Path, kb: &Knowledge, teams: &[Team], only: &[String]) -> anyhow::Result<Converted> {
    use anyhow::Context;
    let all = activities(dir).with_context(|| format!("reading {}", dir.display()))?;
    for name in only {
        if !all.iter().any(|a| &a.name == name) {
            anyhow::bail!("{}: no activity `{name}`", dir.display());
        }
    }
    let mut suites: BTreeMap<Team, Vec<Scenario>> = BTreeMap::new();
    let mut conversions = Vec::new();
    for a in all.iter().filter(|a| only.is_empty() || only.contains(&a.name)) {
        // A file that does not read is counted, with its error, for every team.
        let problem = read_problem(&a.path);
        for &team in teams {
            let mut row = Conversion {
                activity: a.name.clone(),
                team: team.scenario().into(),
                not_expressible: None,
                class: None,
                goal_literals: 0,
                families: Vec::new(),
            };
            let converted = match &problem {
                Ok(p) => scenario(p, kb, team),
                Err(e) => {
                    row.not_expressible = Some(e.to_string());
                    row.class = Some("unreadable file".into());
                    conversions.push(row);
                    continue;
                }
            };
            match converted {
                Ok(s) => {
                    row.goal_literals = s.goal.len();
                    let goal: Vec<String> = s.goal.iter().map(|l| s.domain.fmt_lit(l)).collect();
                    row.families = families(&goal);
                    // What a recipe of several inputs makes (team B).
                    let recipes = s.domain.type_id("recipe");
                    if recipes.is_some_and(|t| s.domain.objects_of(t).next().is_some()) {
                        row.families.push("recipes".into());
                        row.families.sort();
                    }
                    suites.entry(team).or_default().push(s);
                }
                Err(ActivityError::NotExpressible(e)) => {
                    row.not_expressible = Some(e.reason.clone());
                    row.class = Some(e.class.clone());
                }
                Err(e) => return Err(e.into()),
            }
            conversions.push(row);
        }
    }
    Ok(Converted { suites, conversions })
}

/// `n` names drawn without replacement by a seeded shuffle (SplitMix64),
/// in their original order.
pub fn sample(names: &[String], n: usize, seed: u64) -> Vec<String> {
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let mut idx: Vec<usize> = (0..names.len()).collect();
    for i in (1..idx.len()).rev() {
        let j = (next() % (i as u64 + 1)) as usize;
        idx.swap(i, j);
    }
    idx.truncate(n);
    idx.sort();
    idx.into_iter().map(|i| names[i].clone()).collect()
}

/// What `hbt bench behavior` runs.
#[derive(Clone, Debug)]
pub struct BehaviorOptions {
    /// hbt and the optimum (and `hbt-llm` with an LLM) on every expressible
    /// activity; MCTS only on the sample.
    pub bench: BenchOptions,
    pub sample_size: usize,
    pub sample_seed: u64,
    /// MCTS on the sample.
    pub mcts: bool,
}

/// Everything the bench measured.
#[derive(Serialize)]
pub struct BehaviorReport {
    pub conversions: Vec<Conversion>,
    /// Per team, the sampled activities.
    pub sample: BTreeMap<String, Vec<String>>,
    pub records: Vec<PaperRun>,
}

/// Runs the bench over converted suites.
pub fn run_behavior(
    converted: Converted,
    opts: &BehaviorOptions,
    progress: &mut (dyn FnMut(usize, usize, &PaperRun) + Send),
) -> BehaviorReport {
    let mut sample_of = BTreeMap::new();
    let mut sampled_suites = Vec::new();
    for (team, suite) in &converted.suites {
        let names: Vec<String> = suite.iter().map(|s| activity_of(s).to_string()).collect();
        let chosen = sample(&names, opts.sample_size, opts.sample_seed);
        sampled_suites.push(
            suite
                .iter()
                .filter(|s| chosen.iter().any(|c| c == activity_of(s)))
                .cloned()
                .collect::<Vec<_>>(),
        );
        sample_of.insert(team.scenario().to_string(), chosen);
    }
    let suites: Vec<Vec<Scenario>> = converted.suites.into_values().collect();
    // The optimum of an activity whose start no seed changes (one floor) is
    // the same in every trial: searched once, its record given to each.
    let optimal = opts.bench.methods.contains(&Method::Optimal);
    let others = BenchOptions {
        methods: opts
            .bench
            .methods
            .iter()
            .copied()
            .filter(|m| *m != Method::Optimal)
            .collect(),
        ..opts.bench.clone()
    };
    let mut records = run_paper(&suites, &others, progress);
    if optimal {
        let (fixed, drawn): (Vec<Vec<Scenario>>, Vec<Vec<Scenario>>) = suites
            .iter()
            .map(|suite| {
                let (f, d): (Vec<Scenario>, Vec<Scenario>) =
                    suite.iter().cloned().partition(|s| s.randomize.is_empty());
                (f, d)
            })
            .unzip();
        let once = BenchOptions {
            methods: vec![Method::Optimal],
            trials: opts.bench.trials.min(1),
            ..opts.bench.clone()
        };
        for r in run_paper(&fixed, &once, progress) {
            for trial in 0..opts.bench.trials {
                let mut copy = r.clone();
                copy.trial = trial;
                copy.seed = trial as u64;
                records.push(copy);
            }
        }
        let every = BenchOptions {
            methods: vec![Method::Optimal],
            ..opts.bench.clone()
        };
        records.extend(run_paper(&drawn, &every, progress));
    }
    if opts.mcts {
        let mcts = BenchOptions {
            methods: vec![Method::Mcts],
            ..opts.bench.clone()
        };
        records.extend(run_paper(&sampled_suites, &mcts, progress));
    }
    BehaviorReport {
        conversions: converted.conversions,
        sample: sample_of,
        records,
    }
}

fn activity_of(s: &Scenario) -> &str {
    s.name.split_once('/').map_or(s.name.as_str(), |(_, a)| a)
}

/// One team's figures over the whole set.
#[derive(Clone, Debug, Serialize)]
pub struct TeamFigures {
    pub team: String,
    pub activities: usize,
    pub expressible: usize,
    /// Expressible activities whose every trial the optimum solved exactly.
    pub optimum_solved: usize,
    /// ... of which hbt solved every trial.
    pub hbt_solved: usize,
    /// Activities where the search gave up on some trial (a lower bound).
    pub optimum_bounded: usize,
    /// Activities the optimum proved impossible for this team.
    pub impossible: usize,
    /// Mean ticks over the trials both solved, hbt and optimum.
    pub hbt_as: Option<f64>,
    pub optimal_as: Option<f64>,
    /// hbt's ticks over the optimum's, summed over those runs.
    pub hbt_over_optimal: Option<f64>,
    /// Activities hbt failed on a trial that the optimum solved.
    pub hbt_failures: Vec<String>,
}

/// Per team, from the records.
pub fn figures(report: &BehaviorReport) -> Vec<TeamFigures> {
    let teams: std::collections::BTreeSet<String> =
        report.conversions.iter().map(|c| c.team.clone()).collect();
    teams
        .into_iter()
        .map(|team| figures_of(report, &team, team.clone(), &|_| true))
        .collect()
}

/// Per team and family of work (an activity counts in each of its
/// families; `team` reads `B/cleaning`): the expressible activities only.
pub fn family_figures(report: &BehaviorReport) -> Vec<TeamFigures> {
    let mut keys: std::collections::BTreeSet<(String, String)> = std::collections::BTreeSet::new();
    for c in &report.conversions {
        for f in &c.families {
            keys.insert((c.team.clone(), f.clone()));
        }
    }
    keys.into_iter()
        .map(|(team, family)| {
            figures_of(report, &team, format!("{team}/{family}"), &|c: &Conversion| {
                c.families.contains(&family)
            })
        })
        .collect()
}

fn figures_of(
    report: &BehaviorReport,
    team: &str,
    label: String,
    keep: &dyn Fn(&Conversion) -> bool,
) -> TeamFigures {
    {
        let rows: Vec<&Conversion> = report
            .conversions
            .iter()
            .filter(|c| c.team == team && keep(c))
            .collect();
        let expressible: Vec<&str> = rows
            .iter()
            .filter(|c| c.not_expressible.is_none())
            .map(|c| c.activity.as_str())
            .collect();
        let runs = |a: &str, m: Method| -> Vec<&PaperRun> {
            report
                .records
                .iter()
                .filter(|r| r.scenario == team && r.task == a && r.method == m)
                .collect()
        };
        let mut f = TeamFigures {
            team: label,
            activities: rows.len(),
            expressible: expressible.len(),
            optimum_solved: 0,
            hbt_solved: 0,
            optimum_bounded: 0,
            impossible: 0,
            hbt_as: None,
            optimal_as: None,
            hbt_over_optimal: None,
            hbt_failures: Vec::new(),
        };
        let (mut h_sum, mut o_sum, mut n) = (0u64, 0u64, 0u64);
        for a in &expressible {
            let opt = runs(a, Method::Optimal);
            let hbt = runs(a, Method::Hbt);
            let bounded = opt.iter().any(|r| r.note.contains("lower bound"));
            if bounded {
                f.optimum_bounded += 1;
            }
            if opt.is_empty() {
                continue;
            }
            if opt.iter().all(|r| !r.success) {
                f.impossible += 1;
                continue;
            }
            if bounded || !opt.iter().all(|r| r.success) {
                continue;
            }
            f.optimum_solved += 1;
            if !hbt.is_empty() && hbt.iter().all(|r| r.success) {
                f.hbt_solved += 1;
            } else {
                f.hbt_failures.push(a.to_string());
            }
            for o in &opt {
                if let (Some(ot), Some(h)) = (
                    o.ticks,
                    hbt.iter().find(|h| h.trial == o.trial).and_then(|h| h.ticks),
                ) {
                    h_sum += h;
                    o_sum += ot;
                    n += 1;
                }
            }
        }
        if n > 0 {
            f.hbt_as = Some(h_sum as f64 / n as f64);
            f.optimal_as = Some(o_sum as f64 / n as f64);
            f.hbt_over_optimal = (o_sum > 0).then(|| h_sum as f64 / o_sum as f64);
        }
        f
    }
}

/// Why activities are not expressible: per team, each class with its count
/// and a first example, most frequent first.
pub fn reasons(conversions: &[Conversion]) -> Vec<(String, String, usize, String)> {
    let mut m: BTreeMap<(String, String), (usize, String)> = BTreeMap::new();
    for c in conversions {
        if let (Some(class), Some(reason)) = (&c.class, &c.not_expressible) {
            let e = m
                .entry((c.team.clone(), class.clone()))
                .or_insert((0, format!("{}: {reason}", c.activity)));
            e.0 += 1;
        }
    }
    let mut v: Vec<(String, String, usize, String)> =
        m.into_iter().map(|((t, c), (n, ex))| (t, c, n, ex)).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0).then(b.2.cmp(&a.2)).then(a.1.cmp(&b.1)));
    v
}

/// The figures as a text table.
pub fn figures_table(f: &[TeamFigures]) -> String {
    let mut out = String::from(
        "team              activities  expressible  optimum solves  hbt solves  bounded  impossible  AS hbt  AS optimal  hbt/optimal\n",
    );
    let fmt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
    for t in f {
        out.push_str(&format!(
            "{:<16}  {:>10}  {:>11}  {:>14}  {:>10}  {:>7}  {:>10}  {:>6}  {:>10}  {:>11}\n",
            t.team,
            t.activities,
            t.expressible,
            t.optimum_solved,
            t.hbt_solved,
            t.optimum_bounded,
            t.impossible,
            fmt(t.hbt_as),
            fmt(t.optimal_as),
            fmt(t.hbt_over_optimal)
        ));
    }
    out
}
