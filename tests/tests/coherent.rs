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

#[test]
fn optimal_matches_the_hand_count_and_hbt_solves_every_task() {
    let tasks = coherent::read_tasks(&fixture()).unwrap();
    let opts = CoherentOptions::default();
    for t in tasks.iter().filter(|t| t.task_id != 2) {
        let r = run_task("two_rooms", t, &opts);
        assert!(r.import_error.is_none(), "{r:?}");
        assert_eq!(
            r.optimal_actions,
            t.ground_truth(),
            "task {}: {:?}",
            t.task_id,
            r.optimal_plan
        );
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
