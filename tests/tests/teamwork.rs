//! Teamwork: goals spread over the team at task initialization (the
//! makespan at its lower bound), a goal that moves to a robot that became
//! idle, a helper that does not redo a condition once the requester used it,
//! a helper that finishes what it holds in hand before it helps, or while
//! its job waits for another robot, one requester's jobs in its order,
//! a helper that starts in the tick it was asked, and distributed equal to
//! in-process for a multi-robot warehouse.

use hbt_bench::warehouse::WarehouseSpec;
use hbt_protocol::Event;
use hbt_tests::{load_variant, run};

fn warehouse(
    robots: u32,
    items: u32,
    seed: u64,
) -> (
    hbt_bench::warehouse::Warehouse,
    tempfile::TempDir,
    hbt_protocol::Scenario,
) {
    let w = WarehouseSpec {
        robots,
        items,
        arms: 0,
        seed,
    }
    .generate();
    let (dir, s) = load_variant(&w.text);
    (w, dir, s.expect("the generated warehouse loads"))
}

#[test]
fn independent_goals_are_spread_and_the_makespan_is_at_its_bound() {
    for seed in 0..3 {
        let (w, _dir, s) = warehouse(3, 6, seed);
        let run = run(s, 0);
        let r = &run.result;
        assert!(r.success, "seed {seed}: {}", r.reason);
        // Every robot got two goals at task initialization...
        let per_robot: Vec<usize> = run
            .events
            .iter()
            .filter_map(|e| match e {
                Event::Initialized { goals, .. } => Some(goals.len()),
                _ => None,
            })
            .collect();
        assert_eq!(per_robot, vec![2, 2, 2], "seed {seed}");
        // ... and did its share of the work, all at once.
        assert!(
            r.actions_by_robot.values().all(|n| *n == 8),
            "{:?}",
            r.actions_by_robot
        );
        assert_eq!(w.makespan_bound, 8);
        assert_eq!(r.ticks, w.makespan_bound, "seed {seed}");
    }
}

#[test]
fn a_goal_moves_to_a_robot_that_has_nothing_left_to_do() {
    // Two robots, three items: r0 gets two, r1 one. r0's first action fails
    // (scripted), so r1 is done while r0 has not started its second goal.
    let (w, _dir, _) = warehouse(2, 3, 0);
    let text = w.text + "\n[[disturbance]]\nat_tick = 0\nfail_action = { robot = \"r0\", nth = 1 }\n";
    let (_dir, s) = load_variant(&text);
    let run = run(s.unwrap(), 0);
    assert!(run.result.success, "{}", run.result.reason);
    let moved: Vec<(String, String)> = run
        .events
        .iter()
        .filter_map(|e| match e {
            Event::GoalMoved { from, to, .. } => Some((
                run.domain.robots[from.index()].name.clone(),
                run.domain.robots[to.index()].name.clone(),
            )),
            _ => None,
        })
        .collect();
    assert_eq!(
        moved,
        vec![("r0".to_string(), "r1".to_string())],
        "{:#?}",
        run.events
    );
    // The moved goal is r1's second: r1 carried two items, r0 one.
    let r = &run.result;
    assert_eq!(r.actions_by_robot["r1"], 8, "{:?}", r.actions_by_robot);
    assert_eq!(r.actions_by_robot["r0"], 4, "{:?}", r.actions_by_robot);
}

#[test]
fn a_helper_does_not_redo_what_the_requester_used_up() {
    // In the café the arm takes the bottle the rover brought to the counter:
    // on(bottle, counter) is false again, and the rover must not go back
    // for the bottle (it used to walk back to the human).
    for seed in 0..4 {
        let run = hbt_tests::run_shipped("cafe", seed);
        assert!(run.result.success);
        let rover_starts = run
            .events
            .iter()
            .filter(|e| {
                matches!(e, Event::ActionStarted { action, .. }
                    if run.domain.robots[action.robot.index()].name == "rover")
            })
            .count();
        assert_eq!(
            rover_starts, run.result.actions_by_robot["rover"] as usize,
            "seed {seed}"
        );
        assert_eq!(run.result.actions_by_robot["rover"], 4, "seed {seed}");
    }
}

#[test]
fn a_helper_starts_in_the_tick_it_is_asked() {
    // Decisions cost no tick: Alex answers the arm's call before the sim
    // completes the tick, and the rover acts on its patch at once.
    for seed in 0..4 {
        let run = hbt_tests::run_shipped("cafe", seed);
        assert!(run.result.success);
        let asked = run
            .events
            .iter()
            .find_map(|e| match e {
                Event::CallHelp { tick, .. } => Some(*tick),
                _ => None,
            })
            .expect("the arm asks for the bottle");
        let delegated = run.events.iter().find_map(|e| match e {
            Event::Delegated { tick, .. } => Some(*tick),
            _ => None,
        });
        let rover_first = run.first_start("rover", "");
        assert_eq!(delegated, Some(asked), "seed {seed}");
        assert_eq!(rover_first, Some(asked), "seed {seed}: the rover starts at once");
    }
}

#[test]
fn a_robot_does_its_own_part_while_it_waits_for_another() {
    // S3 T13: the parcel and the letter go from the drone, over the porch
    // and the dog, to the arm. Work while waiting: the dog walks to the
    // porch before the drone has landed anything there, and the arm puts
    // the letter away while the parcel is still on its way (its goals'
    // order is parcel first).
    for seed in 0..3 {
        let run = run(hbt_deploy::builtin::load("s3#T13").unwrap(), seed);
        assert!(run.result.success, "seed {seed}: {}", run.result.reason);
        let d = &run.domain;
        let first = |robot: &str, action: &str| run.first_start(robot, action);
        let dog_moves = first("dog", "MoveToNoObject(porch)").expect("the dog goes to the porch");
        let drone_lands = first("drone", "LandOnWithObject").expect("the drone lands an item");
        assert!(
            dog_moves < drone_lands,
            "seed {seed}: dog at {dog_moves}, drone at {drone_lands}"
        );
        // The drone is not held back by what the relaxed plan of the dog's
        // next call has it do itself (take off): it starts when asked.
        let drone_asked = run
            .events
            .iter()
            .find_map(|e| match e {
                Event::Delegated { tick, helper, .. } if d.robots[helper.index()].name == "drone" => {
                    Some(*tick)
                }
                _ => None,
            })
            .expect("the dog asks the drone");
        assert_eq!(first("drone", "TakeOff"), Some(drone_asked), "seed {seed}");
        let letter = first("arm", "Grab(letter").expect("the arm takes the letter");
        let parcel = first("arm", "Grab(parcel").expect("the arm takes the parcel");
        assert!(
            letter < parcel,
            "seed {seed}: letter at {letter}, parcel at {parcel}"
        );
    }
}

#[test]
fn a_helper_finishes_the_step_it_holds_in_hand_before_it_helps() {
    // S3 T20: the dog is carrying the apple to the counter when the arm asks
    // it for the parcel too. Help comes first in the paper, but the parcel
    // needs the dog's hand empty: the job goes after the apple's step, and
    // the dog never puts the apple down anywhere but on the counter.
    for seed in 0..3 {
        let run = run(hbt_deploy::builtin::load("s3#T20").unwrap(), seed);
        assert!(run.result.success, "seed {seed}: {}", run.result.reason);
        let puts: Vec<String> = run
            .completed()
            .into_iter()
            .filter(|a| a.starts_with("dog.PutOn(apple"))
            .collect();
        assert_eq!(puts, vec!["dog.PutOn(apple, counter)"], "seed {seed}");
        assert_eq!(
            run.helpers().iter().filter(|h| *h == "dog").count(),
            2,
            "seed {seed}"
        );
    }
}

#[test]
fn a_helper_does_its_own_step_while_its_job_waits_for_another_robot() {
    // S3 T19: the arm asks the dog for the bottle (in the fridge) and the
    // parcel (which the drone must first land on the porch). The parcel job
    // needs the drone's work first: it goes after the bottle, and the dog
    // fetches the bottle meanwhile instead of standing at the porch.
    for seed in 0..3 {
        let run = run(hbt_deploy::builtin::load("s3#T19").unwrap(), seed);
        assert!(run.result.success, "seed {seed}: {}", run.result.reason);
        let bottle = run
            .first_start("dog", "Grab(bottle")
            .expect("the dog takes the bottle");
        let parcel = run
            .first_start("dog", "Grab(parcel")
            .expect("the dog takes the parcel");
        assert!(
            bottle < parcel,
            "seed {seed}: bottle at {bottle}, parcel at {parcel}"
        );
        assert_eq!(run.result.ticks, 11, "seed {seed}");
    }
}

#[test]
fn a_helper_does_one_requesters_jobs_in_the_order_its_tree_needs_them() {
    // S2 T15: the dog needs the parcel, then the letter, from the porch, and
    // asks the drone for both. The drone lands them in that order (helping
    // first would put the letter, asked for last, before the parcel: the dog
    // took the letter and had to put it back to take the parcel).
    for seed in 0..3 {
        let run = run(hbt_deploy::builtin::load("s2#T15").unwrap(), seed);
        assert!(run.result.success, "seed {seed}: {}", run.result.reason);
        let parcel = run
            .first_start("drone", "LandOnWithObject(parcel")
            .expect("the parcel lands");
        let letter = run
            .first_start("drone", "LandOnWithObject(letter")
            .expect("the letter lands");
        assert!(
            parcel < letter,
            "seed {seed}: parcel at {parcel}, letter at {letter}"
        );
        assert!(
            !run.completed()
                .iter()
                .any(|a| a.starts_with("dog.PutOn(letter, porch")),
            "seed {seed}: {:?}",
            run.completed()
        );
        assert_eq!(run.result.ticks, 10, "seed {seed}");
    }
}

/// The café with two rovers where the arm needs two items, one for each.
fn two_items() -> String {
    hbt_tests::TWO_ROVERS
        .replace(
            r#""bottle - item", "human dock"#,
            r#""bottle cup - item", "human shelf dock"#,
        )
        .replace(
            r#""on(bottle, human)","#,
            r#""on(bottle, human)", "on(cup, shelf)","#,
        )
        .replace(
            r#"goal = ["on(bottle, counter_spot)"]"#,
            r#"goal = ["on(bottle, counter_spot)", "on(cup, counter_spot)"]"#,
        )
}

#[test]
fn independent_failure_nodes_go_to_several_helpers_at_once() {
    // The arm's two items are independent failure nodes: both are asked for
    // in tick 0 (the second planned ahead, answered in a further round of
    // the tick), each goes to its own rover by finish time, and both rovers
    // start at once. 4 ticks of carrying in parallel, then the arm's 4.
    let (_dir, s) = load_variant(&two_items());
    let run = run(s.unwrap(), 0);
    assert!(run.result.success, "{}", run.result.reason);
    let d = &run.domain;
    let delegations: Vec<(u64, String)> = run
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Delegated { tick, helper, .. } => Some((*tick, d.robots[helper.index()].name.clone())),
            _ => None,
        })
        .collect();
    assert_eq!(
        delegations,
        vec![(0, "rover".to_string()), (0, "rover2".to_string())]
    );
    for rover in ["rover", "rover2"] {
        assert_eq!(run.first_start(rover, ""), Some(0), "{rover} starts at once");
    }
    assert_eq!(run.result.ticks, 8);
}

#[test]
fn a_distributed_warehouse_equals_the_in_process_one() {
    use hbt_deploy::net::{LaunchOptions, run_distributed};
    use std::sync::Arc;
    use std::time::Duration;
    let w = WarehouseSpec {
        robots: 4,
        items: 8,
        arms: 1,
        seed: 3,
    }
    .generate();
    let (_dir, file) = hbt_tests::write_variant(&w.text);
    let scn = Arc::new(hbt_deploy::builtin::load(file.to_str().unwrap()).unwrap());
    let inproc = run((*scn).clone(), 0).result;
    assert!(inproc.success, "{}", inproc.reason);
    assert!(
        inproc.delegations > 0,
        "the arm's high bin needs a carrier's help"
    );
    let opts = LaunchOptions {
        scenario_arg: file.to_str().unwrap().to_string(),
        seed: 0,
        max_ticks: None,
        verbose: false,
        timeout: Duration::from_secs(20),
        exe: Some(hbt_tests::hbt_binary()),
        realtime: None,
        coordinator_args: vec![],
        sim_args: vec![],
        record: false,
        view: None,
        ..LaunchOptions::new("", Duration::ZERO)
    };
    let rt = tokio::runtime::Runtime::new().unwrap();
    let dist = rt.block_on(run_distributed(scn, &opts)).expect("distributed run");
    assert!(dist.success, "{}", dist.reason);
    assert_eq!(
        (
            inproc.ticks,
            inproc.actions,
            inproc.delegations,
            &inproc.actions_by_robot
        ),
        (dist.ticks, dist.actions, dist.delegations, &dist.actions_by_robot)
    );
    assert_eq!(inproc.completed, dist.completed);
    for (a, b) in inproc.final_trees.iter().zip(&dist.final_trees) {
        assert_eq!((&a.robot, &a.tree), (&b.robot, &b.tree));
    }
    // Each process timed its own decisions, as many as the in-process
    // driver timed, and the launcher read every process's peak memory.
    let (ti, td) = (inproc.timing.unwrap(), dist.timing.unwrap());
    assert_eq!(
        (ti.robot_decisions.count, ti.alex_decisions.count),
        (td.robot_decisions.count, td.alex_decisions.count),
        "decisions timed in-process {ti:?}, distributed {td:?}"
    );
    assert!(td.robot_decisions.count > 0 && td.setup_ms.is_none());
    let mut roles: Vec<&str> = dist.process_rss_mb.keys().map(String::as_str).collect();
    roles.sort();
    let mut want: Vec<&str> = dist.actions_by_robot.keys().map(String::as_str).collect();
    want.extend(["alex", "sim"]);
    want.sort();
    assert_eq!(roles, want, "{:?}", dist.process_rss_mb);
    assert!(
        dist.process_rss_mb.values().all(|mb| *mb > 0.0),
        "{:?}",
        dist.process_rss_mb
    );
}

#[test]
fn a_100_robot_500_item_warehouse_loads_and_is_allocated() {
    // Too large to ground up front (the planner works backwards from each
    // literal); task initialization spreads the 500 goals over all 100 robots.
    let (w, _dir, s) = warehouse(100, 500, 0);
    let s = std::sync::Arc::new(s);
    let mut team = hbt_deploy::mission::Team::assemble(&s, 0).expect("the team assembles");
    let patches = team.alex.initialize().expect("every goal has a robot");
    assert_eq!(patches.len(), 100, "every robot gets goals");
    let loads: Vec<u32> = team
        .alex
        .take_events(0)
        .into_iter()
        .filter_map(|d| match d {
            hbt_protocol::Event::Initialized { goals, load, .. } => {
                assert_eq!(goals.len(), 5);
                Some(load)
            }
            _ => None,
        })
        .collect();
    assert_eq!(loads.len(), 100);
    assert!(
        loads.iter().all(|l| u64::from(*l) == w.makespan_bound),
        "{loads:?}"
    );
}

/// 1000 robots and 5000 items: 7000 objects, so (objects)^2 atoms per
/// binary predicate would be 98 million, over the loader's limit. Each
/// argument ranges over its type's objects (decision 0028): `at(robot,
/// place)`, `holding(robot, item)` and `on(item, place)` and the unary
/// ones, about 11 million; an atom with an argument of a type its
/// predicate never takes has no place, and a message naming one is refused.
#[test]
fn a_1000_robot_5000_item_warehouse_loads_with_atoms_indexed_by_type() {
    let (_w, _dir, s) = warehouse(1000, 5000, 0);
    let d = &s.domain;
    let (robots, items) = (1000usize, 5000usize);
    let places = d.objects.len() - robots - items;
    let binary = robots * places + robots * items + items * places;
    let atoms = d.empty_set().indexer().len();
    assert!(
        atoms >= binary && atoms <= binary + 4 * (robots + places + items),
        "{atoms} atoms for {places} places"
    );
    let at = d.parse_literal("at(r0, shelf0)").expect("a robot at a shelf");
    assert!(d.is_valid_atom(&at.atom));
    let mut wrong = at.atom;
    wrong.args[0] = d.object("item0").expect("an item");
    assert!(
        !d.is_valid_atom(&wrong),
        "an item is never where `at` wants a robot"
    );
    assert!(!d.empty_set().contains(&wrong));
}

#[test]
fn bench_scale_writes_its_scenarios_and_figures_and_names_a_bad_size() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    hbt_tests::hbt_ok(&[
        "bench",
        "scale",
        "--sizes",
        "2x4",
        "--distributed-up-to",
        "2",
        "--mesh",
        "3",
        "--out",
        d,
    ]);
    let records = hbt_tests::read_json(&dir.path().join("scale.json"));
    let modes: Vec<&str> = records
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["mode"].as_str().unwrap())
        .collect();
    assert_eq!(modes, ["in-process", "distributed", "mesh"]);
    assert!(records[2]["messages_per_tick"].as_f64().unwrap() > 0.0);
    for r in &records.as_array().unwrap()[1..] {
        // Each tick timed from the sim's rosters: 8 ticks, 7 intervals.
        assert_eq!(r["tick_times"]["count"], 7, "{r}");
    }
    for r in records.as_array().unwrap() {
        assert_eq!(r["success"], true, "{r}");
        assert_eq!(r["ticks"], 8, "{r}");
        assert_eq!(r["makespan_bound"], 8, "{r}");
        assert_eq!(r["robots_working"], 2, "{r}");
    }
    assert!(records[1]["messages_per_tick"].as_f64().unwrap() > 0.0);
    assert!(records[0]["peak_rss_mb"].as_f64().unwrap() > 0.0);
    for f in [
        "scale.csv",
        "makespan.svg",
        "tick_time.svg",
        "scenarios/warehouse_2x4_s0.toml",
    ] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
    let bad = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["bench", "scale", "--sizes", "3y4"])
        .output()
        .unwrap();
    assert_ne!(bad.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("size `3y4`: write robots x items"));
}
