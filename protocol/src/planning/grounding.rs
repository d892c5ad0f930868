//! The team's actions grounded up front, and the relaxed fixpoint over them:
//! the planner's fast path for small worlds.
//!
//! For a world of a few thousand operators (the paper's suites, COHERENT's
//! scenes), one Bellman-Ford pass over every operator from a state is
//! cheaper than backward searches, and the exhaustive baselines ask for
//! h_max in tens of thousands of states. Past [`GROUND_LIMIT`] operators
//! the planner does not ground (a warehouse of 100 robots and 500 items
//! would need millions) and works backwards from each literal asked about.
//! Both give the same numbers (a test holds them to it), so the choice is
//! only one of speed.

use super::{INF, Operator, Planner};
use crate::action::holds;
use crate::action::{GroundAction, for_each_binding};
use crate::atom::Literal;
use crate::state::AtomSet;
use crate::symbols::RobotIdx;
use std::collections::HashMap;

/// The most operators the planner grounds up front.
pub const GROUND_LIMIT: usize = 250_000;

#[derive(Clone, Debug)]
struct GroundOp {
    pre: Vec<u32>,
    effects: Vec<u32>,
    duration: u32,
}

/// Every operator of the team over literal ids.
#[derive(Debug)]
pub(super) struct Grounding {
    ops: Vec<GroundOp>,
    lits: Vec<Literal>,
    ids: HashMap<Literal, u32>,
    /// For each literal id, the operators that make it true.
    achievers: Vec<Vec<u32>>,
    /// The operators the fixpoint runs over: those with an effect that some
    /// operator needs. (Moving deletes the robot's old place for every
    /// place, and nothing needs "not at": those operators only slow the
    /// fixpoint down; a literal no operator needs gets its cost from its
    /// achievers in one step, see `cost`.)
    relevant: Vec<u32>,
    op_relevant: Vec<bool>,
}

impl Planner {
    /// Every operator of `action`: its own effects, then one per grounding
    /// of each conditional effect whose static conditions hold (with the
    /// action's preconditions and the effect's condition). Non-static
    /// preconditions only; effects as literals (a deletion negative).
    pub fn ground_operators(&self, a: &GroundAction) -> Vec<Operator> {
        let d = self.domain();
        let schema = d.schema(a);
        let pre: Vec<Literal> = schema
            .pre
            .iter()
            .map(|t| t.ground(&a.args))
            .filter(|l| !d.is_static(l.atom.pred))
            .collect();
        let mut eff: Vec<Literal> = schema
            .add
            .iter()
            .map(|t| Literal::pos(t.ground(&a.args)))
            .collect();
        eff.extend(schema.del.iter().map(|t| Literal::neg(t.ground(&a.args))));
        let mut out = vec![Operator {
            action: a.clone(),
            pre: pre.clone(),
            effects: eff,
            duration: schema.duration,
            cond: None,
        }];
        for (wi, w) in schema.when.iter().enumerate() {
            let mut b = a.args.clone();
            for_each_binding(d, &w.forall, &mut b, &mut |b| {
                let cond: Vec<Literal> = w.cond.iter().map(|c| c.ground(b)).collect();
                if cond
                    .iter()
                    .any(|l| d.is_static(l.atom.pred) && !holds(self.statics(), l))
                {
                    return;
                }
                let mut all = pre.clone();
                all.extend(
                    cond.into_iter()
                        .filter(|l| !d.is_static(l.atom.pred) && !pre.contains(l)),
                );
                let mut eff: Vec<Literal> = w.add.iter().map(|t| Literal::pos(t.ground(b))).collect();
                eff.extend(w.del.iter().map(|t| Literal::neg(t.ground(b))));
                out.push(Operator {
                    action: a.clone(),
                    pre: all,
                    effects: eff,
                    duration: schema.duration,
                    cond: Some((wi as u16, b[a.args.len()..].to_vec())),
                });
            });
        }
        out
    }
}

impl Grounding {
    /// Grounds every action of every robot; `None` past `limit` operators.
    pub(super) fn new(planner: &Planner, limit: usize) -> Option<Grounding> {
        let d = planner.domain();
        let mut g = Grounding {
            ops: Vec::new(),
            lits: Vec::new(),
            ids: HashMap::new(),
            achievers: Vec::new(),
            relevant: Vec::new(),
            op_relevant: Vec::new(),
        };
        for r in 0..d.robots.len() {
            let acts = planner.ground_actions(RobotIdx(r as u16), limit).ok()?;
            for a in &acts {
                for op in planner.ground_operators(a) {
                    g.push(&op.pre, &op.effects, op.duration);
                }
                if g.ops.len() > limit {
                    return None;
                }
            }
        }
        let mut needed = vec![false; g.lits.len()];
        for op in &g.ops {
            for &l in &op.pre {
                needed[l as usize] = true;
            }
        }
        g.relevant = (0..g.ops.len() as u32)
            .filter(|&i| g.ops[i as usize].effects.iter().any(|&e| needed[e as usize]))
            .collect();
        g.op_relevant = vec![false; g.ops.len()];
        for &o in &g.relevant {
            g.op_relevant[o as usize] = true;
        }
        Some(g)
    }

    fn id(&mut self, l: Literal) -> u32 {
        if let Some(&i) = self.ids.get(&l) {
            return i;
        }
        let i = self.lits.len() as u32;
        self.lits.push(l);
        self.ids.insert(l, i);
        self.achievers.push(Vec::new());
        i
    }

    fn push(&mut self, pre: &[Literal], eff: &[Literal], duration: u32) {
        if eff.is_empty() {
            return;
        }
        let pre = pre.iter().map(|l| self.id(*l)).collect();
        let effects: Vec<u32> = eff.iter().map(|l| self.id(*l)).collect();
        let o = self.ops.len() as u32;
        for &e in &effects {
            self.achievers[e as usize].push(o);
        }
        self.ops.push(GroundOp {
            pre,
            effects,
            duration,
        });
    }

    /// The least fixpoint from `state` (h_max with `max`, else h_add) over
    /// the relevant operators, per literal id; operators of `without` do
    /// not count.
    pub(super) fn fixpoint(&self, state: &AtomSet, max: bool) -> Vec<u32> {
        let mut cost: Vec<u32> = self
            .lits
            .iter()
            .map(|l| if holds(state, l) { 0 } else { INF })
            .collect();
        for _ in 0..=self.lits.len() {
            let mut changed = false;
            for &o in &self.relevant {
                let op = &self.ops[o as usize];
                let Some(v) = self.value(op, &cost, max) else {
                    continue;
                };
                for &e in &op.effects {
                    if v < cost[e as usize] {
                        cost[e as usize] = v;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        cost
    }

    fn value(&self, op: &GroundOp, cost: &[u32], max: bool) -> Option<u32> {
        let mut pre = 0u32;
        for &p in &op.pre {
            let c = cost[p as usize];
            pre = if max { pre.max(c) } else { pre.saturating_add(c) };
            if pre >= INF {
                return None;
            }
        }
        Some(pre.saturating_add(op.duration))
    }

    /// A literal's cost given a fixpoint from `state`; `None` when the
    /// grounding does not mention it (no operator needs or makes it).
    pub(super) fn cost(&self, fixpoint: &[u32], lit: &Literal, max: bool) -> Option<u32> {
        let &i = self.ids.get(lit)?;
        let c = fixpoint[i as usize];
        if c == 0
            || self.achievers[i as usize]
                .iter()
                .all(|o| self.op_relevant[*o as usize])
        {
            return Some(c);
        }
        // Achieved by operators the fixpoint skipped: one step from theirs.
        let best = self.achievers[i as usize]
            .iter()
            .filter_map(|o| self.value(&self.ops[*o as usize], fixpoint, max))
            .fold(c, u32::min);
        Some(best)
    }
}
