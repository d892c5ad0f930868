//! A robot lost at any tick (issue 13): the café stepped tick by tick with
//! its roles' state machines (the sim's world, both agents, Alex), the rover
//! told lost at the start of tick `k`, for every `k`. Wherever the arm alone
//! can finish (the rover had put the bottle on the counter), the mission
//! succeeds; before that it fails, and the reason names the loss or what
//! nobody left can do. A served condition that holds is not work to hand on.

use hbt_protocol::{GroundAction, RobotIdx};

/// A run with `robot` lost at the start of tick `lost_at`: whether the goal
/// held, the failure if Alex gave one, the completed actions.
type Outcome = (bool, Option<String>, Vec<(u64, GroundAction)>);

/// Steps `scenario` (seed 0) with its roles' state machines, in lock-step,
/// `robot` lost at the start of tick `lost_at` (`u64::MAX`: never).
fn run_with_loss(scenario: &str, robot: &str, lost_at: u64) -> Outcome {
    let path = hbt_tests::scenarios_dir().join(format!("{scenario}.toml"));
    let scn = std::sync::Arc::new(hbt_deploy::builtin::load(path.to_str().unwrap()).unwrap());
    let mut team = hbt_deploy::mission::Team::assemble(&scn, 0).expect("plannable");
    for p in team.alex.initialize().expect("initializes") {
        let ack = team.agents[p.robot.index()].on_patch(&p);
        team.alex.on_ack(&ack);
    }
    let gone = scn.domain.robot(robot).unwrap();
    let mut lost = false;
    for tick in 0..scn.max_ticks as u64 {
        if team.sim.goal_holds() {
            return (true, None, team.sim.completed().to_vec());
        }
        if tick == lost_at {
            lost = true;
            team.sim.abandon(gone);
            if let Err(f) = team.alex.on_robot_lost(gone) {
                return (false, Some(f.reason), team.sim.completed().to_vec());
            }
        }
        for r in 0..scn.domain.robots.len() {
            let r = RobotIdx(r as u16);
            if lost && r == gone {
                continue;
            }
            let msg = team.sim.tick_msg(r);
            let rep = team.agents[r.index()].on_tick(&msg);
            for c in team.agents[r.index()].adapter_mut().take_commands() {
                team.sim.on_command(c);
            }
            team.alex.on_report(&rep);
        }
        let patches = match team.alex.end_tick() {
            Ok(p) => p,
            Err(f) => return (false, Some(f.reason), team.sim.completed().to_vec()),
        };
        for p in patches {
            if lost && p.robot == gone {
                continue;
            }
            let ack = team.agents[p.robot.index()].on_patch(&p);
            for c in team.agents[p.robot.index()].adapter_mut().take_commands() {
                team.sim.on_command(c);
            }
            team.alex.on_ack(&ack);
        }
        team.sim.end_tick();
    }
    (team.sim.goal_holds(), None, team.sim.completed().to_vec())
}

fn cafe_with_the_rover_lost_at(lost_at: u64) -> Outcome {
    run_with_loss("cafe", "rover", lost_at)
}

#[test]
fn the_rover_lost_at_any_tick_fails_the_cafe_only_while_its_work_is_needed() {
    let d = hbt_tests::cafe_domain();
    // The reference: nobody lost.
    let (ok, why, reference) = cafe_with_the_rover_lost_at(u64::MAX);
    assert!(ok, "{why:?}");
    let put = reference
        .iter()
        .find(|(_, a)| d.fmt_action(a) == "rover.PutOn(bottle, counter)")
        .map(|(t, _)| *t)
        .expect("the rover puts the bottle on the counter");
    let end = reference.last().unwrap().0 + 1;
    for k in 0..=end {
        let (ok, why, _) = cafe_with_the_rover_lost_at(k);
        if k > put {
            assert!(ok, "lost at tick {k}, after its work was done: {why:?}");
        } else {
            assert!(
                !ok,
                "lost at tick {k}, before its work was done, and still a success?"
            );
            let why = why.unwrap_or_default();
            assert!(
                why.contains("rover") || why.contains("no robot"),
                "tick {k}: {why}"
            );
        }
    }
}

/// The three-robot scenario, each robot lost at the start of every tick:
/// wherever the lost robot had nothing left to do (in the run where nobody
/// is lost, its last action was done), the others finish.
#[test]
fn in_a_three_robot_team_a_robot_lost_once_its_part_is_done_leaves_the_others_to_finish() {
    let (ok, why, reference) = run_with_loss("apple_handover", "arm", u64::MAX);
    assert!(ok, "{why:?}");
    let d = hbt_deploy::builtin::load(
        hbt_tests::scenarios_dir()
            .join("apple_handover.toml")
            .to_str()
            .unwrap(),
    )
    .unwrap()
    .domain;
    let end = reference.last().unwrap().0 + 1;
    for robot in &d.robots {
        let idx = d.robot(&robot.name).unwrap();
        let last = reference
            .iter()
            .filter(|(_, a)| a.robot == idx)
            .map(|(t, _)| *t)
            .max();
        for k in 0..=end {
            let (ok, why, _) = run_with_loss("apple_handover", &robot.name, k);
            if last.is_none_or(|l| k > l) {
                assert!(ok, "{} lost at tick {k}, its part done: {why:?}", robot.name);
            } else if !ok {
                // It had work left: a failure must say why.
                assert!(
                    why.is_some_and(|w| !w.is_empty()),
                    "{} lost at tick {k}: no reason",
                    robot.name
                );
            }
        }
    }
}
