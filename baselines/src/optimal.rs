//! Exhaustive optimal search: A* on the same symbolic world, for the fewest
//! actions (one action a step, any robot) and for the fewest ticks (every
//! robot may act in the same tick). The lower bound every method is
//! measured against.
//!
//! The tick search's estimate is the larger of h_max and LM-cut's bound
//! (`lmcut.rs`: the landmarks' actions per robot, and the whole divided
//! among the robots); the action search's is h_max. Both are admissible, so
//! the optimum found is exact, and where the budget runs out the least f
//! still open is a proven lower bound. Both leave out the actions that
//! cannot matter to the goal.

use crate::lmcut::RelaxedTask;
use crate::model::Model;
use hbt_protocol::AtomSet;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

/// States A* may expand before it gives up and says so (the joint search of
/// three robots branches by the product of their choices).
pub const MAX_EXPANSIONS: usize = 100_000;

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Optimum {
    /// The optimal cost, and the states expanded to prove it.
    Found { cost: u32, expanded: usize },
    /// The goal cannot be reached from here.
    Unreachable { expanded: usize },
    /// The search stopped at [`MAX_EXPANSIONS`]; `bound` is the best lower
    /// bound it proved (the least f of the open states).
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

/// A* over states; `successors` gives each next state with the action that
/// leads there. Returns the optimum and, when found, one optimal plan.
fn astar<L: Clone>(
    model: &Model,
    init: &AtomSet,
    budget: usize,
    successors: impl Fn(&Model, &AtomSet) -> Vec<(AtomSet, L)>,
) -> (Optimum, Vec<L>) {
    let model = &relevant_only(model);
    // h_max: LM-cut proves no more here (the action searches of the suites
    // and of COHERENT finish with h_max) and costs twice the time.
    let estimate = |s: &AtomSet| model.h_max(s);
    let mut best: HashMap<AtomSet, u32> = HashMap::new();
    let mut open = BinaryHeap::new();
    // Every state pushed, with its parent and the action from there.
    let mut states: Vec<(AtomSet, Option<(usize, L)>)> = vec![(init.clone(), None)];
    best.insert(init.clone(), 0);
    open.push((Reverse(estimate(init)), 0u32, 0usize));
    let mut expanded = 0;
    while let Some((Reverse(f), g, i)) = open.pop() {
        let s = states[i].0.clone();
        if best.get(&s).is_some_and(|b| *b < g) {
            continue; // A stale queue entry.
        }
        if model.goal_holds(&s) {
            let mut plan = Vec::new();
            let mut at = i;
            while let Some((p, l)) = &states[at].1 {
                plan.push(l.clone());
                at = *p;
            }
            plan.reverse();
            return (Optimum::Found { cost: g, expanded }, plan);
        }
        expanded += 1;
        if expanded > budget {
            // With a consistent heuristic the popped f is a lower bound.
            return (Optimum::Budget { bound: f }, Vec::new());
        }
        for (n, label) in successors(model, &s) {
            let g2 = g + 1;
            if best.get(&n).is_some_and(|b| *b <= g2) {
                continue;
            }
            let h = estimate(&n);
            if h >= hbt_protocol::planning::INF {
                continue;
            }
            best.insert(n.clone(), g2);
            states.push((n, Some((i, label))));
            open.push((Reverse(g2 + h), g2, states.len() - 1));
        }
    }
    (Optimum::Unreachable { expanded }, Vec::new())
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
    astar(model, init, budget, |model, s| {
        let mut out = Vec::new();
        for r in 0..model.per_robot.len() {
            for a in model.applicable(s, r) {
                out.push((model.step(s, &[Some(a)]).0, a.clone()));
            }
        }
        out
    })
}

/// The fewest ticks that reach the goal, every robot starting at most one
/// (one-tick) action per tick.
///
/// Searching joint actions directly branches by the product of the robots'
/// choices; instead a tick is built robot by robot, in robot order (so each
/// set of actions is built once): an action of robot `r` costs nothing within
/// the open tick, must be applicable in the state the tick started from (the
/// sim checks starts against it) and in the state so far (the sim checks
/// again at completion, in robot order). Opening a tick costs one.
///
/// A weighted search (f = g + 3h) first finds a plan; its ticks are an
/// upper bound, and the exact search stops as soon as the least f still
/// open reaches it (then that plan is optimal: the bound is proved from
/// both sides). Where the budget runs out first, the least f open is the
/// lower bound reported.
pub fn optimal_ticks(model: &Model, init: &AtomSet) -> Optimum {
    let model = &relevant_only(model);
    let est = TickEstimate::new(model);
    let upper = tick_search(model, init, &est, 3, None).cost();
    tick_search(model, init, &est, 1, upper)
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

/// The tick search's estimate per state (see the module doc), remembered:
/// many nodes share a state (at different points of a tick), and both
/// searches see the same states.
struct TickEstimate<'a> {
    model: &'a Model,
    lm: RelaxedTask,
    cache: std::cell::RefCell<HashMap<AtomSet, u32>>,
}

impl<'a> TickEstimate<'a> {
    fn new(model: &'a Model) -> TickEstimate<'a> {
        TickEstimate {
            model,
            lm: RelaxedTask::new(model),
            cache: Default::default(),
        }
    }

    fn of(&self, s: &AtomSet) -> u32 {
        *self
            .cache
            .borrow_mut()
            .entry(s.clone())
            .or_insert_with(|| match self.lm.bound(s) {
                Some(b) => self.model.h_max(s).max(b.ticks()),
                None => hbt_protocol::planning::INF,
            })
    }
}

/// A* over ticks with f = g + `weight` x h (1: exact; else the first plan
/// found, and no bound). With `upper` (the ticks of a plan known), a
/// popped f at `upper` proves that plan optimal: found, at that cost.
fn tick_search(
    model: &Model,
    init: &AtomSet,
    est: &TickEstimate<'_>,
    weight: u32,
    upper: Option<u32>,
) -> Optimum {
    #[derive(Clone, PartialEq, Eq, Hash)]
    struct Node {
        cur: AtomSet,
        /// The state the open tick started from; `None`: no tick is open.
        start: Option<AtomSet>,
        next_robot: usize,
    }
    let n_robots = model.per_robot.len();
    let d = model.planner.domain().clone();
    let h = |n: &Node| {
        let hm = est.of(&n.cur);
        if n.start.is_some() && n.next_robot < n_robots {
            hm.saturating_sub(1)
        } else {
            hm
        }
    };
    let root = Node {
        cur: init.clone(),
        start: None,
        next_robot: 0,
    };
    let mut best: HashMap<Node, u32> = HashMap::new();
    let mut nodes = vec![root.clone()];
    let mut open = BinaryHeap::new();
    best.insert(root.clone(), 0);
    open.push((Reverse(h(&root)), 0u32, 0usize));
    let mut expanded = 0;
    while let Some((Reverse(f), g, i)) = open.pop() {
        // Among equal f, the deepest node first (ties broken toward the goal).
        let node = nodes[i].clone();
        if best.get(&node).is_some_and(|b| *b < g) {
            continue;
        }
        if model.goal_holds(&node.cur) {
            return Optimum::Found { cost: g, expanded };
        }
        if weight == 1
            && let Some(u) = upper
            && f >= u
        {
            return Optimum::Found { cost: u, expanded };
        }
        expanded += 1;
        if expanded > MAX_EXPANSIONS {
            return Optimum::Budget { bound: f };
        }
        let mut succ: Vec<(Node, u32)> = Vec::new();
        let start = node.start.clone().unwrap_or_else(|| node.cur.clone());
        let open_cost = if node.start.is_some() { 0 } else { 1 };
        for r in node.next_robot..n_robots {
            for a in model.applicable(&start, r) {
                if a.unmet_pre(&d, &node.cur).is_none() {
                    let mut cur = node.cur.clone();
                    a.apply(&d, &mut cur);
                    let next = if r + 1 < n_robots {
                        Node {
                            cur,
                            start: Some(start.clone()),
                            next_robot: r + 1,
                        }
                    } else {
                        Node {
                            cur,
                            start: None,
                            next_robot: 0,
                        }
                    };
                    succ.push((next, open_cost));
                }
            }
        }
        if node.start.is_some() {
            // Close the tick: the rest of the robots idle.
            succ.push((
                Node {
                    cur: node.cur.clone(),
                    start: None,
                    next_robot: 0,
                },
                0,
            ));
        }
        for (nx, c) in succ {
            let g2 = g + c;
            if best.get(&nx).is_some_and(|b| *b <= g2) {
                continue;
            }
            let hx = h(&nx);
            if hx >= hbt_protocol::planning::INF {
                continue;
            }
            best.insert(nx.clone(), g2);
            nodes.push(nx);
            open.push((Reverse(g2 + weight * hx), g2, nodes.len() - 1));
        }
    }
    Optimum::Unreachable { expanded }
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
