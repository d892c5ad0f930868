//! Exhaustive optimal search: A* on the same symbolic world, for the fewest
//! actions (one action a step, any robot) and for the fewest ticks (every
//! robot may act in the same tick). The lower bound every method is
//! measured against.
//!
//! The tick search estimates with LM-cut (`lmcut.rs`): the landmarks per
//! robot, the whole divided among the robots, each from its release time,
//! and h_max. The action search with h_max, and with LM-cut's landmark cost
//! where that runs out of budget (see [`optimum`]). Both are admissible, so
//! the optimum found is exact, and where the budget runs out the least f
//! still open is a proven lower bound. Both leave out the actions that
//! cannot matter to the goal.

use crate::lmcut::{Bound, Measure, RelaxedTask, Reuse};
use crate::model::Model;
use hbt_protocol::AtomSet;
use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, HashSet};

/// States A* may expand (per search: the weighted one that finds a plan,
/// the exact one that proves it) before it gives up and says so.
pub const MAX_EXPANSIONS: usize = 250_000;

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Optimum {
    /// The optimal cost, and the states expanded to prove it.
    Found { cost: u32, expanded: usize },
    /// The goal cannot be reached from here.
    Unreachable { expanded: usize },
    /// The search stopped at its budget; `bound` is the best lower bound it
    /// proved (the least f of the open states).
    Budget { bound: u32 },
}

impl Optimum {
    pub fn cost(&self) -> Option<u32> {
        match self {
            Optimum::Found { cost, .. } => Some(*cost),
            _ => None,
        }
    }

    /// The optimum, or the lower bound proved when the budget ran out.
    pub fn lower_bound(&self) -> Option<u32> {
        match self {
            Optimum::Found { cost, .. } => Some(*cost),
            Optimum::Budget { bound } => Some(*bound),
            Optimum::Unreachable { .. } => None,
        }
    }
}

/// The fewest actions that reach the goal (one action a step).
pub fn optimal_actions(model: &Model, init: &AtomSet) -> Optimum {
    optimal_actions_within(model, init, MAX_EXPANSIONS)
}

/// [`optimal_actions`] with a budget of `budget` expanded states.
pub fn optimal_actions_within(model: &Model, init: &AtomSet, budget: usize) -> Optimum {
    optimal_action_plan(model, init, budget).0
}

/// The fewest actions and one plan that achieves them (empty unless found).
pub fn optimal_action_plan(
    model: &Model,
    init: &AtomSet,
    budget: usize,
) -> (Optimum, Vec<hbt_protocol::GroundAction>) {
    optimum(
        model,
        init,
        Measure::Actions,
        Limits::expanded(budget),
        |model, s| {
            let mut out = Vec::new();
            for r in 0..model.per_robot.len() {
                for (k, a) in model.applicable_indexed(s, r) {
                    out.push((model.step(s, &[Some(a)]).0, a.clone(), vec![(r as u16, k)]));
                }
            }
            out
        },
    )
}

/// The fewest ticks that reach the goal, every robot starting at most one
/// (one-tick) action per tick (see [`tick_successors`] for what a tick may
/// hold).
pub fn optimal_ticks(model: &Model, init: &AtomSet) -> Optimum {
    optimal_ticks_within(model, init, MAX_EXPANSIONS)
}

/// [`optimal_ticks`] with a budget of `budget` expanded states.
pub fn optimal_ticks_within(model: &Model, init: &AtomSet, budget: usize) -> Optimum {
    optimal_ticks_limited(model, init, Limits::expanded(budget))
}

/// [`optimal_ticks`] within `limits`: with many robots a state has
/// thousands of joint successors, so a bound on expansions alone does not
/// bound the time (three drones in three rooms: 20 000 expansions took
/// four minutes); one on the states generated does.
pub fn optimal_ticks_limited(model: &Model, init: &AtomSet, limits: Limits) -> Optimum {
    let succ = |model: &Model, s: &AtomSet| {
        tick_successors(model, s, limits.generated)
            .into_iter()
            .map(|(n, applied)| (n, (), applied))
            .collect()
    };
    optimum(model, init, Measure::Ticks, limits, succ).0
}

/// [`optimal_ticks_limited`] and one plan that achieves it, tick by tick
/// (empty unless found): what the optimum does where hbt takes longer.
pub fn optimal_tick_plan(
    model: &Model,
    init: &AtomSet,
    limits: Limits,
) -> (Optimum, Vec<Vec<hbt_protocol::GroundAction>>) {
    let succ = |model: &Model, s: &AtomSet| {
        tick_successors(model, s, limits.generated)
            .into_iter()
            .map(|(n, applied)| {
                let tick = applied
                    .iter()
                    .map(|&(r, k)| model.per_robot[r as usize][k as usize].clone())
                    .collect();
                (n, tick, applied)
            })
            .collect()
    };
    optimum(model, init, Measure::Ticks, limits, succ)
}

/// How far one search (each of [`optimum`]'s phases) may go before it
/// stops with the lower bound proved so far.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// States expanded.
    pub expanded: usize,
    /// Successor states generated (every joint step of every expansion).
    pub generated: usize,
    /// States costed by the estimate (LM-cut: most of the search's time).
    pub estimated: usize,
}

impl Limits {
    /// A bound on expansions alone.
    pub fn expanded(expanded: usize) -> Limits {
        Limits {
            expanded,
            generated: usize::MAX,
            estimated: usize::MAX,
        }
    }
}

/// The actions a step took: (robot, index in `Model::per_robot`).
type Applied = Vec<(u16, u32)>;

/// One step of a search: the state it reaches, its label in the plan, and
/// the actions it took.
type Step<L> = (AtomSet, L, Applied);

/// The optimum of `measure` over the steps `successors` gives (each costs
/// one), and a plan that achieves it.
///
/// For ticks, and for actions where A* with h_max runs out of budget (S3's
/// two-item tasks; on COHERENT's scenes h_max is enough and LM-cut costs
/// three times as much per state): a weighted search (f = g + 3h) first
/// finds a plan; its cost is an upper bound. The exact search then only has
/// to show that no cheaper plan exists: it drops every state whose f
/// reaches the known cost (asking LM-cut no more than that), and when
/// nothing is left open the plan is proved optimal from both sides. Where
/// the budget runs out first, the least f open is the lower bound
/// reported. Expansions are counted over every search.
fn optimum<L: Clone>(
    model: &Model,
    init: &AtomSet,
    measure: Measure,
    limits: Limits,
    successors: impl Fn(&Model, &AtomSet) -> Vec<Step<L>>,
) -> (Optimum, Vec<L>) {
    let budget = limits.expanded;
    let model = &relevant_only(model);
    let step = |s: &AtomSet| successors(model, s);
    let mut spent = 0;
    if measure == Measure::Actions {
        match astar(model, init, &Estimate::h_max(model), 1, None, limits, &step) {
            (Optimum::Budget { .. }, _) => spent = budget,
            done => return done,
        }
    }
    let est = Estimate::lm_cut(model, measure);
    let (first, plan) = astar(model, init, &est, 3, None, limits, &step);
    let (found, plan) = match first {
        Optimum::Found { cost, expanded } => {
            spent += expanded;
            match astar(model, init, &est, 1, Some(cost), limits, &step) {
                // Nothing cheaper: the weighted search's plan is optimal.
                (Optimum::Found { cost: c, expanded }, cheaper) => (
                    Optimum::Found { cost: c, expanded },
                    if c == cost { plan } else { cheaper },
                ),
                other => other,
            }
        }
        Optimum::Unreachable { expanded } => (Optimum::Unreachable { expanded }, Vec::new()),
        // The weighted search's f proves nothing: search exactly.
        Optimum::Budget { .. } => {
            spent += budget;
            astar(model, init, &est, 1, None, limits, &step)
        }
    };
    let found = match found {
        Optimum::Found { cost, expanded } => Optimum::Found {
            cost,
            expanded: spent + expanded,
        },
        Optimum::Unreachable { expanded } => Optimum::Unreachable {
            expanded: spent + expanded,
        },
        bound => bound,
    };
    (found, plan)
}

/// A* with f = g + `weight` x h (1: exact; else the first plan found, and
/// no bound). With `upper` (the cost of a plan known) and `weight` 1, it
/// proves that cost optimal (found, at that cost, with no plan) or finds a
/// cheaper plan.
///
/// Estimates are deferred (lazy A*): a successor is queued with its
/// parent's estimate less one step, which is admissible wherever the
/// parent's is (one step lowers the true cost by one at most), or with
/// what the parent's landmarks that its step did not pay still prove
/// ([`Reuse`]), whichever is more, and costed only when it comes off the
/// queue; one whose estimate then raises its f goes back in. Without the
/// landmarks every successor of a four-robot state tied with its parent
/// and was costed before the search went on (B+S3's
/// `stash_snacks_in_your_room` at budget 1 000: 41 s, now 9 s). A state
/// of six robots has thousands of joint successors and LM-cut costs most
/// of the search's time: only the states that reach the front are costed,
/// and they are few. The least f open stays a lower
/// bound, so a budget's bound and the optimum are what they were.
fn astar<L: Clone>(
    model: &Model,
    init: &AtomSet,
    est: &Estimate<'_>,
    weight: u32,
    upper: Option<u32>,
    limits: Limits,
    successors: &dyn Fn(&AtomSet) -> Vec<Step<L>>,
) -> (Optimum, Vec<L>) {
    let mut generated = 0usize;
    let mut estimated = 0usize;
    let proving = upper.filter(|_| weight == 1);
    let mut best: HashMap<AtomSet, u32> = HashMap::new();
    // Every state pushed, with its parent and the step from there.
    let mut states: Vec<(AtomSet, Option<(usize, L)>)> = vec![(init.clone(), None)];
    best.insert(init.clone(), 0);
    let mut open = BinaryHeap::new();
    // Among equal f the deepest first, then the newest (toward the goal);
    // the last field is the state's estimate once it is costed.
    open.push((Reverse(0u32), 0u32, 0usize, None::<u32>));
    let mut expanded = 0;
    while let Some((Reverse(f), g, i, known)) = open.pop() {
        if best.get(&states[i].0).is_some_and(|b| *b < g) {
            continue; // A stale queue entry.
        }
        if model.goal_holds(&states[i].0) {
            let mut plan = Vec::new();
            let mut at = i;
            while let Some((p, l)) = &states[at].1 {
                plan.push(l.clone());
                at = *p;
            }
            plan.reverse();
            return (Optimum::Found { cost: g, expanded }, plan);
        }
        let h = match known {
            Some(h) => h,
            None => {
                estimated += 1;
                if estimated > limits.estimated {
                    return (Optimum::Budget { bound: f }, Vec::new());
                }
                let h = match proving {
                    Some(u) => est.at_least(&states[i].0, u.saturating_sub(g)),
                    None => est.of(&states[i].0),
                };
                if h >= hbt_planning::INF {
                    continue;
                }
                let f2 = g + weight * h;
                if f2 > f {
                    // Only a plan cheaper than the one known matters.
                    if proving.is_none_or(|u| g + h < u) {
                        open.push((Reverse(f2), g, i, Some(h)));
                    }
                    continue;
                }
                h
            }
        };
        if let Some(u) = proving
            && f >= u
        {
            return (Optimum::Found { cost: u, expanded }, Vec::new());
        }
        expanded += 1;
        if expanded > limits.expanded {
            // With an admissible estimate the least f open is a lower bound.
            return (Optimum::Budget { bound: f }, Vec::new());
        }
        let g2 = g + 1;
        // A successor's estimate until it is costed: one step less than
        // this state's, and a step at least unless it is the goal; or what
        // this state's landmarks that the step did not pay still prove.
        let deferred = h.saturating_sub(1).max(1);
        let reuse = est.reuse(&states[i].0, proving.map_or(u32::MAX, |u| u.saturating_sub(g)));
        for (next, label, applied) in successors(&states[i].0) {
            generated += 1;
            if generated > limits.generated {
                return (Optimum::Budget { bound: f }, Vec::new());
            }
            if best.get(&next).is_some_and(|b| *b <= g2) {
                continue;
            }
            let goal = model.goal_holds(&next);
            let deferred = match &reuse {
                Some(r) if !goal => deferred.max(r.after(&applied, est.measure())),
                _ => deferred,
            };
            // Only a plan cheaper than the one known matters.
            if let Some(u) = proving
                && g2 + deferred >= u
                && !goal
            {
                continue;
            }
            let (h, known) = if goal { (0, Some(0)) } else { (deferred, None) };
            best.insert(next.clone(), g2);
            states.push((next, Some((i, label))));
            open.push((Reverse(g2 + weight * h), g2, states.len() - 1, known));
        }
    }
    match proving {
        // Nothing cheaper is left: the known cost is optimal.
        Some(u) => (Optimum::Found { cost: u, expanded }, Vec::new()),
        None => (Optimum::Unreachable { expanded }, Vec::new()),
    }
}

/// `model` without the actions that cannot matter to its goal (see
/// [`RelaxedTask::relevant`]): the same optima, fewer branches (the drone
/// need not consider every room it could fly to).
fn relevant_only(model: &Model) -> Model {
    let keep = RelaxedTask::new(model).relevant(model);
    Model {
        planner: model.planner.clone(),
        per_robot: model
            .per_robot
            .iter()
            .zip(&keep)
            .map(|(acts, k)| {
                acts.iter()
                    .zip(k)
                    .filter(|(_, k)| **k)
                    .map(|(a, _)| a.clone())
                    .collect()
            })
            .collect(),
        goal: model.goal.clone(),
    }
}

/// The searches' estimate per state, remembered: both searches see the
/// same states.
struct Estimate<'a> {
    model: &'a Model,
    /// `None`: h_max alone. Else LM-cut's bound on this measure.
    lm: Option<(RelaxedTask, Measure)>,
    /// Per state, its estimate and whether it is the whole estimate
    /// (`false`: LM-cut stopped once it proved what was asked).
    cache: RefCell<HashMap<AtomSet, (u32, bool)>>,
    /// The last state LM-cut ran on and its landmarks (the search expands
    /// it next, most often: see [`Estimate::reuse`]).
    last: RefCell<Option<(AtomSet, Bound)>>,
}

impl<'a> Estimate<'a> {
    fn h_max(model: &'a Model) -> Estimate<'a> {
        Estimate {
            model,
            lm: None,
            cache: Default::default(),
            last: Default::default(),
        }
    }

    fn lm_cut(model: &'a Model, measure: Measure) -> Estimate<'a> {
        Estimate {
            model,
            lm: Some((RelaxedTask::new(model), measure)),
            cache: Default::default(),
            last: Default::default(),
        }
    }

    /// The measure LM-cut bounds (h_max bounds both).
    fn measure(&self) -> Measure {
        self.lm.as_ref().map_or(Measure::Actions, |(_, m)| *m)
    }

    /// `s`'s landmarks to estimate its successors with (LM-cut run again
    /// unless `s` was the last it ran on), asked up to `enough` as
    /// [`Estimate::at_least`]; `None` with h_max alone or where the goal
    /// is out of reach.
    fn reuse(&self, s: &AtomSet, enough: u32) -> Option<Reuse> {
        let (lm, measure) = self.lm.as_ref()?;
        let last = self.last.borrow_mut().take();
        let bound = match last {
            Some((at, b)) if at == *s => b,
            _ => lm.bound_until(s, *measure, enough)?,
        };
        Some(lm.reuse(bound))
    }

    fn of(&self, s: &AtomSet) -> u32 {
        self.at_least(s, u32::MAX)
    }

    /// The estimate of `s`, or any value of at least `enough` that it
    /// proves (LM-cut stops there: a state that cannot beat a known plan
    /// need not be estimated further).
    fn at_least(&self, s: &AtomSet, enough: u32) -> u32 {
        if let Some(&(h, complete)) = self.cache.borrow().get(s)
            && (complete || h >= enough)
        {
            return h;
        }
        let (h, complete) = match &self.lm {
            None => (self.model.h_max(s), true),
            Some((lm, measure)) => match lm.bound_until(s, *measure, enough) {
                Some(b) => {
                    let found = (b.of(*measure), b.complete);
                    *self.last.borrow_mut() = Some((s.clone(), b));
                    found
                }
                None => (hbt_planning::INF, true),
            },
        };
        self.cache.borrow_mut().insert(s.clone(), (h, complete));
        h
    }
}

/// Every distinct state one tick can lead to from `s`: each robot idles or
/// starts one action applicable in `s` (the sim checks starts against the
/// tick's first state) and still applicable when its turn comes (the sim
/// applies effects in robot order and checks each action again; one that
/// fails has no effect, which is the same as idling). Built robot by
/// robot, so each set of actions is tried once; `s` itself is left out
/// (a tick that changes nothing never shortens a plan). At most `max` of
/// them: the search stops at its budget of generated states anyway, and
/// the joint choices of six robots run to millions.
fn tick_successors(model: &Model, s: &AtomSet, max: usize) -> Vec<(AtomSet, Applied)> {
    let d = model.planner.domain();
    let options: Vec<_> = (0..model.per_robot.len())
        .map(|r| model.applicable_indexed(s, r))
        .collect();
    let mut seen: HashSet<AtomSet> = HashSet::new();
    let mut out = Vec::new();
    // Each partial tick with the actions it took (robot, index).
    let mut stack: Vec<(AtomSet, usize, Applied)> = vec![(s.clone(), 0, Vec::new())];
    while let Some((cur, r, applied)) = stack.pop() {
        if r == options.len() {
            if cur != *s && seen.insert(cur.clone()) {
                out.push((cur, applied));
                if out.len() > max {
                    break;
                }
            }
            continue;
        }
        for (k, a) in &options[r] {
            if a.unmet_pre(d, &cur).is_none() {
                let mut next = cur.clone();
                a.apply(d, &mut next);
                let mut took = applied.clone();
                took.push((r as u16, *k));
                stack.push((next, r + 1, took));
            }
        }
        stack.push((cur, r + 1, applied)); // Robot r idles.
    }
    out
}

/// Calls `f` with every joint choice (each robot: idle or one of its options).
pub fn product<'a>(
    options: &[Vec<&'a hbt_protocol::GroundAction>],
    i: usize,
    joint: &mut Vec<Option<&'a hbt_protocol::GroundAction>>,
    f: &mut dyn FnMut(&[Option<&'a hbt_protocol::GroundAction>]),
) {
    if i == options.len() {
        f(joint);
        return;
    }
    joint[i] = None;
    product(options, i + 1, joint, f);
    for a in &options[i] {
        joint[i] = Some(a);
        product(options, i + 1, joint, f);
    }
    joint[i] = None;
}
