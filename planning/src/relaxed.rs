//! The relaxed estimates (h_add, h_max) of single literals, computed
//! backwards from the literal asked about, on demand, and remembered for the
//! state they were asked in.
//!
//! h_add(l) is the least fixpoint of `h(l) = 0` when `l` holds, else the
//! cheapest achiever's duration plus the sum of its preconditions' `h` (the
//! maximum for h_max). It is computed by a depth-first branch and bound over
//! the achievers of `l`, built on demand (`achievers.rs`):
//!
//! - every duration is at least 1, so an unmet literal costs at least 1 and
//!   an operator at least its duration plus 1 per unmet precondition (`lb`);
//!   achievers are tried cheapest bound first and cut once their bound
//!   reaches the best found, so `at(r, p)` never looks at the 500 objects a
//!   robot could move while holding once it can simply walk there;
//! - bindings that are not *supported* (an anchoring precondition false) have
//!   one unmet precondition more, and are enumerated only when that bound
//!   could still win;
//! - a literal met again on the path being explored costs INF there (its own
//!   cost never depends on itself, as every duration is positive); a value
//!   computed under such a cut of an ancestor is not remembered, since it
//!   may be too high in another context. The literal asked about has no
//!   ancestors, so its value is exact: the same number the fixpoint over the
//!   whole grounding gives (a test holds the two to it on the shipped
//!   scenarios).

use super::achievers::Coverage;
use super::grounding::Frontier;
use super::{INF, Operator, Planner};
use hbt_protocol::action::holds;
use hbt_protocol::atom::Literal;
use hbt_protocol::state::AtomSet;
use hbt_protocol::symbols::{ObjId, RobotIdx};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// How deep one estimate may recurse; deeper is treated as a cut (not
/// remembered), a guard against pathological domains.
const MAX_DEPTH: usize = 256;

/// No cut below: the value does not depend on the path it was computed on.
const NO_CUT: usize = usize::MAX;

#[derive(Clone, Copy, Debug)]
pub(super) enum Memo {
    Exact(u32),
    /// The cost is at least this.
    AtLeast(u32),
}

/// The relaxed costs of literals from one state, computed as they are asked
/// for (see the module doc). Cheap to make; every literal asked about is
/// remembered.
#[derive(Debug)]
pub struct Costs {
    state: AtomSet,
    pub(super) max: bool,
    /// Robots whose actions do not count (for "could the others do it").
    without: Vec<RobotIdx>,
    /// Shared with every other `Costs` of the same state and kind (see
    /// `Planner::memo`): Alex's protections, his reasoner's choice and the
    /// robots of an in-process team ask about one view many times.
    memo: Arc<Mutex<HashMap<Literal, Memo>>>,
    /// With a grounded planner (and every robot counted): the forward pass
    /// from this state, shared with every other question in it.
    frontier: Option<Arc<Mutex<Frontier>>>,
    /// Per robot, the first robot interchangeable with it in this state
    /// (see [`crate::symmetry`]; the robots left out are only themselves),
    /// found when first needed.
    twins: std::sync::OnceLock<Arc<crate::symmetry::Twins>>,
    /// Anyone's cheapest achiever of each literal asked about
    /// (`Planner::best_any`): relaxed plans walked from this state share
    /// their steps (task initialization walks one per goal and robot).
    anyone: Mutex<HashMap<Literal, Option<(Operator, u32)>>>,
}

impl Costs {
    pub(super) fn new(planner: &Planner, state: &AtomSet, max: bool, without: &[RobotIdx]) -> Costs {
        let frontier = match &planner.grounding {
            Some(g) if without.is_empty() => Some(planner.frontier(g, state, max)),
            _ => None,
        };
        let memo = if without.is_empty() {
            planner.memo(state, max)
        } else {
            Arc::default()
        };
        Costs {
            state: state.clone(),
            max,
            without: without.to_vec(),
            memo,
            frontier,
            twins: std::sync::OnceLock::new(),
            anyone: Mutex::default(),
        }
    }

    pub fn state(&self) -> &AtomSet {
        &self.state
    }

    /// `f`'s answer for `lit`, remembered (see `Costs::anyone`).
    pub(crate) fn anyone(
        &self,
        lit: &Literal,
        f: impl FnOnce() -> Option<(Operator, u32)>,
    ) -> Option<(Operator, u32)> {
        if let Some(v) = self.anyone.lock().expect("cheapest cache").get(lit) {
            return v.clone();
        }
        let v = f();
        self.anyone
            .lock()
            .expect("cheapest cache")
            .insert(*lit, v.clone());
        v
    }

    pub(crate) fn twins(&self, planner: &Planner) -> &crate::symmetry::Twins {
        self.twins
            .get_or_init(|| planner.twins_in(&self.state, &self.without))
    }
}

/// One top-level estimate: the path being explored and the memo.
struct Eval<'a> {
    planner: &'a Planner,
    costs: &'a Costs,
    memo: &'a mut HashMap<Literal, Memo>,
    stack: Vec<Literal>,
    on_stack: HashMap<Literal, usize>,
    /// Per object, how many literals on the path name it: an achiever of
    /// an interchangeable robot is skipped only where the path names
    /// nothing the renaming between the two moves (a cut on the path could
    /// tell them apart).
    named_on_stack: Vec<u32>,
    /// Operators valued in this estimate, against the planner's budget.
    work: u64,
    budget: u64,
    /// The budget ran out: values from here on are the best found so far.
    exhausted: bool,
    /// Some branch was cut by a bound in this round (so a value at or above
    /// the round's bound is not known to be unreachable).
    pruned: bool,
}

impl Planner {
    /// Runs `f` with a fresh path over `costs`' memo (one top-level estimate).
    fn session<R>(&self, costs: &Costs, f: impl FnOnce(&mut Eval<'_>) -> R) -> R {
        let mut memo = costs.memo.lock().expect("costs memo");
        let mut e = Eval {
            planner: self,
            costs,
            memo: &mut memo,
            stack: Vec::new(),
            on_stack: HashMap::new(),
            named_on_stack: vec![0; self.domain.objects.len()],
            work: 0,
            budget: self.budget(),
            exhausted: false,
            pruned: false,
        };
        let r = f(&mut e);
        if e.exhausted {
            self.note_budget_hit(e.work);
        }
        r
    }

    /// The estimate of `lit` (h_add or h_max, as `costs` was made).
    pub(super) fn estimate(&self, costs: &Costs, lit: &Literal) -> u32 {
        self.session(costs, |e| e.deepening(INF, |e, cap| e.eval(lit, cap).0).min(INF))
    }

    /// The value of `op` if it is below `limit`, else some number at least
    /// `limit` (then not exact).
    pub(super) fn op_value_below(&self, costs: &Costs, op: &Operator, limit: u32) -> u32 {
        self.session(costs, |e| e.deepening(limit, |e, cap| e.op_value(op, cap).0))
    }

    /// A lower bound of `op`'s value from what is known (see `Eval::lb1`).
    pub(super) fn op_lower_bound(&self, costs: &Costs, op: &Operator) -> u32 {
        let memo = costs.memo.lock().expect("costs memo");
        lower_bound(self, costs, &memo, op)
    }
}

fn lb1(p: &Planner, costs: &Costs, memo: &HashMap<Literal, Memo>, l: &Literal) -> u32 {
    if p.domain.is_static(l.atom.pred) {
        return if holds(&p.statics, l) { 0 } else { INF };
    }
    if holds(&costs.state, l) {
        return 0;
    }
    match memo.get(l) {
        Some(Memo::Exact(v)) | Some(Memo::AtLeast(v)) => (*v).max(1),
        None => 1,
    }
}

fn lower_bound(p: &Planner, costs: &Costs, memo: &HashMap<Literal, Memo>, op: &Operator) -> u32 {
    let mut acc = 0u32;
    for l in &op.pre {
        let b = lb1(p, costs, memo, l);
        acc = if costs.max {
            acc.max(b)
        } else {
            acc.saturating_add(b)
        };
    }
    op.duration.saturating_add(acc)
}

/// The first bound of an estimate's deepening (see `Eval::deepening`).
const FIRST_BOUND: u32 = 4;

impl Eval<'_> {
    /// Runs `round(cap)` (a value exact below `cap`, else at least `cap`)
    /// with caps 4, 8, 16, ... up to `limit`, until a round finds a value
    /// below its cap or cuts nothing (then even INF is exact). A depth-first
    /// search under a loose bound dives along long chains before it finds
    /// any plan (a parcel passed from quadruped to quadruped over every
    /// shelf, 60 levels deep, where the drone lands it in 3); under a tight
    /// one it looks only at chains that could be that cheap, and what a
    /// round proves (`Memo::AtLeast`) the next one reuses. When the budget
    /// runs out, the best value found stands; with none, the last cap
    /// proven: late, never impossible (only a search that cut nothing
    /// says INF).
    fn deepening(&mut self, limit: u32, mut round: impl FnMut(&mut Self, u32) -> u32) -> u32 {
        let mut cap = FIRST_BOUND.min(limit);
        let mut proven = 0;
        loop {
            self.pruned = false;
            let v = round(self, cap);
            if self.exhausted && v >= cap {
                return proven.max(1).min(limit.saturating_sub(1));
            }
            if v < cap || cap >= limit || !self.pruned || self.exhausted {
                return v;
            }
            proven = cap;
            cap = cap.saturating_mul(2).min(limit);
        }
    }

    /// Counts the objects `l` names on the path (`push`) or off it.
    fn count_named(&mut self, l: &Literal, push: bool) {
        for (k, o) in l.atom.args.iter().enumerate() {
            if *o != ObjId::NONE
                && !l.atom.args[..k].contains(o)
                && let Some(n) = self.named_on_stack.get_mut(o.0 as usize)
            {
                *n = if push { *n + 1 } else { *n - 1 };
            }
        }
    }

    /// Counts one operator valued; false once the budget is spent.
    fn spend(&mut self) -> bool {
        self.work += 1;
        if self.work > self.budget {
            self.exhausted = true;
        }
        !self.exhausted
    }

    /// The cost of `l` if below `bound` (exact), else a number at least
    /// `bound`; and the shallowest stack depth a cut below it reached.
    fn eval(&mut self, l: &Literal, bound: u32) -> (u32, usize) {
        let p = self.planner;
        if p.domain.is_static(l.atom.pred) {
            return (if holds(&p.statics, l) { 0 } else { INF }, NO_CUT);
        }
        if holds(&self.costs.state, l) {
            return (0, NO_CUT);
        }
        if let (Some(g), Some(frontier)) = (&p.grounding, &self.costs.frontier)
            && g.answers(l)
        {
            let mut f = frontier.lock().expect("forward pass");
            return (g.cost(&mut f, l).unwrap_or(INF), NO_CUT);
        }
        match self.memo.get(l) {
            Some(Memo::Exact(v)) => return (*v, NO_CUT),
            Some(Memo::AtLeast(b)) if *b >= bound => {
                self.pruned = true;
                return (*b, NO_CUT);
            }
            _ => {}
        }
        if let Some(&k) = self.on_stack.get(l) {
            return (INF, k);
        }
        if self.stack.len() >= MAX_DEPTH || self.exhausted {
            self.pruned = true;
            return (INF, 0);
        }
        let depth = self.stack.len();
        self.stack.push(*l);
        self.on_stack.insert(*l, depth);
        self.count_named(l, true);
        let (best, low) = self.best_value(l, bound);
        self.count_named(l, false);
        self.stack.pop();
        self.on_stack.remove(l);
        // A value the budget cut short is not remembered.
        let low = if self.exhausted { 0 } else { low };
        if low >= depth {
            let m = if best < bound {
                Memo::Exact(best)
            } else {
                Memo::AtLeast(bound)
            };
            self.memo.insert(*l, m);
            (best, NO_CUT)
        } else {
            (best, low)
        }
    }

    /// The cheapest achiever's value below `bound` (INF when none is).
    fn best_value(&mut self, l: &Literal, bound: u32) -> (u32, usize) {
        let p = self.planner;
        let sources = p.sources(l);
        let mut low = NO_CUT;
        let mut best = INF;
        // Supported bindings first (cheap: anchored on what holds), with
        // the bound of each source's other bindings.
        let mut cands: Vec<(u32, Operator)> = Vec::new();
        let mut rest: Vec<(u32, super::achievers::Source)> = Vec::new();
        let twins = self.costs.twins(p);
        for (robot, kind_src) in sources.entries(p.domain(), None) {
            if self.costs.without.contains(&robot) {
                continue;
            }
            // An earlier robot interchangeable with this one has the same
            // achievers, names swapped, at the same costs (see
            // `crate::symmetry`): where the path names nothing the renaming
            // moves, they are its.
            let b = robot.index();
            if twins.is_twin(b)
                && twins
                    .moved(b)
                    .iter()
                    .all(|o| self.named_on_stack.get(o.0 as usize) == Some(&0))
            {
                continue;
            }
            let src = kind_src.of(robot, p.domain().robots[b].object);
            let state = &self.costs.state;
            let coverage = p.for_each_binding(&src, Some(state), &mut |b| {
                let op = p.operator(&src, b);
                cands.push((lower_bound(p, self.costs, self.memo, &op), op));
                true
            });
            rest.push((p.unsupported_bound(self.costs, self.memo, &src, coverage), src));
        }
        self.try_ops(cands, bound, &mut best, &mut low);
        rest.sort_by_key(|(lb, _)| *lb);
        for (lb, src) in rest {
            if lb >= best.min(bound) {
                self.pruned |= lb >= bound && best >= bound;
                break;
            }
            let src = &src;
            let mut ops: Vec<(u32, Operator)> = Vec::new();
            p.for_each_binding(src, None, &mut |b| {
                let op = p.operator(src, b);
                ops.push((lower_bound(p, self.costs, self.memo, &op), op));
                true
            });
            self.try_ops(ops, bound, &mut best, &mut low);
        }
        (best, low)
    }

    /// Lowers `best` to the cheapest of `ops` (each with its lower bound)
    /// below `bound`, the cheapest bounds first.
    fn try_ops(&mut self, mut ops: Vec<(u32, Operator)>, bound: u32, best: &mut u32, low: &mut usize) {
        ops.sort_by_key(|(lb, _)| *lb);
        for (lb, op) in &ops {
            let limit = (*best).min(bound);
            if *lb >= limit {
                self.pruned |= *lb >= bound && *best >= bound;
                break;
            }
            if !self.spend() {
                self.pruned = true;
                break;
            }
            let (v, lo) = self.op_value(op, limit);
            *low = (*low).min(lo);
            *best = (*best).min(v);
        }
    }

    /// `op`'s duration plus its preconditions' costs (sum or max), if below
    /// `limit`; else a number at least `limit`.
    fn op_value(&mut self, op: &Operator, limit: u32) -> (u32, usize) {
        let p = self.planner;
        let mut low = NO_CUT;
        let unmet: Vec<(Literal, u32)> = op
            .pre
            .iter()
            .filter(|l| !holds(&self.costs.state, l))
            .map(|l| (*l, lb1(p, self.costs, self.memo, l)))
            .collect();
        let max = self.costs.max;
        // With h_add, the bounds of the preconditions not evaluated yet
        // narrow each one's budget; with h_max, each gets the whole rest.
        let mut later: u32 = if max {
            0
        } else {
            unmet.iter().fold(0u32, |s, (_, b)| s.saturating_add(*b))
        };
        let mut acc = 0u32;
        for (l, lb) in &unmet {
            later = later.saturating_sub(*lb);
            let cap = limit
                .saturating_sub(op.duration)
                .saturating_sub(if max { 0 } else { acc })
                .saturating_sub(later);
            if *lb >= cap {
                self.pruned = true;
                return (INF, low);
            }
            let (v, lo) = self.eval(l, cap);
            low = low.min(lo);
            if v >= cap {
                self.pruned |= v < INF;
                return (INF, low);
            }
            acc = if max { acc.max(v) } else { acc.saturating_add(v) };
        }
        (op.duration.saturating_add(acc), low)
    }
}

impl Planner {
    /// A lower bound of the operators of `src` outside its supported
    /// bindings (all of them when it has no anchors: `anchored` false).
    fn unsupported_bound(
        &self,
        costs: &Costs,
        memo: &HashMap<Literal, Memo>,
        src: &super::achievers::Source,
        coverage: Coverage,
    ) -> u32 {
        let partial = self.source_lower_bound(costs, memo, src);
        match (coverage, costs.max) {
            (Coverage::Complete, _) => INF,
            (Coverage::Unanchored, _) => partial,
            (Coverage::Partial(k), false) => partial.saturating_add(k),
            (Coverage::Partial(_), true) => partial.max(self.source_duration(src).saturating_add(1)),
        }
    }

    /// [`Planner::unsupported_bound`] from what `costs` knows now.
    pub(super) fn unsupported_bound_now(
        &self,
        costs: &Costs,
        src: &super::achievers::Source,
        coverage: Coverage,
    ) -> u32 {
        let memo = costs.memo.lock().expect("costs memo");
        self.unsupported_bound(costs, &memo, src, coverage)
    }

    fn source_duration(&self, src: &super::achievers::Source) -> u32 {
        self.domain.robot_kind(src.robot).actions[src.schema as usize].duration
    }

    /// A lower bound of every operator of `src`: its duration plus what its
    /// preconditions bound by the source alone cost at least.
    fn source_lower_bound(
        &self,
        costs: &Costs,
        memo: &HashMap<Literal, Memo>,
        src: &super::achievers::Source,
    ) -> u32 {
        let schema = &self.domain.robot_kind(src.robot).actions[src.schema as usize];
        let n = schema.params.len();
        let bound = |t: &hbt_protocol::action::LitTemplate, b: &[hbt_protocol::symbols::ObjId]| {
            t.atom.args.iter().all(|a| match a {
                hbt_protocol::action::Term::Param(i) => b
                    .get(*i as usize)
                    .is_some_and(|o| *o != hbt_protocol::symbols::ObjId::NONE),
                hbt_protocol::action::Term::Const(_) => true,
            })
        };
        let mut acc = 0u32;
        let mut add = |l: Literal| {
            let b = lb1(self, costs, memo, &l);
            acc = if costs.max {
                acc.max(b)
            } else {
                acc.saturating_add(b)
            };
        };
        for t in schema.pre.iter().filter(|t| bound(t, &src.binding[..n])) {
            add(t.ground(&src.binding[..n]));
        }
        if let Some(wi) = src.cond {
            for t in schema.when[wi as usize]
                .cond
                .iter()
                .filter(|t| bound(t, &src.binding))
            {
                let l = t.ground(&src.binding);
                if !schema.pre.iter().any(|x| x.ground(&src.binding[..n]) == l) {
                    add(l);
                }
            }
        }
        schema.duration.saturating_add(acc)
    }
}
