//! `hbt bench behavior`: BEHAVIOR-1K's activities for the paper's teams.

use crate::bench::Progress;
use anyhow::Context;
use hbt_bench::behavior::{self, BehaviorOptions, Knowledge, Team};
use hbt_bench::{BenchOptions, Method, output};
use std::path::PathBuf;

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BehaviorMethod {
    Hbt,
    Optimal,
    Mcts,
}

#[derive(clap::Args)]
pub struct BehaviorArgs {
    /// The `bddl` package's folder (holding activity_definitions/ and
    /// generated_data/): `python3 -c 'import bddl, os; print(os.path.dirname(bddl.__file__))'`.
    #[arg(long, env = "HBT_BDDL")]
    pub bddl: PathBuf,
    /// Comma-separated: S1 (a quadruped), S2 (+ a drone), S3 (+ an arm), B
    /// (BEHAVIOR's mobile manipulator), B+S3 (the manipulator with the
    /// paper's three).
    #[arg(long, value_delimiter = ',', default_value = "S1,S2,S3,B")]
    pub teams: Vec<Team>,
    /// Only these activities (comma-separated names).
    #[arg(long, value_delimiter = ',')]
    pub activities: Vec<String>,
    /// Seeded trials per activity and method (the seed draws where the
    /// quadruped starts when the activity has several floors).
    #[arg(long, default_value_t = 5)]
    pub trials: u32,
    /// Activities per team in the sample (Tables III and IV, and MCTS).
    #[arg(long, default_value_t = 20)]
    pub sample: usize,
    /// The sample's seed.
    #[arg(long, default_value_t = 0)]
    pub sample_seed: u64,
    /// Comma-separated: hbt and optimal run on every expressible activity,
    /// mcts on the sample only.
    #[arg(long, value_delimiter = ',', default_value = "hbt,optimal,mcts")]
    pub methods: Vec<BehaviorMethod>,
    /// States the optimal search may expand per measure and activity; past
    /// it the run reports the lower bound proved. Smaller than `hbt bench
    /// paper`'s 250 000: with it the largest activities take minutes each
    /// (the whole bench takes about 15 minutes on 2 cores at 5 000).
    #[arg(long, default_value_t = 5_000)]
    pub optimal_budget: usize,
    #[command(flatten)]
    pub mcts: crate::bench::MctsArgs,
    /// Write behavior.json (conversions, the sample, every run), figures.json,
    /// families.json, records.csv, sample.html, chart.svg and reasons.csv here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn bench_behavior(a: BehaviorArgs) -> anyhow::Result<bool> {
    let dir = behavior::activity_dir(&a.bddl);
    let kb = Knowledge::read(&Knowledge::beside(&dir))?;
    let t0 = std::time::Instant::now();
    let converted = behavior::convert_all(&dir, &kb, &a.teams, &a.activities)?;
    eprintln!(
        "converted {} activities x {} teams in {:.1} s",
        converted.conversions.len() / a.teams.len().max(1),
        a.teams.len(),
        t0.elapsed().as_secs_f64()
    );
    let opts = BehaviorOptions {
        bench: BenchOptions {
            methods: a
                .methods
                .iter()
                .filter_map(|m| match m {
                    BehaviorMethod::Hbt => Some(Method::Hbt),
                    BehaviorMethod::Optimal => Some(Method::Optimal),
                    BehaviorMethod::Mcts => None,
                })
                .collect(),
            trials: a.trials,
            mcts: a.mcts.config(),
            disturb: false,
            tasks: Vec::new(),
            distributed: None,
            llm: None,
            optimal_budget: a.optimal_budget,
        },
        sample_size: a.sample,
        sample_seed: a.sample_seed,
        mcts: a.methods.contains(&BehaviorMethod::Mcts),
    };
    let mut bar = Progress::default();
    let report = behavior::run_behavior(converted, &opts, &mut |done, total, r| {
        bar.report_run(done, total, r)
    });
    bar.finish();
    eprintln!(
        "{} runs in {:.1} s",
        report.records.len(),
        t0.elapsed().as_secs_f64()
    );

    // The paper's tables for the sample.
    let sampled: Vec<hbt_bench::PaperRun> = report
        .records
        .iter()
        .filter(|r| {
            report
                .sample
                .get(&r.scenario)
                .is_some_and(|s| s.contains(&r.task))
        })
        .cloned()
        .collect();
    let summary = output::summarize(&sampled);
    let (iv, iii) = (output::table_iv(&sampled), output::table_iii(&summary));
    for (team, names) in &report.sample {
        println!("{team} sample (seed {}): {}", a.sample_seed, names.join(", "));
    }
    println!("{iv}");
    println!("{iii}");
    let figures = behavior::figures(&report);
    println!(
        "Every expressible activity (hbt and the optimum, {} trials):",
        a.trials
    );
    print!("{}", behavior::figures_table(&figures));
    let families = behavior::family_figures(&report);
    println!("By family of work (an activity counts in each of its families):");
    print!("{}", behavior::figures_table(&families));
    for f in &figures {
        if !f.hbt_failures.is_empty() {
            println!(
                "{}: hbt failed where the optimum succeeds: {}",
                f.team,
                f.hbt_failures.join(", ")
            );
        }
    }
    println!("Not expressible, by reason:");
    let reasons = behavior::reasons(&report.conversions);
    for (team, class, n, example) in &reasons {
        println!("  {team} {n:>4}  {class}  (e.g. {example})");
    }
    if let Some(dir) = a.out {
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let write = |name: &str, text: String| {
            std::fs::write(dir.join(name), text)
                .with_context(|| format!("cannot write {}", dir.join(name).display()))
        };
        write("behavior.json", serde_json::to_string_pretty(&report)?)?;
        write("figures.json", serde_json::to_string_pretty(&figures)?)?;
        write("families.json", serde_json::to_string_pretty(&families)?)?;
        write("records.csv", output::csv(&report.records))?;
        write("chart.svg", output::svg(&summary))?;
        write("sample.html", output::html_report(&iii, &iv, &[]))?;
        write(
            "reasons.csv",
            output::csv_text(
                &["team", "class", "count", "example"],
                reasons
                    .iter()
                    .map(|(t, c, n, e)| vec![t.clone(), c.clone(), n.to_string(), e.clone()]),
            ),
        )?;
        println!(
            "wrote behavior.json, figures.json, families.json, records.csv, chart.svg, sample.html and reasons.csv to {}",
            dir.display()
        );
    }
    Ok(true)
}
