//! The symbolic reasoner: among every robot's ground actions that make the
//! condition true, the one that would be done first: the robot's queued
//! work (`AssignRequest::load`) plus the action's estimated cost (its
//! duration plus h_add of its preconditions from Alex's view, plus a
//! penalty per condition the robots rely on that it may undo), plus what
//! the requester has left to do from where the action leaves the world
//! (its nearest ancestor's h_add there, `Planner::project`): the helper's
//! finish alone would land the drone next to itself, not where the dog
//! waits. Ties go to the earlier finish, the cheaper action, then the
//! earlier robot, then the earlier action in its file.

use crate::reasoner::{AssignRequest, Assignment, NoAchiever, Reasoner};
use crate::remainder::{remainder_lower_bound, requester_remainder};
use hbt_planning::symmetry::{named_objects, named_robots, representatives};
use hbt_planning::{Costs, INF, Planner, Rank};
use hbt_protocol::AtomSet;
use hbt_protocol::RobotIdx;
use std::sync::Arc;

/// Cost added per condition the robots rely on that an achiever, or the
/// relaxed plan of its unmet preconditions, may undo:
/// more than a detour of a few actions, so that the drone lands where the dog
/// waits rather than in the next room.
pub const PROTECT_PENALTY: u32 = 10;

pub struct SymbolicReasoner {
    planner: Arc<Planner>,
    /// h_add of the last view asked about: task initialization asks about
    /// every goal in one view.
    cache: Option<(AtomSet, Arc<Costs>)>,
}

impl SymbolicReasoner {
    pub fn new(planner: Arc<Planner>) -> SymbolicReasoner {
        SymbolicReasoner { planner, cache: None }
    }

    fn costs(&mut self, view: &AtomSet) -> Arc<Costs> {
        if let Some((v, c)) = &self.cache
            && v == view
        {
            return c.clone();
        }
        let c = Arc::new(self.planner.h_add(view));
        self.cache = Some((view.clone(), c.clone()));
        c
    }
}

impl Reasoner for SymbolicReasoner {
    fn name(&self) -> &str {
        "symbolic"
    }

    /// The earliest estimated finish (load plus estimate), ties to the
    /// cheaper estimate, then the earlier robot: the auction's winner.
    fn choose_for_goal(
        &mut self,
        req: &AssignRequest<'_>,
        estimates: &[u32],
    ) -> Result<(RobotIdx, u32), NoAchiever> {
        let mut best: Option<(u32, u32, usize)> = None;
        for (r, &c) in estimates.iter().enumerate() {
            if c >= INF || req.alive.get(r) == Some(&false) {
                continue;
            }
            let key = (crate::allocation::finish_time(req, RobotIdx(r as u16), c), c, r);
            if best.is_none_or(|b| (key.0, key.1) < (b.0, b.1)) {
                best = Some(key);
            }
        }
        match best {
            Some((_, c, r)) => Ok((RobotIdx(r as u16), c)),
            None => Err(NoAchiever {
                why: self.explain(req),
                gave_up: false,
            }),
        }
    }

    fn deterministic(&self) -> bool {
        true
    }

    fn assign(&mut self, req: &AssignRequest<'_>) -> Result<Assignment, NoAchiever> {
        let costs = self.costs(req.view);
        let costs = &*costs;
        let p = &self.planner;
        let d = p.domain();
        let mut exclude = req.ancestors.to_vec();
        exclude.push(req.condition);
        // What the requester still has to do once the achiever is done: its
        // nearest ancestor (the condition its blocked action achieves) from
        // where the achiever leaves the world. Among achievers, the one that
        // leaves the basket in the dog's room, not the one next to the
        // drone, when landing costs the drone the same either way. Where
        // the sums tie, the requester's part decides: it is the nearer
        // estimate (h_add counts the drone's take-off twice on one way and
        // not on the other).
        let goal_after = req.requester.and(req.ancestors.first().copied());
        let after_memo: std::cell::RefCell<Vec<(hbt_planning::Operator, u32)>> = Default::default();
        let requester_after = |op: &hbt_planning::Operator| {
            if let Some((_, a)) = after_memo.borrow().iter().find(|(o, _)| o == op) {
                return *a;
            }
            let a = requester_remainder(p, req, op, costs).unwrap_or(0);
            after_memo.borrow_mut().push((op.clone(), a));
            a
        };
        let mut best: Option<(Key, Assignment)> = None;
        for (bound, robot) in candidates(p, req, costs, &exclude) {
            // Sorted by their bounds: once one cannot beat the best, none
            // after it can.
            if best.as_ref().is_some_and(|(k, _)| bound > *k) {
                break;
            }
            let r = robot.index();
            // An achiever whose cost is a cycle's (its relaxed plan goes
            // through the condition itself or one being achieved above) is
            // no candidate: its estimate says nothing about when it is done.
            let undoes = |op: &hbt_planning::Operator| {
                if p.relies_on(op, req.view, costs, &exclude) {
                    return INF;
                }
                let relied: Vec<&hbt_protocol::Literal> = req
                    .protected
                    .iter()
                    .filter(|l| hbt_protocol::action::holds(req.view, l))
                    .collect();
                if relied.is_empty() {
                    return 0;
                }
                // The achiever and the relaxed plan of its unmet
                // preconditions: the drone asked to land low flies into the
                // next room on its way, away from the dog waiting for it.
                let mut acts = vec![op.action.clone()];
                for l in op
                    .pre
                    .iter()
                    .filter(|l| !hbt_protocol::action::holds(req.view, l))
                {
                    acts.extend(p.relaxed_plan_actions(l, req.view, costs));
                }
                relied
                    .iter()
                    .filter(|l| acts.iter().any(|a| p.may_undo(a, l, req.view)))
                    .count() as u32
                    * PROTECT_PENALTY
            };
            let penalty = |op: &hbt_planning::Operator| undoes(op).saturating_add(requester_after(op));
            // Only a total that could still tie the best finish counts.
            let load = req.load.get(r).copied().unwrap_or(0);
            let below = best
                .as_ref()
                .map_or(INF, |(k, _)| k.0.saturating_add(1).saturating_sub(load));
            let rank = Rank {
                penalty: &penalty,
                tie: &requester_after,
                below,
            };
            let Some((op, total)) =
                p.best_achiever_by(robot, &req.condition, req.view, costs, &exclude, &rank)
            else {
                continue;
            };
            // The helper's own estimate, for its load and the log: the
            // requester's part was only there to choose.
            let after = requester_after(&op);
            let c = total.saturating_sub(after);
            let finish = crate::allocation::finish_time(req, robot, c);
            let key = (finish.saturating_add(after), after, finish, c, r);
            if best.as_ref().is_none_or(|(k, _)| key < *k) {
                best = Some((
                    key,
                    Assignment {
                        robot,
                        action: op.action.clone(),
                        pre: p.ordered_pre(&op, req.view, costs),
                        cost: c,
                        reason: format!(
                            "{} makes {} true at estimated cost {c}{}{}",
                            d.fmt_action(&op.action),
                            d.fmt_lit(&req.condition),
                            if load > 0 {
                                format!(", done by about {finish} after the {load} it has queued")
                            } else {
                                String::new()
                            },
                            match (req.requester, goal_after) {
                                (Some(q), Some(g)) if q != robot => format!(
                                    ", leaving {} about {after} for {}",
                                    d.robots[q.index()].name,
                                    d.fmt_lit(&g)
                                ),
                                _ => String::new(),
                            }
                        ),
                    },
                ));
            }
        }
        best.map(|(_, a)| a).ok_or_else(|| NoAchiever {
            why: self.explain(req),
            gave_up: false,
        })
    }
}

impl SymbolicReasoner {
    /// No ground action has the condition among its effects: either no library
    /// has such an action at all, or the scenario's static facts rule out every
    /// grounding (say `reaches(arm, shelf)` is not among them).
    fn explain_unreachable_schema(&self, req: &AssignRequest<'_>) -> String {
        use hbt_protocol::ObjId;
        use hbt_protocol::action::holds;
        let d = self.planner.domain();
        let c = d.fmt_lit(&req.condition);
        let mut candidate: Option<String> = None;
        for robot in &d.robots {
            let kind = &d.kinds[robot.kind];
            for schema in &kind.actions {
                let effects = if req.condition.positive {
                    &schema.add
                } else {
                    &schema.del
                };
                for e in effects {
                    let mut b = vec![ObjId::NONE; schema.params.len()];
                    b[0] = robot.object;
                    let typed = |b: &[ObjId]| {
                        b.iter()
                            .zip(&schema.params)
                            .all(|(o, p)| *o == ObjId::NONE || d.has_type(*o, p.ty))
                    };
                    if !e.unify(&req.condition.atom, &mut b) || !typed(&b) {
                        continue;
                    }
                    candidate.get_or_insert_with(|| format!("{}.{}", robot.name, schema.name));
                    // Static preconditions that fail with what the condition binds.
                    let failing: Vec<String> = schema
                        .pre
                        .iter()
                        .filter(|t| d.is_static(t.atom.pred))
                        .filter(|t| t.atom.args.iter().all(|a| !matches!(a, hbt_protocol::action::Term::Param(i) if b[*i as usize] == ObjId::NONE)))
                        .map(|t| t.ground(&b))
                        .filter(|l| !holds(self.planner.statics(), l))
                        .map(|l| d.fmt_lit(&l))
                        .collect();
                    if !failing.is_empty() {
                        return format!(
                            "{c} could only come from {}.{}, which needs {} (a fixed fact of the scenario that does not hold)",
                            robot.name,
                            schema.name,
                            failing.join(" and ")
                        );
                    }
                }
            }
        }
        if let Some(a) = candidate {
            return format!(
                "{c} could only come from actions such as {a}, and the scenario's fixed facts rule out every way to ground them"
            );
        }
        let kinds: Vec<String> = d
            .kinds
            .iter()
            .map(|k| format!("{} ({})", k.name, k.source.display()))
            .collect();
        format!(
            "no action of any robot has {c} among its effects (libraries: {})",
            kinds.join(", ")
        )
    }

    /// Why nobody can achieve the condition.
    fn explain(&self, req: &AssignRequest<'_>) -> String {
        let p = &self.planner;
        let d = p.domain();
        let c = d.fmt_lit(&req.condition);
        let ops = p.achievers(&req.condition);
        if ops.is_empty() {
            return self.explain_unreachable_schema(req);
        }
        let costs = p.h_add(req.view);
        let op = &ops[0];
        let blocked: Vec<String> = op
            .pre
            .iter()
            .filter(|l| p.cost(&costs, req.view, l) >= INF)
            .map(|l| d.fmt_lit(l))
            .collect();
        let cyclic: Vec<String> = op
            .pre
            .iter()
            .filter(|l| req.ancestors.contains(l) || **l == req.condition)
            .map(|l| d.fmt_lit(l))
            .collect();
        let mut why = format!(
            "{c} is made true only by {} action(s) such as {}",
            ops.len(),
            d.fmt_action(&op.action)
        );
        if !blocked.is_empty() {
            why += &format!(
                ", which needs {} that no robot can achieve",
                blocked.join(" and ")
            );
        } else if !cyclic.is_empty() {
            why += &format!(", which needs {} undone (a cycle)", cyclic.join(" and "));
        }
        why
    }
}

/// How the symbolic reasoner ranks a robot's best achiever, the lowest
/// first: its finish plus what the requester has left after it, that
/// remainder, the finish, the helper's own estimate, the robot.
type Key = (u32, u32, u32, u32, usize);

/// The robots worth valuing for `req` (alive, not a twin of an earlier
/// one, with an achiever), each with a lower bound of its [`Key`], the
/// lowest first. The bound is the robot's load plus its cheapest
/// achiever's value `v` without the penalties (which only add), plus the
/// requester's remainder's lower bound `a` (see [`remainder_lower_bound`]):
/// `(load + v + a, a, load + v, v, r)`.
///
/// Branch and bound over the candidates: the penalties are the costly part
/// of valuing a robot (the cycle check, the projection and the requester's
/// estimate from it, per achiever), and a robot whose bound is above the
/// best key found is not valued; the one valued after a best is found is
/// asked only for achievers that could still tie it (`Rank::below`). An
/// idle robot more, no better than one valued, costs one estimate of its
/// cheapest achiever (shared with every other question in the view, see
/// `Planner::memo`) and no penalties.
fn candidates(
    p: &Planner,
    req: &AssignRequest<'_>,
    costs: &Costs,
    exclude: &[hbt_protocol::Literal],
) -> Vec<(Key, RobotIdx)> {
    let a = remainder_lower_bound(p, req);
    let mut out: Vec<(Key, RobotIdx)> = Vec::new();
    for (r, &is_twin) in twins(p, req).iter().enumerate() {
        // A robot interchangeable with an earlier one would come out the
        // same, names swapped, and lose the tie (see `twins`).
        if req.alive.get(r) == Some(&false) || is_twin {
            continue;
        }
        let robot = RobotIdx(r as u16);
        let Some((_, v)) =
            p.best_achiever_by(robot, &req.condition, req.view, costs, exclude, &Rank::default())
        else {
            continue;
        };
        let finish = crate::allocation::finish_time(req, robot, v);
        out.push(((finish.saturating_add(a), a, finish, v, r), robot));
    }
    out.sort();
    out
}

/// Per robot, whether an earlier robot is interchangeable with it for `req`
/// (see [`hbt_planning::symmetry`]: the view, the fixed facts, the
/// protected conditions, its load and whether it is alive; neither named by
/// the condition, its ancestors nor the requester): it would come out the
/// same as that one, names swapped, and lose the tie, so it is not valued.
fn twins(p: &Planner, req: &AssignRequest<'_>) -> Vec<bool> {
    let d = p.domain();
    let mut named = named_robots(d, std::iter::once(&req.condition).chain(req.ancestors));
    if let Some(r) = req.requester {
        named[r.index()] = true;
    }
    let twins = representatives(
        d,
        p.static_signatures(),
        req.view,
        req.protected,
        req.load,
        req.alive,
        &named,
        &named_objects(std::iter::once(&req.condition).chain(req.ancestors)),
    );
    (0..d.robots.len()).map(|r| twins.is_twin(r)).collect()
}
