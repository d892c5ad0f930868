//! Decisions bounded by design: the planner's estimates on a staged depot
//! whose drones park on a shelf (the backward search used to dive along
//! chains of quadrupeds passing a parcel from shelf to shelf, 60 levels
//! deep, and never came back), and a decision budget that, once reached,
//! ends an estimate with the best value found and says so.

use hbt_bench::depot::DepotSpec;
use hbt_tests::{hbt_ok, write_variant};

/// The depot of 10 stations, 30 quadrupeds and 10 drones parked on a shelf
/// (too large to ground: estimated backwards), run in process with
/// `budget`: its JSON summary and its log records.
fn depot_run(budget: u64) -> (serde_json::Value, Vec<hbt_tests::log::Record>) {
    let w = DepotSpec {
        stations: 10,
        quadrupeds: 30,
        drones: 10,
        items: 150,
        drones_on_shelf: true,
        seed: 0,
    }
    .generate();
    let (_dir, file) = write_variant(&w.text);
    let out = hbt_ok(&[
        "run",
        file.to_str().unwrap(),
        "--in-process",
        "--json",
        "--decision-budget",
        &budget.to_string(),
        "--log-format",
        "json",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .expect("a JSON line");
    let summary: serde_json::Value = serde_json::from_str(line).unwrap();
    let records = hbt_tests::log::records(&String::from_utf8_lossy(&out.stderr));
    (summary, records)
}

#[test]
fn a_depot_whose_drones_park_on_a_shelf_is_planned_within_a_small_budget() {
    // Fifty times below the default: no estimate here needs that many.
    let (summary, records) = depot_run(20_000);
    assert_eq!(summary["success"], true, "{summary}");
    assert!(
        !records.iter().any(|r| r.kind() == "decision_budget"),
        "an estimate reached the budget"
    );
    // Staged teams keep every stage busy: the lower bound is 35 ticks (3 +
    // 2 x the 16 loads of each arm); the issue asks for <= 1.25x (43).
    let ticks = summary["ticks"].as_u64().unwrap();
    assert!(ticks <= 43, "{ticks} ticks against a lower bound of 35");
}

#[test]
fn a_budget_reached_is_a_note_and_the_mission_goes_on() {
    let (summary, records) = depot_run(50);
    assert_eq!(summary["success"], true, "{summary}");
    let hit = records
        .iter()
        .find(|r| r.kind() == "decision_budget")
        .expect("a decision_budget event");
    assert_eq!(
        hit.0.get("budget").and_then(|v| v.as_u64()),
        Some(50),
        "{:?}",
        hit.0
    );
}
