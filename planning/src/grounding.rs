//! The team's actions grounded up front, and the relaxed costs over them
//! computed forwards: the planner's path for every world small enough.
//!
//! The costs from a state are the classical planners' queue-driven pass
//! (Bonet & Geffner's h_add and h_max by a generalized Dijkstra, as FF and
//! Fast Downward compute them): the literals that hold start at 0; the
//! cheapest literal not yet settled is settled next; an operator whose
//! preconditions are all settled offers its duration plus their sum (or
//! maximum) to its effects. Each literal is settled once and each operator
//! is looked at once per precondition, so a whole pass is linear in the
//! grounded task (times the queue's log), and it is *lazy*: a question
//! runs the pass only until the literal asked about is settled, and the
//! next question in the same state goes on from there ([`Frontier`]).
//! Every question asked in one state shares one pass (the planner keeps
//! the last few, see `Planner::frontier`), so the robots of an in-process
//! team that see the same world share it too.
//!
//! Past [`GROUND_LIMIT`] operators the planner does not ground (a warehouse
//! of 100 robots and 500 items would need millions) and works backwards
//! from each literal asked about (`relaxed.rs`). Both give the same numbers
//! (a test holds them to it), so the choice is only one of speed.
//!
//! Conditional effects that only make literals true that nothing needs
//! (moving deletes the robot's old place for every place, and no action
//! needs "not at") are not grounded: they would be most of the operators.
//! A question about such a literal (a goal "not at(r, p)") is answered by
//! the backward search, over the forward costs of its preconditions.

use super::{INF, Operator, Planner};
use hbt_protocol::action::holds;
use hbt_protocol::action::{GroundAction, for_each_binding};
use hbt_protocol::atom::Literal;
use hbt_protocol::state::AtomSet;
use hbt_protocol::symbols::RobotIdx;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

/// The most operators the planner grounds up front (about 40 bytes each,
/// and as many more per state being asked about).
pub const GROUND_LIMIT: usize = 250_000;

/// Every operator of the team over literal ids, in flat arrays.
#[derive(Debug)]
pub(super) struct Grounding {
    lits: Vec<Literal>,
    ids: HashMap<Literal, u32>,
    /// Operator `o`'s preconditions are `pre[pre_start[o]..pre_start[o + 1]]`.
    pre_start: Vec<u32>,
    pre: Vec<u32>,
    eff_start: Vec<u32>,
    eff: Vec<u32>,
    duration: Vec<u32>,
    /// For each literal id, the operators that need it, once per mention.
    cons_start: Vec<u32>,
    cons: Vec<u32>,
    /// Operators with no precondition to wait for.
    free: Vec<u32>,
    /// (predicate, positive) pairs some of whose achievers were left out
    /// (see the module doc): their literals are not answered here.
    incomplete: Vec<bool>,
}

/// The forward pass from one state, as far as it has gone.
#[derive(Debug)]
pub(super) struct Frontier {
    max: bool,
    cost: Vec<u32>,
    settled: Vec<bool>,
    /// Per operator: preconditions not settled yet, and the sum (or
    /// maximum) of those settled.
    waiting: Vec<u32>,
    acc: Vec<u32>,
    queue: BinaryHeap<Reverse<(u32, u32)>>,
}

impl Planner {
    /// Every operator of `action`: its own effects, then one per grounding
    /// of each conditional effect whose static conditions hold (with the
    /// action's preconditions and the effect's condition). Non-static
    /// preconditions only; effects as literals (a deletion negative).
    pub fn ground_operators(&self, a: &GroundAction) -> Vec<Operator> {
        self.ground_operators_skipping(a, &[])
    }

    /// [`Planner::ground_operators`] without the conditional effects whose
    /// index `skip` marks.
    fn ground_operators_skipping(&self, a: &GroundAction, skip: &[bool]) -> Vec<Operator> {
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
            if skip.get(wi).copied().unwrap_or(false) {
                continue;
            }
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
        let np = d.predicates.len();
        // What some action needs, by (predicate, polarity).
        let mut needed = vec![false; np * 2];
        for k in &d.kinds {
            for a in &k.actions {
                for t in a.pre.iter().chain(a.when.iter().flat_map(|w| w.cond.iter())) {
                    needed[t.atom.pred.0 as usize * 2 + t.positive as usize] = true;
                }
            }
        }
        let mut g = Grounding {
            lits: Vec::new(),
            ids: HashMap::new(),
            pre_start: vec![0],
            pre: Vec::new(),
            eff_start: vec![0],
            eff: Vec::new(),
            duration: Vec::new(),
            cons_start: Vec::new(),
            cons: Vec::new(),
            free: Vec::new(),
            incomplete: vec![false; np * 2],
        };
        // A conditional effect is left out when nothing needs what it does.
        let mut skip: Vec<Vec<Vec<bool>>> = Vec::new();
        for k in &d.kinds {
            skip.push(
                k.actions
                    .iter()
                    .map(|a| {
                        a.when
                            .iter()
                            .map(|w| {
                                let useless = w
                                    .add
                                    .iter()
                                    .map(|t| (t.pred, true))
                                    .chain(w.del.iter().map(|t| (t.pred, false)))
                                    .all(|(p, pos)| !needed[p.0 as usize * 2 + pos as usize]);
                                if useless {
                                    for (p, pos) in w
                                        .add
                                        .iter()
                                        .map(|t| (t.pred, true))
                                        .chain(w.del.iter().map(|t| (t.pred, false)))
                                    {
                                        g.incomplete[p.0 as usize * 2 + pos as usize] = true;
                                    }
                                }
                                useless
                            })
                            .collect()
                    })
                    .collect(),
            );
        }
        for r in 0..d.robots.len() {
            let robot = RobotIdx(r as u16);
            let kind = d.robots[r].kind;
            let acts = planner.ground_actions(robot, limit).ok()?;
            for a in &acts {
                for op in planner.ground_operators_skipping(a, &skip[kind][a.schema as usize]) {
                    g.push(&op.pre, &op.effects, op.duration);
                }
                if g.duration.len() > limit {
                    return None;
                }
            }
        }
        // The consumers of each literal, counted then filled.
        let n = g.lits.len();
        let mut count = vec![0u32; n + 1];
        for &l in &g.pre {
            count[l as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        g.cons = vec![0; g.pre.len()];
        for o in 0..g.duration.len() {
            for &l in &g.pre[g.pre_start[o] as usize..g.pre_start[o + 1] as usize] {
                g.cons[fill[l as usize] as usize] = o as u32;
                fill[l as usize] += 1;
            }
        }
        g.cons_start = count;
        Some(g)
    }

    /// How many operators were grounded.
    pub(super) fn len(&self) -> usize {
        self.duration.len()
    }

    fn id(&mut self, l: Literal) -> u32 {
        if let Some(&i) = self.ids.get(&l) {
            return i;
        }
        let i = self.lits.len() as u32;
        self.lits.push(l);
        self.ids.insert(l, i);
        i
    }

    fn push(&mut self, pre: &[Literal], eff: &[Literal], duration: u32) {
        if eff.is_empty() {
            return;
        }
        for l in pre {
            let i = self.id(*l);
            self.pre.push(i);
        }
        for l in eff {
            let i = self.id(*l);
            self.eff.push(i);
        }
        if pre.is_empty() {
            self.free.push(self.duration.len() as u32);
        }
        self.pre_start.push(self.pre.len() as u32);
        self.eff_start.push(self.eff.len() as u32);
        self.duration.push(duration);
    }

    /// Whether the forward costs answer for `lit` (every operator making it
    /// true is grounded).
    pub(super) fn answers(&self, lit: &Literal) -> bool {
        !self.incomplete[lit.atom.pred.0 as usize * 2 + lit.positive as usize]
    }

    /// A pass from `state` that has not started yet (h_max with `max`).
    pub(super) fn frontier(&self, state: &AtomSet, max: bool) -> Frontier {
        let n = self.lits.len();
        let mut f = Frontier {
            max,
            cost: vec![INF; n],
            settled: vec![false; n],
            waiting: self.pre_start.windows(2).map(|w| w[1] - w[0]).collect(),
            acc: vec![0; self.duration.len()],
            queue: BinaryHeap::new(),
        };
        for (i, l) in self.lits.iter().enumerate() {
            if holds(state, l) {
                f.cost[i] = 0;
                f.queue.push(Reverse((0, i as u32)));
            }
        }
        for &o in &self.free {
            self.offer(&mut f, o, self.duration[o as usize]);
        }
        f
    }

    fn offer(&self, f: &mut Frontier, o: u32, v: u32) {
        let o = o as usize;
        for &e in &self.eff[self.eff_start[o] as usize..self.eff_start[o + 1] as usize] {
            if v < f.cost[e as usize] {
                f.cost[e as usize] = v;
                f.queue.push(Reverse((v, e)));
            }
        }
    }

    /// Runs `f` until `lit` is settled (or nothing more can be); its cost.
    /// `None` when the grounding does not mention it (no operator needs or
    /// makes it): it can only hold or not.
    pub(super) fn cost(&self, f: &mut Frontier, lit: &Literal) -> Option<u32> {
        let &i = self.ids.get(lit)?;
        let i = i as usize;
        while !f.settled[i] {
            let Some(Reverse((c, x))) = f.queue.pop() else {
                break;
            };
            let x = x as usize;
            if f.settled[x] || c > f.cost[x] {
                continue;
            }
            f.settled[x] = true;
            for &o in &self.cons[self.cons_start[x] as usize..self.cons_start[x + 1] as usize] {
                let ou = o as usize;
                f.acc[ou] = if f.max {
                    f.acc[ou].max(c)
                } else {
                    f.acc[ou].saturating_add(c)
                };
                f.waiting[ou] -= 1;
                if f.waiting[ou] == 0 {
                    let v = self.duration[ou].saturating_add(f.acc[ou]);
                    if v < INF {
                        self.offer(f, o, v);
                    }
                }
            }
        }
        Some(f.cost[i].min(INF))
    }
}
