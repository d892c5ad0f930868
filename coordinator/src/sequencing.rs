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
//! A greedy chain misses the order where the first goal is bought dearer
//! so that the rest come cheap: a rag that wipes the monitor's dust and,
//! soaked, its stain is soaked before the first wipe (grasp, soak, walk,
//! wipe, wipe: 5 ticks), where the chain wipes the dust first since it is
//! the cheaper goal and walks back to soak (7). So up to [`MAX_PERMUTED`]
//! goals every order is weighed, the prefixes shared; one of the three
//! above wins a tie.
//!
//! The projection itself: where the robot can reach each of its goals
//! alone, each goal's step is the robot's searched plan
//! ([`Planner::search_plan`], with deletes: after walking to the sink it
//! is no longer where it was), measured in ticks; the relaxed projection
//! made the walk back to soak the rag free. Where some goal needs
//! another robot (S2's parcel only the drone can bring down), every order
//! is weighed by the relaxed measure as before: a searched goal beside a
//! relaxed one would be weighed by two measures (S2 T16 took 11 ticks for
//! 8 when they were).
//!
//! Bounded: small worlds only (a kept grounding), at most
//! [`MAX_CHAINED`] goals per robot, since each step costs a relaxed pass
//! (the chain `n` passes and `n²/2` estimates; sixty-four covers
//! BEHAVIOR's snack of twelve chips, each covered three times, that the
//! auction's order had the robot fetch each topping for each chip);
//! every order only up to [`MAX_PERMUTED`] (325 projected steps for five,
//! each search kept for the orders that share its prefix).

use hbt_planning::{Costs, Planner};
use hbt_protocol::action::holds;
use hbt_protocol::{AtomSet, Literal, RobotIdx};
use std::collections::HashMap;

/// Goals per robot beyond which the auction's order is kept (16 before:
/// `making_a_snack`'s 37 went to the robot chip by chip, 157 ticks
/// against 113 chained).
pub const MAX_CHAINED: usize = 64;

/// Goals per robot up to which every order is weighed.
pub const MAX_PERMUTED: usize = 5;

/// States one search for a goal's plan expands at most.
const MAX_SEARCHED: usize = 64;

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
    if goals.len() < 2 || goals.len() > MAX_CHAINED || !planner.is_grounded() {
        return repaired(goals);
    }
    let mut w = World {
        planner,
        robot,
        state,
        costs,
        actions: planner.own_actions(robot),
        searched: Default::default(),
    };
    // Searched plans where the robot can do each goal alone from here;
    // otherwise (a parcel only the drone can bring) the relaxed measure
    // for every order, as before: a searched goal beside a relaxed one
    // would be weighed by two measures.
    let alone = (0..goals.len()).all(|k| {
        let others: Vec<Literal> = goals
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .map(|(_, g)| *g)
            .collect();
        holds(state, &goals[k]) || w.search(state, &goals[k], &others).is_some()
    });
    if !alone {
        w.actions = None;
    }
    if w.actions.is_none() && goals.len() < 3 {
        return repaired(goals);
    }
    let chained = w.chain(goals.clone());
    let n = goals.len();
    let candidates = [repaired(goals.clone()), repaired(chained.clone()), chained];
    let scores: Vec<Score> = candidates.iter().map(|o| w.score(o)).collect();
    let best = (0..candidates.len()).min_by_key(|&k| (scores[k], k)).unwrap_or(0);
    let mut best = (
        scores[best],
        candidates.into_iter().nth(best).expect("three orders"),
    );
    if n <= MAX_PERMUTED && w.actions.is_some() {
        let mut prefix = Vec::with_capacity(n);
        let mut found: Option<(Score, Vec<Literal>)> = None;
        w.every_order(&goals, &mut prefix, &None, (0, 0), &mut found);
        if let Some(f) = found.filter(|f| f.0 < best.0) {
            best = f;
        }
    }
    best.1
}

/// An order's measure, the least best (see [`World::score`]).
type Score = (usize, u32, u32);

/// Those of `later` that do not hold in `s`, the first
/// [`MAX_LATER_GOALS`] of them.
fn pending(s: &AtomSet, later: &[Literal]) -> Vec<Literal> {
    later
        .iter()
        .filter(|l| !holds(s, l))
        .take(MAX_LATER_GOALS)
        .copied()
        .collect()
}

/// A search asked for: from a state, a goal, the later goals (sorted).
type Asked = (AtomSet, Literal, Vec<Literal>);

/// One robot's goals weighed from the team's state.
struct World<'a> {
    planner: &'a Planner,
    robot: RobotIdx,
    state: &'a AtomSet,
    costs: &'a Costs,
    /// The robot's ground actions, for the search of its plans (`None`
    /// where the world is too large, see [`Planner::own_actions`]).
    actions: Option<std::sync::Arc<Vec<hbt_protocol::GroundAction>>>,
    /// The searches made, by state, goal and later goals: the three
    /// orders weighed first are among the orders weighed after.
    searched: std::cell::RefCell<HashMap<Asked, Option<(AtomSet, u32)>>>,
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
        match self.step(&at, g, later)? {
            (None, _) => Some(at),
            (next, _) => Some(next),
        }
    }

    /// [`World::after`] with `at` borrowed (`None` for the world where
    /// `g` holds there already), and the step's length: the ticks of the
    /// robot's searched plan (see [`World::search`]); where the search
    /// finds none within its bound, the relaxed plans' actions, each once
    /// (unlike h_add's sum, which counts twice the grasp of a rag to be
    /// soaked and then wiped with); without the robot's actions (some goal
    /// needs another robot), 0, so that the estimates alone decide, as
    /// before.
    fn step(
        &self,
        at: &Option<(AtomSet, Costs)>,
        g: &Literal,
        later: &[Literal],
    ) -> Option<(Option<(AtomSet, Costs)>, u32)> {
        let (s, c) = at.as_ref().map_or((self.state, self.costs), |(s, c)| (s, c));
        if holds(s, g) {
            return Some((None, 0));
        }
        let later = pending(s, later);
        if self.actions.is_some()
            && let Some((end, ticks)) = self.search(s, g, &later)
        {
            let costs = self.planner.h_add(&end);
            return Some((Some((end, costs)), ticks));
        }
        let (op, cost) = self.planner.best_achiever(self.robot, g, s, c, &[*g])?;
        let op = match later.is_empty() {
            true => op,
            false => {
                self.planner
                    .cheapest_for_later_goals(self.robot, g, op, cost, &later, s, c, &[*g], &|_| 0)
            }
        };
        // Without a search, the estimates alone (the measure before it).
        let length = match self.actions {
            Some(_) => self.planner.relaxed_plan_length(&op.pre, s, c) + 1,
            None => 0,
        };
        let next = self.planner.project(&op, s, c);
        let next_costs = self.planner.h_add(&next);
        Some((Some((next, next_costs)), length))
    }

    /// The robot's searched plan for `g` from `s` (see
    /// [`Planner::search_plan`]), among equally short ones the one after
    /// which `later` is cheapest: where it ends and its ticks; `None`
    /// without the robot's actions or where the search finds none within
    /// its bound. Kept per state, goal and later goals.
    fn search(&self, s: &AtomSet, g: &Literal, later: &[Literal]) -> Option<(AtomSet, u32)> {
        let actions = self.actions.as_ref()?;
        let later = pending(s, later);
        let mut key_later = later.clone();
        key_later.sort();
        let key = (s.clone(), *g, key_later);
        if let Some(hit) = self.searched.borrow().get(&key) {
            return hit.clone();
        }
        let tie = |end: &AtomSet| {
            let costs = self.planner.h_add(end);
            later.iter().fold(0u32, |sum, l| {
                sum.saturating_add(crate::allocation::estimate(
                    self.planner,
                    &costs,
                    end,
                    self.robot,
                    l,
                    &[*l],
                ))
            })
        };
        let found = self
            .planner
            .search_plan(self.robot, actions, &[*g], s, MAX_SEARCHED, &tie)
            .map(|p| (p.end, p.ticks));
        self.searched.borrow_mut().insert(key, found.clone());
        found
    }

    /// An order's projected outcome: how many of its goals do not hold once
    /// the last is achieved, how many actions the projection took (see
    /// [`World::step`]), and the sum of the robot's estimates, each from
    /// where the goals before it leave the world.
    fn score(&self, order: &[Literal]) -> Score {
        let mut here: Option<(AtomSet, Costs)> = None;
        let (mut actions, mut total) = (0u32, 0u32);
        for (k, g) in order.iter().enumerate() {
            total = total.saturating_add(self.estimate(&here, g));
            match self.step(&here, g, &order[k + 1..]) {
                Some((next, n)) => {
                    actions = actions.saturating_add(n);
                    if next.is_some() {
                        here = next;
                    }
                }
                None => return (usize::MAX, hbt_planning::INF, hbt_planning::INF),
            }
        }
        let end = here.as_ref().map_or(self.state, |(s, _)| s);
        (order.iter().filter(|g| !holds(end, g)).count(), actions, total)
    }

    /// Every order of `goals` that begins with `prefix` (whose goals are
    /// marked taken; the world after them `here`, their projected actions
    /// and estimates `sums`), the best by [`World::score`]'s measure kept
    /// in `found`, the first found where they tie.
    fn every_order(
        &self,
        goals: &[Literal],
        prefix: &mut Vec<usize>,
        here: &Option<(AtomSet, Costs)>,
        sums: (u32, u32),
        found: &mut Option<(Score, Vec<Literal>)>,
    ) {
        if prefix.len() == goals.len() {
            let end = here.as_ref().map_or(self.state, |(s, _)| s);
            let score = (goals.iter().filter(|g| !holds(end, g)).count(), sums.0, sums.1);
            if found.as_ref().is_none_or(|f| score < f.0) {
                *found = Some((score, prefix.iter().map(|&k| goals[k]).collect()));
            }
            return;
        }
        for k in 0..goals.len() {
            if prefix.contains(&k) {
                continue;
            }
            let g = &goals[k];
            let estimate = self.estimate(here, g);
            let later: Vec<Literal> = (0..goals.len())
                .filter(|j| *j != k && !prefix.contains(j))
                .map(|j| goals[j])
                .collect();
            // An order through a goal nobody can tell the end of is no
            // better than the three weighed already.
            let Some((next, n)) = self.step(here, g, &later) else {
                continue;
            };
            prefix.push(k);
            let sums = (sums.0.saturating_add(n), sums.1.saturating_add(estimate));
            self.every_order(goals, prefix, next.as_ref().map_or(here, |_| &next), sums, found);
            prefix.pop();
        }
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
