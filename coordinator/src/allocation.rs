//! Task allocation for makespan: which robot takes which goal, so that the
//! whole team works at once and the last robot finishes as early as it can.
//!
//! The problem is Gerkey & Matarić's ST-SR-TA (single-task robots,
//! single-robot tasks, time-extended assignment) with the MiniMax (makespan)
//! objective. The method is the sequential single-item auction of Koenig,
//! Tovey, Lagoudakis et al. ("The power of sequential single-item auctions
//! for agent coordination", AAAI 2006; Lagoudakis et al., RSS 2005): in each
//! round every robot bids, for every goal not yet allocated, the time at
//! which it would finish that goal after the work it already has (its load
//! plus its estimated cost of the goal), and the lowest bid of the round
//! wins. It is cheap (goals x robots bids per round, from one h_add of the
//! view) and within known bounds of the optimum for MiniMax.
//!
//! A robot's estimated cost of a goal is the symbolic reasoner's: the
//! duration of its cheapest achiever plus h_add of the achiever's
//! preconditions over the whole team (the help it will need included).
//! Moves cost the same wherever a robot stands in our symbolic worlds, so a
//! goal's cost does not depend on which goals the robot did before it:
//! loads add up.

use crate::reasoner::AssignRequest;
use hbt_planning::{Costs, INF, Planner};
use hbt_protocol::{AtomSet, Literal, RobotIdx};

/// A robot's estimated cost of achieving `goal` from `view` with its own
/// cheapest achiever (INF when it has none that the team can enable).
/// `exclude`: conditions being achieved above, which an achiever must not need.
pub fn estimate(
    planner: &Planner,
    costs: &Costs,
    view: &AtomSet,
    robot: RobotIdx,
    goal: &Literal,
    exclude: &[Literal],
) -> u32 {
    estimate_keeping(planner, costs, view, robot, goal, exclude, None)
}

/// The goals that hold now, for [`estimate_keeping`], with the relaxed
/// plans of the preconditions looked at so far: one initialization asks
/// about the same preconditions for every goal and robot.
pub struct KeptGoals<'a> {
    planner: &'a Planner,
    view: &'a AtomSet,
    costs: &'a Costs,
    goals: Vec<Literal>,
    plans: std::cell::RefCell<std::collections::HashMap<Literal, Vec<hbt_protocol::GroundAction>>>,
}

impl<'a> KeptGoals<'a> {
    /// Those of `goals` that hold in `view`.
    pub fn new(planner: &'a Planner, view: &'a AtomSet, costs: &'a Costs, goals: &[Literal]) -> Self {
        KeptGoals {
            planner,
            view,
            costs,
            goals: goals
                .iter()
                .copied()
                .filter(|g| hbt_protocol::action::holds(view, g))
                .collect(),
            plans: Default::default(),
        }
    }

    /// Whether `op` undoes a kept goal on its way: by its own effects, or by
    /// an action of the relaxed plan for one of its unmet preconditions.
    fn undone_by(&self, op: &hbt_planning::Operator) -> bool {
        let (p, view) = (self.planner, self.view);
        if self.goals.is_empty() {
            return false;
        }
        let mut plans = self.plans.borrow_mut();
        let mut ways = vec![op.action.clone()];
        for l in op.pre.iter().filter(|l| !hbt_protocol::action::holds(view, l)) {
            ways.extend(
                plans
                    .entry(*l)
                    .or_insert_with(|| p.relaxed_plan_actions(l, view, self.costs))
                    .iter()
                    .cloned(),
            );
        }
        self.goals
            .iter()
            .any(|k| ways.iter().any(|a| p.may_undo(a, k, view)))
    }
}

/// [`estimate`], where an achiever that undoes one of the goals `kept` on
/// its way counts its cost twice: what it undoes must be made good again.
/// The arm holding the cup would have the tray flown over to put the cup on
/// it, and the tray must stay where it stands; the arm beside the tray gets
/// the cup flown to it instead (COHERENT env3, task 5).
pub fn estimate_keeping(
    planner: &Planner,
    costs: &Costs,
    view: &AtomSet,
    robot: RobotIdx,
    goal: &Literal,
    exclude: &[Literal],
    kept: Option<&KeptGoals<'_>>,
) -> u32 {
    if hbt_protocol::action::holds(view, goal) {
        return 0;
    }
    planner
        .best_achiever_penalized(robot, goal, view, costs, exclude, &|op| {
            if planner.relies_on(op, view, costs, exclude) {
                INF
            } else if kept.is_some_and(|k| k.undone_by(op)) {
                planner.op_cost(op, view, costs)
            } else {
                0
            }
        })
        .map(|(_, c)| c)
        .unwrap_or(INF)
}

/// One winning bid of the auction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Award {
    /// Index into the goals given to [`auction`].
    pub goal: usize,
    pub robot: RobotIdx,
    pub cost: u32,
}

/// Sequential single-item auction with the MiniMax rule over `costs[g][r]`
/// (INF: robot `r` cannot achieve goal `g`). `load[r]` is each robot's work
/// already queued; it grows with every award. Ties go to the cheaper bid,
/// then to the goal fewer robots can achieve (the blanket only the
/// manipulator can lay goes to it before the pillow the dog could carry
/// as well, so the pillow then goes to the dog: 3 ticks for the team where
/// the manipulator alone took 7), then the earlier goal, then the earlier
/// robot. Goals no robot can achieve are left out (the caller reports
/// them).
///
/// The result is that of the plain loop (every open goal against every
/// robot, the least finish awarded, again; see the test's
/// `auction_by_rounds`), found without its goals x goals x robots work:
/// robots whose bids are the same for every goal form a class (the
/// warehouse's idle quadrupeds at one dock); a class bids its least-loaded
/// robot for its cheapest open goal, since one load stands for the whole
/// class; a heap holds each class's bid, and only bids an award changed
/// are made again. 5000 goals among 1000 robots: under a second, not
/// minutes.
pub fn auction(costs: &[Vec<u32>], load: &mut [u32]) -> Vec<Award> {
    use std::cmp::Reverse;
    use std::collections::{BTreeSet, BinaryHeap, HashMap};
    let n_goals = costs.len();
    let n_robots = costs.iter().map(Vec::len).max().unwrap_or(0);
    let bid = |g: usize, r: usize| costs[g].get(r).copied().unwrap_or(INF);
    // Robots with the same column of bids, by first member.
    let mut class_of: HashMap<Vec<u32>, usize> = HashMap::new();
    let mut members: Vec<BTreeSet<(u32, usize)>> = Vec::new();
    let mut column_of: Vec<usize> = Vec::new();
    for (r, &l) in load.iter().enumerate().take(n_robots) {
        let column: Vec<u32> = (0..n_goals).map(|g| bid(g, r)).collect();
        let k = *class_of.entry(column).or_insert_with(|| {
            members.push(BTreeSet::new());
            column_of.push(r);
            members.len() - 1
        });
        members[k].insert((l, r));
    }
    let able: Vec<usize> = (0..n_goals)
        .map(|g| (0..n_robots).filter(|&r| bid(g, r) < INF).count())
        .collect();
    // Per class, its achievable goals by (bid, robots able, goal), and how
    // far they are taken.
    let order: Vec<Vec<(u32, usize, usize)>> = column_of
        .iter()
        .map(|&r| {
            let mut o: Vec<(u32, usize, usize)> = (0..n_goals)
                .map(|g| (bid(g, r), able[g], g))
                .filter(|(c, _, _)| *c < INF)
                .collect();
            o.sort_unstable();
            o
        })
        .collect();
    let mut next = vec![0usize; order.len()];
    let mut open = vec![true; n_goals];
    // A class's bid: (finish, cost, robots that can achieve the goal, goal,
    // robot, class).
    let bid_of = |k: usize, next: &mut [usize], open: &[bool], members: &[BTreeSet<(u32, usize)>]| {
        while next[k] < order[k].len() && !open[order[k][next[k]].2] {
            next[k] += 1;
        }
        let &(c, able, g) = order[k].get(next[k])?;
        let &(l, r) = members[k].first()?;
        Some((l.saturating_add(c), c, able, g, r, k))
    };
    let mut heap = BinaryHeap::new();
    for k in 0..order.len() {
        if let Some(b) = bid_of(k, &mut next, &open, &members) {
            heap.push(Reverse(b));
        }
    }
    let mut awards = Vec::new();
    while let Some(Reverse(b)) = heap.pop() {
        let k = b.5;
        // Stale: its goal taken, or its robot's load grown since.
        let now = bid_of(k, &mut next, &open, &members);
        if now != Some(b) {
            if let Some(fresh) = now {
                heap.push(Reverse(fresh));
            }
            continue;
        }
        let (_, cost, _, g, r, _) = b;
        open[g] = false;
        awards.push(Award {
            goal: g,
            robot: RobotIdx(r as u16),
            cost,
        });
        members[k].remove(&(load[r], r));
        load[r] = load[r].saturating_add(cost);
        members[k].insert((load[r], r));
        if let Some(fresh) = bid_of(k, &mut next, &open, &members) {
            heap.push(Reverse(fresh));
        }
    }
    awards
}

/// The estimated finish time of `robot` taking the condition of `req`
/// (its load plus its cost), as the reasoners compare helpers.
pub fn finish_time(req: &AssignRequest<'_>, robot: RobotIdx, cost: u32) -> u32 {
    req.load
        .get(robot.index())
        .copied()
        .unwrap_or(0)
        .saturating_add(cost)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The auction as its rule says: every open goal against every robot,
    /// the least (finish, cost, robots able) awarded, earlier goal then
    /// earlier robot on ties; again until no goal is left.
    fn auction_by_rounds(costs: &[Vec<u32>], load: &mut [u32]) -> Vec<Award> {
        let mut open: Vec<usize> = (0..costs.len())
            .filter(|&g| costs[g].iter().any(|&c| c < INF))
            .collect();
        let able = |g: usize| costs[g].iter().filter(|&&c| c < INF).count();
        let mut awards = Vec::new();
        while !open.is_empty() {
            let mut best: Option<(u32, u32, usize, usize, usize)> = None;
            for (k, &g) in open.iter().enumerate() {
                for (r, &c) in costs[g].iter().enumerate() {
                    if c >= INF {
                        continue;
                    }
                    let key = (load[r].saturating_add(c), c, able(g), k, r);
                    if best.is_none_or(|b| (key.0, key.1, key.2) < (b.0, b.1, b.2)) {
                        best = Some(key);
                    }
                }
            }
            let Some((_, cost, _, k, r)) = best else { break };
            let g = open.remove(k);
            awards.push(Award {
                goal: g,
                robot: RobotIdx(r as u16),
                cost,
            });
            load[r] = load[r].saturating_add(cost);
        }
        awards
    }

    /// Equal bids: the blanket only the manipulator (robot 0) can lay goes
    /// to it first, so the pillow either could carry goes to the dog.
    #[test]
    fn on_equal_bids_the_goal_fewer_robots_can_achieve_goes_first() {
        let costs = vec![vec![3, 3], vec![3, INF]];
        let awards = auction(&costs, &mut [0, 0]);
        let who: Vec<(usize, u16)> = awards.iter().map(|a| (a.goal, a.robot.0)).collect();
        assert_eq!(who, vec![(1, 0), (0, 1)]);
    }

    /// Random cost tables with many ties, robots alike and goals nobody
    /// can achieve: the same awards in the same order as the rounds.
    #[test]
    fn the_auction_awards_what_its_rounds_award() {
        let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = |m: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % m
        };
        for case in 0..300 {
            let goals = 1 + next(12) as usize;
            let robots = 1 + next(8) as usize;
            let kinds = 1 + next(robots as u64) as usize;
            let columns: Vec<Vec<u32>> = (0..kinds)
                .map(|_| {
                    (0..goals)
                        .map(|_| if next(6) == 0 { INF } else { next(5) as u32 })
                        .collect()
                })
                .collect();
            let pick: Vec<usize> = (0..robots).map(|_| next(kinds as u64) as usize).collect();
            let costs: Vec<Vec<u32>> = (0..goals)
                .map(|g| pick.iter().map(|&k| columns[k][g]).collect())
                .collect();
            let start: Vec<u32> = (0..robots).map(|_| next(3) as u32).collect();
            let (mut a, mut b) = (start.clone(), start.clone());
            assert_eq!(
                auction(&costs, &mut a),
                auction_by_rounds(&costs, &mut b),
                "case {case}: {costs:?}, load {start:?}"
            );
            assert_eq!(a, b, "case {case}");
        }
    }
}
