//! The order of one robot's goals: each next goal the one cheapest from
//! where the previous ones leave the world.
//!
//! The auction decides who does what from the state of now, where every
//! goal costs what it costs alone; the order it hands the goals out in
//! follows the loads, not the world. For one robot with a rag and a
//! bottle of disinfectant, wiping four things and disinfecting them,
//! that order alternated the tools (grasp the rag, wipe, put it down,
//! grasp the bottle, spread, put it down, and again: 24 ticks where 12
//! do). Chained from the projected state (see
//! [`hbt_planning::Planner::project`]), the next goal is the one the robot
//! finishes soonest from where the last one leaves it: with the rag in
//! hand, the next wipe.
//!
//! `Planner::order_by_conflicts` repairs an order where one goal's plan
//! spoils a later one's, and it judges by relaxed plans that miss what a
//! put-down gives back (it puts each wipe before each spreading, since the
//! bottle in hand takes the hand the rag needs). So three orders are
//! weighed by the same projection, one goal after the other: the auction's
//! repaired (as before), the chain, and the chain repaired. The one that
//! leaves the fewest goals undone at the end, then the cheapest in all,
//! wins; the auction's, repaired, where they tie.
//!
//! Bounded: small worlds only (a kept grounding), at most
//! [`MAX_CHAINED`] goals per robot, since each step costs a relaxed pass.

use hbt_planning::{Costs, Planner};
use hbt_protocol::action::holds;
use hbt_protocol::{AtomSet, Literal, RobotIdx};

/// Goals per robot beyond which the auction's order is kept.
pub const MAX_CHAINED: usize = 16;

/// Later goals an achiever's tie is weighed against at most (as the
/// robot's own extension does).
const MAX_LATER_GOALS: usize = 8;

/// The order `robot` gets `goals` in (the auction's order given): see the
/// module doc.
pub fn best_order(
    planner: &Planner,
    robot: RobotIdx,
    goals: Vec<Literal>,
    state: &AtomSet,
    costs: &Costs,
) -> Vec<Literal> {
    let repaired = |o: Vec<Literal>| planner.order_by_conflicts(o, state, costs, Some((robot, &[])), false);
    if goals.len() < 3 || goals.len() > MAX_CHAINED || !planner.is_grounded() {
        return repaired(goals);
    }
    let w = World {
        planner,
        robot,
        state,
        costs,
    };
    let chained = w.chain(goals.clone());
    let candidates = [repaired(goals), repaired(chained.clone()), chained];
    let scores: Vec<(usize, u32)> = candidates.iter().map(|o| w.score(o)).collect();
    let best = (0..candidates.len()).min_by_key(|&k| (scores[k], k)).unwrap_or(0);
    candidates.into_iter().nth(best).expect("three orders")
}

/// One robot's goals weighed from the team's state.
struct World<'a> {
    planner: &'a Planner,
    robot: RobotIdx,
    state: &'a AtomSet,
    costs: &'a Costs,
}

impl World<'_> {
    /// The robot's estimate of `g` from `at` (the state of now when `None`).
    fn estimate(&self, at: &Option<(AtomSet, Costs)>, g: &Literal) -> u32 {
        let (s, c) = at.as_ref().map_or((self.state, self.costs), |(s, c)| (s, c));
        crate::allocation::estimate(self.planner, c, s, self.robot, g, &[*g])
    }

    /// Where achieving `g` from `at` leaves the world (projected), `at`
    /// itself when `g` holds there, `None` when the robot has no achiever.
    /// Among equally cheap achievers, the one the robot itself would take
    /// with `later` after `g` (the one after which they are cheapest): the
    /// potato sprayed with the atomizer in hand, not dipped into it, so
    /// that the next goal is the next spraying.
    fn after(
        &self,
        at: Option<(AtomSet, Costs)>,
        g: &Literal,
        later: &[Literal],
    ) -> Option<Option<(AtomSet, Costs)>> {
        let (s, c) = at.as_ref().map_or((self.state, self.costs), |(s, c)| (s, c));
        if holds(s, g) {
            return Some(at);
        }
        let (op, cost) = self.planner.best_achiever(self.robot, g, s, c, &[*g])?;
        let later: Vec<Literal> = later
            .iter()
            .filter(|l| !holds(s, l))
            .take(MAX_LATER_GOALS)
            .copied()
            .collect();
        let op = match later.is_empty() {
            true => op,
            false => {
                self.planner
                    .cheapest_for_later_goals(self.robot, g, op, cost, &later, s, c, &[*g], &|_| 0)
            }
        };
        let next = self.planner.project(&op, s, c);
        let next_costs = self.planner.h_add(&next);
        Some(Some((next, next_costs)))
    }

    /// An order's projected outcome: how many of its goals do not hold once
    /// the last is achieved, and the sum of the robot's estimates, each from
    /// where the goals before it leave the world.
    fn score(&self, order: &[Literal]) -> (usize, u32) {
        let mut here: Option<(AtomSet, Costs)> = None;
        let mut total = 0u32;
        for (k, g) in order.iter().enumerate() {
            total = total.saturating_add(self.estimate(&here, g));
            match self.after(here, g, &order[k + 1..]) {
                Some(next) => here = next,
                None => return (usize::MAX, hbt_planning::INF),
            }
        }
        let end = here.as_ref().map_or(self.state, |(s, _)| s);
        (order.iter().filter(|g| !holds(end, g)).count(), total)
    }

    /// `goals` (the auction's order) chained greedily: each next the one
    /// the robot estimates cheapest from where the last leaves the world,
    /// the earlier in `goals` where they tie.
    fn chain(&self, goals: Vec<Literal>) -> Vec<Literal> {
        let mut rest = goals;
        let mut out: Vec<Literal> = Vec::with_capacity(rest.len());
        let mut here: Option<(AtomSet, Costs)> = None;
        while !rest.is_empty() {
            let (k, _) = rest
                .iter()
                .enumerate()
                .map(|(k, g)| (k, self.estimate(&here, g)))
                .min_by_key(|&(k, v)| (v, k))
                .expect("not empty");
            let g = rest.remove(k);
            out.push(g);
            match self.after(here, &g, &rest) {
                Some(next) => here = next,
                None => {
                    // Nobody can tell where this one leaves the world: the
                    // rest keep their order.
                    out.append(&mut rest);
                    break;
                }
            }
        }
        out
    }
}
