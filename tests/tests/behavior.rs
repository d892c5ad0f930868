//! BEHAVIOR-1K's activities as hbt scenarios (`hbt import bddl`,
//! `hbt bench behavior`): our own activity files in the `bddl` package's
//! format (`tests/fixtures/behavior/bddl/`), each a case of the conversion,
//! and the real package's 1016 activities, which `.ci/run` installs into
//! `.venv` (`pip install --no-deps bddl==3.6.0`: only its files are read).

use hbt_bench::behavior::{self, BehaviorOptions, Knowledge, Team};
use hbt_bench::{BenchOptions, Method, PaperRun};
use hbt_tests::hbt_binary;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/behavior/bddl")
}

fn options(trials: u32) -> BehaviorOptions {
    BehaviorOptions {
        bench: BenchOptions {
            methods: vec![Method::Hbt, Method::Optimal],
            trials,
            mcts: Default::default(),
            disturb: false,
            tasks: Vec::new(),
            distributed: None,
            llm: None,
            optimal_budget: hbt_baselines::MAX_EXPANSIONS,
        },
        sample_size: 20,
        sample_seed: 0,
        mcts: false,
    }
}

fn runs<'a>(records: &'a [PaperRun], team: &str, activity: &str, m: Method) -> Vec<&'a PaperRun> {
    records
        .iter()
        .filter(|r| r.scenario == team && r.task == activity && r.method == m)
        .collect()
}

#[test]
fn each_case_converts_as_decided_and_hbt_matches_the_optimum() {
    let dir = behavior::activity_dir(&fixtures());
    let kb = Knowledge::read(&Knowledge::beside(&dir)).unwrap();
    let converted = behavior::convert_all(&dir, &kb, &Team::ALL, &[]).unwrap();
    let report = behavior::run_behavior(converted, &options(2), &mut |_, _, _| {});

    // What cannot be expressed says why, with the line at fault.
    let why = |activity: &str| {
        report
            .conversions
            .iter()
            .find(|c| c.activity == activity && c.team == "S1")
            .and_then(|c| Some((c.class.clone()?, c.not_expressible.clone()?)))
    };
    let (class, reason) = why("cooking_an_egg").expect("cooked is refused");
    assert_eq!(class, "predicate cooked");
    assert!(reason.starts_with("line 18: `cooked`"), "{reason}");
    let (class, reason) = why("boxing_and_storing").expect("nesting is refused");
    assert_eq!(class, "nesting", "{reason}");
    let (class, reason) = why("opening_the_bin").expect("an ashcan does not open");
    assert_eq!(
        (class.as_str(), reason.as_str()),
        ("cannot open", "line 14: `ashcan_1` cannot be opened")
    );
    assert!(why("pairing_socks").is_none());

    for team in ["S1", "S2", "S3"] {
        for activity in ["stocking_the_pantry", "pairing_socks", "shelving_a_book"] {
            let opt = runs(&report.records, team, activity, Method::Optimal);
            let hbt = runs(&report.records, team, activity, Method::Hbt);
            assert_eq!((opt.len(), hbt.len()), (2, 2), "{team} {activity}");
            for (o, h) in opt.iter().zip(&hbt) {
                // The quadruped alone never reaches the shelf; with the
                // drone the book comes by air.
                let possible = !(team == "S1" && activity == "shelving_a_book");
                assert_eq!(o.success, possible, "{team} {activity}: {}", o.note);
                assert_eq!(h.success, possible, "{team} {activity}: {}", h.note);
                assert_eq!(h.ticks, o.ticks, "{team} {activity} trial {}", h.trial);
            }
        }
    }
    // A closed container and the objects far from it: the robot must open
    // it before its hands are full (and, for the tool kit, close it after
    // the last tool is in). These livelocked before: the dog grabbed first,
    // then put down to open. hbt solves what the optimum solves, within two
    // ticks of it.
    for team in ["S1", "S2", "S3"] {
        for activity in ["storing_spare_batteries", "packing_the_tool_kit"] {
            let opt = runs(&report.records, team, activity, Method::Optimal);
            let hbt = runs(&report.records, team, activity, Method::Hbt);
            assert_eq!((opt.len(), hbt.len()), (2, 2), "{team} {activity}");
            for (o, h) in opt.iter().zip(&hbt) {
                // The batteries are on a high shelf: only the arm reaches it.
                let possible = team == "S3" || activity == "packing_the_tool_kit";
                assert_eq!(o.success, possible, "{team} {activity}: {}", o.note);
                assert_eq!(h.success, possible, "{team} {activity}: {}", h.note);
                if possible {
                    let (h_ticks, o_ticks) = (h.ticks.unwrap(), o.ticks.unwrap());
                    assert!(
                        h_ticks <= o_ticks + 2,
                        "{team} {activity}: {h_ticks} against {o_ticks}"
                    );
                }
            }
        }
    }
    let figures = behavior::figures(&report);
    let s1 = figures.iter().find(|f| f.team == "S1").unwrap();
    assert_eq!(
        (
            s1.activities,
            s1.expressible,
            s1.optimum_solved,
            s1.hbt_solved,
            s1.impossible
        ),
        (8, 5, 3, 3, 2)
    );
    assert_eq!(s1.hbt_over_optimal, Some(1.0));
}

#[test]
fn quantifiers_expand_over_the_objects_and_choices_fit_together() {
    let dir = behavior::activity_dir(&fixtures());
    let kb = Knowledge::read(&Knowledge::beside(&dir)).unwrap();
    let p = behavior::read_problem(&dir.join("pairing_socks/problem0.bddl")).unwrap();
    let c = behavior::convert(&p, &kb, Team::Quadruped, None).unwrap();
    // forpairs: each sock beside its own shoe; forn (2): the two shoes
    // already on the floor stay (they become places); or: the hamper.
    assert_eq!(
        c.goal,
        [
            "on(shoe_3, hamper_1)",
            "on(sock_1, shoe_1_side)",
            "on(sock_2, shoe_2_side)"
        ]
    );
    let p = behavior::read_problem(&dir.join("stocking_the_pantry/problem0.bddl")).unwrap();
    let c = behavior::convert(&p, &kb, Team::QuadrupedDroneArm, None).unwrap();
    // exists: the first cabinet for both cans (no choice contradicts);
    // forall not open: every cabinet closed, as it starts.
    assert_eq!(
        c.goal,
        [
            "closed(cabinet_1)",
            "closed(cabinet_2)",
            "on(can_1, cabinet_1)",
            "on(can_2, cabinet_1)"
        ]
    );
    assert!(c.text.contains("\"closed(cabinet_1)\""), "{}", c.text);
    assert!(
        c.text.contains("\"at(dog, floor_2)\""),
        "the agent's floor: {}",
        c.text
    );
    assert!(c.text.contains("\"reaches(arm, countertop_1)\""), "{}", c.text);
    // The water the can holds is a substance: not an object here.
    assert!(!c.text.contains("water"), "{}", c.text);
}

#[test]
fn hbt_import_bddl_writes_scenarios_that_run_and_names_what_is_wrong() {
    let out = tempfile::tempdir().unwrap();
    let o = hbt_tests::hbt_ok(&[
        "import".as_ref(),
        "bddl".as_ref(),
        "stocking_the_pantry".as_ref(),
        "--bddl".as_ref(),
        fixtures().as_os_str(),
        "--team".as_ref(),
        "S1".as_ref(),
        "--out".as_ref(),
        out.path().as_os_str(),
    ]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("S1-stocking_the_pantry.toml"));
    let file = out.path().join("S1-stocking_the_pantry.toml");
    let r = hbt_tests::run_json(&["run", file.to_str().unwrap(), "--in-process", "--json"]);
    assert_eq!(r["success"], true, "{r}");

    let fail = |args: &[&str]| {
        let o = std::process::Command::new(hbt_binary())
            .args(args)
            .output()
            .unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let fx = fixtures();
    let fx = fx.to_str().unwrap();
    let o = out.path().to_str().unwrap();
    let (code, err) = fail(&["import", "bddl", "no_such_activity", "--bddl", fx, "--out", o]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no activity `no_such_activity`"), "{err}");
    let (code, err) = fail(&["import", "bddl", "cooking_an_egg", "--bddl", fx, "--out", o]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("cooking_an_egg: line 18: `cooked`"), "{err}");
    let bad = out.path().join("bad.bddl");
    std::fs::write(
        &bad,
        "(define (problem bad-0)\n  (:objects a.n.01_1 - a.n.01)\n  (:init (ontop a.n.01_1\n",
    )
    .unwrap();
    let (code, err) = fail(&["import", "bddl", bad.to_str().unwrap(), "--bddl", fx, "--out", o]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("bad.bddl: line 3: this `(` is never closed"),
        "{err}"
    );
}

/// The `bddl` package in `.venv` (or `$HBT_BDDL`).
fn bddl_package() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("HBT_BDDL") {
        return Some(PathBuf::from(d));
    }
    let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/lib");
    let found = std::fs::read_dir(&lib).ok().and_then(|d| {
        d.filter_map(Result::ok)
            .map(|e| e.path().join("site-packages/bddl"))
            .find(|p| p.join("activity_definitions").is_dir())
    });
    if found.is_none() {
        let why = "no bddl package in .venv (`.venv/bin/pip install --no-deps bddl==3.6.0`, as .ci/run does) or HBT_BDDL";
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "{why} under CI=true"
        );
        eprintln!("SKIPPED: {why}");
    }
    found
}

#[test]
fn every_behavior_1k_activity_converts_or_says_why() {
    let Some(pkg) = bddl_package() else {
        return;
    };
    let dir = behavior::activity_dir(&pkg);
    let kb = Knowledge::read(&Knowledge::beside(&dir)).unwrap();
    let converted = behavior::convert_all(&dir, &kb, &Team::ALL, &[]).unwrap();
    assert_eq!(converted.conversions.len(), 3 * 1016);
    for c in &converted.conversions {
        match (&c.not_expressible, &c.class) {
            (None, None) => assert!(c.goal_literals > 0, "{}", c.activity),
            (Some(why), Some(class)) => assert!(!why.is_empty() && !class.is_empty()),
            _ => panic!("{c:?}"),
        }
    }
    for (team, suite) in &converted.suites {
        // Every one loaded; as many as the libraries allow (172 with 3.6.0).
        assert!(suite.len() >= 150, "{team:?}: {}", suite.len());
    }
    // hbt on S3's seeded sample: every run ends, and a failure says why.
    let s3: Vec<String> = converted.suites[&Team::QuadrupedDroneArm]
        .iter()
        .map(|s| s.name.split_once('/').unwrap().1.to_string())
        .collect();
    let sample = behavior::sample(&s3, 20, 0);
    assert_eq!(sample.len(), 20);
    assert_eq!(sample, behavior::sample(&s3, 20, 0), "seeded");
    let only = behavior::convert_all(&dir, &kb, &[Team::QuadrupedDroneArm], &sample).unwrap();
    let mut opts = options(1);
    opts.bench.methods = vec![Method::Hbt];
    let report = behavior::run_behavior(only, &opts, &mut |_, _, _| {});
    assert_eq!(report.records.len(), 20);
    for r in &report.records {
        assert!(
            r.success || !r.note.is_empty(),
            "{}: failed without a reason",
            r.task
        );
    }
    // With the arm, every expressible activity is solved (two livelocked
    // until the dog learnt to open a container before its hands are full).
    let all = behavior::convert_all(&dir, &kb, &[Team::QuadrupedDroneArm], &[]).unwrap();
    let report = behavior::run_behavior(all, &opts, &mut |_, _, _| {});
    assert_eq!(report.records.len(), s3.len());
    let failed: Vec<String> = report
        .records
        .iter()
        .filter(|r| !r.success)
        .map(|r| format!("{}: {}", r.task, r.note))
        .collect();
    assert!(failed.is_empty(), "{failed:#?}");

    // Team B, BEHAVIOR's own robot: at least 70 % of the activities, every
    // one left out named with its reason, and hbt solves each it expresses.
    let b = behavior::convert_all(&dir, &kb, &[Team::Manipulator], &[]).unwrap();
    let expressible = b.suites.get(&Team::Manipulator).map_or(0, Vec::len);
    assert!(
        expressible * 100 >= 70 * 1016,
        "team B expresses {expressible} of 1016"
    );
    for c in &b.conversions {
        assert_eq!(c.not_expressible.is_some(), c.class.is_some(), "{c:?}");
    }
    let report = behavior::run_behavior(b, &opts, &mut |_, _, _| {});
    assert_eq!(report.records.len(), expressible);
    // hbt fails only where its reachability analysis proves the goal out of
    // the robot's reach (melted butter wanted in a pot it cannot heat: 3 with
    // 3.6.0), never by a livelock or the tick limit.
    let failed: Vec<String> = report
        .records
        .iter()
        .filter(|r| !r.success)
        .map(|r| format!("{}: {}", r.task, r.note))
        .collect();
    let alone_failed: Vec<String> = report
        .records
        .iter()
        .filter(|r| !r.success)
        .map(|r| r.task.clone())
        .collect();
    assert!(failed.len() <= 3, "{failed:#?}");
    assert!(
        failed.iter().all(|f| f.contains("cannot be completed")),
        "{failed:#?}"
    );

    // B+S3, the manipulator with the paper's three: the same activities,
    // and the team as sure as the robot alone (32 livelocked before goals
    // were put in their reasonable order, see `hbt_coordinator::ordering`,
    // and the robot's extension counted what its preconditions undo).
    let team = behavior::convert_all(&dir, &kb, &[Team::ManipulatorAndPaper], &[]).unwrap();
    assert_eq!(
        team.suites.get(&Team::ManipulatorAndPaper).map_or(0, Vec::len),
        expressible
    );
    let report = behavior::run_behavior(team, &opts, &mut |_, _, _| {});
    // Every activity the robot alone does, the team does too: a failure
    // said to be out of reach is out of reach alone as well (the dog and the
    // manipulator each taking the egg from the other once made
    // `make_muffins` look so).
    let stuck: Vec<String> = report
        .records
        .iter()
        .filter(|r| {
            !r.success && (!r.note.contains("cannot be completed") || !alone_failed.contains(&r.task))
        })
        .map(|r| format!("{}: {}", r.task, r.note))
        .collect();
    assert!(stuck.is_empty(), "{stuck:#?}");
}

fn household() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/behavior/household")
}

/// The household fixtures but the nine pans (`wet_and_oil_nine_pans`):
/// at the default budget the optimum takes a minute to prove its 22 ticks
/// over every order of eighteen goals, so its own test gives it a small
/// budget.
fn household_families() -> Vec<String> {
    let mut out: Vec<String> = std::fs::read_dir(behavior::activity_dir(&household()))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|a| a != "wet_and_oil_nine_pans")
        .collect();
    out.sort();
    out
}

/// Team B, BEHAVIOR's own robot: one case of each family of household work
/// (`tests/fixtures/behavior/household/`), each converted with the
/// knowledge base's facts and solved by hbt within 10 % of the optimum's
/// ticks over the families (101 against 95).
#[test]
fn the_manipulator_cleans_fills_cooks_switches_folds_and_carries_a_full_bowl() {
    let dir = behavior::activity_dir(&household());
    let kb = Knowledge::read(&Knowledge::beside(&dir)).unwrap();
    let converted = behavior::convert_all(&dir, &kb, &[Team::Manipulator], &household_families()).unwrap();
    let text = |activity: &str| {
        let s = converted.suites[&Team::Manipulator]
            .iter()
            .find(|s| s.name == format!("B/{activity}"))
            .unwrap_or_else(|| panic!("{activity} converts"));
        s.init
            .iter()
            .map(|a| s.domain.fmt_atom(a))
            .collect::<Vec<String>>()
    };
    // What the knowledge base says, as facts of the world.
    let apple = text("slice_and_fry_an_apple");
    for fact in [
        "slicer(carving_knife_1)",
        "slices_into(apple_1, half__apple_1)",
        "slices_into(apple_1, half__apple_2)",
    ] {
        assert!(apple.iter().any(|a| a == fact), "{fact}: {apple:?}");
    }
    let water = text("boil_water_in_a_pot");
    assert!(
        water.iter().any(|a| a == "boils_into(water_1, cooked__water_1)"),
        "{water:?}"
    );
    let counter = text("clean_the_counter");
    for fact in [
        "removes(rag_1, dust_1)",
        "removes_soaked(rag_1, stain_1, water_1)",
        "source(sink_1, water_1)",
        "closed(cabinet_1)",
    ] {
        assert!(counter.iter().any(|a| a == fact), "{fact}: {counter:?}");
    }
    let egg = text("fry_an_egg");
    for fact in [
        "heats(stove_1, frying_pan_1)",
        "cookable(egg_1)",
        "colocated(frying_pan_1, stove_1)",
    ] {
        assert!(egg.iter().any(|a| a == fact), "{fact}: {egg:?}");
    }
    // A bowl that receives the apples and is carried is an item and a place.
    let bowl = text("serve_a_bowl_of_apples");
    assert!(bowl.iter().any(|a| a == "on(bowl_1, countertop_1)"), "{bowl:?}");
    let refused = converted
        .conversions
        .iter()
        .find(|c| c.activity == "drain_the_sink")
        .unwrap();
    assert_eq!(refused.class.as_deref(), Some("emptying (filled)"), "{refused:?}");

    let report = behavior::run_behavior(converted, &options(2), &mut |_, _, _| {});
    let (mut h_sum, mut o_sum) = (0, 0);
    for activity in [
        "clean_the_counter",
        "fill_the_bucket",
        "fry_an_egg",
        "light_the_lamp",
        "fold_the_towels",
        "serve_a_bowl_of_apples",
        "water_the_plant",
        "roast_an_oiled_quail",
        "boil_water_in_a_pot",
        "slice_and_fry_an_apple",
        "fry_and_plate_an_egg",
        // Pouring the can over each pot, not dipping each pot into the
        // can: the robot holds the can for the next (6 ticks, was 13).
        "water_three_pots",
        "wipe_the_dust_and_the_stain_off_a_plate",
        "dust_and_oil_a_pan",
        "fold_the_towels_in_the_basket",
        "oil_the_pan_where_it_stands",
    ] {
        let opt = runs(&report.records, "B", activity, Method::Optimal);
        let hbt = runs(&report.records, "B", activity, Method::Hbt);
        assert_eq!((opt.len(), hbt.len()), (2, 2), "{activity}");
        for (o, h) in opt.iter().zip(&hbt) {
            assert!(o.success, "{activity}: the optimum: {}", o.note);
            assert!(h.success, "{activity}: hbt: {}", h.note);
            let (h, o) = (h.ticks.unwrap(), o.ticks.unwrap());
            // Slicing the apple in the pan, after carrying it there, takes
            // the optimum 11 ticks; hbt slices it on its board (14).
            assert!(h <= o + 3, "{activity}: {h} ticks against {o}");
            h_sum += h;
            o_sum += o;
        }
    }
    assert!(
        h_sum * 100 <= o_sum * 110,
        "hbt {h_sum} ticks, the optimum {o_sum}"
    );

    // With the paper's three beside it, every case is done, and in fewer
    // ticks in all than by the manipulator alone (Alex hands the carrying
    // to the quadruped and the arm).
    let both = behavior::convert_all(&dir, &kb, &[Team::ManipulatorAndPaper], &household_families()).unwrap();
    let mut opts = options(2);
    opts.bench.methods = vec![Method::Hbt];
    let team = behavior::run_behavior(both, &opts, &mut |_, _, _| {});
    assert_eq!(team.records.len(), 38);
    let mut team_sum = 0;
    for r in &team.records {
        assert!(r.success, "B+S3 {}: {}", r.task, r.note);
        team_sum += r.ticks.unwrap();
    }
    assert!(team_sum < h_sum, "B+S3 {team_sum} ticks, B alone {h_sum}");
    // The egg is plated once fried (see `hbt_coordinator::ordering`): given
    // to the quadruped at once, it went to the counter while the
    // manipulator wanted it in the pan, and each took it from the other
    // until the holds ran out (33 ticks against 10).
    let alone = runs(&report.records, "B", "fry_and_plate_an_egg", Method::Hbt);
    for (r, a) in runs(&team.records, "B+S3", "fry_and_plate_an_egg", Method::Hbt)
        .iter()
        .zip(&alone)
    {
        assert!(
            r.ticks <= a.ticks,
            "B+S3 {:?} ticks, B alone {:?}",
            r.ticks,
            a.ticks
        );
    }
}

/// The offers of help in a run: requester, helper, condition.
fn offers(run: &hbt_tests::Run) -> Vec<(String, String, String)> {
    let name = |r: &hbt_protocol::RobotIdx| run.domain.robots[r.index()].name.clone();
    run.events
        .iter()
        .filter_map(|e| match e {
            hbt_protocol::Event::HelpOffered {
                requester,
                helper,
                condition,
                ..
            } => Some((name(requester), name(helper), run.domain.fmt_lit(condition))),
            _ => None,
        })
        .collect()
}

/// Whether `action` (`robot.Action(args)`) finished well in the run.
fn done(run: &hbt_tests::Run, action: &str) -> bool {
    run.events.iter().any(|e| {
        matches!(e, hbt_protocol::Event::ActionFinished { action: a, ok: true, .. }
            if run.domain.fmt_action(a) == action)
    })
}

/// Team B (the manipulator alone) and B+S3 (with the paper's three) on one
/// household activity, in process.
fn alone_and_with_the_team(activity: &str) -> (hbt_tests::Run, hbt_tests::Run) {
    let dir = behavior::activity_dir(&household());
    let kb = Knowledge::read(&Knowledge::beside(&dir)).unwrap();
    let teams = [Team::Manipulator, Team::ManipulatorAndPaper];
    let mut converted = behavior::convert_all(&dir, &kb, &teams, &[activity.into()]).unwrap();
    let mut run = |team: Team| {
        let s = converted
            .suites
            .get_mut(&team)
            .and_then(|v| v.pop())
            .expect("converts");
        hbt_tests::run(s, 0)
    };
    let alone = run(Team::Manipulator);
    let team = run(Team::ManipulatorAndPaper);
    assert!(alone.result.success && team.result.success, "{activity}");
    (alone, team)
}

/// A robot with nothing left to do takes a precondition that a busy robot
/// extended its own tree for (`hbt_coordinator::offering`): in team B+S3
/// the dog opens the oven while the manipulator fetches the quail from the
/// fridge, where the manipulator alone (team B, the same conversion) opens
/// both itself. Nothing else of the manipulator's is offered to the drone
/// or the arm: they cannot open, toggle or carry to the oven.
#[test]
fn an_idle_teammate_opens_the_oven_while_the_manipulator_fetches_the_quail() {
    let (alone, team) = alone_and_with_the_team("roast_an_oiled_quail");
    assert_eq!(
        offers(&team),
        [("robot".into(), "dog".into(), "not closed(oven_1)".into())]
    );
    assert!(done(&team, "dog.Open(oven_1)"));
    assert!(
        team.result.ticks + 2 <= alone.result.ticks,
        "{} ticks with the dog's help, {} alone",
        team.result.ticks,
        alone.result.ticks
    );
}

/// A robot with work of its own is offered a precondition too, when it is
/// less busy and the other is done sooner for it: the manipulator, given
/// the oven to switch on, opens it on the way for the dog that carries the
/// quail in (4 ticks, the optimum; 6 with the dog opening it itself).
#[test]
fn a_less_busy_teammate_opens_the_oven_for_the_one_that_carries_the_quail() {
    let (_, team) = alone_and_with_the_team("put_the_quail_in_the_oven_and_switch_it_on");
    assert_eq!(
        offers(&team),
        [("dog".into(), "robot".into(), "not closed(oven_1)".into())]
    );
    assert!(done(&team, "robot.Open(oven_1)") && !done(&team, "dog.Open(oven_1)"));
    assert_eq!(team.result.ticks, 4);
}

/// Two robots' goals on one thing, in the order the first one's tree has
/// them (decision 12): the manipulator switches both lamps on where they
/// stand, and the dog, whose goal is to carry the second to the other
/// table, waits for it to be on (kept as what the manipulator's next goal
/// relies on). Before, the dog took the lamp first and the two passed it
/// to and fro: 19 ticks where the manipulator alone takes 6.
#[test]
fn a_teammate_leaves_the_lamp_until_it_is_switched_on_where_it_stands() {
    let (alone, team) = alone_and_with_the_team("switch_on_both_lamps_and_move_one");
    assert!(done(&team, "robot.ToggleOnObject(table_lamp_2, table_2)"));
    assert!(
        team.result.ticks <= alone.result.ticks,
        "{} ticks with the team, {} alone",
        team.result.ticks,
        alone.result.ticks
    );
}

/// A later goal's precondition is offered too (decision 31): the dog opens
/// the cabinet for the second lamp while the manipulator switches the
/// first on, instead of being offered it once the manipulator has come to
/// the second lamp (4 ticks against 5 alone; 5 with the team before).
#[test]
fn an_idle_teammate_opens_the_cabinet_for_the_manipulators_next_goal() {
    let (alone, team) = alone_and_with_the_team("switch_on_a_lamp_and_one_in_the_cabinet");
    assert_eq!(
        offers(&team),
        [("robot".into(), "dog".into(), "not closed(cabinet_1)".into())]
    );
    assert!(done(&team, "dog.Open(cabinet_1)"));
    assert!(
        team.result.ticks < alone.result.ticks,
        "{} ticks with the team, {} alone",
        team.result.ticks,
        alone.result.ticks
    );
}

/// hbt's ticks and the optimum's on one household activity for team B
/// (the manipulator alone), one trial.
fn hbt_and_the_optimum(activity: &str) -> (u64, u64) {
    hbt_and_the_optimum_within(Team::Manipulator, activity, hbt_baselines::MAX_EXPANSIONS)
}

/// [`hbt_and_the_optimum`] for `team`, with the optimum's search budget
/// given; the optimum must be proved, not a lower bound.
fn hbt_and_the_optimum_within(team: Team, activity: &str, budget: usize) -> (u64, u64) {
    let dir = behavior::activity_dir(&household());
    let kb = Knowledge::read(&Knowledge::beside(&dir)).unwrap();
    let converted = behavior::convert_all(&dir, &kb, &[team], &[activity.into()]).unwrap();
    let mut opts = options(1);
    opts.bench.optimal_budget = budget;
    let report = behavior::run_behavior(converted, &opts, &mut |_, _, _| {});
    let ticks = |m: Method| {
        let r = runs(&report.records, team.scenario(), activity, m);
        assert!(
            r.len() == 1 && r[0].success && !r[0].note.contains("lower bound"),
            "{activity} {m:?}: {:?}",
            r.first().map(|r| &r.note)
        );
        r[0].ticks.unwrap()
    };
    (ticks(Method::Hbt), ticks(Method::Optimal))
}

/// Two goals on one plate, dust (the rag dry) and a stain (the rag soaked
/// at the sink): the cheaper alone comes first by the estimate, and then
/// the robot walks back to the sink. Every order of a robot's few goals
/// is weighed by its searched plan (`hbt_coordinator::sequencing`): the
/// rag is soaked first and both are wiped in one visit, the optimum (7
/// ticks; 8 before).
#[test]
fn the_rag_is_soaked_before_the_first_wipe_so_one_visit_does_both() {
    let (h, o) = hbt_and_the_optimum("wipe_the_dust_and_the_stain_off_a_plate");
    assert_eq!(h, o, "hbt {h} ticks, the optimum {o}");
}

/// Oiling a pan: dipping the pan into the bottle and spreading the bottle
/// over the pan cost the same by h_add, and the same from the relaxed
/// projection, which never deletes; but the bottle must be fetched and
/// carried to the pan, and the rag for the dust is where the bottle was.
/// The robot's equally cheap achievers are weighed by searched plans
/// (`Planner::cheapest_for_later_goals`): the pan goes to the oil and the
/// rag, the optimum (6 ticks; 8 before).
#[test]
fn the_pan_goes_to_the_oil_and_the_rag_not_the_oil_to_the_pan() {
    let (h, o) = hbt_and_the_optimum("dust_and_oil_a_pan");
    assert_eq!(h, o, "hbt {h} ticks, the optimum {o}");
}

/// Two towels to fold and put in the hamper, in team B+S3: the
/// manipulator folds the first on the floor while the dog carries the
/// second to the hamper, and the arm the first. The manipulator's way to
/// fold the second was grounded while it lay on the floor: fold it there.
/// It would have taken the towel out of the hamper, laid it on the floor
/// and folded it there, the dog then carrying it back (8 ticks). An action
/// of its own that completes the extension now starts instead of the step
/// towards it (`hbt_agent::extension::shortcut_at_start`): it folds the
/// towel in the hamper it stands at, 4 ticks against the optimum's 3 (the
/// optimum has the manipulator walk to the hamper while the arm and the
/// dog carry, and fold there once).
#[test]
fn a_towel_a_teammate_put_in_the_hamper_is_folded_there() {
    let (_, team) = alone_and_with_the_team("fold_the_towels_in_the_basket");
    assert!(
        done(&team, "robot.Fold(towel_2, hamper_1)") || done(&team, "robot.Fold(towel_1, hamper_1)"),
        "{:?}",
        team.result
    );
    assert!(!done(&team, "robot.Grasp(towel_2, hamper_1)") && !done(&team, "robot.Grasp(towel_1, hamper_1)"));
    let (h, o) = hbt_and_the_optimum_within(
        Team::ManipulatorAndPaper,
        "fold_the_towels_in_the_basket",
        hbt_baselines::MAX_EXPANSIONS,
    );
    assert!(h <= o + 1, "hbt {h} ticks, the optimum {o}");
}

/// Nine pans each to be wetted from the bucket and oiled from the bottle:
/// eighteen goals for one robot, which the auction hands out pan by pan.
/// Chained from the projected state (`hbt_coordinator::sequencing`, up
/// to `MAX_CHAINED` goals), each next goal is the one cheapest from where
/// the last leaves the robot: with the bottle in hand, the next pan's
/// oil. The robot takes each container in hand once, the optimum (22
/// ticks; 36 when only 16 goals were chained and it dipped each pan into
/// both in turn).
#[test]
fn eighteen_goals_are_chained_so_each_container_is_taken_once() {
    let (h, o) = hbt_and_the_optimum_within(Team::Manipulator, "wet_and_oil_nine_pans", 1_000);
    assert_eq!(h, o, "hbt {h} ticks, the optimum {o}");
}

/// The pan stands on the counter, where a goal wants it, and is to be
/// oiled: dipping it into the bottle on the floor and pouring the bottle
/// over it cost the same, but the dip takes the pan off the counter.
/// Alex does not hold the goal that holds back to be achieved again
/// (`hbt_coordinator::ordering`: an equally cheap way keeps it), and the
/// robot's tie rule weighs what each way undoes of the goals after it
/// (`Planner::cheapest_for_later_goals`): the bottle goes to the pan, the
/// optimum (3 ticks; 6 before).
#[test]
fn a_pan_that_stands_where_a_goal_wants_it_is_oiled_there() {
    let (h, o) = hbt_and_the_optimum("oil_the_pan_where_it_stands");
    assert_eq!(h, o, "hbt {h} ticks, the optimum {o}");
}

fn recipes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/behavior/recipes")
}

/// Recipes of several inputs (BEHAVIOR's transition maps, cut down in
/// `tests/fixtures/behavior/recipes/`): lemonade stirred with a spoon,
/// a smoothie run in the blender and poured into a glass, cookies baked on
/// a sheet in the oven, and cookies of a dough the mixer makes first. Each
/// is converted with its inputs, tool, machine
/// or heat source as facts, and the robot, alone and with the paper's
/// three, makes it with the action written out for the recipe; a recipe
/// whose input the activity lacks is refused with the rule's name.
#[test]
fn the_manipulator_stirs_blends_and_bakes_recipes_of_several_inputs() {
    let dir = behavior::activity_dir(&recipes());
    let kb = Knowledge::read(&Knowledge::beside(&dir)).unwrap();
    let teams = [Team::Manipulator, Team::ManipulatorAndPaper];
    let mut converted = behavior::convert_all(&dir, &kb, &teams, &[]).unwrap();
    let refused = converted
        .conversions
        .iter()
        .find(|c| c.activity == "make_a_cappuccino_without_espresso" && c.team == "B")
        .unwrap();
    assert_eq!(
        refused.class.as_deref(),
        Some("objects made: a recipe"),
        "{refused:?}"
    );
    let why = refused.not_expressible.as_deref().unwrap_or_default();
    assert!(why.contains("recipe `cappuccino` needs `espresso.n.01`"), "{why}");
    for (activity, facts, action) in [
        (
            "make_lemonade_in_a_pitcher",
            &[
                "needs(lemonade_recipe, water_1)",
                "needs(lemonade_recipe, granulated_sugar_1)",
                "needs(lemonade_recipe, lemon_juice_1)",
                "makes(lemonade_recipe, lemonade_1)",
                "stirred(lemonade_recipe)",
                "stirs(wooden_spoon_1)",
            ][..],
            "Stir",
        ),
        (
            "blend_a_smoothie_into_a_glass",
            &[
                "needs_item(smoothie_0_recipe, strawberry_1)",
                "needs_item(smoothie_0_recipe, strawberry_2)",
                "needs_item(smoothie_0_recipe, ice_cube_1)",
                "needs(smoothie_0_recipe, lemon_juice_1)",
                "runs_in(smoothie_0_recipe, blender_1)",
            ][..],
            "RunMachine",
        ),
        (
            "bake_sugar_cookies",
            &[
                "needs_item(sugar_cookies_recipe, sugar_cookie_dough_1)",
                "makes(sugar_cookies_recipe, sugar_cookie_1)",
                "makes(sugar_cookies_recipe, sugar_cookie_2)",
                "bakes_in(sugar_cookies_recipe, cookie_sheet_1)",
                "bakes_at(sugar_cookies_recipe, oven_1)",
            ][..],
            "Bake",
        ),
        // The dough is no object of the activity: another recipe makes it
        // (run in the mixer from what is on the counter), then it is baked.
        (
            "bake_cookies_from_scratch",
            &[
                "makes(sugar_cookie_dough_recipe, sugar_cookie_dough_1)",
                "runs_in(sugar_cookie_dough_recipe, electric_mixer_1)",
                "needs_item(sugar_cookie_dough_recipe, raw_egg_2)",
                "needs(sugar_cookie_dough_recipe, melted__butter_1)",
                "needs_item(sugar_cookies_recipe, sugar_cookie_dough_1)",
            ][..],
            "Bake",
        ),
    ] {
        for team in teams {
            let suite = converted.suites.get_mut(&team).unwrap();
            let at = suite
                .iter()
                .position(|s| s.name.ends_with(&format!("/{activity}")))
                .unwrap_or_else(|| panic!("{activity} converts"));
            let s = suite.remove(at);
            let init: Vec<String> = s.init.iter().map(|a| s.domain.fmt_atom(a)).collect();
            for f in facts {
                assert!(init.iter().any(|a| a == f), "{activity}: {f}: {init:?}");
            }
            let run = hbt_tests::run(s, 0);
            assert!(run.result.success, "{activity} ({team:?}): {:?}", run.result);
            // The recipe is made by its own action, written out for it.
            let made = run.events.iter().any(|e| {
                matches!(e, hbt_protocol::Event::ActionFinished { action: a, ok: true, .. }
                    if run.domain.fmt_action(a).split_once('.').is_some_and(|(_, n)| n.starts_with(action) && n.contains("_recipe")))
            });
            assert!(made, "{activity} ({team:?}): no {action}_..._recipe finished");
        }
    }
}
