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
    /// The operators without preconditions (they hang off every state).
    no_pre: Vec<u32>,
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
    /// Per landmark (in the order of `landmarks`), the operators of its cut.
    pub cuts: Vec<Vec<u32>>,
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
        let no_pre = (0..ops.len() as u32)
            .filter(|&o| ops[o as usize].pre.is_empty())
            .collect();
        RelaxedTask {
            lits,
            ops,
            no_pre,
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
        self.bound_with(state, measure, enough, Exploration::Incremental)
    }

    /// LM-cut with each round's h_max found as `exploration` says: both
    /// give the same values and the same precondition choices, so the same
    /// bound (the test `incremental_h_max_gives_the_bound_of_a_full_one`).
    fn bound_with(
        &self,
        state: &AtomSet,
        measure: Measure,
        enough: u32,
        exploration: Exploration,
    ) -> Option<Bound> {
        if self.goal_unmade.iter().any(|g| !holds(state, g)) {
            return None;
        }
        let init: Vec<bool> = self.lits.iter().map(|l| holds(state, l)).collect();
        let init_facts: Vec<u32> = (0..self.lits.len() as u32)
            .filter(|&f| init[f as usize])
            .collect();
        let mut cost: Vec<u32> = self.ops.iter().map(|o| o.cost).collect();
        let mut bound = Bound {
            actions: 0,
            per_robot: vec![0; self.robots],
            landmarks: Vec::new(),
            h_max: 0,
            complete: false,
            cuts: Vec::new(),
        };
        let (mut h, mut pcf, mut buckets) = (Vec::new(), Vec::new(), Vec::new());
        self.h_max(&init_facts, &cost, &mut h, &mut pcf, &mut buckets);
        // Per operator, the earliest tick it can start (h_max of its
        // preconditions at the original costs).
        let release: Vec<u32> = self
            .ops
            .iter()
            .map(|op| op.pre.iter().map(|&p| h[p as usize]).max().unwrap_or(0))
            .collect();
        let mut zone = vec![false; self.lits.len()];
        let mut before = vec![false; self.lits.len()];
        let mut in_cut = vec![false; self.ops.len()];
        let (mut zone_facts, mut before_facts, mut cut) = (Vec::new(), Vec::new(), Vec::new());
        // Per fact, the operators whose chosen precondition it is (rebuilt
        // each round: the choices move as costs fall).
        let (mut chosen_start, mut chosen_ops) = (Vec::new(), Vec::new());
        // Each round removes at least one unit of cost: bounded by the
        // total cost of the operators.
        loop {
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
            zone_facts.iter().for_each(|&f: &u32| zone[f as usize] = false);
            zone_facts.clear();
            zone[top as usize] = true;
            zone_facts.push(top);
            let mut i = 0;
            while let Some(&f) = zone_facts.get(i) {
                i += 1;
                for &o in &self.made_by[f as usize] {
                    let p = pcf[o as usize];
                    if cost[o as usize] == 0 && p != NONE && h[p as usize] != INF && !zone[p as usize] {
                        zone[p as usize] = true;
                        zone_facts.push(p);
                    }
                }
            }
            // The facts reached from the state without entering the zone,
            // along the chosen preconditions.
            chosen_start.clear();
            chosen_start.resize(self.lits.len() + 1, 0u32);
            for &p in &pcf {
                if p != NONE {
                    chosen_start[p as usize + 1] += 1;
                }
            }
            for f in 0..self.lits.len() {
                chosen_start[f + 1] += chosen_start[f];
            }
            chosen_ops.clear();
            chosen_ops.resize(chosen_start[self.lits.len()] as usize, 0u32);
            let mut fill = chosen_start.clone();
            for (o, &p) in pcf.iter().enumerate() {
                if p != NONE {
                    chosen_ops[fill[p as usize] as usize] = o as u32;
                    fill[p as usize] += 1;
                }
            }
            before_facts
                .iter()
                .for_each(|&f: &u32| before[f as usize] = false);
            before_facts.clear();
            for &f in &init_facts {
                before[f as usize] = true;
                before_facts.push(f);
            }
            let reach = |o: u32, before: &mut Vec<bool>, before_facts: &mut Vec<u32>| {
                for &e in &self.ops[o as usize].eff {
                    if !zone[e as usize] && !before[e as usize] {
                        before[e as usize] = true;
                        before_facts.push(e);
                    }
                }
            };
            for &o in &self.no_pre {
                reach(o, &mut before, &mut before_facts);
            }
            let mut i = 0;
            while let Some(&f) = before_facts.get(i) {
                i += 1;
                let (a, b) = (chosen_start[f as usize], chosen_start[f as usize + 1]);
                for &o in &chosen_ops[a as usize..b as usize] {
                    reach(o, &mut before, &mut before_facts);
                }
            }
            // The cut: operators from the before-set into the zone.
            cut.clear();
            for &f in &zone_facts {
                for &o in &self.made_by[f as usize] {
                    if in_cut[o as usize] {
                        continue;
                    }
                    let p = pcf[o as usize];
                    let reached = if self.ops[o as usize].pre.is_empty() {
                        true
                    } else {
                        p != NONE && h[p as usize] != INF && before[p as usize]
                    };
                    if reached {
                        in_cut[o as usize] = true;
                        cut.push(o as usize);
                    }
                }
            }
            cut.iter().for_each(|&o| in_cut[o] = false);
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
            bound.cuts.push(cut.iter().map(|&o| o as u32).collect());
            for &o in &cut {
                cost[o] -= m;
            }
            if enough != u32::MAX && bound.of(measure) >= enough {
                return Some(bound);
            }
            match exploration {
                Exploration::Incremental => self.lower_after_cut(&cut, &cost, &mut h, &mut pcf, &mut buckets),
                Exploration::Full => self.h_max(&init_facts, &cost, &mut h, &mut pcf, &mut buckets),
            }
        }
    }

    /// h_max of every fact under `cost` (Dijkstra with max), and each
    /// reached operator's precondition choice (see [`RelaxedTask::chosen`]).
    ///
    /// Costs start at 0 or 1 and each round of the cut lowers some by the
    /// cut's least cost, so values stay small integers: a bucket queue per
    /// value (Dial's algorithm) instead of a binary heap, which was a
    /// quarter of the optimal tick search's time.
    fn h_max(
        &self,
        init_facts: &[u32],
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
        for &f in init_facts {
            h[f as usize] = 0;
            push(buckets, 0, f);
        }
        for &o in &self.no_pre {
            self.relax(o as usize, 0, cost, h, buckets);
        }
        drain(h, buckets, |f, v, h, buckets| {
            for &o in &self.pre_of[f as usize] {
                let o = o as usize;
                unmet[o] -= 1;
                if unmet[o] == 0 {
                    // Popped in order: every precondition is settled.
                    pcf[o] = self.chosen(o, h);
                    self.relax(o, v, cost, h, buckets);
                }
            }
        });
    }

    /// h_max again after the cut lowered the costs of `cut`'s operators:
    /// values only fall, and only along the operators whose chosen
    /// precondition fell, so only those are looked at again (a full h_max
    /// per round was half of LM-cut's time on BEHAVIOR's team tasks).
    fn lower_after_cut(
        &self,
        cut: &[usize],
        cost: &[u32],
        h: &mut [u32],
        pcf: &mut [u32],
        buckets: &mut Vec<Vec<u32>>,
    ) {
        buckets.iter_mut().for_each(Vec::clear);
        for &o in cut {
            let p = pcf[o];
            let base = if p == NONE { 0 } else { h[p as usize] };
            self.relax(o, base, cost, h, buckets);
        }
        drain(h, buckets, |f, _, h, buckets| {
            for &o in &self.pre_of[f as usize] {
                let o = o as usize;
                if pcf[o] == f {
                    pcf[o] = self.chosen(o, h);
                    let base = h[pcf[o] as usize];
                    self.relax(o, base, cost, h, buckets);
                }
            }
        });
    }

    /// Operator `o`'s chosen precondition: the first of its costliest. Any
    /// costliest one keeps LM-cut admissible; the first makes the choice
    /// the same however h_max was reached.
    fn chosen(&self, o: usize, h: &[u32]) -> u32 {
        let pre = &self.ops[o].pre;
        let mut best = pre[0];
        for &p in &pre[1..] {
            if h[p as usize] > h[best as usize] {
                best = p;
            }
        }
        best
    }

    /// Lowers `o`'s effects to `base` plus its cost where that is less.
    fn relax(&self, o: usize, base: u32, cost: &[u32], h: &mut [u32], buckets: &mut Vec<Vec<u32>>) {
        let val = base.saturating_add(cost[o]);
        for &e in &self.ops[o].eff {
            if val < h[e as usize] {
                h[e as usize] = val;
                push(buckets, val, e);
            }
        }
    }
}

impl RelaxedTask {
    /// What `bound`'s landmarks still prove of the states one step on.
    pub fn reuse(&self, bound: Bound) -> Reuse {
        let mut by_action: HashMap<(u16, u32), Vec<u32>> = HashMap::new();
        for (l, cut) in bound.cuts.iter().enumerate() {
            for &o in cut {
                let op = &self.ops[o as usize];
                let of = by_action.entry((op.robot, op.action)).or_default();
                if of.last() != Some(&(l as u32)) {
                    of.push(l as u32);
                }
            }
        }
        Reuse { bound, by_action }
    }
}

/// A state's landmarks, kept to estimate its successors without LM-cut
/// (Pommerening & Helmert's observation, ICAPS 2013): a plan from a
/// successor, after the step that led there, is a plan from the state, so
/// it pays every landmark that the step's own actions are not in, at the
/// same partitioned costs. Each is released at most a tick earlier (the
/// step reaches in one relaxed layer what it makes), and the critical path
/// is at most a tick shorter. With four robots a state has thousands of
/// successors, and most do nothing a landmark needs: their estimate stays
/// that of the state, and the search leaves them unexpanded instead of
/// running LM-cut on each.
pub struct Reuse {
    bound: Bound,
    /// Per action (robot, index in `Model::per_robot`), the landmarks
    /// whose cuts hold it.
    by_action: HashMap<(u16, u32), Vec<u32>>,
}

impl Reuse {
    /// The lower bound on `measure` of the state reached by a step that
    /// took `applied` (robot, action index) from the state of the bound.
    pub fn after(&self, applied: &[(u16, u32)], measure: Measure) -> u32 {
        let mut hit: Vec<u32> = Vec::new();
        for a in applied {
            if let Some(ls) = self.by_action.get(a) {
                hit.extend_from_slice(ls);
            }
        }
        let base = &self.bound;
        let mut b = Bound {
            actions: 0,
            per_robot: vec![0; base.per_robot.len()],
            landmarks: Vec::with_capacity(base.landmarks.len()),
            h_max: base.h_max.saturating_sub(1),
            complete: false,
            cuts: Vec::new(),
        };
        for (l, &(release, cost, robot)) in base.landmarks.iter().enumerate() {
            if hit.contains(&(l as u32)) {
                continue;
            }
            b.actions += cost;
            if let Some(r) = robot {
                b.per_robot[r as usize] += cost;
            }
            b.landmarks.push((release.saturating_sub(1), cost, robot));
        }
        b.of(measure)
    }
}

/// How each round of LM-cut finds h_max again.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Exploration {
    /// From the costs that fell (what the searches use).
    Incremental,
    /// From scratch (what the test compares it with).
    #[cfg_attr(not(test), allow(dead_code))]
    Full,
}

/// Settles the facts queued in `buckets` in the order of their values:
/// `settled(fact, value, h, buckets)` for each, once, with its final value
/// (a zero-cost operator pushes into the bucket being emptied).
fn drain(
    h: &mut [u32],
    buckets: &mut Vec<Vec<u32>>,
    mut settled: impl FnMut(u32, u32, &mut [u32], &mut Vec<Vec<u32>>),
) {
    let mut v = 0;
    while v < buckets.len() {
        while let Some(f) = buckets[v].pop() {
            if v as u32 > h[f as usize] {
                continue; // Queued again since at a lower value.
            }
            settled(f, v as u32, h, buckets);
        }
        v += 1;
    }
}

fn push(buckets: &mut Vec<Vec<u32>>, v: u32, f: u32) {
    let v = v as usize;
    if buckets.len() <= v {
        buckets.resize_with(v + 1, Vec::new);
    }
    buckets[v].push(f);
}

#[cfg(test)]
mod tests {
    use super::{Bound, Exploration, Measure, RelaxedTask};
    use crate::model::Model;
    use hbt_planning::Planner;
    use hbt_protocol::load::{LoadOptions, load_suite};
    use hbt_sim::Sim;
    use std::sync::Arc;

    /// Every state a seeded walk of the paper's tasks passes, LM-cut with
    /// h_max lowered round by round and found again from scratch: the same
    /// bound, landmark for landmark.
    #[test]
    fn incremental_h_max_gives_the_bound_of_a_full_one() {
        let mut compared = 0;
        for suite in ["s1", "s2", "s3"] {
            let path = format!(
                "{}/../deploy/bench/paper/{suite}.toml",
                env!("CARGO_MANIFEST_DIR")
            );
            let scenarios = load_suite(std::path::Path::new(&path), LoadOptions::default()).unwrap();
            for (k, s) in scenarios.iter().enumerate() {
                let sim = Sim::new(Arc::new(s.clone()), k as u64);
                let planner = Arc::new(Planner::with_statics(s.domain.clone(), &sim.statics()).unwrap());
                let m = Model::new(planner, s).unwrap();
                let task = RelaxedTask::new(&m);
                let mut state = sim.state().clone();
                let mut seed = k as u64 * 7919 + 1;
                for _ in 0..12 {
                    let full = task.bound_with(&state, Measure::Actions, u32::MAX, Exploration::Full);
                    let inc = task.bound_with(&state, Measure::Actions, u32::MAX, Exploration::Incremental);
                    assert_eq!(inc, full, "{}: {state:?}", s.name);
                    compared += 1;
                    // The next state: a seeded pick among every robot's
                    // applicable actions.
                    let options: Vec<_> = (0..m.per_robot.len())
                        .flat_map(|r| m.applicable(&state, r))
                        .collect();
                    if options.is_empty() {
                        break;
                    }
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let a = options[(seed >> 33) as usize % options.len()];
                    state = m.step(&state, &[Some(a)]).0;
                }
            }
        }
        assert!(compared > 200, "only {compared} states compared");
    }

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
            cuts: vec![],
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
            cuts: vec![],
        };
        assert_eq!(shared.ticks(), 6);
        // Without release times it is the old bound.
        let flat = Bound {
            actions: 6,
            per_robot: vec![2, 4],
            landmarks: vec![],
            h_max: 0,
            complete: true,
            cuts: vec![],
        };
        assert_eq!(flat.ticks(), 4);
        // The critical path counts where it is longer.
        assert_eq!(Bound { h_max: 5, ..flat }.ticks(), 5);
    }
}
