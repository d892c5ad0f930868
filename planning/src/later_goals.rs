//! Among equally cheap achievers, the one that serves the goals after it:
//! the robot's own choice of extension (`hbt_agent`) and Alex's projection
//! of a robot's goal order (`hbt_coordinator::sequencing`) take the same,
//! so that the order Alex weighs is the one the robot then walks.

use super::{Costs, INF, Operator, Planner, Rank};
use hbt_protocol::{AtomSet, GroundAction, Literal, RobotIdx};

/// Equally cheap achievers weighed against each other at most this many.
const MAX_TIED: usize = 4;

/// States one search of [`Planner::least_searched`] expands at most.
const MAX_SEARCHED: usize = 128;

impl Planner {
    /// Among achievers as cheap as `op` (at `cost`, with `penalty`), the one
    /// the robot's searched plans say is quickest with its next goal after
    /// it (see `least_searched` below); where a search cannot tell,
    /// the one after which the robot's later goals are cheapest (h_add from
    /// the projected state, see `Planner::project`), `op` where they tie. Three
    /// pots to water with a can: dipping each pot into the can and pouring
    /// the can over it cost the same for one pot, but after pouring the robot
    /// holds the can for the next two (4 ticks against 8). A small world only
    /// (a kept grounding): each candidate costs a relaxed pass.
    #[allow(clippy::too_many_arguments)]
    pub fn cheapest_for_later_goals(
        &self,
        robot: RobotIdx,
        condition: &Literal,
        op: Operator,
        cost: u32,
        later: &[Literal],
        belief: &AtomSet,
        costs: &Costs,
        exclude: &[Literal],
        penalty: &dyn Fn(&Operator) -> u32,
    ) -> Operator {
        let mut tied = vec![op];
        while tied.len() < MAX_TIED {
            let seen: Vec<GroundAction> = tied.iter().map(|o| o.action.clone()).collect();
            let fresh = |o: &Operator| {
                if seen.contains(&o.action) { INF } else { penalty(o) }
            };
            let rank = Rank {
                penalty: &fresh,
                below: cost.saturating_add(1),
                ..Rank::default()
            };
            match self.best_achiever_by(robot, condition, belief, costs, exclude, &rank) {
                Some((o, c)) if c <= cost => tied.push(o),
                _ => break,
            }
        }
        if tied.len() == 1 {
            return tied.swap_remove(0);
        }
        let score = |o: &Operator| {
            let after = self.project(o, belief, costs);
            let c = self.h_add(&after);
            later
                .iter()
                .fold(0u32, |sum, g| sum.saturating_add(self.cost(&c, &after, g)))
        };
        if let Some(k) = self.least_searched(robot, &tied, later, belief) {
            return tied.swap_remove(k);
        }
        let mut best = 0;
        let mut best_score = score(&tied[0]);
        for (k, o) in tied.iter().enumerate().skip(1) {
            let v = score(o);
            if v < best_score {
                (best, best_score) = (k, v);
            }
        }
        tied.swap_remove(best)
    }

    /// Among `tied`, the one whose searched plan (see
    /// [`Planner::search_plan`]: its preconditions' plan and its own
    /// ticks) and the searched plan of the next of `later` from where it
    /// leaves the world (with the goals of `later` that hold now and not
    /// there) take the fewest ticks together, the earlier where
    /// they tie; `None` where a search finds nothing within its bound for
    /// one of them, or they all tie (the relaxed measure decides then).
    ///
    /// By h_add, soaking the keg in the disinfectant and spreading the
    /// disinfectant over the keg cost the same, and so they do from the
    /// projection, which never deletes; searched, the bottle is fetched
    /// and carried to the keg, and the towel for the next goal is where
    /// the bottle was (4 + 5 ticks), where the keg goes to the bottle and
    /// the towel (3 + 3).
    fn least_searched(
        &self,
        robot: RobotIdx,
        tied: &[Operator],
        later: &[Literal],
        belief: &AtomSet,
    ) -> Option<usize> {
        let actions = self.own_actions(robot)?;
        let d = self.domain();
        let holds = hbt_protocol::action::holds;
        let next = later.iter().find(|l| !holds(belief, l));
        let mut totals = Vec::with_capacity(tied.len());
        for o in tied {
            // Every precondition, not the unmet alone: the robot stands at
            // the keg now, and would not once it has fetched the bottle.
            let (mut end, ticks) = match o.pre.iter().all(|p| holds(belief, p)) {
                true => (belief.clone(), 0),
                false => {
                    let p = self.search_plan(robot, &actions, &o.pre, belief, MAX_SEARCHED, &|_| 0)?;
                    (p.end, p.ticks)
                }
            };
            o.action.apply(d, &mut end);
            // The next goal to do, and the later ones that hold now but
            // not where this leaves the world (the lens taken off the
            // camera to be dipped is to be put back).
            let mut then_goals: Vec<Literal> = later
                .iter()
                .filter(|l| holds(belief, l) && !holds(&end, l))
                .copied()
                .collect();
            if let Some(l) = next.filter(|l| !holds(&end, l)) {
                then_goals.push(*l);
            }
            let then = match then_goals.is_empty() {
                true => 0,
                false => {
                    self.search_plan(robot, &actions, &then_goals, &end, MAX_SEARCHED, &|_| 0)?
                        .ticks
                }
            };
            totals.push(ticks.saturating_add(o.duration).saturating_add(then));
        }
        let least = *totals.iter().min()?;
        if totals.iter().all(|&t| t == least) {
            return None;
        }
        totals.iter().position(|&t| t == least)
    }
}
