//! The symbolic world as the planners see it: the team's ground actions and
//! one joint step with the sim's semantics (preconditions checked against the
//! state at the start of the tick, effects applied in robot order, each action
//! checked again before it applies; every shipped action takes one tick).

use hbt_planning::{Planner, PlanningError};
use hbt_protocol::action::holds;
use hbt_protocol::{AtomSet, GroundAction, Literal, RobotIdx, Scenario};

/// The most ground actions one robot may have for the exhaustive searches.
pub const MAX_ACTIONS: usize = 2_000_000;

/// Ground actions per robot, and the goal.
pub struct Model {
    pub planner: std::sync::Arc<Planner>,
    pub per_robot: Vec<Vec<GroundAction>>,
    pub goal: Vec<Literal>,
}

impl Model {
    /// The model of `scenario`: every ground action of every robot whose
    /// static preconditions hold (the exhaustive searches need them all;
    /// more than [`MAX_ACTIONS`] per robot is refused).
    pub fn new(planner: std::sync::Arc<Planner>, scenario: &Scenario) -> Result<Model, PlanningError> {
        let d = planner.domain().clone();
        let per_robot = (0..d.robots.len())
            .map(|r| planner.ground_actions(RobotIdx(r as u16), MAX_ACTIONS))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Model {
            planner,
            per_robot,
            goal: scenario.goal.clone(),
        })
    }

    pub fn goal_holds(&self, s: &AtomSet) -> bool {
        self.goal.iter().all(|g| holds(s, g))
    }

    /// The actions `robot` can start in `s`.
    pub fn applicable(&self, s: &AtomSet, robot: usize) -> Vec<&GroundAction> {
        let d = self.planner.domain();
        self.per_robot[robot]
            .iter()
            .filter(|a| a.unmet_pre(d, s).is_none())
            .collect()
    }

    /// The actions `robot` can start in `s`, each with its index in
    /// `per_robot[robot]`.
    pub fn applicable_indexed(&self, s: &AtomSet, robot: usize) -> Vec<(u32, &GroundAction)> {
        let d = self.planner.domain();
        self.per_robot[robot]
            .iter()
            .enumerate()
            .filter(|(_, a)| a.unmet_pre(d, s).is_none())
            .map(|(i, a)| (i as u32, a))
            .collect()
    }

    /// Every robot's applicable actions in `s`.
    pub fn applicable_all(&self, s: &AtomSet) -> Vec<Vec<&GroundAction>> {
        (0..self.per_robot.len()).map(|r| self.applicable(s, r)).collect()
    }

    /// One tick with these actions started (one per robot at most; all
    /// applicable in `s`). Returns the next state and how many actions took
    /// effect (a later robot's action fails if an earlier one undid its
    /// preconditions, as in the sim).
    pub fn step(&self, s: &AtomSet, joint: &[Option<&GroundAction>]) -> (AtomSet, u32) {
        let d = self.planner.domain();
        let mut next = s.clone();
        let mut done = 0;
        for a in joint.iter().flatten() {
            if a.unmet_pre(d, &next).is_none() {
                a.apply(d, &mut next);
                done += 1;
            }
        }
        (next, done)
    }

    /// h_max of the goal from `s`: the costliest goal literal under the
    /// relaxed estimate where a literal's cost is its cheapest achiever plus
    /// its costliest precondition. Admissible for actions and for ticks.
    pub fn h_max(&self, s: &AtomSet) -> u32 {
        let p = &self.planner;
        let costs = p.h_max(s);
        self.goal.iter().map(|g| p.cost(&costs, s, g)).max().unwrap_or(0)
    }
}
