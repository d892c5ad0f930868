//! Random worlds against the optimum: seeded scenes in COHERENT's format
//! (`hbt_bench::random_world`: rooms and doors, tables high and low,
//! containers open and closed, a mixed team of COHERENT's kinds, a few
//! goals), each run by hbt in process and searched by the optimal tick
//! search. Wherever the optimum finds a plan hbt must succeed, within 1.5x
//! its ticks, with no decision over its budget; over a fixed sample the
//! mean must stay within 1.1x.
//!
//! The property test draws its worlds with proptest, from a fixed seed (the
//! same worlds on every run), and shrinks a failing one towards fewer rooms,
//! robots, objects and goals, so a failure comes back as a small world; its
//! name (`random_r.._s..`) is the world: `hbt bench random` writes it as a
//! task file and a scenario. `hbt bench random --worlds 2000` runs more,
//! with larger teams.

use hbt_bench::random_world::{WorldCheck, WorldSpec, check};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use std::ops::RangeInclusive;

/// States the optimal search may expand per world (and 25 times as many
/// generated): enough for most of these small worlds; one it cannot finish
/// in that is checked for success only. (The search's time goes almost all
/// to the worlds it cannot finish: hbt runs all 60 of the fixed sample in
/// under a second.)
const OPTIMAL_BUDGET: usize = 1_000;

/// The worst ratio to the optimum's ticks allowed on one world.
const MAX_RATIO: f64 = 1.5;

/// Worlds of `robots` robots among `dogs`, `drones` and `arms` (someone
/// who carries things among them), with `objects` objects and `goals`
/// goals, in 1-3 rooms.
fn worlds(
    dogs: RangeInclusive<u32>,
    drones: RangeInclusive<u32>,
    arms: RangeInclusive<u32>,
    robots: RangeInclusive<u32>,
    objects: RangeInclusive<u32>,
    goals: RangeInclusive<u32>,
) -> impl Strategy<Value = WorldSpec> {
    (1u32..=3, dogs, drones, arms, objects, goals, any::<u64>())
        .prop_filter("a team of that size, someone carries things", move |w| {
            robots.contains(&(w.1 + w.2 + w.3)) && w.1 + w.2 > 0
        })
        .prop_map(|(rooms, dogs, drones, arms, objects, goals, seed)| WorldSpec {
            rooms,
            dogs,
            drones,
            arms,
            objects,
            goals,
            seed,
        })
}

/// Small worlds: up to two dogs, a drone, two arms, 1-6 objects, 1-4 goals.
fn small_world() -> impl Strategy<Value = WorldSpec> {
    worlds(0..=2, 0..=1, 0..=2, 1..=5, 1..=6, 1..=4)
}

/// Larger worlds: 4-6 robots of mixed kinds (at most one drone, as in
/// COHERENT), 3-8 objects, 5-8 goals.
fn larger_world() -> impl Strategy<Value = WorldSpec> {
    worlds(0..=4, 0..=1, 0..=4, 4..=6, 3..=8, 5..=8)
}

/// The optimum's budget on the larger worlds: about a third of them it
/// solves within it, most of the rest it cannot (six robots' joint steps);
/// where it solves one it does so in well under a second.
const LARGER_OPTIMAL_BUDGET: usize = 200;

/// What is wrong with hbt on the world checked, if anything: besides
/// [`WorldCheck::fault`], a failure where the optimum neither found a plan
/// nor proved that none exists (hbt's refusal at tick 0 is a proof too, by
/// delete relaxation, but it is not taken on its own word here).
fn wrong(c: &WorldCheck) -> Option<String> {
    if let Some(why) = &c.not_expressible {
        return Some(format!("{}: not expressible: {why}", c.world));
    }
    let fault = c.fault(MAX_RATIO).or_else(|| c.undecided_failure())?;
    Some(format!("{}: {fault}", describe(c)))
}

fn describe(c: &WorldCheck) -> String {
    format!(
        "{}: hbt {:?} ticks (success {}, {}), optimum {:?} (bound {:?})",
        c.world, c.hbt_ticks, c.hbt_success, c.hbt_note, c.optimal_ticks, c.optimal_bound
    )
}

proptest! {
    #![proptest_config(Config {
        cases: 160,
        rng_seed: RngSeed::Fixed(30),
        failure_persistence: None,
        max_shrink_iters: 200,
        ..Config::default()
    })]

    #[test]
    fn hbt_holds_against_the_optimum_on_random_worlds(spec in small_world()) {
        let c = check(&spec, OPTIMAL_BUDGET);
        if let Some(wrong) = wrong(&c) {
            prop_assert!(false, "{wrong}");
        }
    }
}

proptest! {
    #![proptest_config(Config {
        cases: 40,
        rng_seed: RngSeed::Fixed(31),
        failure_persistence: None,
        max_shrink_iters: 100,
        ..Config::default()
    })]

    /// On the larger worlds the optimum often decides nothing within its
    /// budget; hbt must then succeed all the same, unless the optimum proved
    /// that no plan exists.
    #[test]
    fn hbt_holds_on_larger_random_worlds(spec in larger_world()) {
        let c = check(&spec, LARGER_OPTIMAL_BUDGET);
        if let Some(wrong) = wrong(&c) {
            prop_assert!(false, "{wrong}");
        }
    }
}

/// A fixed sample drawn as `hbt bench random` draws (up to 3 robots and 4
/// goals): none at fault, the mean ratio within 1.1x, and about half of
/// them with an optimum found (31 of the 60 at this budget; 12 have no plan
/// at all; a sample the search cannot finish proves nothing).
#[test]
fn random_worlds_average_near_the_optimum() {
    let checks: Vec<WorldCheck> = (0..60)
        .map(|seed| check(&WorldSpec::draw(7_000 + seed, 3, 4), OPTIMAL_BUDGET))
        .collect();
    let faults: Vec<String> = checks
        .iter()
        .filter_map(|c| c.fault(MAX_RATIO).map(|f| format!("{}: {f}", describe(c))))
        .collect();
    assert!(
        faults.is_empty(),
        "{} world(s) at fault:\n{}",
        faults.len(),
        faults.join("\n")
    );
    let ratios: Vec<f64> = checks.iter().filter_map(WorldCheck::ratio).collect();
    assert!(
        ratios.len() >= 28,
        "only {} of 60 worlds with an optimum",
        ratios.len()
    );
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    assert!(mean <= 1.1, "mean ratio {mean:.3} over {} worlds", ratios.len());
}

/// Worlds that random sampling once found at fault, by name (see
/// docs/benchmarks.md#random-worlds-against-the-optimum for what each
/// taught): a drone held for an arm that needed it elsewhere first, a dog
/// ordering its steps by another dog's hands, an extension grounded where
/// the drone was before, two dogs each waiting for the other to open the
/// cabinet.
#[test]
fn worlds_once_at_fault_hold() {
    for name in [
        "random_r3_d0_q1_a2_o4_g3_s7013",
        "random_r2_d1_q1_a1_o6_g2_s7035",
        "random_r2_d2_q0_a2_o2_g2_s17659635059806370031",
        "random_r2_d2_q0_a0_o2_g2_s17659635027506998374",
    ] {
        let spec = WorldSpec::parse(name).unwrap_or_else(|| panic!("{name}: not a world name"));
        let c = check(&spec, OPTIMAL_BUDGET);
        assert!(c.hbt_success, "{}", describe(&c));
        assert!(c.fault(MAX_RATIO).is_none(), "{}", describe(&c));
    }
}

/// A larger world (3 arms, a dog and a drone, 6 goals) hbt once livelocked
/// on where the optimum decides nothing in reach: the drone's job of flying
/// the plate to the dog, planned while it waited for the arm to load it,
/// took off from the table its own earlier goal had it land on, and the
/// drone landed back every other tick. Work planned past a wait now gets
/// PA-BT's conflict rule as well: the job moves before the goal it undoes.
#[test]
fn a_job_planned_past_a_wait_goes_before_the_goal_it_undoes() {
    let spec = WorldSpec::parse("random_r3_d1_q1_a3_o5_g7_s9012").expect("a world name");
    // The optimum is only asked briefly: hbt is what is checked here.
    let c = check(&spec, 50);
    assert!(c.hbt_success, "{}", describe(&c));
    assert_eq!(c.budget_hits, 0, "{}", describe(&c));
}
