//! The symbolic reasoner: among every robot's ground actions that make the
//! condition true, the one with the least estimated cost: its duration plus
//! h_add of its preconditions from Alex's view, plus a penalty per delegation
//! the robot is already serving. Ties go to the earlier robot, then the
//! earlier action in its file.

use crate::reasoner::{AssignRequest, Assignment, NoAchiever, Reasoner};
use hbt_protocol::planning::{Planner, INF};
use hbt_protocol::RobotIdx;
use std::sync::Arc;

/// Cost added per delegation a robot already serves: roughly one action, so a
/// busy robot is passed over for an idle one that is not much farther.
pub const BUSY_PENALTY: u32 = 2;

pub struct SymbolicReasoner {
    planner: Arc<Planner>,
}

impl SymbolicReasoner {
    pub fn new(planner: Arc<Planner>) -> SymbolicReasoner {
        SymbolicReasoner { planner }
    }
}

impl Reasoner for SymbolicReasoner {
    fn name(&self) -> &str {
        "symbolic"
    }

    fn assign(&mut self, req: &AssignRequest<'_>) -> Result<Assignment, NoAchiever> {
        let p = &self.planner;
        let d = p.domain();
        let costs = p.h_add(req.view);
        let mut exclude = req.ancestors.to_vec();
        exclude.push(req.condition);
        let mut best: Option<Assignment> = None;
        for r in 0..d.robots.len() {
            let robot = RobotIdx(r as u16);
            let Some((op, c)) = p.best_achiever(robot, &req.condition, req.view, &costs, &exclude) else {
                continue;
            };
            let busy = req.busy.get(r).copied().unwrap_or(0);
            let total = c.saturating_add(BUSY_PENALTY * busy);
            if best.as_ref().is_none_or(|b| total < b.cost) {
                best = Some(Assignment {
                    robot,
                    action: op.action.clone(),
                    pre: p.ordered_pre(op, req.view, &costs),
                    cost: total,
                    reason: format!(
                        "{} makes {} true at estimated cost {c}{}",
                        d.fmt_action(&op.action),
                        d.fmt_lit(&req.condition),
                        if busy > 0 { format!(" (+{} busy)", BUSY_PENALTY * busy) } else { String::new() }
                    ),
                });
            }
        }
        best.ok_or_else(|| NoAchiever { why: self.explain(req) })
    }
}

impl SymbolicReasoner {
    /// Why nobody can achieve the condition.
    fn explain(&self, req: &AssignRequest<'_>) -> String {
        let p = &self.planner;
        let d = p.domain();
        let c = d.fmt_lit(&req.condition);
        let ops: Vec<_> = p.achievers(&req.condition).collect();
        if ops.is_empty() {
            let kinds: Vec<String> = d.kinds.iter().map(|k| format!("{} ({})", k.name, k.source.display())).collect();
            return format!(
                "no action of any robot has {c} among its effects (libraries: {})",
                kinds.join(", ")
            );
        }
        let costs = p.h_add(req.view);
        let op = ops[0];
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
        let mut why = format!("{c} is made true only by {} action(s) such as {}", ops.len(), d.fmt_action(&op.action));
        if !blocked.is_empty() {
            why += &format!(", which needs {} that no robot can achieve", blocked.join(" and "));
        } else if !cyclic.is_empty() {
            why += &format!(", which needs {} undone (a cycle)", cyclic.join(" and "));
        }
        why
    }
}
