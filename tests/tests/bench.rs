//! A small subset of the paper benchmark: one task per scenario. hbt succeeds,
//! the optimum is never above hbt, MCTS repeats itself for a seed.

use hbt_baselines::MctsConfig;
use hbt_bench::{BenchOptions, Method, paper::run_one};
use std::sync::Arc;

fn task(suite: usize, name: &str) -> Arc<hbt_protocol::Scenario> {
    let suites = hbt_deploy::builtin::paper_suites().expect("the built-in suites load");
    assert_eq!(suites.len(), 3);
    for s in &suites {
        assert_eq!(s.len(), 20, "20 tasks per scenario");
    }
    Arc::new(
        suites[suite]
            .iter()
            .find(|s| s.name.ends_with(&format!("/{name}")))
            .expect("task")
            .clone(),
    )
}

fn opts() -> BenchOptions {
    BenchOptions {
        methods: vec![],
        trials: 1,
        mcts: MctsConfig {
            rollouts: 100,
            ..MctsConfig::default()
        },
        disturb: false,
        tasks: vec![],
        distributed: None,
        llm: None,
        optimal_budget: hbt_baselines::MAX_EXPANSIONS,
    }
}

#[test]
fn one_task_per_scenario() {
    for (suite, name) in [(0, "T4"), (1, "T3"), (2, "T2")] {
        let s = task(suite, name);
        for trial in 0..1 {
            let hbt = run_one(&s, trial, Method::Hbt, &opts());
            let opt = run_one(&s, trial, Method::Optimal, &opts());
            assert!(hbt.success, "{}: {}", s.name, hbt.note);
            assert!(
                opt.success && opt.note.is_empty(),
                "{}: the optimum is exact here: {}",
                s.name,
                opt.note
            );
            assert!(
                opt.ticks <= hbt.ticks,
                "{}: optimal {:?} ticks, hbt {:?}",
                s.name,
                opt.ticks,
                hbt.ticks
            );
            assert!(
                opt.actions <= hbt.actions,
                "{}: optimal {:?} actions, hbt {:?}",
                s.name,
                opt.actions,
                hbt.actions
            );
            let m1 = run_one(&s, trial, Method::Mcts, &opts());
            let m2 = run_one(&s, trial, Method::Mcts, &opts());
            assert_eq!(
                (m1.success, m1.ticks, m1.actions),
                (m2.success, m2.ticks, m2.actions),
                "{}: MCTS is seeded",
                s.name
            );
            if m1.success {
                assert!(opt.ticks <= m1.ticks);
            }
        }
    }
}

#[test]
fn llm_methods_are_listed_as_skipped() {
    let r = run_one(&task(0, "T1"), 0, Method::HbtLlm, &opts());
    assert!(!r.success);
    assert!(r.note.starts_with("skipped: no LLM"), "{}", r.note);
}

#[test]
fn the_paper_suites_need_their_robot_kinds() {
    // Tasks marked as needing the drone cannot be done without it: removing
    // the drone's basket load makes them impossible for the rest of the team.
    let s = task(1, "T9");
    let d = &s.domain;
    assert!(s.goal.iter().any(|g| d.fmt_lit(g) == "on(parcel, kitchen_table)"));
    let r = run_one(&s, 0, Method::Hbt, &opts());
    assert!(r.delegations >= 1, "the drone is asked for help: {r:?}");
}

#[test]
fn conflicting_preconditions_are_ordered_when_the_extension_is_built() {
    // S1/T12: the apple into the closed cabinet. Opening needs an empty hand,
    // which holding the apple would take: the extension opens the cabinet
    // first (the obstacle is hoisted), so nothing has to be moved at run
    // time and the dog needs the optimal 6 actions.
    let s = task(0, "T12");
    let d = s.domain.clone();
    let mut moved = false;
    let r =
        hbt_deploy::mission::run_in_process(s, &hbt_deploy::mission::MissionOptions::default(), &mut |e| {
            if let hbt_protocol::Event::LocalExtension {
                moved_before: Some(_),
                ..
            } = e
            {
                moved = true;
            }
        })
        .unwrap();
    assert!(r.success, "{}", r.reason);
    assert!(!moved, "no branch had to move");
    let order: Vec<String> = r.completed.iter().map(|(_, a)| d.fmt_action(a)).collect();
    assert_eq!(r.actions, 6, "{order:?}");
    let at = |name: &str| order.iter().position(|a| a.contains(name)).unwrap();
    assert!(at("Open(cabinet)") < at("Grab(apple"), "{order:?}");
}

#[test]
fn distributed_hbt_gives_the_in_process_result() {
    let s = task(2, "T10");
    let inproc = run_one(&s, 1, Method::Hbt, &opts());
    let dist = run_one(
        &s,
        1,
        Method::Hbt,
        &BenchOptions {
            distributed: Some(hbt_tests::hbt_binary()),
            ..opts()
        },
    );
    assert!(inproc.success && dist.success, "{} / {}", inproc.note, dist.note);
    assert_eq!(
        (inproc.ticks, inproc.actions, inproc.delegations),
        (dist.ticks, dist.actions, dist.delegations)
    );
}

#[test]
fn tasks_really_need_the_kinds_they_name() {
    let suites = hbt_deploy::builtin::paper_suites().unwrap();
    let mut needing = [0usize; 3];
    for (i, suite) in suites.iter().enumerate() {
        for s in suite {
            let d = &s.domain;
            let sim = hbt_sim::Sim::new(Arc::new(s.clone()), 0);
            let planner = hbt_planning::Planner::with_statics(d.clone(), &sim.statics()).unwrap();
            assert!(
                planner.relaxed_reachable_without(sim.state(), &s.goal, &[]),
                "{} is solvable",
                s.name
            );
            for kind in &s.needs {
                let without: Vec<hbt_protocol::RobotIdx> = (0..d.robots.len() as u16)
                    .map(hbt_protocol::RobotIdx)
                    .filter(|r| &d.kinds[d.robots[r.index()].kind].name == kind)
                    .collect();
                assert!(
                    !planner.relaxed_reachable_without(sim.state(), &s.goal, &without),
                    "{} says it needs the {kind}, but the others can do it",
                    s.name
                );
            }
            needing[i] += !s.needs.is_empty() as usize;
        }
    }
    assert_eq!(needing[0], 0);
    assert!(
        needing[1] >= 10 && needing[2] >= 10,
        "a good share needs the extra kinds: {needing:?}"
    );
}

#[test]
fn the_optimum_is_exact_where_one_robot_must_do_all_the_work() {
    // S2 T20: three items to carry, and only the dog can carry them (the
    // drone lands only what it has loaded): 4 actions an item, one a tick.
    // h_max alone proved 6 ticks within the budget; LM-cut's per-robot
    // landmarks prove the 12 a hand count gives, and hbt takes as many.
    let s = task(1, "T20");
    let opt = run_one(&s, 0, Method::Optimal, &opts());
    assert!(opt.success && opt.note.is_empty(), "exact: {}", opt.note);
    assert_eq!(opt.ticks, Some(12));
    let hbt = run_one(&s, 0, Method::Hbt, &opts());
    assert_eq!(hbt.ticks, Some(12));
}

/// `hbt bench scenarios` on files a user has: every scenario run by each
/// method asked for, the tables printed and the report written. The
/// shipped café takes hbt 6 ticks and the optimum 6; the rooftop parcel 6
/// both.
#[test]
fn bench_scenarios_runs_a_users_files_with_the_methods_asked_for() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["bench", "scenarios"])
        .arg(root.join("deploy/scenarios/cafe.toml"))
        .arg(root.join("deploy/scenarios/rooftop_parcel.toml"))
        .args(["--methods", "hbt,optimal", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    for f in [
        "records.json",
        "summary.json",
        "records.csv",
        "chart.svg",
        "index.html",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} not written: {stderr}");
    }
    let records: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("records.json")).unwrap()).unwrap();
    let ticks = |task: &str, method: &str| {
        let r = records
            .iter()
            .find(|r| r["task"] == task && r["method"] == method)
            .unwrap_or_else(|| panic!("no {method} run of {task}: {records:?}"));
        assert_eq!(r["success"], true, "{r}");
        r["ticks"].as_u64().unwrap()
    };
    assert_eq!(records.len(), 4);
    for task in ["cafe", "rooftop_parcel"] {
        assert_eq!(ticks(task, "hbt"), 6, "{task}");
        assert_eq!(ticks(task, "optimal"), 6, "{task}");
    }

    // A scenario named with a folder ("mine/cafe", as `hbt import bddl`
    // names its "B/cook_a_ham") still gets its tree pictures.
    let cafe = std::fs::read_to_string(root.join("deploy/scenarios/cafe.toml")).unwrap();
    let named = dir.path().join("named.toml");
    std::fs::write(
        &named,
        cafe.replacen("name = \"cafe\"", "name = \"mine/cafe\"", 1),
    )
    .unwrap();
    let out_named = dir.path().join("named");
    let o = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["bench", "scenarios"])
        .arg(&named)
        .arg("--out")
        .arg(&out_named)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pictures: Vec<String> = std::fs::read_dir(out_named.join("trees"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        pictures
            .iter()
            .any(|f| f.contains("mine_cafe") && f.ends_with("_arm.svg")),
        "{pictures:?}"
    );

    // A file that is not there is named, and nothing runs.
    let missing = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["bench", "scenarios", "no_such_world.toml"])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("no_such_world.toml: cannot read"));
}

/// `hbt bench random --world NAME` runs the named world again and writes it
/// as a COHERENT task and a scenario that `hbt run` takes; a name that is
/// none is refused with the form names take.
#[test]
fn bench_random_writes_a_named_world_that_runs() {
    let dir = tempfile::tempdir().unwrap();
    let name = "random_r2_d2_q0_a0_o2_g2_s17659635027506998374";
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["bench", "random", "--world", name, "--max-ratio", "1.0", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // 8 ticks against the optimum's 6: at fault under a ratio of 1.0, so
    // written out, and the exit says so.
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let scenario = dir.path().join(format!("coherent_{name}_t0.toml"));
    assert!(dir.path().join(format!("{name}.json")).is_file(), "{stderr}");
    assert!(scenario.is_file(), "{stderr}");
    let run = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["run", "--in-process", "-q", "--json"])
        .arg(&scenario)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));

    let bad = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["bench", "random", "--world", "random_r2"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--world random_r2: not a world's name"));
}
