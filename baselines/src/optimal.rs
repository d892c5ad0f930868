//! Exhaustive optimal search: A* with the admissible h_max on the same
//! symbolic world, for the fewest actions (one action a step, any robot) and
//! for the fewest ticks (every robot may act in the same tick). The lower
//! bound every method is measured against.

use crate::model::Model;
use hbt_protocol::AtomSet;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

/// States A* may expand before it gives up and says so.
pub const MAX_EXPANSIONS: usize = 200_000;

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Optimum {
    /// The optimal cost, and the states expanded to prove it.
    Found { cost: u32, expanded: usize },
    /// The goal cannot be reached from here.
    Unreachable { expanded: usize },
    /// The search stopped at [`MAX_EXPANSIONS`].
    Budget,
}

impl Optimum {
    pub fn cost(&self) -> Option<u32> {
        match self {
            Optimum::Found { cost, .. } => Some(*cost),
            _ => None,
        }
    }
}

fn astar(model: &Model, init: &AtomSet, successors: impl Fn(&AtomSet) -> Vec<AtomSet>) -> Optimum {
    let mut best: HashMap<AtomSet, u32> = HashMap::new();
    let mut open = BinaryHeap::new();
    let mut states: Vec<AtomSet> = vec![init.clone()];
    best.insert(init.clone(), 0);
    open.push((Reverse(model.h_max(init)), Reverse(0u32), 0usize));
    let mut expanded = 0;
    while let Some((_, Reverse(g), i)) = open.pop() {
        let s = states[i].clone();
        if best.get(&s).is_some_and(|b| *b < g) {
            continue; // A stale queue entry.
        }
        if model.goal_holds(&s) {
            return Optimum::Found { cost: g, expanded };
        }
        expanded += 1;
        if expanded > MAX_EXPANSIONS {
            return Optimum::Budget;
        }
        for n in successors(&s) {
            let g2 = g + 1;
            if best.get(&n).is_some_and(|b| *b <= g2) {
                continue;
            }
            let h = model.h_max(&n);
            if h >= hbt_protocol::planning::INF {
                continue;
            }
            best.insert(n.clone(), g2);
            states.push(n);
            open.push((Reverse(g2 + h), Reverse(g2), states.len() - 1));
        }
    }
    Optimum::Unreachable { expanded }
}

/// The fewest actions that reach the goal (one action a step).
pub fn optimal_actions(model: &Model, init: &AtomSet) -> Optimum {
    astar(model, init, |s| {
        let mut out = Vec::new();
        for r in 0..model.per_robot.len() {
            for a in model.applicable(s, r) {
                out.push(model.step(s, &[Some(a)]).0);
            }
        }
        out
    })
}

/// The fewest ticks that reach the goal, every robot starting at most one
/// (one-tick) action per tick.
pub fn optimal_ticks(model: &Model, init: &AtomSet) -> Optimum {
    astar(model, init, |s| {
        let options = model.applicable_all(s);
        let mut out = Vec::new();
        let mut joint: Vec<Option<&hbt_protocol::GroundAction>> = vec![None; options.len()];
        product(&options, 0, &mut joint, &mut |j| {
            if j.iter().any(Option::is_some) {
                out.push(model.step(s, j).0);
            }
        });
        out
    })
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
