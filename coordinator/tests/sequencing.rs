//! The order of one robot's goals (see `hbt_coordinator::sequencing`): the
//! next goal is the one cheapest from where the last leaves the world.

use hbt_coordinator::sequencing::best_order;
use hbt_planning::Planner;
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use hbt_protocol::{Literal, RobotIdx, Scenario};
use std::path::PathBuf;

/// The scenario of `text` and the order [`best_order`] gives its one
/// robot's goals from its start.
fn ordered(text: &str) -> (Scenario, Vec<Literal>) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/test.toml");
    let s = load_scenario_text(path, text.to_string(), LoadOptions::default()).unwrap();
    let mut state = s.domain.empty_set();
    for a in &s.init {
        state.insert(a);
    }
    let planner = Planner::with_statics(s.domain.clone(), &s.init).unwrap();
    let costs = planner.h_add(&state);
    let order = best_order(&planner, RobotIdx(0), s.goal.clone(), &state, &costs);
    (s, order)
}

/// A rag that wipes dust and a bottle of disinfectant, three things to
/// wipe and disinfect, the auction's order alternating the two.
const TOOLS: &str = r#"
name = "tools"
robot_dir = "../robots"
max_ticks = 64
objects = [
  "rag_1 bottle_1 broom_1 bucket_1 swab_1 - item thing",
  "floor_1 - place thing",
  "dust_1 disinfectant_1 - substance",
]
init = [
  "at(robot, floor_1)", "handempty(robot)",
  "on(rag_1, floor_1)", "on(bottle_1, floor_1)", "on(broom_1, floor_1)",
  "on(bucket_1, floor_1)", "on(swab_1, floor_1)",
  "covered(broom_1, dust_1)", "covered(bucket_1, dust_1)", "covered(swab_1, dust_1)",
  "removes(rag_1, dust_1)", "fillable(bottle_1)",
  "contains(bottle_1, disinfectant_1)", "filled(bottle_1, disinfectant_1)",
]
goal = [
  "not covered(broom_1, dust_1)", "covered(broom_1, disinfectant_1)",
  "not covered(bucket_1, dust_1)", "covered(bucket_1, disinfectant_1)",
  "not covered(swab_1, dust_1)", "covered(swab_1, disinfectant_1)",
]

[[robot]]
name = "robot"
kind = "manipulator"
"#;

#[test]
fn one_robots_goals_keep_the_tool_in_hand() {
    let (s, order) = ordered(TOOLS);
    let wipes: Vec<bool> = order.iter().map(|g| !g.positive).collect();
    // One tool after the other: the wipes together, the spreading together.
    let switches = wipes.windows(2).filter(|w| w[0] != w[1]).count();
    let named: Vec<String> = order.iter().map(|g| s.domain.fmt_lit(g)).collect();
    assert_eq!(switches, 1, "{named:?}");
}

/// Three potatoes to cover with fertilizer (an atomizer) and soil (a pot):
/// each can be sprayed with the container in hand or dipped into it, at
/// the same cost. Projected with the achiever the robot itself takes
/// (the one after which its later goals are cheapest), the order sprays
/// all three from one container, then from the other: 9 ticks, the
/// optimum; with the first achiever found, the projection held a potato
/// and kept the auction's alternating order (13 ticks).
const POTATOES: &str = r#"
name = "potatoes"
robot_dir = "../robots"
max_ticks = 64
objects = [
  "pot_1 potato_1 potato_2 potato_3 - item thing",
  "atomizer_1 - item thing device",
  "floor_1 - place thing",
  "fertilizer_1 soil_1 - substance",
]
init = [
  "at(robot, floor_1)", "handempty(robot)",
  "contains(atomizer_1, fertilizer_1)", "contains(pot_1, soil_1)",
  "fillable(pot_1)", "filled(pot_1, soil_1)",
  "on(atomizer_1, floor_1)", "on(pot_1, floor_1)",
  "on(potato_1, floor_1)", "on(potato_2, floor_1)", "on(potato_3, floor_1)",
]
goal = [
  "covered(potato_1, fertilizer_1)", "covered(potato_1, soil_1)",
  "covered(potato_2, fertilizer_1)", "covered(potato_2, soil_1)",
  "covered(potato_3, fertilizer_1)", "covered(potato_3, soil_1)",
]

[[robot]]
name = "robot"
kind = "manipulator"
"#;

#[test]
fn the_projection_takes_the_achiever_the_robot_takes() {
    let (s, order) = ordered(POTATOES);
    let named: Vec<String> = order.iter().map(|g| s.domain.fmt_lit(g)).collect();
    let soil = s.domain.object("soil_1").unwrap();
    let with_soil: Vec<bool> = order.iter().map(|g| g.atom.args.contains(&soil)).collect();
    let switches = with_soil.windows(2).filter(|w| w[0] != w[1]).count();
    assert_eq!(switches, 1, "one container, then the other: {named:?}");
}
