//! COHERENT's format on a fixture the project wrote
//! (`tests/fixtures/coherent/two_rooms.json`: two rooms, a closed fridge, a
//! closed cabinet that is also a surface, a dog, a drone with its basket, an
//! arm on a high table). The importer's files load; the optimal search finds
//! the fixture's hand-counted optimum; hbt solves every task, never with
//! fewer actions than the optimum (task 3 needs the drone to stay on the
//! arm's table until the arm has filled its basket: the helper keeps a
//! delegated condition until the requester is done with it); the task hbt
//! cannot express is named with the reason.

use hbt_bench::coherent;
use hbt_bench::coherent::{CoherentOptions, run_task};
use hbt_tests::hbt_binary;
use std::path::PathBuf;

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/coherent/two_rooms.json")
}

#[test]
fn import_writes_loadable_scenarios_and_names_what_it_cannot_express() {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(hbt_binary())
        .args(["import", "coherent"])
        .arg(fixture())
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Task 2 has an agent we have no rules for: exit 1, and the reason.
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("task 2: node 16 (`humanoid`): an agent of a kind hbt has no rules for"),
        "{stderr}"
    );
    // The other two round-trip through the scenario loader, kinds from DIR/robots.
    for (t, goal) in [
        (0, "on(cup_6, coffee_table_7)"),
        (1, "inside(book_13, cabinet_14)"),
    ] {
        let f = dir.path().join(format!("coherent_two_rooms_t{t}.toml"));
        let s = hbt_protocol::load::load_scenario(&f, Default::default())
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let goals: Vec<String> = s.goal.iter().map(|g| s.domain.fmt_lit(g)).collect();
        assert_eq!(goals, vec![goal.to_string()]);
        assert_eq!(s.domain.robots.len(), 3);
        assert!(s.domain.kinds.iter().all(|k| k.source.starts_with(dir.path())));
    }
    // Only task 1: written alone; an unknown task id is an error naming the ids.
    let only = std::process::Command::new(hbt_binary())
        .args(["import", "coherent"])
        .arg(fixture())
        .args(["--task", "7", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(only.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&only.stderr).contains("no task 7 (tasks: 0, 1, 2, 3)"));
}

/// The optimal search found the task's hand-counted ground truth.
fn assert_optimum_is_ground_truth(t: &coherent::Task, r: &coherent::CoherentRun) {
    assert_eq!(
        r.optimal_actions,
        t.ground_truth(),
        "task {}: {:?}",
        t.task_id,
        r.optimal_plan
    );
}

#[test]
fn optimal_matches_the_hand_count_and_hbt_solves_every_task() {
    let tasks = coherent::read_tasks(&fixture()).unwrap();
    let opts = CoherentOptions::default();
    for t in tasks.iter().filter(|t| t.task_id != 2) {
        let r = run_task("two_rooms", t, &opts);
        assert!(r.import_error.is_none(), "{r:?}");
        assert_optimum_is_ground_truth(t, &r);
        assert_eq!(r.optimal_plan.len() as u32, r.optimal_actions.unwrap());
        assert!(r.hbt_success, "task {}: {}", t.task_id, r.hbt_note);
        assert!(r.hbt_actions.unwrap() >= u64::from(r.optimal_actions.unwrap()));
    }
    // Task 3: the drone, done on the arm's table, takes off for its own goal;
    // the run-time conflict rule (PA-BT's move) puts that branch before the
    // delegated landing it would undo.
    let scn = std::sync::Arc::new(coherent::scenario("two_rooms", &tasks[3]).unwrap());
    let mut moved = 0;
    let run = hbt_deploy::mission::run_in_process(scn, &Default::default(), &mut |e| {
        if let hbt_protocol::Event::LocalExtension {
            moved_before: Some(_),
            ..
        } = e
        {
            moved += 1;
        }
    })
    .unwrap();
    assert!(run.success && moved == 1, "{} moves: {moved}", run.reason);
    // The cabinet is closed and also a surface: "into" must mean inside, so
    // the plan opens it (putting the book on top would save two actions).
    let r = run_task("two_rooms", &tasks[1], &opts);
    assert!(
        r.optimal_plan
            .iter()
            .any(|a| a == "robot_dog_12.open(cabinet_14)"),
        "{:?}",
        r.optimal_plan
    );
    assert!(
        r.optimal_plan
            .last()
            .unwrap()
            .contains("putinto(book_13, cabinet_14)")
    );
}

#[test]
fn bad_task_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("broken.json");
    std::fs::write(
        &f,
        "[{\"task_id\": 0,\n \"init_graph\": {\"nodes\": [], \"edges\": []}, \"task_goal\": 3}]",
    )
    .unwrap();
    let err = coherent::read_tasks(&f).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("broken.json: not a COHERENT task file") && msg.contains("line 2"),
        "{msg}"
    );
    // A goal key that is not `relation_<a>(id)_<b>(id)`.
    let mut t = coherent::read_tasks(&fixture()).unwrap().remove(0);
    t.task_goal = serde_json::from_str(r#"{"near_<cup>(6)": [1, []]}"#).unwrap();
    let e = coherent::to_scenario_text("x", &t, "robots")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "task 0: goal `near_<cup>(6)`: expected two `<name>(id)`s, found 1"
    );
}

/// Cases of COHERENT's other scenes, made from the fixture's task 0 (the
/// cup onto the coffee table, 8 actions): a node listed twice (COHERENT's
/// own data has such scenes) is one node; two different nodes under one id
/// are refused with the id; an `inside` goal of a plain surface is the cup
/// on it (goals hold on or inside); and a kind's library is named as the
/// COHERENT one in messages.
#[test]
fn other_scenes_cases_convert_by_the_rules() {
    let text = std::fs::read_to_string(fixture()).unwrap();
    let tasks: serde_json::Value = serde_json::from_str(&text).unwrap();
    let base = tasks[0].clone();
    let mut repeated = base.clone();
    let cup = repeated["init_graph"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == 6)
        .unwrap()
        .clone();
    repeated["task_id"] = 10.into();
    repeated["init_graph"]["nodes"]
        .as_array_mut()
        .unwrap()
        .push(cup.clone());
    let mut clash = repeated.clone();
    clash["task_id"] = 11.into();
    let mut other = cup.clone();
    other["class_name"] = "mug".into();
    clash["init_graph"]["nodes"].as_array_mut().unwrap().push(other);
    let mut inside = base.clone();
    inside["task_id"] = 12.into();
    inside["task_goal"] = serde_json::json!({"inside_<cup>(6)_<coffee table>(7)": [1, []]});
    // Two nodes under the fridge's id (5, not in the goal): alike but for
    // the name, the later one stands; with other properties, refused.
    let fridge = base["init_graph"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == 5)
        .unwrap()
        .clone();
    let mut renamed = base.clone();
    renamed["task_id"] = 13.into();
    let mut icebox = fridge.clone();
    icebox["class_name"] = "icebox".into();
    renamed["init_graph"]["nodes"]
        .as_array_mut()
        .unwrap()
        .push(icebox.clone());
    let mut unlike = base.clone();
    unlike["task_id"] = 14.into();
    icebox["properties"] = serde_json::json!(["SURFACES"]);
    unlike["init_graph"]["nodes"].as_array_mut().unwrap().push(icebox);
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("cases.json");
    std::fs::write(
        &f,
        serde_json::to_string(&vec![repeated, clash, inside, renamed, unlike]).unwrap(),
    )
    .unwrap();
    let cases = coherent::read_tasks(&f).unwrap();

    let opts = CoherentOptions::default();
    for t in [&cases[0], &cases[2]] {
        let r = run_task("cases", t, &opts);
        assert!(r.import_error.is_none(), "{r:?}");
        assert_eq!(r.optimal_actions, Some(8), "task {}", t.task_id);
        assert!(r.hbt_success, "task {}: {}", t.task_id, r.hbt_note);
    }
    let s = coherent::scenario("cases", &cases[2]).unwrap();
    let goals: Vec<String> = s.goal.iter().map(|g| s.domain.fmt_lit(g)).collect();
    assert_eq!(goals, ["on(cup_6, coffee_table_7)"]);
    assert!(
        s.domain
            .kinds
            .iter()
            .all(|k| k.source.starts_with("<built-in>/robots/coherent/")),
        "{:?}",
        s.domain.kinds.iter().map(|k| &k.source).collect::<Vec<_>>()
    );
    let err = coherent::scenario("cases", &cases[1]).unwrap_err().to_string();
    assert_eq!(
        err,
        "task 11: node 6 (`mug`): the id is also node `cup`, and the goal names the id"
    );
    let r = run_task("cases", &cases[3], &opts);
    assert!(r.import_error.is_none(), "{r:?}");
    assert!(r.hbt_success, "task 13: {}", r.hbt_note);
    assert_eq!(r.hbt_actions, r.optimal_actions.map(u64::from), "task 13");
    let s = coherent::scenario("cases", &cases[3]).unwrap();
    assert!(s.domain.object("icebox_5").is_some(), "the later node stands");
    assert!(s.domain.object("fridge_5").is_none());
    let err = coherent::scenario("cases", &cases[4]).unwrap_err().to_string();
    assert_eq!(
        err,
        "task 14: node 5 (`icebox`): the id is also node `fridge`, and they differ in more than their names"
    );
}

/// The kinds of task the other COHERENT scenes fail on, rebuilt in our own
/// fixture (`tests/fixtures/coherent/other_scenes.json`: the two rooms with a
/// counter, a trash can that does not open, a tray, an apple in the fridge
/// and a high dining table no arm stands on), each hand-counted by the
/// README's rules:
/// - 0: into a container that cannot be opened (5 actions);
/// - 1, 6, 7: onto the arm's own table, through the drone's basket;
/// - 4: the drone landed on a high table without an arm;
/// - 5: from the arm's table down to the kitchen counter;
/// - 8: onto the arm's table behind a closed door two rooms away: the dog
///   fills the basket before it walks off to open the door (it opened the
///   door first and walked back: 15 actions against 14);
/// - 9: from the arm's table into the cabinet of the dog's room (COHERENT
///   env0's tasks 14, 15 and 17): the drone lands with the basket in the
///   dog's room, not back in its own, where landing costs it as much and
///   the dog would walk there and back (16 actions against 14);
/// - 2, 3, 7: stacked goals (the cup on the tray, the tray somewhere): the
///   tray's goal waits until what goes on it is there, then the tray carries
///   it, where moving the tray first would make that dearer. Task 3 spans
///   the three robots (the book comes from the arm's table, which the tray
///   on the coffee table is out of) and livelocked before; in task 2 the
///   dog alone puts the cup on the tray as easily on the coffee table, so
///   nothing waits.
///
/// hbt solves every task; it takes the optimum's actions on all but task 3
/// (20 against 18: the arm puts the book on the tray in the basket, and the
/// tray is taken out again), where its three robots work in parallel
/// (17 ticks).
#[test]
fn other_scenes_kinds_of_task_are_solved() {
    let f = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/coherent/other_scenes.json");
    let tasks = coherent::read_tasks(&f).unwrap();
    assert_eq!(tasks.len(), 10);
    for t in &tasks {
        // Task 3's optimum takes ~10 s of search: its count is checked by
        // `hbt bench coherent`, not here.
        let opts = CoherentOptions {
            run_optimal: t.task_id != 3,
            ..CoherentOptions::default()
        };
        let r = run_task("other_scenes", t, &opts);
        assert!(r.import_error.is_none(), "{r:?}");
        assert!(r.hbt_success, "task {}: {}", t.task_id, r.hbt_note);
        let gt = u64::from(t.ground_truth().unwrap());
        if t.task_id != 3 {
            assert_optimum_is_ground_truth(t, &r);
            assert_eq!(r.hbt_actions, Some(gt), "task {}", t.task_id);
        } else {
            let (a, ticks) = (r.hbt_actions.unwrap(), r.hbt_ticks.unwrap());
            assert!(
                a >= gt && a <= gt + 2 && ticks < gt,
                "task 3: {a} actions in {ticks} ticks"
            );
        }
    }
    // The stacked goals: the tray's goal is held back, then given out once
    // the book is on it, where the tray on the coffee table would be out of
    // the arm's reach (task 3); not where the cup goes on it as easily
    // there (task 2).
    let order_of = |task: usize| {
        let scn = std::sync::Arc::new(coherent::scenario("other_scenes", &tasks[task]).unwrap());
        let mut order = Vec::new();
        let run = hbt_deploy::mission::run_in_process(scn.clone(), &Default::default(), &mut |e| match e {
            hbt_protocol::Event::GoalDeferred { goal, after, .. } => order.push(format!(
                "deferred {} after {}",
                scn.domain.fmt_lit(goal),
                scn.domain.fmt_lit(&after[0])
            )),
            hbt_protocol::Event::GoalReleased { goal, .. } => {
                order.push(format!("released {}", scn.domain.fmt_lit(goal)))
            }
            _ => {}
        })
        .unwrap();
        assert!(run.success, "task {task}: {}", run.reason);
        order
    };
    assert_eq!(
        order_of(3),
        [
            "deferred on(tray_20, coffee_table_7) after on(book_13, tray_20)",
            "released on(tray_20, coffee_table_7)"
        ]
    );
    assert_eq!(order_of(2), Vec::<String>::new());
    // Task 9: the drone asked to bring the book down lands in the kitchen,
    // where the dog waits.
    let scn = std::sync::Arc::new(coherent::scenario("other_scenes", &tasks[9]).unwrap());
    let mut landings = Vec::new();
    let run = hbt_deploy::mission::run_in_process(scn.clone(), &Default::default(), &mut |e| {
        if let hbt_protocol::Event::Delegated {
            condition, action, ..
        } = e
            && scn.domain.fmt_lit(condition) == "not high(book_13)"
        {
            landings.push(scn.domain.fmt_action(action));
        }
    })
    .unwrap();
    assert!(run.success, "{}", run.reason);
    assert_eq!(landings, ["quadrotor_10.land_on(kitchen_floor_1)"]);
}

/// What a scene leaves unmarked is read from the data, as COHERENT's own
/// environment acts on it (env3's trash can has no properties, yet its task
/// 0 puts cups into it; env3's closed toaster oven has no `CAN_OPEN`, yet
/// its task 12 opens it): a closed container opens by its state, and the
/// target of an `inside_` goal marked neither container nor surface holds
/// things. Our two-room tasks with those marks struck out take the same
/// actions as with them.
#[test]
fn unmarked_containers_and_lids_are_read_from_the_data() {
    let tasks = coherent::read_tasks(&fixture()).unwrap();
    let opts = CoherentOptions {
        run_optimal: false,
        ..CoherentOptions::default()
    };
    for id in [0, 1] {
        let mut t = tasks.iter().find(|t| t.task_id == id).unwrap().clone();
        let marked = run_task("two_rooms", &t, &opts);
        assert!(marked.hbt_success, "task {id}: {}", marked.hbt_note);
        for n in &mut t.init_graph.nodes {
            n.properties.retain(|p| p != "CAN_OPEN");
            // Task 1's goal is the book inside the cabinet.
            if id == 1 && n.class_name == "cabinet" {
                n.properties.retain(|p| p != "CONTAINERS" && p != "SURFACES");
            }
        }
        let r = run_task("two_rooms", &t, &opts);
        assert!(r.import_error.is_none(), "task {id}: {r:?}");
        assert!(r.hbt_success, "task {id}: {}", r.hbt_note);
        assert_eq!(r.hbt_actions, marked.hbt_actions, "task {id}");
    }
}

/// A goal that holds already is kept, or given back, while the others are
/// worked on (`tests/fixtures/coherent/kept_goal.json`, ours, both 10
/// actions by the optimum):
/// - 0: the mug on one arm's workbench goes onto the tray on the other's,
///   and the tray stays there. The arm holding the mug would have the tray
///   flown over and never get it back (refused before); the arm beside the
///   tray gets the mug flown to it (COHERENT env3's task 5 is this kind).
/// - 1: the mug into the basket of the drone landed on a high shelf, where
///   it must end. The drone takes off for the dog; asked to land back for
///   the arm whose goal that is, it went before the dog's job, and the two
///   jobs undid each other (a livelock before; env3's task 9).
#[test]
fn a_goal_that_holds_is_not_undone_to_reach_another() {
    let f = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/coherent/kept_goal.json");
    let tasks = coherent::read_tasks(&f).unwrap();
    assert_eq!(tasks.len(), 2);
    for t in &tasks {
        let r = run_task("kept_goal", t, &CoherentOptions::default());
        assert!(r.hbt_success, "task {}: {}", t.task_id, r.hbt_note);
        assert_optimum_is_ground_truth(t, &r);
        assert_eq!(r.hbt_actions, Some(10), "task {}", t.task_id);
    }
}

/// The conditions a robot keeps for another are those its tree relies on
/// in the world as the tick leaves it (`Alex::protections`): the drone
/// whose basket the dog puts the apple into takes off in the very next
/// tick, not one later (the basket was kept landed for the dog's action of
/// the tick before; other_scenes task 4, 11 ticks -> 10).
#[test]
fn a_robot_goes_on_the_tick_after_what_it_kept_for_another_is_done() {
    let dir = tempfile::tempdir().unwrap();
    let f = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/coherent/other_scenes.json");
    let out = std::process::Command::new(hbt_binary())
        .args(["import", "coherent"])
        .arg(&f)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let path = dir.path().join("coherent_other_scenes_t4.toml");
    let s = hbt_deploy::builtin::load(path.to_str().unwrap()).unwrap();
    let run = hbt_tests::run(s, 0);
    assert!(run.result.success);
    let put = run
        .first_start("robot_dog_12", "putinto(apple_21, basket_11)")
        .expect("the dog puts the apple in");
    let off = run
        .first_start("quadrotor_10", "takeoff_from")
        .expect("the drone takes off");
    assert_eq!(off, put + 1, "{:?}", run.completed());
    assert_eq!(run.result.ticks, 10);
}
