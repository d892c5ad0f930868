//! Relaxed planning over the team's actions: the estimates that a robot
//! uses to ground and order an extension, and that Alex's symbolic reasoner
//! uses to pick a helper.
//!
//! Nothing is grounded up front. The operators that make a literal true are
//! found from the action schemas when the literal is asked about
//! (`achievers.rs`), and the additive heuristic (Bonet & Geffner's h_add) or
//! h_max of a literal from a state is computed backwards from that literal
//! (`relaxed.rs`), so loading and planning grow with what a decision looks
//! at, not with robots x objects x places. The cost of a literal is 0 when it
//! holds, else the cheapest operator adding it plus the sum (h_add) or the
//! maximum (h_max) of its preconditions' costs; a conditional effect counts
//! as an operator of its own, with its condition among the preconditions.

mod achievers;
mod grounding;
mod later_goals;
mod projection;
mod relaxed;
mod search;
pub mod symmetry;

pub use grounding::GROUND_LIMIT;

pub use relaxed::Costs;
pub use search::{MAX_SEARCHED_ACTIONS, MAX_SEARCHED_OPERATORS, SearchedPlan};

use hbt_protocol::action::{GroundAction, holds};
use hbt_protocol::atom::{Atom, Literal};
use hbt_protocol::domain::Domain;
use hbt_protocol::state::AtomSet;
use hbt_protocol::symbols::{ObjId, RobotIdx};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// "Unreachable" cost.
pub const INF: u32 = u32::MAX / 4;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanningError {
    #[error(
        "grounding the team's actions gives more than {limit} operators (at {schema}); use fewer objects or narrower parameter types"
    )]
    TooLarge { limit: usize, schema: String },
}

/// The relaxed plan of one literal (see `Planner::walk_relaxed_plan`), as
/// the conflict rule reads it.
struct RelaxedPlan {
    /// Its actions, each once, in the walk's order.
    actions: Vec<GroundAction>,
    /// Its steps: (a precondition of the step's action, the literal the
    /// step achieves).
    steps: Vec<(Literal, Literal)>,
    /// The literal itself and each literal a step achieves on the way.
    achieved: Vec<Literal>,
}

/// Who will achieve the conditions being ordered (see
/// [`Planner::order_by_conflicts`]): a robot, and literals its achievers may
/// not need (those it is achieving them for).
pub type By<'a> = Option<(RobotIdx, &'a [Literal])>;

/// How [`Planner::best_achiever_by`] ranks the operators that make a
/// literal true.
#[derive(Clone, Copy)]
pub struct Rank<'a> {
    /// Added to an operator's value (say, for undoing what another robot
    /// relies on).
    pub penalty: &'a dyn Fn(&Operator) -> u32,
    /// Among equal totals, the lower first (say, what the requester has left
    /// to do after it), before the team's order.
    pub tie: &'a dyn Fn(&Operator) -> u32,
    /// Only totals below this count: a search for something at least as
    /// cheap as a known operator stops as soon as nothing can be.
    pub below: u32,
}

impl Default for Rank<'_> {
    fn default() -> Self {
        Rank {
            penalty: &|_| 0,
            tie: &|_| 0,
            below: INF,
        }
    }
}

/// One relaxed operator: a ground action, or one of its conditional effects.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Operator {
    pub action: GroundAction,
    /// Non-static preconditions (with the effect's condition for a conditional
    /// effect), in the schema's order.
    pub pre: Vec<Literal>,
    /// Literals made true: added atoms positive, deleted atoms negative.
    pub effects: Vec<Literal>,
    pub duration: u32,
    /// For a conditional effect: its index in the schema and the binding of
    /// its `forall` variables.
    pub cond: Option<(u16, Vec<ObjId>)>,
}

/// See [`Operator::order_key`].
pub type OrderKey<'a> = (RobotIdx, u16, &'a [ObjId], Option<&'a (u16, Vec<ObjId>)>);

impl Operator {
    /// The team's order of operators: robot, schema, arguments, an action's
    /// own effects before its conditional ones. Ties between equally cheap
    /// operators go to the earlier one.
    pub fn order_key(&self) -> OrderKey<'_> {
        (
            self.action.robot,
            self.action.schema,
            &self.action.args,
            self.cond.as_ref(),
        )
    }
}

/// The team's actions and their relaxed estimates.
#[derive(Debug)]
pub struct Planner {
    domain: Arc<Domain>,
    statics: AtomSet,
    /// Where each literal asked about can come from (`achievers.rs`).
    sources: Mutex<HashMap<Literal, Arc<achievers::SourceSet>>>,
    /// Whether each literal asked about can be made true by anyone.
    achievable: Mutex<HashMap<Literal, bool>>,
    /// The whole grounding, for worlds small enough (see `grounding.rs`).
    grounding: Option<grounding::Grounding>,
    /// The forward passes of the last few states asked about (h_max or
    /// not), newest last: the robots and Alex ask in the same states.
    frontiers: Mutex<Vec<KeptFrontier>>,
    /// The backward estimates' memos of the last few states, shared like
    /// the forward passes (see [`Planner::memo`]).
    memos: Mutex<Vec<KeptMemo>>,
    /// Operators one backward estimate may value (see [`DEFAULT_BUDGET`]).
    budget: AtomicU64,
    /// Estimates that reached the budget.
    budget_hits: AtomicU64,
    /// Each robot's ground actions, for [`Planner::search_plan`] (see
    /// [`Planner::own_actions`]).
    own_actions: Mutex<HashMap<RobotIdx, Option<Arc<Vec<GroundAction>>>>>,
    /// Each robot's fixed facts, for telling interchangeable robots apart
    /// (see [`symmetry`]).
    static_signatures: symmetry::StaticSignatures,
    /// The interchangeable robots of the last state asked about (every
    /// robot counted): the questions of one tick share a state.
    last_twins: Mutex<Option<(AtomSet, Arc<symmetry::Twins>)>>,
}

/// How many operators one backward estimate values at most by default.
/// Every estimate on the shipped, paper, COHERENT and BEHAVIOR worlds and
/// the generated warehouses and depots stays far below it (the most seen
/// is a few tens of thousands); one that reaches it ends with the best
/// value found and a `decision_budget` event, instead of running on.
pub const DEFAULT_BUDGET: u64 = 1_000_000;

/// The budget of planners made from now on in this process (`hbt
/// --decision-budget`; the launcher hands it to every role it starts).
static PROCESS_BUDGET: AtomicU64 = AtomicU64::new(DEFAULT_BUDGET);

thread_local! {
    /// Estimates made on this thread that reached their budget.
    static THREAD_BUDGET_HITS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// How many estimates made on this thread (by any planner) have reached
/// their budget: an in-process run's roles all plan on the thread that runs
/// it, so a benchmark that runs missions side by side counts each its own.
pub fn budget_hits_on_this_thread() -> u64 {
    THREAD_BUDGET_HITS.with(|c| c.get())
}

/// Sets the budget of the planners this process makes from now on.
pub fn set_default_budget(operators: u64) {
    PROCESS_BUDGET.store(operators.max(1), Ordering::Relaxed);
}

/// The budget new planners of this process get.
pub fn default_budget() -> u64 {
    PROCESS_BUDGET.load(Ordering::Relaxed)
}

/// A state, whether the pass is h_max, and the pass.
type KeptFrontier = (AtomSet, bool, Arc<Mutex<grounding::Frontier>>);

/// How many states' forward passes the planner keeps.
const FRONTIERS_KEPT: usize = 8;

/// A state, whether the costs are h_max, and what the backward estimates
/// have learnt of the literals' costs there.
type KeptMemo = (AtomSet, bool, Arc<Mutex<HashMap<Literal, relaxed::Memo>>>);

/// What `kept` holds for `state` and `max` (moved to the newest end), or
/// `make`'s, kept in place of the oldest past [`FRONTIERS_KEPT`].
fn recent<T: Clone>(
    kept: &mut Vec<(AtomSet, bool, T)>,
    state: &AtomSet,
    max: bool,
    make: impl FnOnce() -> T,
) -> T {
    if let Some(i) = kept.iter().position(|(s, m, _)| *m == max && s == state) {
        let hit = kept.remove(i);
        let t = hit.2.clone();
        kept.push(hit);
        return t;
    }
    let t = make();
    if kept.len() >= FRONTIERS_KEPT {
        kept.remove(0);
    }
    kept.push((state.clone(), max, t.clone()));
    t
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

    /// The planner; `statics` holds the static facts. A world of at most
    /// [`GROUND_LIMIT`] operators is grounded up front (the estimates then
    /// come from one fixpoint per state); a larger one never is. Cannot fail
    /// today; the `Result` is kept for planners that might.
    pub fn new(domain: Arc<Domain>, statics: AtomSet) -> Result<Planner, PlanningError> {
        let mut p = Planner::lazy(domain, statics);
        p.grounding = grounding::Grounding::new(&p, GROUND_LIMIT);
        Ok(p)
    }

    /// A planner that never grounds up front, whatever the world's size
    /// (the estimates are the same; tests and benchmarks compare the two).
    pub fn lazy(domain: Arc<Domain>, statics: AtomSet) -> Planner {
        Planner {
            static_signatures: symmetry::StaticSignatures::new(&domain, &statics),
            last_twins: Mutex::new(None),
            domain,
            statics,
            sources: Mutex::new(HashMap::new()),
            achievable: Mutex::new(HashMap::new()),
            grounding: None,
            frontiers: Mutex::new(Vec::new()),
            memos: Mutex::new(Vec::new()),
            budget: AtomicU64::new(default_budget()),
            budget_hits: AtomicU64::new(0),
            own_actions: Mutex::new(HashMap::new()),
        }
    }

    /// Sets how many operators one backward estimate may value (at least 1).
    pub fn set_budget(&self, operators: u64) {
        self.budget.store(operators.max(1), Ordering::Relaxed);
    }

    pub fn budget(&self) -> u64 {
        self.budget.load(Ordering::Relaxed)
    }

    /// How many estimates have reached the budget so far.
    pub fn budget_hits(&self) -> u64 {
        self.budget_hits.load(Ordering::Relaxed)
    }

    /// An estimate reached the budget: counted, and told as a structured
    /// event (`kind = "decision_budget"`).
    fn note_budget_hit(&self, work: u64) {
        let hits = self.budget_hits.fetch_add(1, Ordering::Relaxed) + 1;
        THREAD_BUDGET_HITS.with(|c| c.set(c.get() + 1));
        tracing::warn!(
            kind = "decision_budget",
            operators = work,
            budget = self.budget(),
            hits,
            "an estimate reached its budget of {} operators; the best value found so far stands",
            self.budget()
        );
    }

    /// The forward pass from `state` over `g`, shared with every earlier
    /// question in the same state while it is among the last few.
    fn frontier(
        &self,
        g: &grounding::Grounding,
        state: &AtomSet,
        max: bool,
    ) -> Arc<Mutex<grounding::Frontier>> {
        let mut kept = self.frontiers.lock().expect("frontier cache");
        recent(&mut kept, state, max, || {
            Arc::new(Mutex::new(g.frontier(state, max)))
        })
    }

    /// The memo of the backward estimates from `state` (see `relaxed.rs`),
    /// shared by every [`Costs`] of that state and kind made while it is
    /// among the last [`FRONTIERS_KEPT`] asked about: one estimate per
    /// literal and state, whoever asks (the values do not depend on who
    /// asks; a value a budget or a cut on the path made is not kept).
    fn memo(&self, state: &AtomSet, max: bool) -> Arc<Mutex<HashMap<Literal, relaxed::Memo>>> {
        let mut kept = self.memos.lock().expect("memo cache");
        recent(&mut kept, state, max, Arc::default)
    }

    /// How many operators are grounded up front (0 for a world too large).
    pub fn grounded_operators(&self) -> usize {
        self.grounding.as_ref().map_or(0, |g| g.len())
    }

    /// Whether the whole grounding is kept (a small world).
    pub fn is_grounded(&self) -> bool {
        self.grounding.is_some()
    }

    pub fn domain(&self) -> &Arc<Domain> {
        &self.domain
    }

    pub fn statics(&self) -> &AtomSet {
        &self.statics
    }

    /// Per robot, the first robot interchangeable with it in `state` (see
    /// [`symmetry`]); those in `without` are only themselves.
    fn twins_in(&self, state: &AtomSet, without: &[RobotIdx]) -> Arc<symmetry::Twins> {
        if without.is_empty()
            && let Some((s, t)) = &*self.last_twins.lock().expect("twins cache")
            && s == state
        {
            return t.clone();
        }
        let mut named = vec![false; self.domain.robots.len()];
        for r in without {
            named[r.index()] = true;
        }
        let t = Arc::new(symmetry::representatives(
            &self.domain,
            &self.static_signatures,
            state,
            &[],
            &[],
            &[],
            &named,
            &[],
        ));
        if without.is_empty() {
            *self.last_twins.lock().expect("twins cache") = Some((state.clone(), t.clone()));
        }
        t
    }

    /// Each robot's fixed facts with its name taken out (see [`symmetry`]).
    pub fn static_signatures(&self) -> &symmetry::StaticSignatures {
        &self.static_signatures
    }

    fn sources(&self, lit: &Literal) -> Arc<achievers::SourceSet> {
        if let Some(s) = self.sources.lock().expect("sources cache").get(lit) {
            return s.clone();
        }
        let s = Arc::new(self.make_source_set(lit));
        self.sources
            .lock()
            .expect("sources cache")
            .insert(*lit, s.clone());
        s
    }

    /// h_add from `state`, computed literal by literal as it is asked for.
    pub fn h_add(&self, state: &AtomSet) -> Costs {
        Costs::new(self, state, false, &[])
    }

    /// h_max from `state`: like h_add, but an operator costs its costliest
    /// precondition, not their sum. Admissible.
    pub fn h_max(&self, state: &AtomSet) -> Costs {
        Costs::new(self, state, true, &[])
    }

    /// Whether `goal` is reachable from `state` in the relaxed sense (delete
    /// effects ignored) using only the actions of robots not in `without`.
    /// "No" is exact: then no plan without those robots exists.
    pub fn relaxed_reachable_without(&self, state: &AtomSet, goal: &[Literal], without: &[RobotIdx]) -> bool {
        let costs = Costs::new(self, state, true, without);
        goal.iter().all(|g| self.estimate(&costs, g) < INF)
    }

    /// The estimated cost of making `lit` true, from the state `costs` was
    /// made for (`state` must be that state).
    pub fn cost(&self, costs: &Costs, state: &AtomSet, lit: &Literal) -> u32 {
        debug_assert!(costs.state() == state, "costs of another state");
        self.estimate(costs, lit)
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
        if !self.domain().action_may_ever_undo(action, lit) {
            return false;
        }
        self.operators_of(action, &lit.negated())
            .iter()
            .any(|op| !op.pre.iter().any(|p| !holds(state, p) && !self.can_achieve(p)))
    }

    /// Every operator of the team (any robot, any grounding whose static
    /// preconditions hold) that makes `lit` true.
    pub fn all_operators_making(&self, lit: &Literal) -> Vec<Operator> {
        let mut out = Vec::new();
        self.for_each_operator_making(lit, &mut |op| {
            out.push(op);
            true
        });
        out
    }

    /// [`Planner::all_operators_making`] one at a time, in the same order,
    /// until `f` returns false (a thousand robots' `PutOn` need not all be
    /// made to find that there are more than a few).
    pub fn for_each_operator_making(&self, lit: &Literal, f: &mut dyn FnMut(Operator) -> bool) {
        self.for_each_making(None, lit, f)
    }

    /// [`Planner::for_each_operator_making`] for `robot`'s operators only.
    pub fn for_each_own_operator_making(
        &self,
        robot: RobotIdx,
        lit: &Literal,
        f: &mut dyn FnMut(Operator) -> bool,
    ) {
        self.for_each_making(Some(robot), lit, f)
    }

    fn for_each_making(&self, robot: Option<RobotIdx>, lit: &Literal, f: &mut dyn FnMut(Operator) -> bool) {
        let sources = self.sources(lit);
        let mut go_on = true;
        for (r, k) in sources.entries(&self.domain, robot) {
            let src = k.of(r, self.domain.robots[r.index()].object);
            self.for_each_binding(&src, None, &mut |b| {
                go_on = f(self.operator(&src, b));
                go_on
            });
            if !go_on {
                return;
            }
        }
    }

    /// The operators of `action` (its own effects, its conditional effects'
    /// groundings) that make `lit` true; none when its static preconditions
    /// fail.
    pub fn operators_of(&self, action: &GroundAction, lit: &Literal) -> Vec<Operator> {
        let n = action.args.len();
        let mut out = Vec::new();
        let sources = self.sources(lit);
        for (r, src) in sources.entries(&self.domain, Some(action.robot)) {
            let me = self.domain.robots[r.index()].object;
            if src.schema != action.schema
                || src.binding.len() < n
                || src.binding[1..n]
                    .iter()
                    .zip(&action.args[1..])
                    .any(|(b, a)| *b != ObjId::NONE && b != a)
                || action.args[0] != me
            {
                continue;
            }
            let mut fixed = src.of(r, me);
            fixed.binding[..n].copy_from_slice(&action.args);
            self.for_each_binding(&fixed, None, &mut |b| {
                out.push(self.operator(&fixed, b));
                true
            });
        }
        out.sort_by(|a, b| a.order_key().cmp(&b.order_key()));
        out.dedup_by(|a, b| a.order_key() == b.order_key());
        out
    }

    /// The cheapest operator making `lit` true among `robot`'s (or anyone's
    /// with `None`), with its value plus `rank.penalty(op)` below
    /// `rank.below`, skipping operators with an unmet precondition among
    /// `exclude`. Ties go to the lower `rank.tie(op)`, then the earlier
    /// operator (see [`Operator::order_key`]).
    fn cheapest(
        &self,
        robot: Option<RobotIdx>,
        lit: &Literal,
        costs: &Costs,
        exclude: &[Literal],
        rank: &Rank<'_>,
    ) -> Option<(Operator, u32)> {
        let Rank { penalty, tie, below } = *rank;
        let state = costs.state();
        let sources = self.sources(lit);
        // Anyone's cheapest (the default rank: no penalty, no tie-break
        // but the team's order): a robot interchangeable with an earlier
        // one (see [`symmetry`]) has that one's operators, names swapped,
        // at the same values, and loses the tie, where neither `lit` nor
        // `exclude` names what the renaming moves.
        let twins = robot.is_none().then(|| costs.twins(self));
        let kept_apart = |o: &ObjId| {
            let names = |l: &Literal| l.atom.args.contains(o);
            names(lit) || exclude.iter().any(names)
        };
        let twin_of_earlier = |robot: RobotIdx| {
            let r = robot.index();
            twins.is_some_and(|t| t.is_twin(r) && !t.moved(r).iter().any(kept_apart))
        };
        let mut best: Option<(Operator, u32)> = None;
        let consider = |op: Operator, best: &mut Option<(Operator, u32)>| {
            if op.pre.iter().any(|p| exclude.contains(p) && !holds(state, p)) {
                return;
            }
            let cap = best.as_ref().map(|(_, c)| c.saturating_add(1)).unwrap_or(below);
            if self.op_lower_bound(costs, &op) >= cap {
                return;
            }
            let v = self.op_value_below(costs, &op, cap);
            if v >= cap || v >= INF {
                return;
            }
            let total = v.saturating_add(penalty(&op));
            if total >= INF || total >= below {
                return;
            }
            let better = match best {
                None => true,
                Some((b, c)) => {
                    total < *c || (total == *c && (tie(&op), op.order_key()) < (tie(b), b.order_key()))
                }
            };
            if better {
                *best = Some((op, total));
            }
        };
        let mine: Vec<achievers::Source> = sources
            .entries(&self.domain, robot)
            .into_iter()
            .filter(|(r, _)| !twin_of_earlier(*r))
            .map(|(r, k)| k.of(r, self.domain.robots[r.index()].object))
            .collect();
        // The supported bindings first (they set a bound cheaply), then the
        // others, where they could still be as cheap (ties count: the
        // earlier operator wins).
        let mut coverage = Vec::new();
        for src in &mine {
            let mut ops = Vec::new();
            coverage.push(self.for_each_binding(src, Some(state), &mut |b| {
                ops.push(self.operator(src, b));
                true
            }));
            for op in ops {
                consider(op, &mut best);
            }
        }
        for (src, coverage) in mine.iter().zip(coverage) {
            let bound = self.unsupported_bound_now(costs, src, coverage);
            if bound >= INF || bound >= below || best.as_ref().is_some_and(|(_, c)| bound > *c) {
                continue;
            }
            let mut ops = Vec::new();
            self.for_each_binding(src, None, &mut |b| {
                ops.push(self.operator(src, b));
                true
            });
            for op in ops {
                consider(op, &mut best);
            }
        }
        best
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
    ) -> Option<(Operator, u32)> {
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
    ) -> Option<(Operator, u32)> {
        let rank = Rank {
            penalty,
            ..Rank::default()
        };
        self.best_achiever_by(robot, lit, state, costs, exclude, &rank)
    }

    /// [`Planner::best_achiever`] ranked by `rank`: a penalty, a tie-break
    /// and a bound.
    pub fn best_achiever_by(
        &self,
        robot: RobotIdx,
        lit: &Literal,
        state: &AtomSet,
        costs: &Costs,
        exclude: &[Literal],
        rank: &Rank<'_>,
    ) -> Option<(Operator, u32)> {
        debug_assert!(costs.state() == state, "costs of another state");
        self.cheapest(Some(robot), lit, costs, exclude, rank)
    }

    /// The cheapest operator of `by`'s robot that makes `lit` true with no
    /// unmet precondition among `by`'s literals or `also` (the literals a
    /// relaxed plan is already achieving: the arm's own way to put the tray
    /// in the basket is to grab it out of the basket, a cycle; the dog's is
    /// the plan), or of anyone's where it has none (or `by` is `None`).
    fn best_preferring(
        &self,
        by: By<'_>,
        lit: &Literal,
        costs: &Costs,
        also: &[Literal],
    ) -> Option<(Operator, u32)> {
        by.and_then(|(r, exclude)| {
            let all: Vec<Literal> = exclude.iter().chain(also).copied().collect();
            self.cheapest(Some(r), lit, costs, &all, &Rank::default())
        })
        .or_else(|| self.best_any(lit, costs))
    }

    /// Whether some robot's operator makes `lit` true with no unmet
    /// precondition among `exclude`: false where every achiever needs one of
    /// the conditions being achieved above (a cycle).
    pub fn achievable_without(&self, lit: &Literal, costs: &Costs, exclude: &[Literal]) -> bool {
        self.cheapest(None, lit, costs, exclude, &Rank::default())
            .is_some()
    }

    /// The cheapest operator of anyone that makes `lit` true.
    pub fn best_any(&self, lit: &Literal, costs: &Costs) -> Option<(Operator, u32)> {
        costs.anyone(lit, || self.cheapest(None, lit, costs, &[], &Rank::default()))
    }

    /// The preconditions that hold in `state` along the relaxed plan for
    /// `lit` (its cheapest achiever, any robot, and recursively those of the
    /// unmet preconditions, a few levels deep): what achieving `lit` will
    /// rely on, before anyone has extended it.
    pub fn relaxed_needs(&self, lit: &Literal, state: &AtomSet, costs: &Costs) -> Vec<Literal> {
        let mut out: Vec<Literal> = Vec::new();
        for (p, _) in self.relaxed_needs_by(lit, state, costs) {
            if !out.contains(&p) {
                out.push(p);
            }
        }
        out
    }

    /// [`Planner::relaxed_needs`], each with the robot whose action of the
    /// relaxed plan needs it (a literal two robots' actions need comes twice).
    pub fn relaxed_needs_by(
        &self,
        lit: &Literal,
        state: &AtomSet,
        costs: &Costs,
    ) -> Vec<(Literal, RobotIdx)> {
        let mut out: Vec<(Literal, RobotIdx)> = Vec::new();
        self.walk_relaxed_plan(lit, state, costs, &mut |_, op| {
            for p in &op.pre {
                let need = (*p, op.action.robot);
                if holds(state, p)
                    && *p != *lit
                    && !self.domain.is_static(p.atom.pred)
                    && !out.contains(&need)
                {
                    out.push(need);
                }
            }
        });
        out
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
        self.ordered_pre_within(op, state, costs, &[])
    }

    /// [`Planner::ordered_pre`] for an extension under the conditions
    /// `above` (being achieved by the branches around it): the robot's own
    /// achievers that the order weighs need none of them, as its own
    /// extension's would not (the dog does not put the book into the basket
    /// in order to reach it).
    pub fn ordered_pre_within(
        &self,
        op: &Operator,
        state: &AtomSet,
        costs: &Costs,
        above: &[Literal],
    ) -> Vec<Literal> {
        let mut pre: Vec<(u32, usize, Literal)> = op
            .pre
            .iter()
            .filter(|l| !holds(state, l) || self.can_achieve(&l.negated()))
            .enumerate()
            .map(|(i, l)| (self.cost(costs, state, l), i, *l))
            .collect();
        pre.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let order: Vec<Literal> = pre.into_iter().map(|(_, _, l)| l).collect();
        // The robot's own achievers, but none that needs what `op` is to
        // make (the arm does not put the apple into the basket to grab it)
        // or what is being achieved above.
        let mut not_needing: Vec<Literal> = op.effects.clone();
        for l in above {
            if !not_needing.contains(l) {
                not_needing.push(*l);
            }
        }
        self.order_by_conflicts(order, state, costs, Some((op.action.robot, &not_needing)), true)
    }

    /// Orders conditions to be achieved one after the other (an extension's
    /// preconditions, a robot's goals) so that achieving one does not spoil
    /// another (see the rules below); with `hoist`, obstacles that a later
    /// one must remove first come in front.
    ///
    /// `by`: the robot that will achieve them (see [`By`]). Its own achievers are the
    /// ones its extensions will use, so each condition's relaxed plan takes
    /// them where it has one (the dog that must open the cabinet and carry
    /// the cup into it opens it itself, with its own empty hand, not with
    /// the idle dog's); anyone's cheapest elsewhere.
    pub fn order_by_conflicts(
        &self,
        mut order: Vec<Literal>,
        state: &AtomSet,
        costs: &Costs,
        by: By<'_>,
        hoist: bool,
    ) -> Vec<Literal> {
        // PA-BT's conflict rule, applied when the extension is built: a
        // precondition that the relaxed plan of a later one may undo moves
        // after it (the arm needs the drone on its table *and* the knife in
        // the basket: the basket is filled first, since the drone must fly
        // off for that). Mutual conflicts stay as they are; bounded.
        // Each condition's relaxed plan, walked once.
        let plans: Vec<(Literal, RelaxedPlan)> = order
            .iter()
            .map(|l| (*l, self.relaxed_plan(l, state, costs, by)))
            .collect();
        let plan_of = |l: &Literal| &plans.iter().find(|(x, _)| x == l).expect("planned").1;
        let acts_of = |l: &Literal| &plan_of(l).actions;
        let steps_of = |l: &Literal| &plan_of(l).steps;
        // Lost for good: some action of the plan may undo it and none puts it
        // back (a grab empties the hand, the put that follows fills it). A
        // conditional effect puts it back only where its condition holds
        // now or the plan makes it hold: walking to the counter reaches what
        // stands on it, not the tray the dog has left elsewhere.
        let lost = |l: &Literal, x: &Literal| {
            let acts = acts_of(l);
            let got = &plan_of(l).achieved;
            acts.iter().any(|a| self.may_undo(a, x, state))
                && !acts.iter().any(|a| {
                    self.operators_of(a, x)
                        .iter()
                        .any(|op| op.pre.iter().all(|p| holds(state, p) || got.contains(p)))
                })
        };
        let undone_by = |p: &Literal, q: &Literal| acts_of(q).iter().any(|a| self.may_undo(a, p, state));
        // And a later precondition whose plan needs a fact that holds now and
        // that an earlier one's plan destroys goes first, when the earlier
        // one's plan does not undo it in turn (the dog fills the basket
        // while it is low, before the drone takes it up to the arm).
        // (A fact that both plans need and use up is no conflict between
        // them, nor is one needed for a step both plans share: the door both
        // must open. One that only the later plan uses up still is: the dog
        // near the tray must grab it before it walks to the counter.)
        let spoils = |p: &Literal, q: &Literal| {
            let p_steps = steps_of(p);
            steps_of(q).iter().any(|(x, y)| {
                holds(state, x)
                    && lost(p, x)
                    && !(lost(q, x) && p_steps.iter().any(|(px, _)| px == x))
                    && !p_steps.iter().any(|(_, py)| py == y)
            })
        };
        // Where each spoils the other, the one whose loss can only be made
        // good by undoing it goes second: with the battery in its gripper,
        // the dog gets its hand free for the cabinet door only by putting the
        // battery down; with the door open first, it only walks back to the
        // battery. `must_undo(p, q)`: some fact `q`'s plan needs and `p`'s
        // plan destroys is achieved most cheaply, once `p`'s achiever has
        // run, by an action that undoes `p`.
        let must_undo = |p: &Literal, q: &Literal| {
            let Some((op, _)) = self.best_preferring(by, p, costs, &[]) else {
                return false;
            };
            let mut after = state.clone();
            op.action.apply(&self.domain, &mut after);
            if p.positive {
                after.insert(&p.atom);
            } else {
                after.remove(&p.atom);
            }
            let after_costs = self.h_add(&after);
            steps_of(q).iter().any(|(x, _)| {
                holds(state, x)
                    && !holds(&after, x)
                    && lost(p, x)
                    && self
                        .best_preferring(by, x, &after_costs, &[])
                        .is_some_and(|(fix, _)| self.may_undo(&fix.action, p, &after))
            })
        };
        // Achieved first, `p` must be undone for `q`: from the state that
        // `p`'s relaxed plan leaves, `q`'s relaxed plan undoes `p` (the
        // basket must be on the arm's own table and hold the apple, which
        // only the other arm reaches: the drone landed at the first table has
        // to fly to the second, so the apple goes in first). This sees what
        // the plans from the state now hide: two plans that share their first
        // steps (the drone's take-off) and then need the same robot in two
        // places. The state after `p` is its plan's actions run from the
        // first step on (a robot's moves in turn), so that the robot that
        // achieved `p` is there and nowhere else: its achiever alone would
        // leave the drone landed on two tables at once. One estimate per
        // ordered pair, kept, and only for a few conditions.
        let undone_after_memo: std::cell::RefCell<Vec<((Literal, Literal), bool)>> = Default::default();
        let undone_after = |p: &Literal, q: &Literal| {
            if let Some((_, u)) = undone_after_memo.borrow().iter().find(|(k, _)| *k == (*p, *q)) {
                return *u;
            }
            let acts = acts_of(p);
            let u = !acts.is_empty() && {
                let mut after = state.clone();
                for a in acts.iter().rev() {
                    a.apply(&self.domain, &mut after);
                }
                if p.positive {
                    after.insert(&p.atom);
                } else {
                    after.remove(&p.atom);
                }
                !holds(&after, q) && {
                    let after_costs = self.h_add(&after);
                    self.relaxed_plan(q, &after, &after_costs, by)
                        .actions
                        .iter()
                        .any(|a| self.may_undo(a, p, &after))
                }
            };
            undone_after_memo.borrow_mut().push(((*p, *q), u));
            u
        };
        const FEW: usize = 4;
        let few = order.len() <= FEW;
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
                    let first = || {
                        if !spoils(&p, &q) || undone_by(&q, &p) {
                            return false;
                        }
                        !spoils(&q, &p) || (must_undo(&p, &q) && !must_undo(&q, &p))
                    };
                    if first() || (few && undone_after(&p, &q) && !undone_after(&q, &p)) {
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
        let all_actions: Vec<&GroundAction> = plans.iter().flat_map(|(_, p)| p.actions.iter()).collect();
        let mut hoisted: Vec<Literal> = Vec::new();
        for (i, p) in order.iter().enumerate() {
            for q in &order[i + 1..] {
                for &(x, y) in steps_of(q) {
                    if holds(state, &x)
                        && !y.positive
                        && !holds(state, &y)
                        && y != *q
                        && !order.contains(&y)
                        && !hoisted.contains(&y)
                        && lost(p, &x)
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

    /// The relaxed plan for `lit`, walked once (see [`RelaxedPlan`]), with
    /// `by`'s own achievers where it has one.
    fn relaxed_plan(&self, lit: &Literal, state: &AtomSet, costs: &Costs, by: By<'_>) -> RelaxedPlan {
        let mut plan = RelaxedPlan {
            actions: Vec::new(),
            steps: Vec::new(),
            achieved: vec![*lit],
        };
        self.walk_relaxed_plan_by(by, lit, state, costs, &mut |l, op| {
            plan.steps.extend(op.pre.iter().map(|p| (*p, l)));
            plan.achieved.push(l);
            if !plan.actions.contains(&op.action) {
                plan.actions.push(op.action.clone());
            }
        });
        plan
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
        self.walk_relaxed_plan_by(None, lit, state, costs, f)
    }

    /// [`Planner::walk_relaxed_plan`] with `by`'s own achievers where it
    /// has one.
    fn walk_relaxed_plan_by(
        &self,
        by: By<'_>,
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
            if let Some((op, _)) = self.best_preferring(by, &l, costs, &seen) {
                f(l, &op);
                stack.extend(op.pre.iter().map(|p| (*p, depth + 1)));
            }
        }
    }

    /// The actions of the relaxed plan for `lit` from `state` (see
    /// `walk_relaxed_plan`).
    pub fn relaxed_plan_actions(&self, lit: &Literal, state: &AtomSet, costs: &Costs) -> Vec<GroundAction> {
        self.relaxed_plan(lit, state, costs, None).actions
    }

    /// How many actions the relaxed plans of `lits` from `state` take
    /// together, each action once (FF's count): unlike h_add's sum, it does
    /// not count twice the grasp two literals both need.
    pub fn relaxed_plan_length(&self, lits: &[Literal], state: &AtomSet, costs: &Costs) -> u32 {
        let mut actions: Vec<GroundAction> = Vec::new();
        for l in lits.iter().filter(|l| !holds(state, l)) {
            for a in self.relaxed_plan_actions(l, state, costs) {
                if !actions.contains(&a) {
                    actions.push(a);
                }
            }
        }
        actions.len() as u32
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
