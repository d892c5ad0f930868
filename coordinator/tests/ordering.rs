//! Goals in a reasonable order (see `hbt_coordinator::ordering`): a goal
//! that achieving another would undo waits for it, on BEHAVIOR's robot
//! kinds as shipped.

use hbt_coordinator::ordering::waits;
use hbt_planning::Planner;
use hbt_protocol::Scenario;
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use std::path::PathBuf;

fn load(text: &str) -> Scenario {
    // Anchored in deploy/scenarios so the shipped robot files are found on disk.
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/test.toml");
    load_scenario_text(path, text.to_string(), LoadOptions::default()).unwrap()
}

/// The scenario and, per goal, the goals it waits for at the start.
fn waits_of(text: &str) -> (Scenario, Vec<Vec<usize>>) {
    let s = load(text);
    let mut state = s.domain.empty_set();
    for a in &s.init {
        state.insert(a);
    }
    let planner = Planner::with_statics(s.domain.clone(), &s.init).unwrap();
    let costs = planner.h_add(&state);
    let w = waits(&planner, &s.goal, &state, &costs);
    (s, w)
}

/// `cook_a_brisket` as `hbt import bddl --team B+S3` writes it, with a
/// second thing that only moves.
const BRISKET: &str = r#"
name = "brisket"
robot_dir = "../robots"
max_ticks = 64
objects = [
  "brisket_1 bread_1 - item thing",
  "electric_refrigerator_1 - place container thing",
  "oven_1 - place container thing device",
  "chopping_board_1 floor_1 - place thing",
]
init = [
  "at(dog, floor_1)", "at(robot, floor_1)",
  "closed(electric_refrigerator_1)", "closed(oven_1)",
  "cookable(brisket_1)", "fillable(oven_1)", "heats(oven_1, oven_1)",
  "handempty(dog)", "handempty(robot)",
  "on(brisket_1, electric_refrigerator_1)", "on(bread_1, floor_1)",
]
goal = ["cooked(brisket_1)", "on(brisket_1, chopping_board_1)", "on(bread_1, chopping_board_1)"]

[[robot]]
name = "robot"
kind = "manipulator"

[[robot]]
name = "dog"
kind = "quadruped"
"#;

#[test]
fn a_goal_that_achieving_another_would_undo_waits_for_it() {
    let (s, w) = waits_of(BRISKET);
    let goals = &s.goal;
    assert_eq!(s.domain.fmt_lit(&goals[1]), "on(brisket_1, chopping_board_1)");
    // Cooking the brisket takes it off the board: it goes there after.
    assert_eq!(w[1], vec![0]);
    // Nothing undoes `cooked`, and the bread is another thing.
    assert!(w[0].is_empty(), "{:?}", w[0]);
    assert!(w[2].is_empty(), "{:?}", w[2]);
}

/// A jar closed at the start that the sausage goes in, and a rag on its
/// shelf that wipes the table: the goals that hold now wait for the ones
/// that undo them, and the rag's goal is paired with the wiping through
/// the achiever (the goals name no common object).
const JAR_AND_RAG: &str = r#"
name = "jar and rag"
robot_dir = "../robots"
max_ticks = 64
objects = [
  "sausage_1 rag_1 - item thing",
  "jar_1 - place container thing",
  "counter_1 shelf_1 table_1 floor_1 - place thing",
  "dust_1 - substance",
]
init = [
  "at(robot, floor_1)", "handempty(robot)",
  "closed(jar_1)", "on(sausage_1, counter_1)",
  "on(rag_1, shelf_1)", "covered(table_1, dust_1)", "removes(rag_1, dust_1)",
]
goal = ["closed(jar_1)", "on(sausage_1, jar_1)", "on(rag_1, shelf_1)", "not covered(table_1, dust_1)"]

[[robot]]
name = "robot"
kind = "manipulator"
"#;

#[test]
fn a_goal_that_holds_now_waits_for_the_one_that_undoes_it() {
    let (s, w) = waits_of(JAR_AND_RAG);
    let goals = &s.goal;
    let named: Vec<String> = goals.iter().map(|g| s.domain.fmt_lit(g)).collect();
    assert_eq!(named[0], "closed(jar_1)");
    assert_eq!(w[0], vec![1], "the jar opens for the sausage: {named:?}");
    assert_eq!(w[2], vec![3], "the rag leaves its shelf to wipe: {named:?}");
    assert!(w[1].is_empty() && w[3].is_empty(), "{w:?}");
}

/// Mid-mission in `freeze_pies`: the tupperware is in the freezer by now,
/// the pie frozen beside it. Closing the freezer is what waited for those;
/// putting the pie in the tupperware would open it again, which no object
/// the two goals name showed at the start.
const FREEZER_NOW: &str = r#"
name = "freezer now"
robot_dir = "../robots"
max_ticks = 64
objects = [
  "tupperware_1 - item place container thing",
  "apple_pie_1 - item thing",
  "electric_refrigerator_1 - place container thing",
  "floor_1 - place thing",
]
init = [
  "at(robot, floor_1)", "handempty(robot)", "chills(electric_refrigerator_1)",
  "closed(electric_refrigerator_1)", "fillable(tupperware_1)",
  "on(tupperware_1, electric_refrigerator_1)", "on(apple_pie_1, electric_refrigerator_1)",
  "frozen(apple_pie_1)",
]
goal = ["closed(electric_refrigerator_1)", "on(apple_pie_1, tupperware_1)"]

[[robot]]
name = "robot"
kind = "manipulator"
"#;

#[test]
fn a_goal_about_to_be_given_out_waits_for_one_that_would_undo_it_now() {
    let s = load(FREEZER_NOW);
    let mut state = s.domain.empty_set();
    for a in &s.init {
        state.insert(a);
    }
    let planner = Planner::with_statics(s.domain.clone(), &s.init).unwrap();
    let (closed, pie) = (s.goal[0], s.goal[1]);
    assert_eq!(
        hbt_coordinator::ordering::undone_after(&planner, &closed, &[pie], &state),
        vec![pie],
        "the pie goes in with the freezer open"
    );
    // The other way round nothing is undone: the pie stays in the tupperware.
    assert!(hbt_coordinator::ordering::undone_after(&planner, &pie, &[closed], &state).is_empty());
}
