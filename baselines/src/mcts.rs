//! Monte Carlo tree search over the team's joint actions (the paper's MCTS
//! baseline): UCT, a fixed number of rollouts per decision step, a maximum
//! search depth.
//!
//! - A decision step picks one joint action (every robot idle or starting one
//!   of its applicable actions) and executes it: one tick.
//! - Tree policy: UCT, `c = sqrt(2)`. A node's children are at most
//!   [`MAX_CHILDREN`] joint actions drawn at random (three robots can have a
//!   thousand joint actions; the cap is the usual progressive-widening cut).
//! - Rollout policy: uniformly random joint actions up to the depth limit.
//! - Reward: 1 when a rollout reaches the goal at depth d, discounted to
//!   `1 - 0.5 d / depth`; otherwise half the fraction of goal literals that
//!   hold at the end. Ticks with no action that takes effect are not free:
//!   they count toward the depth like any other.
//! - The episode ends when the goal holds (success) or after `max_steps`
//!   decision steps (failure).
//!
//! LLM-MCTS (Zhao et al. 2023) is the same search with a [`Prior`] over the
//! root's joint actions (from a language model): the root expands its
//! candidates in the prior's order and selects with PUCT,
//! `Q + c P sqrt(N) / (1 + n)`; deeper nodes keep UCT. One prior question
//! per decision step.

use crate::model::Model;
use hbt_protocol::action::holds;
use hbt_protocol::{AtomSet, GroundAction};
use hbt_sim::SplitMix64;

pub const MAX_CHILDREN: usize = 64;

#[derive(Clone, Debug)]
pub struct MctsConfig {
    pub rollouts: u32,
    pub depth: u32,
    pub max_steps: u32,
}

impl Default for MctsConfig {
    /// The paper's setting: 500 rollouts per decision step, depth 20.
    fn default() -> Self {
        MctsConfig {
            rollouts: 500,
            depth: 20,
            max_steps: 40,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MctsOutcome {
    pub success: bool,
    /// Decision steps executed (ticks).
    pub ticks: u32,
    /// Actions that took effect.
    pub actions: u32,
    /// Rollouts made in all.
    pub rollouts: u64,
}

/// One action or none per robot, in robot order.
pub type Joint = Vec<Option<GroundAction>>;

/// Weights over a decision step's candidate joint actions (one per option,
/// any non-negative scale), or `None` to search without a prior.
pub trait Prior {
    fn weights(&mut self, state: &AtomSet, options: &[Joint]) -> Option<Vec<f64>>;
}

struct Node {
    state: AtomSet,
    untried: Vec<Joint>,
    children: Vec<(Joint, usize)>,
    visits: f64,
    value: f64,
    /// The prior of the move into this node (root children with a prior).
    prior: f64,
}

fn random_joint(model: &Model, s: &AtomSet, rng: &mut SplitMix64) -> Joint {
    model
        .applicable_all(s)
        .into_iter()
        .map(|opts| {
            let k = rng.below(opts.len() as u64 + 1) as usize;
            (k < opts.len()).then(|| opts[k].clone())
        })
        .collect()
}

fn step(model: &Model, s: &AtomSet, j: &Joint) -> (AtomSet, u32) {
    let refs: Vec<Option<&GroundAction>> = j.iter().map(Option::as_ref).collect();
    model.step(s, &refs)
}

fn candidates(model: &Model, s: &AtomSet, rng: &mut SplitMix64) -> Vec<Joint> {
    let mut out: Vec<Joint> = Vec::new();
    for _ in 0..MAX_CHILDREN * 4 {
        if out.len() >= MAX_CHILDREN {
            break;
        }
        let j = random_joint(model, s, rng);
        if j.iter().any(Option::is_some) && !out.contains(&j) {
            out.push(j);
        }
    }
    out
}

fn reward(model: &Model, s: &AtomSet, depth: u32, limit: u32) -> f64 {
    if model.goal_holds(s) {
        return 1.0 - 0.5 * depth as f64 / limit as f64;
    }
    let met = model.goal.iter().filter(|g| holds(s, g)).count();
    0.5 * met as f64 / model.goal.len().max(1) as f64
}

/// Plans and executes until the goal holds or the step limit; deterministic
/// for a seed.
pub fn run_mcts(model: &Model, init: &AtomSet, cfg: &MctsConfig, seed: u64) -> MctsOutcome {
    run_mcts_with(model, init, cfg, seed, None)
}

/// [`run_mcts`] with a prior over each decision step's candidates (LLM-MCTS).
pub fn run_mcts_with(
    model: &Model,
    init: &AtomSet,
    cfg: &MctsConfig,
    seed: u64,
    mut prior: Option<&mut dyn Prior>,
) -> MctsOutcome {
    let mut rng = SplitMix64::new(seed ^ 0x6d63_7473);
    let mut s = init.clone();
    let mut out = MctsOutcome {
        success: false,
        ticks: 0,
        actions: 0,
        rollouts: 0,
    };
    while out.ticks < cfg.max_steps {
        if model.goal_holds(&s) {
            out.success = true;
            return out;
        }
        let p: Option<&mut dyn Prior> = match prior {
            Some(ref mut x) => Some(&mut **x),
            None => None,
        };
        let j = decide(model, &s, cfg, &mut rng, &mut out.rollouts, p);
        let Some(j) = j else { return out }; // Nothing applicable: stuck.
        let (n, done) = step(model, &s, &j);
        s = n;
        out.ticks += 1;
        out.actions += done;
    }
    out.success = model.goal_holds(&s);
    out
}

fn decide(
    model: &Model,
    root: &AtomSet,
    cfg: &MctsConfig,
    rng: &mut SplitMix64,
    count: &mut u64,
    prior: Option<&mut dyn Prior>,
) -> Option<Joint> {
    let mut nodes = vec![Node {
        state: root.clone(),
        untried: candidates(model, root, rng),
        children: vec![],
        visits: 0.0,
        value: 0.0,
        prior: 1.0,
    }];
    if nodes[0].untried.is_empty() {
        return None;
    }
    // The root's candidates with their prior, best last (expanded first).
    let mut root_prior: Vec<(Joint, f64)> = Vec::new();
    if let Some(p) = prior
        && let Some(w) = p.weights(root, &nodes[0].untried)
        && w.len() == nodes[0].untried.len()
    {
        let sum: f64 = w.iter().filter(|x| x.is_finite() && **x > 0.0).sum();
        if sum > 0.0 {
            root_prior = nodes[0]
                .untried
                .iter()
                .cloned()
                .zip(
                    w.iter()
                        .map(|x| if x.is_finite() && *x > 0.0 { x / sum } else { 0.0 }),
                )
                .collect();
            root_prior.sort_by(|a, b| a.1.total_cmp(&b.1));
            nodes[0].untried = root_prior.iter().map(|(j, _)| j.clone()).collect();
        }
    }
    let prior_of = |j: &Joint| root_prior.iter().find(|(x, _)| x == j).map(|(_, p)| *p);
    for _ in 0..cfg.rollouts {
        *count += 1;
        // Selection.
        let mut path = vec![0usize];
        let mut depth = 0;
        loop {
            let n = *path.last().expect("root");
            if !nodes[n].untried.is_empty()
                || nodes[n].children.is_empty()
                || model.goal_holds(&nodes[n].state)
                || depth >= cfg.depth
            {
                break;
            }
            let ln = nodes[n].visits.max(1.0).ln();
            let puct = n == 0 && !root_prior.is_empty();
            let big_n = nodes[n].visits.max(1.0).sqrt();
            let (_, c) = nodes[n]
                .children
                .iter()
                .map(|(_, c)| {
                    let ch = &nodes[*c];
                    let q = ch.value / ch.visits.max(1e-9);
                    let u = if puct {
                        q + std::f64::consts::SQRT_2 * ch.prior * big_n / (1.0 + ch.visits)
                    } else {
                        q + std::f64::consts::SQRT_2 * (ln / ch.visits.max(1e-9)).sqrt()
                    };
                    (u, *c)
                })
                .fold((f64::NEG_INFINITY, 0), |a, b| if b.0 > a.0 { b } else { a });
            path.push(c);
            depth += 1;
        }
        // Expansion.
        let n = *path.last().expect("root");
        if depth < cfg.depth && !nodes[n].untried.is_empty() && !model.goal_holds(&nodes[n].state) {
            let j = if n == 0 && !root_prior.is_empty() {
                nodes[n].untried.pop().expect("untried")
            } else {
                let k = rng.below(nodes[n].untried.len() as u64) as usize;
                nodes[n].untried.swap_remove(k)
            };
            let (s2, _) = step(model, &nodes[n].state, &j);
            let untried = candidates(model, &s2, rng);
            let p = if n == 0 { prior_of(&j).unwrap_or(1.0) } else { 1.0 };
            nodes.push(Node {
                state: s2,
                untried,
                children: vec![],
                visits: 0.0,
                value: 0.0,
                prior: p,
            });
            let c = nodes.len() - 1;
            nodes[n].children.push((j, c));
            path.push(c);
            depth += 1;
        }
        // Rollout.
        let mut s = nodes[*path.last().expect("leaf")].state.clone();
        let mut d = depth;
        while d < cfg.depth && !model.goal_holds(&s) {
            let j = random_joint(model, &s, rng);
            s = step(model, &s, &j).0;
            d += 1;
        }
        let r = reward(model, &s, d, cfg.depth);
        for &p in &path {
            nodes[p].visits += 1.0;
            nodes[p].value += r;
        }
    }
    let best = nodes[0]
        .children
        .iter()
        .max_by(|a, b| nodes[a.1].visits.total_cmp(&nodes[b.1].visits))?;
    Some(best.0.clone())
}
