//! End-to-end missions through the in-process driver: the café's delegation,
//! the paper's scenario 3, the drone scenario, a disturbance recovered, an
//! impossible goal, a livelock and the tick bound, each ending with a clear outcome.

use hbt_protocol::Event;
use hbt_tests::{load_variant, run, run_shipped, shipped};

#[test]
fn cafe_succeeds_with_a_delegation_to_the_rover() {
    for seed in 0..4 {
        let run = run_shipped("cafe", seed);
        let r = &run.result;
        assert!(r.success, "seed {seed}: {}", r.reason);
        assert_eq!(run.helpers(), vec!["rover"]);
        assert!(
            run.events.iter().any(|e| matches!(e, Event::Retired { .. })),
            "the delegated subtree is retired"
        );
        // The rover brings the bottle (move, grab, move, put), the arm places it.
        let done = run.completed();
        assert_eq!(done.len(), 6, "{done:?}");
        assert_eq!(done[3], "rover.PutOn(bottle, counter)");
        assert_eq!(
            &done[4..],
            ["arm.Grab(bottle, counter)", "arm.PutOn(bottle, counter_spot)"]
        );
        assert!(r.ticks <= 8, "seed {seed}: {} ticks", r.ticks);
        // The rover's delegated subtree is gone again; the arm kept its own.
        assert_eq!(r.tree_nodes["rover"], 1);
        assert!(r.tree_nodes["arm"] > 5);
    }
}

#[test]
fn same_seed_same_run() {
    let (a, b) = (run_shipped("apple_handover", 3), run_shipped("apple_handover", 3));
    assert_eq!(a.events, b.events);
    assert_eq!(a.result.ticks, b.result.ticks);
}

#[test]
fn scenario3_arm_grasps_the_apple_the_quadruped_brought() {
    for seed in 0..4 {
        let run = run_shipped("apple_handover", seed);
        assert!(run.result.success, "seed {seed}: {}", run.result.reason);
        assert_eq!(run.helpers(), vec!["dog"]);
        let done = run.completed();
        assert!(
            done.contains(&"dog.PutOn(apple, counter)".to_string()),
            "{done:?}"
        );
        assert_eq!(done.last().unwrap(), "arm.Grab(apple, counter)");
    }
}

#[test]
fn rooftop_parcel_needs_the_drone() {
    let run = run_shipped("rooftop_parcel", 0);
    assert!(run.result.success, "{}", run.result.reason);
    assert_eq!(run.helpers(), vec!["drone"]);
    let done = run.completed();
    assert!(
        done.iter()
            .any(|a| a.starts_with("drone.LandOnWithObject(parcel, ")),
        "{done:?}"
    );
    assert_eq!(done.last().unwrap(), "dog.PutOn(parcel, kitchen_table)");
}

#[test]
fn bottle_moved_away_after_delivery_is_recovered() {
    let text = shipped("cafe")
        + r#"
[[disturbance]]
when = ["on(bottle, counter)"]
set = ["on(bottle, human)"]
clear = ["on(bottle, counter)"]
"#;
    let (_dir, s) = load_variant(&text);
    let run = run(s.unwrap(), 0);
    assert!(run.result.success, "{}", run.result.reason);
    assert!(run.events.iter().any(|e| matches!(e, Event::Disturbance { .. })));
    let puts = run
        .completed()
        .iter()
        .filter(|a| *a == "rover.PutOn(bottle, counter)")
        .count();
    assert_eq!(puts, 2, "the rover brings the bottle again after the disturbance");
}

#[test]
fn failing_action_is_retried() {
    let text =
        shipped("cafe") + "\n[[disturbance]]\nat_tick = 0\nfail_action = { robot = \"rover\", nth = 2 }\n";
    let (_dir, s) = load_variant(&text);
    let run = run(s.unwrap(), 0);
    assert!(run.result.success, "{}", run.result.reason);
    assert_eq!(run.result.actions_failed, 1);
}

#[test]
fn impossible_goal_ends_with_the_reason() {
    // Nobody reaches the counter spot without this fact.
    let (_dir, s) = load_variant(&shipped("cafe").replace("\"reaches(arm, counter_spot)\",", ""));
    let r = run(s.unwrap(), 0).result;
    assert!(!r.success);
    assert!(
        r.reason.starts_with("this task cannot be completed"),
        "{}",
        r.reason
    );
    assert!(
        r.reason.contains("on(bottle, counter_spot)") && r.reason.contains("reaches(arm, counter_spot)"),
        "{}",
        r.reason
    );
    assert_eq!(r.ticks, 0);
}

#[test]
fn unreachable_helper_step_ends_with_the_reason() {
    // The human is out of the rover's way: nobody can bring the bottle.
    let (_dir, s) = load_variant(&shipped("cafe").replace(
        "\"high(counter_spot)\",",
        "\"high(counter_spot)\", \"blocked(human)\",",
    ));
    let r = run(s.unwrap(), 0).result;
    assert!(!r.success);
    assert!(r.reason.contains("cannot be completed"), "{}", r.reason);
}

#[test]
fn conflicting_goals_end_with_a_reason() {
    // The bottle cannot be on the counter and by the dock at once: the rover
    // would carry it back and forth for ever.
    let text = shipped("cafe").replace(
        "goal = [\"on(bottle, counter_spot)\"]",
        "goal = [\"on(bottle, counter)\", \"on(bottle, dock)\"]",
    );
    let (_dir, s) = load_variant(&text);
    let r = run(s.unwrap(), 0).result;
    assert!(!r.success);
    // With PA-BT's conflict rule the rover reorders its goals until one
    // needs the other undone: a cycle, or (without the rule) a livelock.
    assert!(
        r.reason.starts_with("livelock") || r.reason.contains("(a cycle)"),
        "{}",
        r.reason
    );
    assert!(r.ticks < 60, "detected before the tick bound");
}

#[test]
fn tick_bound_gives_a_reason() {
    let (_dir, s) = load_variant(&shipped("cafe").replace("max_ticks = 60", "max_ticks = 3"));
    let r = run(s.unwrap(), 0).result;
    assert!(!r.success);
    assert!(r.reason.contains("tick bound (3)"), "{}", r.reason);
    assert_eq!(r.ticks, 3);
}

/// Two rooms; only the robot in the kitchen sees the apple. The robot in the
/// hall must fetch it: it cannot ground the grab from what it sees, asks for
/// help, and Alex (whose view merges both robots' observations) hands the
/// grab back to it, ordered so that it walks over first and then sees the apple.
const TWO_ROOMS: &str = r#"
name = "two_rooms"
max_ticks = 20
types = ["room"]
predicates = ["in_room(place, room)"]
objects = ["kitchen hall - room", "table - place", "sofa - place", "apple - item"]
init = ["on(apple, table)", "at(cook, table)", "at(fetcher, sofa)", "handempty(cook)", "handempty(fetcher)",
        "in_room(table, kitchen)", "in_room(sofa, hall)"]
goal = ["holding(fetcher, apple)"]

[[robot]]
name = "cook"
kind = "quadruped"

[[robot]]
name = "fetcher"
kind = "quadruped"

[observation]
located = ["on", "at"]
carried = ["holding"]
closed = "closed"
room = "in_room"
"#;

#[test]
fn partial_observation_is_merged_by_alex() {
    let (_dir, s) = load_variant(TWO_ROOMS);
    let run = run(s.unwrap(), 0);
    assert!(run.result.success, "{}", run.result.reason);
    let asked: Vec<&Event> = run
        .events
        .iter()
        .filter(|e| matches!(e, Event::CallHelp { .. }))
        .collect();
    assert_eq!(asked.len(), 1, "the fetcher asks once: {asked:?}");
    assert_eq!(run.helpers(), vec!["fetcher"], "and is told to do it itself");
    assert_eq!(
        run.completed(),
        vec!["fetcher.MoveToNoObject(table)", "fetcher.Grab(apple, table)"]
    );
}

#[test]
fn random_action_failures_are_seeded_and_survived() {
    let (_dir, s) =
        load_variant(&shipped("cafe").replace("max_ticks = 60", "max_ticks = 60\naction_failure_p = 0.3"));
    let s = s.unwrap();
    let mut failed = 0;
    for seed in 0..8 {
        let a = run(s.clone(), seed);
        assert!(a.result.success, "seed {seed}: {}", a.result.reason);
        assert_eq!(a.events, run(s.clone(), seed).events, "seed {seed} repeats");
        failed += a.result.actions_failed;
    }
    assert!(failed > 0, "p = 0.3 over 8 runs fails some action");
}

/// Clearing a place one object at a time: to free its gripper for the
/// second turf the quadruped must not put the first back where it came
/// from (which undoes a goal already passed, and went round as a livelock,
/// BEHAVIOR-1K's `remove_sod`); it carries each one to the floor.
#[test]
fn clearing_a_place_puts_each_object_elsewhere_not_back() {
    let (_dir, s) = hbt_tests::load_variant(
        r#"
name = "clear_the_lawn"
objects = ["turf_1 turf_2 turf_3 - item", "floor lawn - place"]
init = ["at(dog, floor)", "handempty(dog)", "on(turf_1, lawn)", "on(turf_2, lawn)", "on(turf_3, lawn)"]
goal = ["not on(turf_1, lawn)", "not on(turf_2, lawn)", "not on(turf_3, lawn)"]

[[robot]]
name = "dog"
kind = "quadruped"
"#,
    );
    let r = hbt_tests::run(s.unwrap(), 0);
    assert!(r.result.success, "{}", r.result.reason);
    let puts: Vec<String> = r
        .completed()
        .into_iter()
        .filter(|a| a.contains("PutOn"))
        .collect();
    assert!(puts.iter().all(|p| p.ends_with(", floor)")), "{puts:?}");
}
