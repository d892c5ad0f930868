//! LM-cut (Helmert & Domshlak, ICAPS 2009) over the team's relaxed actions,
//! with each landmark's cost credited to the robot that alone can pay it.
//!
//! The optimal searches need an admissible estimate far stronger than
//! h_max: in S2 T17 only the dog can carry the three items, so at least 12
//! ticks are needed, but h_max (the costliest single goal) says 4, and the
//! tick search ran out of budget at a bound of 6. LM-cut finds disjoint
//! action landmarks with a cost partitioning: every plan pays at least the
//! sum of their costs in actions. A tick holds at most one action per robot,
//! so a plan needs at least `ceil(total / robots)` ticks, and at least the
//! sum over the landmarks whose actions are all one robot's for that robot
//! (each plan uses, per landmark, actions whose partitioned costs cover it;
//! when they are all robot `r`'s, `r` pays it, one action a tick).
//!
//! The relaxation: an action's own effects are one operator of cost 1 (every
//! action of the model takes one tick); each grounding of a conditional
//! effect is an operator of cost 0 with the action's preconditions and the
//! effect's condition (it happens for free with an application of the action,
//! so no plan is cheaper than its relaxation). Literals are facts, negative
//! ones too (`not closed(fridge)`), as in the planner's own estimates.

use crate::model::Model;
use hbt_protocol::action::holds;
use hbt_protocol::{AtomSet, Literal};
use std::cmp::Reverse;
use std::collections::HashMap;

const INF: u32 = u32::MAX;
/// No precondition chosen: the operator has none (it hangs off the state).
const NONE: u32 = u32::MAX;

struct Op {
    pre: Vec<u32>,
    eff: Vec<u32>,
    cost: u32,
    robot: u16,
    /// The action's index in `Model::per_robot[robot]`.
    action: u32,
}

/// The team's actions as a delete-relaxed task over literal facts.
pub struct RelaxedTask {
    lits: Vec<Literal>,
    ops: Vec<Op>,
    goal: Vec<u32>,
    /// The goal is unreachable whatever is done (a literal nothing makes).
    goal_unmade: Vec<Literal>,
    robots: usize,
    /// Per fact, the operators that need it / make it.
    pre_of: Vec<Vec<u32>>,
    made_by: Vec<Vec<u32>>,
}

/// What LM-cut proves about one state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Bound {
    /// Actions any plan needs (the sum of the landmarks' costs).
    pub actions: u32,
    /// Per robot, the actions it must take itself.
    pub per_robot: Vec<u32>,
    /// Every landmark as (release, cost, the robot that alone pays it): its
    /// release is the earliest tick at which any of its actions can start
    /// (the least h_max of their preconditions, from the state).
    pub landmarks: Vec<(u32, u32, Option<u16>)>,
    /// h_max of the goal (the costliest goal literal, one tick an action):
    /// the critical path, which the landmarks alone may not show.
    pub h_max: u32,
    /// Every landmark was found (else the search stopped at `enough`).
    pub complete: bool,
}

/// What a bound is asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Measure {
    /// Actions, one at a time.
    Actions,
    /// Ticks, one action per robot a tick.
    Ticks,
}

impl Bound {
    /// The bound on `measure`.
    pub fn of(&self, measure: Measure) -> u32 {
        match measure {
            Measure::Actions => self.actions.max(self.h_max),
            Measure::Ticks => self.ticks(),
        }
    }

    /// Ticks any plan needs: one action per robot a tick.
    ///
    /// With release times, the single-machine bound of scheduling: the
    /// landmarks released at tick `t` or later are paid by actions that
    /// start at `t` or later, one a tick per robot, so a plan takes at least
    /// `t` + their cost ticks where one robot pays them all, and `t` +
    /// their cost / robots in any case (S3 T20: the arm's three grabs and
    /// puts wait for the items to reach the counter).
    pub fn ticks(&self) -> u32 {
        let r = self.per_robot.len().max(1) as u32;
        let own = self.per_robot.iter().copied().max().unwrap_or(0);
        let mut best = own.max(self.actions.div_ceil(r)).max(self.h_max);
        let mut by_release = self.landmarks.clone();
        by_release.sort_unstable_by_key(|l| Reverse(l.0));
        let mut total = 0u32;
        let mut per_robot = vec![0u32; self.per_robot.len()];
        for &(release, cost, robot) in &by_release {
            total += cost;
            best = best.max(release.saturating_add(total.div_ceil(r)));
            if let Some(robot) = robot {
                per_robot[robot as usize] += cost;
                best = best.max(release.saturating_add(per_robot[robot as usize]));
            }
        }
        best
    }
}

impl RelaxedTask {
    pub fn new(model: &Model) -> RelaxedTask {
        let mut ids: HashMap<Literal, u32> = HashMap::new();
        let mut lits = Vec::new();
        let mut id = |l: Literal, lits: &mut Vec<Literal>| {
            *ids.entry(l).or_insert_with(|| {
                lits.push(l);
                lits.len() as u32 - 1
            })
        };
        let mut ops = Vec::new();
        for acts in &model.per_robot {
            for (index, a) in acts.iter().enumerate() {
                // A conditional effect comes free with its action: cost 0.
                let found = model
                    .planner
                    .ground_operators(a)
                    .into_iter()
                    .map(|op| (op.pre, op.effects, u32::from(op.cond.is_none())));
                for (pre, eff, cost) in found {
                    if eff.is_empty() {
                        continue;
                    }
                    let mut pre: Vec<u32> = pre.into_iter().map(|l| id(l, &mut lits)).collect();
                    pre.sort_unstable();
                    pre.dedup();
                    let eff = eff.into_iter().map(|l| id(l, &mut lits)).collect();
                    ops.push(Op {
                        pre,
                        eff,
                        cost,
                        robot: a.robot.0,
                        action: index as u32,
                    });
                }
            }
        }
        let mut goal = Vec::new();
        let mut goal_unmade = Vec::new();
        for g in &model.goal {
            match ids.get(g) {
                Some(&i) => goal.push(i),
                None => goal_unmade.push(*g),
            }
        }
        // Effects that no operator needs and no goal names change no
        // estimate (moving deletes the robot's old place, for every place):
        // dropped, and so are operators left with none.
        let mut needed = vec![false; lits.len()];
        for op in &ops {
            for &p in &op.pre {
                needed[p as usize] = true;
            }
        }
        for &g in &goal {
            needed[g as usize] = true;
        }
        for op in &mut ops {
            op.eff.retain(|&e| needed[e as usize]);
        }
        ops.retain(|op| !op.eff.is_empty());
        let mut pre_of = vec![Vec::new(); lits.len()];
        let mut made_by = vec![Vec::new(); lits.len()];
        for (o, op) in ops.iter().enumerate() {
            for &p in &op.pre {
                pre_of[p as usize].push(o as u32);
            }
            for &e in &op.eff {
                made_by[e as usize].push(o as u32);
            }
        }
        RelaxedTask {
            lits,
            ops,
            goal,
            goal_unmade,
            robots: model.per_robot.len(),
            pre_of,
            made_by,
        }
    }

    /// Per robot, per action of `Model::per_robot`: whether the action can
    /// matter to the goal (backward relevance: it makes a literal that the
    /// goal names, or that a relevant action needs, true). An optimal plan
    /// needs no other: leaving such an action out changes no literal that
    /// the goal or a relevant action looks at, except to keep true one that
    /// it would have made false, which nothing relevant needs false.
    pub fn relevant(&self, model: &Model) -> Vec<Vec<bool>> {
        let mut fact = vec![false; self.lits.len()];
        let mut stack: Vec<u32> = self.goal.clone();
        for &g in &self.goal {
            fact[g as usize] = true;
        }
        let mut out: Vec<Vec<bool>> = model.per_robot.iter().map(|a| vec![false; a.len()]).collect();
        while let Some(f) = stack.pop() {
            for &o in &self.made_by[f as usize] {
                let op = &self.ops[o as usize];
                out[op.robot as usize][op.action as usize] = true;
                for &p in &op.pre {
                    if !fact[p as usize] {
                        fact[p as usize] = true;
                        stack.push(p);
                    }
                }
            }
        }
        out
    }

    /// LM-cut from `state`; `None` when the goal is unreachable even relaxed.
    pub fn bound(&self, state: &AtomSet) -> Option<Bound> {
        self.bound_until(state, Measure::Actions, u32::MAX)
    }

    /// [`RelaxedTask::bound`], stopped as soon as the landmarks found prove
    /// `enough` ticks (a search that only needs to know whether a state can
    /// beat a known plan asks no more; [`Bound::complete`] says which).
    pub fn bound_until(&self, state: &AtomSet, measure: Measure, enough: u32) -> Option<Bound> {
        if self.goal_unmade.iter().any(|g| !holds(state, g)) {
            return None;
        }
        let init: Vec<bool> = self.lits.iter().map(|l| holds(state, l)).collect();
        let mut cost: Vec<u32> = self.ops.iter().map(|o| o.cost).collect();
        let mut bound = Bound {
            actions: 0,
            per_robot: vec![0; self.robots],
            landmarks: Vec::new(),
            h_max: 0,
            complete: false,
        };
        // Per operator, the earliest tick it can start (h_max of its
        // preconditions at the original costs).
        let mut release: Vec<u32> = Vec::new();
        let (mut h, mut pcf, mut buckets) = (Vec::new(), Vec::new(), Vec::new());
        let mut zone = vec![false; self.lits.len()];
        let mut before = vec![false; self.lits.len()];
        // Each round removes at least one unit of cost: bounded by the
        // total cost of the operators.
        loop {
            self.h_max(&init, &cost, &mut h, &mut pcf, &mut buckets);
            if release.is_empty() {
                release = self
                    .ops
                    .iter()
                    .map(|op| op.pre.iter().map(|&p| h[p as usize]).max().unwrap_or(0))
                    .collect();
            }
            let Some(&top) = self.goal.iter().max_by_key(|&&g| h[g as usize]) else {
                bound.complete = true;
                return Some(bound);
            };
            match h[top as usize] {
                0 => {
                    bound.complete = true;
                    return Some(bound);
                }
                INF => return None,
                v if bound.landmarks.is_empty() => bound.h_max = v,
                _ => {}
            }
            // The goal zone: facts from which the top goal is reached over
            // zero-cost justification edges.
            zone.iter_mut().for_each(|z| *z = false);
            zone[top as usize] = true;
            let mut stack = vec![top];
            while let Some(f) = stack.pop() {
                for &o in &self.made_by[f as usize] {
                    let p = pcf[o as usize];
                    if cost[o as usize] == 0 && p != NONE && h[p as usize] != INF && !zone[p as usize] {
                        zone[p as usize] = true;
                        stack.push(p);
                    }
                }
            }
            // The facts reached from the state without entering the zone.
            before.iter_mut().for_each(|b| *b = false);
            let mut stack: Vec<u32> = (0..self.lits.len() as u32)
                .filter(|&f| init[f as usize])
                .collect();
            for &f in &stack {
                before[f as usize] = true;
            }
            let reach = |o: usize, stack: &mut Vec<u32>, before: &mut Vec<bool>| {
                for &e in &self.ops[o].eff {
                    if !zone[e as usize] && !before[e as usize] {
                        before[e as usize] = true;
                        stack.push(e);
                    }
                }
            };
            for (o, op) in self.ops.iter().enumerate() {
                if op.pre.is_empty() {
                    reach(o, &mut stack, &mut before);
                }
            }
            while let Some(f) = stack.pop() {
                for &o in &self.pre_of[f as usize] {
                    if pcf[o as usize] == f {
                        reach(o as usize, &mut stack, &mut before);
                    }
                }
            }
            // The cut: operators from the before-set into the zone.
            let cut: Vec<usize> = (0..self.ops.len())
                .filter(|&o| {
                    let p = pcf[o];
                    let reached = if self.ops[o].pre.is_empty() {
                        true
                    } else {
                        p != NONE && h[p as usize] != INF && before[p as usize]
                    };
                    reached && self.ops[o].eff.iter().any(|&e| zone[e as usize])
                })
                .collect();
            let m = cut.iter().map(|&o| cost[o]).min().unwrap_or(0);
            if m == 0 {
                // Cannot happen (a zero-cost operator into the zone puts its
                // precondition in the zone); stop with what is proved.
                return Some(bound);
            }
            bound.actions += m;
            let r = self.ops[cut[0]].robot;
            let alone = cut.iter().all(|&o| self.ops[o].robot == r);
            if alone {
                bound.per_robot[r as usize] += m;
            }
            let earliest = cut.iter().map(|&o| release[o]).min().unwrap_or(0);
            bound.landmarks.push((earliest, m, alone.then_some(r)));
            for &o in &cut {
                cost[o] -= m;
            }
            if enough != u32::MAX && bound.of(measure) >= enough {
                return Some(bound);
            }
        }
    }

    /// h_max of every fact under `cost` (Dijkstra with max), and each
    /// reached operator's precondition choice (its costliest precondition).
    ///
    /// Costs start at 0 or 1 and each round of the cut lowers some by the
    /// cut's least cost, so values stay small integers: a bucket queue per
    /// value (Dial's algorithm) instead of a binary heap, which was a
    /// quarter of the optimal tick search's time.
    fn h_max(
        &self,
        init: &[bool],
        cost: &[u32],
        h: &mut Vec<u32>,
        pcf: &mut Vec<u32>,
        buckets: &mut Vec<Vec<u32>>,
    ) {
        h.clear();
        h.resize(self.lits.len(), INF);
        pcf.clear();
        pcf.resize(self.ops.len(), NONE);
        buckets.iter_mut().for_each(Vec::clear);
        let mut unmet: Vec<u32> = self.ops.iter().map(|o| o.pre.len() as u32).collect();
        let push = |buckets: &mut Vec<Vec<u32>>, v: u32, f: u32| {
            let v = v as usize;
            if buckets.len() <= v {
                buckets.resize_with(v + 1, Vec::new);
            }
            buckets[v].push(f);
        };
        for (f, &t) in init.iter().enumerate() {
            if t {
                h[f] = 0;
                push(buckets, 0, f as u32);
            }
        }
        let relax = |o: usize, v: u32, h: &mut Vec<u32>, buckets: &mut Vec<Vec<u32>>| {
            let val = v.saturating_add(cost[o]);
            for &e in &self.ops[o].eff {
                if val < h[e as usize] {
                    h[e as usize] = val;
                    push(buckets, val, e);
                }
            }
        };
        for (o, op) in self.ops.iter().enumerate() {
            if op.pre.is_empty() {
                relax(o, 0, h, buckets);
            }
        }
        let mut v = 0;
        while v < buckets.len() {
            // A zero-cost operator pushes into the bucket being emptied.
            while let Some(f) = buckets[v].pop() {
                if v as u32 > h[f as usize] {
                    continue;
                }
                for &o in &self.pre_of[f as usize] {
                    let o = o as usize;
                    unmet[o] -= 1;
                    if unmet[o] == 0 {
                        // Popped in order: the last precondition is the costliest.
                        pcf[o] = f;
                        relax(o, v as u32, h, buckets);
                    }
                }
            }
            v += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Bound;

    #[test]
    fn landmarks_released_late_push_the_ticks_up() {
        // Two robots. The arm must pay four landmarks, but three of them
        // (its grabs and puts of items still on their way) cannot start
        // before tick 5: at least 5 + 3 = 8 ticks, where the counts alone
        // say 4.
        let b = Bound {
            actions: 6,
            per_robot: vec![2, 4],
            landmarks: vec![
                (0, 1, Some(0)),
                (1, 1, Some(0)),
                (0, 1, Some(1)),
                (5, 1, Some(1)),
                (5, 1, Some(1)),
                (6, 1, Some(1)),
            ],
            h_max: 0,
            complete: true,
        };
        assert_eq!(b.ticks(), 8);
        // Shared landmarks count for the team: four released at tick 4 or
        // later, two robots, at least 4 + 2 ticks.
        let shared = Bound {
            actions: 4,
            per_robot: vec![0, 0],
            landmarks: vec![(4, 1, None), (4, 1, None), (4, 1, None), (4, 1, None)],
            h_max: 0,
            complete: true,
        };
        assert_eq!(shared.ticks(), 6);
        // Without release times it is the old bound.
        let flat = Bound {
            actions: 6,
            per_robot: vec![2, 4],
            landmarks: vec![],
            h_max: 0,
            complete: true,
        };
        assert_eq!(flat.ticks(), 4);
        // The critical path counts where it is longer.
        assert_eq!(Bound { h_max: 5, ..flat }.ticks(), 5);
    }
}
