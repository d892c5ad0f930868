//! Relaxed planning over the team's ground actions: the estimates that a robot
//! uses to ground and order an extension, and that Alex's symbolic reasoner uses
//! to pick a helper.
//!
//! [`Planner::new`] grounds every action of every robot once per mission,
//! dropping groundings whose static preconditions fail. Each grounding (and
//! each conditional effect of it, with its condition added to the
//! preconditions) becomes a relaxed operator over literals. [`Planner::h_add`]
//! computes the additive heuristic (Bonet & Geffner's h_add) of every literal
//! from a state: the cost of a literal is 0 when it holds, else the cheapest
//! operator adding it plus the sum of its preconditions' costs.

use crate::action::{GroundAction, LitTemplate, for_each_binding, holds};
use crate::atom::{Atom, Literal};
use crate::domain::Domain;
use crate::state::AtomSet;
use crate::symbols::{ObjId, RobotIdx};
use std::collections::HashMap;
use std::sync::Arc;

/// "Unreachable" cost.
pub const INF: u32 = u32::MAX / 4;

/// The most ground operators a mission may have.
const MAX_OPS: usize = 2_000_000;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanningError {
    #[error(
        "grounding the team's actions gives more than {limit} operators (at {schema}); use fewer objects or narrower parameter types"
    )]
    TooLarge { limit: usize, schema: String },
}

/// One relaxed operator: a ground action, or one of its conditional effects.
#[derive(Clone, Debug)]
pub struct Operator {
    pub action: GroundAction,
    /// Non-static preconditions (with the effect's condition for a conditional
    /// effect), in the schema's order.
    pub pre: Vec<Literal>,
    /// Literals made true: added atoms positive, deleted atoms negative.
    pub effects: Vec<Literal>,
    pub duration: u32,
    pre_ids: Vec<u32>,
    eff_ids: Vec<u32>,
}

/// The team's ground actions and their relaxed estimates.
#[derive(Debug)]
pub struct Planner {
    domain: Arc<Domain>,
    statics: AtomSet,
    ops: Vec<Operator>,
    lit_ids: HashMap<Literal, u32>,
    lits: Vec<Literal>,
    /// For each literal id, the operators that make it true.
    achievers: Vec<Vec<u32>>,
    /// The operators the relaxed fixpoint runs over: those with an effect
    /// that some operator needs. (Moving deletes the robot's old place for
    /// every place, and nothing needs "not at": those operators only slow the
    /// fixpoint down. A literal no operator needs gets its cost from its
    /// achievers in one step, see `cost`.)
    relevant_ops: Vec<u32>,
    op_relevant: Vec<bool>,
    /// For each ground action, its operators (the action's own and one per
    /// conditional effect grounding): `ops[start..end]`.
    action_ops: HashMap<GroundAction, (u32, u32)>,
}

/// h_add of every relevant literal from one state.
#[derive(Clone, Debug)]
pub struct Costs {
    cost: Vec<u32>,
    max: bool,
}

impl Planner {
    /// The team's planner over fixed facts given as atoms (a `Join` carries
    /// them; a scenario's `init` holds them). Atoms of predicates that are not
    /// static, or that do not fit the domain, are ignored.
    pub fn with_statics(domain: Arc<Domain>, atoms: &[Atom]) -> Result<Planner, PlanningError> {
        let mut s = domain.empty_set();
        for a in atoms
            .iter()
            .filter(|a| domain.is_valid_atom(a) && domain.is_static(a.pred))
        {
            s.insert(a);
        }
        Planner::new(domain, s)
    }

    /// Grounds the team's actions. `statics` holds the static facts.
    pub fn new(domain: Arc<Domain>, statics: AtomSet) -> Result<Planner, PlanningError> {
        let mut p = Planner {
            domain: domain.clone(),
            statics,
            ops: Vec::new(),
            lit_ids: HashMap::new(),
            lits: Vec::new(),
            achievers: Vec::new(),
            relevant_ops: Vec::new(),
            op_relevant: Vec::new(),
            action_ops: HashMap::new(),
        };
        for (ri, robot) in domain.robots.iter().enumerate() {
            let kind = &domain.kinds[robot.kind];
            for (si, schema) in kind.actions.iter().enumerate() {
                let mut binding = vec![ObjId::NONE; schema.params.len()];
                binding[0] = robot.object;
                let mut found: Vec<Vec<ObjId>> = Vec::new();
                p.ground_params(
                    &schema.pre,
                    &schema.params[..],
                    1,
                    &mut binding,
                    &mut found,
                    schema.name.as_str(),
                )?;
                for args in found {
                    let action = GroundAction {
                        robot: RobotIdx(ri as u16),
                        schema: si as u16,
                        args,
                    };
                    p.add_operators(action)?;
                }
            }
        }
        let mut needed = vec![false; p.lits.len()];
        for op in &p.ops {
            for &l in &op.pre_ids {
                needed[l as usize] = true;
            }
        }
        p.relevant_ops = (0..p.ops.len() as u32)
            .filter(|&i| p.ops[i as usize].eff_ids.iter().any(|&e| needed[e as usize]))
            .collect();
        p.op_relevant = vec![false; p.ops.len()];
        for &o in &p.relevant_ops {
            p.op_relevant[o as usize] = true;
        }
        Ok(p)
    }

    fn static_ok(&self, lit: &Literal) -> bool {
        !self.domain.is_static(lit.atom.pred) || holds(&self.statics, lit)
    }

    /// Backtracking over parameter `i..`, pruning as soon as a static
    /// precondition whose parameters are all bound fails.
    fn ground_params(
        &self,
        pre: &[LitTemplate],
        params: &[crate::action::Param],
        i: usize,
        binding: &mut Vec<ObjId>,
        out: &mut Vec<Vec<ObjId>>,
        schema: &str,
    ) -> Result<(), PlanningError> {
        // The highest parameter a template mentions (None for constants only).
        let last = |t: &LitTemplate| {
            t.atom
                .args
                .iter()
                .filter_map(|a| match a {
                    crate::action::Term::Param(k) => Some(*k as usize),
                    crate::action::Term::Const(_) => None,
                })
                .max()
        };
        // Check the static preconditions that the latest parameter completed.
        for t in pre.iter().filter(|t| self.domain.is_static(t.atom.pred)) {
            let just_bound = match last(t) {
                Some(k) => k + 1 == i,
                None => i == 1,
            };
            if just_bound && !self.static_ok(&t.ground(binding)) {
                return Ok(());
            }
        }
        if i == params.len() {
            if out.len() + self.ops.len() >= MAX_OPS {
                return Err(PlanningError::TooLarge {
                    limit: MAX_OPS,
                    schema: schema.to_string(),
                });
            }
            out.push(binding.clone());
            return Ok(());
        }
        let objs: Vec<ObjId> = self.domain.objects_of(params[i].ty).collect();
        for o in objs {
            binding[i] = o;
            self.ground_params(pre, params, i + 1, binding, out, schema)?;
        }
        binding[i] = ObjId::NONE;
        Ok(())
    }

    fn lit_id(&mut self, l: Literal) -> u32 {
        if let Some(&i) = self.lit_ids.get(&l) {
            return i;
        }
        let i = self.lits.len() as u32;
        self.lits.push(l);
        self.lit_ids.insert(l, i);
        self.achievers.push(Vec::new());
        i
    }

    fn push_op(&mut self, action: GroundAction, pre: Vec<Literal>, effects: Vec<Literal>) {
        if effects.is_empty() {
            return;
        }
        let duration = self.domain.schema(&action).duration;
        let pre_ids = pre.iter().map(|l| self.lit_id(*l)).collect();
        let eff_ids: Vec<u32> = effects.iter().map(|l| self.lit_id(*l)).collect();
        let idx = self.ops.len() as u32;
        for e in &eff_ids {
            self.achievers[*e as usize].push(idx);
        }
        self.ops.push(Operator {
            action,
            pre,
            effects,
            duration,
            pre_ids,
            eff_ids,
        });
    }

    fn add_operators(&mut self, action: GroundAction) -> Result<(), PlanningError> {
        let start = self.ops.len() as u32;
        let r = self.add_operators_of(action.clone());
        self.action_ops.insert(action, (start, self.ops.len() as u32));
        r
    }

    fn add_operators_of(&mut self, action: GroundAction) -> Result<(), PlanningError> {
        let domain = self.domain.clone();
        let schema = domain.schema(&action);
        let pre: Vec<Literal> = schema
            .pre
            .iter()
            .map(|t| t.ground(&action.args))
            .filter(|l| !self.domain.is_static(l.atom.pred))
            .collect();
        let mut effects: Vec<Literal> = schema
            .add
            .iter()
            .map(|t| Literal::pos(t.ground(&action.args)))
            .collect();
        effects.extend(schema.del.iter().map(|t| Literal::neg(t.ground(&action.args))));
        self.push_op(action.clone(), pre.clone(), effects);
        for w in &schema.when {
            let mut binding = action.args.clone();
            let mut groundings: Vec<Vec<ObjId>> = Vec::new();
            for_each_binding(&domain, &w.forall, &mut binding, &mut |b| {
                groundings.push(b.to_vec())
            });
            for b in groundings {
                let cond: Vec<Literal> = w.cond.iter().map(|c| c.ground(&b)).collect();
                if !cond.iter().all(|l| self.static_ok(l)) {
                    continue;
                }
                let mut p = pre.clone();
                p.extend(
                    cond.into_iter()
                        .filter(|l| !self.domain.is_static(l.atom.pred) && !pre.contains(l)),
                );
                let mut eff: Vec<Literal> = w.add.iter().map(|t| Literal::pos(t.ground(&b))).collect();
                eff.extend(w.del.iter().map(|t| Literal::neg(t.ground(&b))));
                self.push_op(action.clone(), p, eff);
                if self.ops.len() >= MAX_OPS {
                    return Err(PlanningError::TooLarge {
                        limit: MAX_OPS,
                        schema: schema.name.clone(),
                    });
                }
            }
        }
        Ok(())
    }

    pub fn domain(&self) -> &Arc<Domain> {
        &self.domain
    }

    pub fn statics(&self) -> &AtomSet {
        &self.statics
    }

    pub fn operators(&self) -> &[Operator] {
        &self.ops
    }

    /// The operators that make `lit` true.
    pub fn achievers(&self, lit: &Literal) -> impl Iterator<Item = &Operator> + '_ {
        let ids: &[u32] = match self.lit_ids.get(lit) {
            Some(&i) => &self.achievers[i as usize],
            None => &[],
        };
        ids.iter().map(move |&o| &self.ops[o as usize])
    }

    /// h_add of every relevant literal from `state`.
    pub fn h_add(&self, state: &AtomSet) -> Costs {
        self.relaxed(state, false)
    }

    /// h_max of every relevant literal from `state`: like h_add, but an
    /// operator costs its costliest precondition, not their sum. Admissible.
    pub fn h_max(&self, state: &AtomSet) -> Costs {
        self.relaxed(state, true)
    }

    fn relaxed(&self, state: &AtomSet, max: bool) -> Costs {
        let combine = |a: u32, b: u32| if max { a.max(b) } else { a.saturating_add(b) };
        let mut cost: Vec<u32> = self
            .lits
            .iter()
            .map(|l| if holds(state, l) { 0 } else { INF })
            .collect();
        // Bellman-Ford style passes until nothing improves; each pass can only
        // lower a cost, and a literal's cost is final after |lits| passes.
        for _ in 0..=self.lits.len() {
            let mut changed = false;
            for &o in &self.relevant_ops {
                let op = &self.ops[o as usize];
                let mut pre = 0u32;
                for &p in &op.pre_ids {
                    pre = combine(pre, cost[p as usize]);
                    if pre >= INF {
                        break;
                    }
                }
                if pre >= INF {
                    continue;
                }
                let sum = pre.saturating_add(op.duration);
                for &e in &op.eff_ids {
                    if sum < cost[e as usize] {
                        cost[e as usize] = sum;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        Costs { cost, max }
    }

    /// Whether `goal` is reachable from `state` in the relaxed sense (delete
    /// effects ignored) using only the actions of robots not in `without`.
    /// "No" is exact: then no plan without those robots exists.
    pub fn relaxed_reachable_without(&self, state: &AtomSet, goal: &[Literal], without: &[RobotIdx]) -> bool {
        let mut reached: Vec<bool> = self.lits.iter().map(|l| holds(state, l)).collect();
        loop {
            let mut changed = false;
            for op in self.ops.iter().filter(|o| !without.contains(&o.action.robot)) {
                if op.pre_ids.iter().all(|p| reached[*p as usize]) {
                    for &e in &op.eff_ids {
                        if !reached[e as usize] {
                            reached[e as usize] = true;
                            changed = true;
                        }
                    }
                }
            }
            if !changed {
                break;
            }
        }
        goal.iter().all(|g| {
            if self.domain.is_static(g.atom.pred) {
                return holds(&self.statics, g);
            }
            match self.lit_ids.get(g) {
                Some(&i) => reached[i as usize],
                None => holds(state, g),
            }
        })
    }

    /// The estimated cost of making `lit` true, given costs from [`Planner::h_add`]
    /// over `state`.
    pub fn cost(&self, costs: &Costs, state: &AtomSet, lit: &Literal) -> u32 {
        if self.domain.is_static(lit.atom.pred) {
            return if holds(&self.statics, lit) { 0 } else { INF };
        }
        let Some(&i) = self.lit_ids.get(lit) else {
            return if holds(state, lit) { 0 } else { INF };
        };
        let c = costs.cost[i as usize];
        if c == 0
            || self.achievers[i as usize]
                .iter()
                .all(|o| self.op_relevant[*o as usize])
        {
            return c;
        }
        // Achieved by operators the fixpoint skipped: one step from theirs.
        let mut best = c;
        for &o in &self.achievers[i as usize] {
            let op = &self.ops[o as usize];
            let mut pre = 0u32;
            for &p in &op.pre_ids {
                let pc = costs.cost[p as usize];
                pre = if costs.max {
                    pre.max(pc)
                } else {
                    pre.saturating_add(pc)
                };
            }
            if pre < INF {
                best = best.min(pre.saturating_add(op.duration));
            }
        }
        best
    }

    /// What applying `op` costs from `state`: its duration plus the estimated
    /// cost of each precondition (h_add's sum).
    pub fn op_cost(&self, op: &Operator, state: &AtomSet, costs: &Costs) -> u32 {
        op.pre
            .iter()
            .fold(op.duration, |s, p| s.saturating_add(self.cost(costs, state, p)))
    }

    /// Whether `action` may make `lit` false from states like `state`: some
    /// operator of it (its own effects, or a conditional effect) deletes the
    /// atom of a positive literal or adds that of a negative one, unless the
    /// operator needs a literal that is false in `state` and that no action
    /// can make true (a conditional effect that can never fire).
    pub fn may_undo(&self, action: &GroundAction, lit: &Literal, state: &AtomSet) -> bool {
        let (a, b) = self.action_ops.get(action).copied().unwrap_or((0, 0));
        let undoing = lit.negated();
        self.ops[a as usize..b as usize].iter().any(|o| {
            o.effects.contains(&undoing)
                && !o
                    .pre
                    .iter()
                    .any(|p| !holds(state, p) && self.achievers(p).next().is_none())
        })
    }

    /// The preconditions that hold in `state` along the relaxed plan for
    /// `lit` (its cheapest achiever, any robot, and recursively those of the
    /// unmet preconditions, a few levels deep): what achieving `lit` will
    /// rely on, before anyone has extended it.
    pub fn relaxed_needs(&self, lit: &Literal, state: &AtomSet, costs: &Costs) -> Vec<Literal> {
        let mut out: Vec<Literal> = Vec::new();
        self.walk_relaxed_plan(lit, state, costs, &mut |_, op| {
            for p in &op.pre {
                if holds(state, p) && *p != *lit && !self.domain.is_static(p.atom.pred) && !out.contains(p) {
                    out.push(*p);
                }
            }
        });
        out
    }

    /// The best operator of `robot` that makes `lit` true: least duration plus
    /// h_add of its preconditions, skipping operators with an unmet
    /// precondition among `exclude` (the conditions being achieved above, which
    /// would make a cycle). Ties go to the earlier operator (file order).
    pub fn best_achiever(
        &self,
        robot: RobotIdx,
        lit: &Literal,
        state: &AtomSet,
        costs: &Costs,
        exclude: &[Literal],
    ) -> Option<(&Operator, u32)> {
        self.best_achiever_penalized(robot, lit, state, costs, exclude, &|_| 0)
    }

    /// [`Planner::best_achiever`] with `penalty(op)` added to each operator's
    /// cost (say, for undoing what another robot relies on).
    pub fn best_achiever_penalized(
        &self,
        robot: RobotIdx,
        lit: &Literal,
        state: &AtomSet,
        costs: &Costs,
        exclude: &[Literal],
        penalty: &dyn Fn(&Operator) -> u32,
    ) -> Option<(&Operator, u32)> {
        let mut best: Option<(&Operator, u32)> = None;
        for op in self.achievers(lit).filter(|o| o.action.robot == robot) {
            if op.pre.iter().any(|p| exclude.contains(p) && !holds(state, p)) {
                continue;
            }
            let c = self.op_cost(op, state, costs);
            if c >= INF {
                continue;
            }
            let c = c.saturating_add(penalty(op));
            if c >= INF {
                continue;
            }
            if best.is_none_or(|(_, b)| c < b) {
                best = Some((op, c));
            }
        }
        best
    }

    /// Whether the relaxed plan for one of `op`'s unmet preconditions goes
    /// through a literal of `exclude` (say the condition `op` is to achieve:
    /// the arm's cheapest way to put the book on the counter starts with the
    /// dog putting it on the counter). Such an achiever's cost is a cycle's,
    /// not a plan's.
    pub fn relies_on(&self, op: &Operator, state: &AtomSet, costs: &Costs, exclude: &[Literal]) -> bool {
        op.pre.iter().filter(|p| !holds(state, p)).any(|p| {
            let mut hit = false;
            self.walk_relaxed_plan(p, state, costs, &mut |l, _| hit |= exclude.contains(&l));
            hit
        })
    }

    /// The preconditions of `op` in the order to achieve them: the costliest
    /// first (it is the likeliest to undo cheaper ones on its way), those that
    /// already hold last, the schema's order among equals.
    ///
    /// A precondition that holds and that no action of the team can undo (say
    /// `not closed(counter)` for a counter that is no container) is left out,
    /// like a static fact: only a disturbance could change it.
    pub fn ordered_pre(&self, op: &Operator, state: &AtomSet, costs: &Costs) -> Vec<Literal> {
        let mut pre: Vec<(u32, usize, Literal)> = op
            .pre
            .iter()
            .filter(|l| !(holds(state, l) && self.achievers(&l.negated()).next().is_none()))
            .enumerate()
            .map(|(i, l)| (self.cost(costs, state, l), i, *l))
            .collect();
        pre.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let order: Vec<Literal> = pre.into_iter().map(|(_, _, l)| l).collect();
        self.order_by_conflicts(order, state, costs, true)
    }

    /// Orders conditions to be achieved one after the other (an extension's
    /// preconditions, a robot's goals) so that achieving one does not spoil
    /// another (see the rules below); with `hoist`, obstacles that a later
    /// one must remove first come in front.
    pub fn order_by_conflicts(
        &self,
        mut order: Vec<Literal>,
        state: &AtomSet,
        costs: &Costs,
        hoist: bool,
    ) -> Vec<Literal> {
        // PA-BT's conflict rule, applied when the extension is built: a
        // precondition that the relaxed plan of a later one may undo moves
        // after it (the arm needs the drone on its table *and* the knife in
        // the basket: the basket is filled first, since the drone must fly
        // off for that). Mutual conflicts stay as they are; bounded.
        let plans: Vec<(Literal, Vec<GroundAction>)> = order
            .iter()
            .map(|l| (*l, self.relaxed_plan_actions(l, state, costs)))
            .collect();
        // Lost for good: some action of the plan may undo it and none puts it
        // back (a grab empties the hand, the put that follows fills it).
        let lost = |acts: &[GroundAction], x: &Literal| {
            acts.iter().any(|a| self.may_undo(a, x, state))
                && !acts.iter().any(|a| self.may_undo(a, &x.negated(), state))
        };
        let undone_by = |p: &Literal, q: &Literal| {
            plans
                .iter()
                .any(|(l, acts)| l == q && acts.iter().any(|a| self.may_undo(a, p, state)))
        };
        // And a later precondition whose plan needs a fact that holds now and
        // that an earlier one's plan destroys goes first, when the earlier
        // one's plan does not undo it in turn (the dog fills the basket
        // while it is low, before the drone takes it up to the arm).
        let steps: Vec<(Literal, Vec<(Literal, Literal)>)> = order
            .iter()
            .map(|l| (*l, self.relaxed_plan_steps(l, state, costs)))
            .collect();
        // (A fact that both plans use up is no conflict between them, nor is
        // one needed for a step both plans share: the door both must open.)
        let acts_of = |l: &Literal| &plans.iter().find(|(x, _)| x == l).expect("planned").1;
        let steps_of = |l: &Literal| &steps.iter().find(|(x, _)| x == l).expect("planned").1;
        let spoils = |p: &Literal, q: &Literal| {
            let (p_acts, q_acts) = (acts_of(p), acts_of(q));
            let p_steps = steps_of(p);
            steps_of(q).iter().any(|(x, y)| {
                holds(state, x)
                    && lost(p_acts, x)
                    && !lost(q_acts, x)
                    && !p_steps.iter().any(|(_, py)| py == y)
            })
        };
        for _ in 0..order.len() * order.len() {
            let mut moved = false;
            'scan: for i in 0..order.len() {
                for j in i + 1..order.len() {
                    let (p, q) = (order[i], order[j]);
                    if undone_by(&p, &q) && !undone_by(&q, &p) {
                        let l = order.remove(i);
                        order.insert(j, l);
                        moved = true;
                        break 'scan;
                    }
                    if spoils(&p, &q) && !undone_by(&q, &p) && !spoils(&q, &p) {
                        let l = order.remove(j);
                        order.insert(i, l);
                        moved = true;
                        break 'scan;
                    }
                }
            }
            if !moved {
                break;
            }
        }
        // Hoisting: a later precondition's relaxed plan may need a fact that
        // holds now and that an earlier one's plan destroys (opening the
        // bedroom door needs empty hands; grabbing the hat first fills
        // them). The literal that step achieves (the door open) goes first,
        // when nothing in these plans undoes it again. Only negative literals
        // (an obstacle removed: a door or container no longer closed) are
        // hoisted: positions (where a robot is, what it is near) change with
        // every move, and one hoisted early would be lost again later.
        if !hoist {
            return order;
        }
        let all_actions: Vec<&GroundAction> = plans.iter().flat_map(|(_, a)| a.iter()).collect();
        let mut hoisted: Vec<Literal> = Vec::new();
        for (i, p) in order.iter().enumerate() {
            let p_actions = &plans.iter().find(|(l, _)| l == p).expect("planned").1;
            for q in &order[i + 1..] {
                for (x, y) in self.relaxed_plan_steps(q, state, costs) {
                    if holds(state, &x)
                        && !y.positive
                        && !holds(state, &y)
                        && y != *q
                        && !order.contains(&y)
                        && !hoisted.contains(&y)
                        && p_actions.iter().any(|a| self.may_undo(a, &x, state))
                        && !all_actions.iter().any(|a| self.may_undo(a, &y, state))
                    {
                        hoisted.push(y);
                    }
                }
            }
        }
        hoisted.extend(order);
        hoisted
    }

    /// The steps of the relaxed plan for `lit`: (a precondition of the
    /// step's action, the literal the step achieves), for every step.
    fn relaxed_plan_steps(&self, lit: &Literal, state: &AtomSet, costs: &Costs) -> Vec<(Literal, Literal)> {
        let mut out = Vec::new();
        self.walk_relaxed_plan(lit, state, costs, &mut |l, op| {
            out.extend(op.pre.iter().map(|p| (*p, l)));
        });
        out
    }

    /// Calls `f(literal, achiever)` for each step of the relaxed plan for
    /// `lit`: its cheapest achiever (any robot) and, recursively, those of
    /// the unmet preconditions, a few levels deep.
    fn walk_relaxed_plan(
        &self,
        lit: &Literal,
        state: &AtomSet,
        costs: &Costs,
        f: &mut dyn FnMut(Literal, &Operator),
    ) {
        const DEPTH: usize = 6;
        let mut seen: Vec<Literal> = Vec::new();
        let mut stack = vec![(*lit, 0usize)];
        while let Some((l, depth)) = stack.pop() {
            if holds(state, &l) || seen.contains(&l) || depth > DEPTH {
                continue;
            }
            seen.push(l);
            let best = self
                .achievers(&l)
                .map(|op| (self.op_cost(op, state, costs), op))
                .filter(|(c, _)| *c < INF)
                .min_by_key(|(c, _)| *c);
            if let Some((_, op)) = best {
                f(l, op);
                stack.extend(op.pre.iter().map(|p| (*p, depth + 1)));
            }
        }
    }

    /// The actions of the relaxed plan for `lit` from `state` (see
    /// `walk_relaxed_plan`).
    pub fn relaxed_plan_actions(&self, lit: &Literal, state: &AtomSet, costs: &Costs) -> Vec<GroundAction> {
        let mut out: Vec<GroundAction> = Vec::new();
        self.walk_relaxed_plan(lit, state, costs, &mut |_, op| {
            if !out.contains(&op.action) {
                out.push(op.action.clone());
            }
        });
        out
    }

    /// A set holding the static facts and `atoms`.
    pub fn state_with(&self, atoms: impl IntoIterator<Item = Atom>) -> AtomSet {
        let mut s = self.statics.clone();
        for a in atoms {
            s.insert(&a);
        }
        s
    }
}
