//! A robot lost at any tick (issue 13): the café stepped tick by tick with
//! its roles' state machines (the sim's world, both agents, Alex), the rover
//! told lost at the start of tick `k`, for every `k`. Wherever the arm alone
//! can finish (the rover had put the bottle on the counter), the mission
//! succeeds; before that it fails, and the reason names the loss or what
//! nobody left can do. A served condition that holds is not work to hand on.

use hbt_protocol::{GroundAction, RobotIdx};

/// Runs the café with the rover lost at the start of tick `lost_at`.
/// Returns whether the goal held, and the failure if Alex gave one.
fn cafe_with_the_rover_lost_at(lost_at: u64) -> (bool, Option<String>, Vec<(u64, GroundAction)>) {
    let (scn, mut team) = hbt_tests::cafe_initialized();
    let rover = scn.domain.robot("rover").unwrap();
    let mut lost = false;
    for tick in 0..scn.max_ticks as u64 {
        if team.sim.goal_holds() {
            return (true, None, team.sim.completed().to_vec());
        }
        if tick == lost_at {
            lost = true;
            team.sim.abandon(rover);
            if let Err(f) = team.alex.on_robot_lost(rover) {
                return (false, Some(f.reason), team.sim.completed().to_vec());
            }
        }
        for r in 0..scn.domain.robots.len() {
            let r = RobotIdx(r as u16);
            if lost && r == rover {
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
            if lost && p.robot == rover {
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
