//! A bounded search for one robot's real plan to one goal: what a
//! projection of its goals costs where the relaxed estimate cannot tell.
//!
//! The relaxed projection ([`Planner::project`]) never deletes: after the
//! robot walks to the sink, it is still where it was, and a towel in hand
//! leaves the hand free. Two orders of a robot's goals then look the same
//! where one walks back to soak the rag (`clean_a_flat_panel_monitor`:
//! wipe the dust, then soak for the stain, 7 ticks; soak first, 5). And
//! two achievers look the same where one carries a bottle there and back
//! (`clean_a_beer_keg`, see `Planner::cheapest_for_later_goals`). A best-first
//! search over the robot's own ground actions, with deletes, gives the
//! plan's true length and where it leaves the world; it is bounded in
//! states expanded, and the caller falls back on the relaxed projection
//! where the bound is reached.

use crate::{Costs, INF, Planner};
use hbt_protocol::action::{GroundAction, holds};
use hbt_protocol::{AtomSet, Literal, RobotIdx};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::sync::Arc;

/// One robot's plan found by [`Planner::search_plan`].
#[derive(Clone, Debug)]
pub struct SearchedPlan {
    /// Its actions, in order.
    pub actions: Vec<GroundAction>,
    /// Ticks it takes (the actions' durations).
    pub ticks: u32,
    /// The world after it.
    pub end: AtomSet,
}

/// A robot's ground actions up to which its plans are searched; beyond,
/// [`Planner::own_actions`] has none and callers estimate as before.
pub const MAX_SEARCHED_ACTIONS: usize = 4_000;

/// Grounded operators (the whole team's) up to which plans are searched:
/// each state a search costs reads every one of them (a relaxed pass), so
/// in a larger world a decision would take seconds (a depot of 15 robots
/// and 45 goals: Alex's first tick 61 ms before the search, 4 s with it).
pub const MAX_SEARCHED_OPERATORS: usize = 20_000;

/// Goal states of the cheapest plan compared at most by their `tie`.
const MAX_TIED_ENDS: usize = 8;

/// A state the search reached: the state, its parent's index with the
/// action (index) from there, and the ticks so far.
type Reached = (AtomSet, Option<(usize, usize)>, u32);

impl Planner {
    /// `robot`'s ground actions, for [`Planner::search_plan`]: in a small
    /// world only (a kept grounding of at most [`MAX_SEARCHED_OPERATORS`]),
    /// up to [`MAX_SEARCHED_ACTIONS`]; listed once per planner.
    pub fn own_actions(&self, robot: RobotIdx) -> Option<Arc<Vec<GroundAction>>> {
        if !self.is_grounded() || self.grounded_operators() > MAX_SEARCHED_OPERATORS {
            return None;
        }
        let mut kept = self.own_actions.lock().unwrap_or_else(|e| e.into_inner());
        kept.entry(robot)
            .or_insert_with(|| {
                self.ground_actions(robot, MAX_SEARCHED_ACTIONS)
                    .ok()
                    .map(Arc::new)
            })
            .clone()
    }

    /// A plan of `robot`'s own `actions` (see [`Planner::own_actions`])
    /// that makes every literal of `goal` true from `state`, the others
    /// standing still: best-first on ticks so far plus the robot's
    /// estimate of `goal` (h_add; a literal's best achiever of its own,
    /// the rest summed), at most `max_expanded` states.
    /// Among the plans as short as the first found, the one whose end
    /// `tie` values least (say, what the robot's later goals cost from
    /// there), then the first. `None` where the bound is reached first or
    /// no plan exists.
    pub fn search_plan(
        &self,
        robot: RobotIdx,
        actions: &[GroundAction],
        goal: &[Literal],
        state: &AtomSet,
        max_expanded: usize,
        tie: &dyn Fn(&AtomSet) -> u32,
    ) -> Option<SearchedPlan> {
        let d = self.domain();
        let duration = |a: &GroundAction| d.schema(a).duration.max(1);
        let done = |s: &AtomSet| goal.iter().all(|l| holds(s, l));
        let h = |s: &AtomSet| -> u32 {
            let mut costs: Option<Costs> = None;
            let mut sum = 0u32;
            for l in goal.iter().filter(|l| !holds(s, l)) {
                let c = costs.get_or_insert_with(|| self.h_add(s));
                let v = self.best_achiever(robot, l, s, c, &[*l]).map_or(INF, |(_, v)| v);
                sum = sum.saturating_add(v);
            }
            sum.min(INF)
        };
        // Every state reached, with its parent and the action from there.
        // A state's estimate is deferred (as in the optimum's A*): it is
        // queued with its parent's less the step, and costed (a relaxed
        // pass) only when it comes off the queue; one whose estimate then
        // raises its f goes back in. Most states generated never are.
        let mut states: Vec<Reached> = vec![(state.clone(), None, 0)];
        let mut best: HashMap<AtomSet, u32> = HashMap::from([(state.clone(), 0)]);
        let mut open = BinaryHeap::from([Reverse((0u32, 0u32, 0usize, false))]);
        let mut ends: Vec<usize> = Vec::new();
        let mut cheapest = INF;
        let mut expanded = 0usize;
        while let Some(Reverse((f, g, i, costed))) = open.pop() {
            // Past the first plan's length by the estimate: the search is
            // done (the estimate may be off, so the plan is short, not
            // proved shortest).
            if f > cheapest || ends.len() >= MAX_TIED_ENDS {
                break;
            }
            if best.get(&states[i].0).is_some_and(|&b| b < g) || g >= cheapest && !done(&states[i].0) {
                continue;
            }
            if done(&states[i].0) {
                if g < cheapest {
                    cheapest = g;
                    ends.clear();
                }
                ends.push(i);
                continue;
            }
            let here = match costed {
                true => f.saturating_sub(g),
                false => {
                    let v = h(&states[i].0);
                    if v >= INF {
                        continue;
                    }
                    if g.saturating_add(v) > f {
                        open.push(Reverse((g.saturating_add(v), g, i, true)));
                        continue;
                    }
                    v
                }
            };
            expanded += 1;
            if expanded > max_expanded {
                break;
            }
            for (k, a) in actions.iter().enumerate() {
                if a.unmet_pre(d, &states[i].0).is_some() {
                    continue;
                }
                let mut next = states[i].0.clone();
                a.apply(d, &mut next);
                let step = duration(a);
                let ng = g.saturating_add(step);
                if best.get(&next).is_some_and(|&b| b <= ng) {
                    continue;
                }
                best.insert(next.clone(), ng);
                let f = ng.saturating_add(here.saturating_sub(step));
                states.push((next, Some((i, k)), ng));
                open.push(Reverse((f, ng, states.len() - 1, false)));
            }
        }
        let end = ends.iter().copied().min_by_key(|&e| (tie(&states[e].0), e))?;
        let mut plan = Vec::new();
        let mut at = end;
        while let Some((parent, k)) = states[at].1 {
            plan.push(actions[k].clone());
            at = parent;
        }
        plan.reverse();
        Some(SearchedPlan {
            actions: plan,
            ticks: cheapest,
            end: states[end].0.clone(),
        })
    }
}
