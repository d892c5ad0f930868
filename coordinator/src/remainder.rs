//! What the requester still has to do once a helper's action is done: the
//! drone that lands with the basket in the dog's room spares the dog a walk
//! there and back, which the helper's own cost does not show. Both
//! reasoners use it: the symbolic one to choose, the LLM's prompt to show.

use crate::reasoner::AssignRequest;
use hbt_planning::{Costs, Operator, Planner};
use hbt_protocol::action::holds;

/// The most the remainder counts: an estimate that finds no way on (the
/// projection is no plan) must not make an achiever look impossible, only
/// late.
pub const REQUESTER_CAP: u32 = 1_000;

/// h_add of the requester's nearest ancestor (the condition its blocked
/// action achieves) from where `op` leaves the world
/// (`Planner::project`), at most [`REQUESTER_CAP`]; `None` at task
/// initialization or with nothing above the condition. `costs` are h_add
/// of `req.view`.
pub fn requester_remainder(
    planner: &Planner,
    req: &AssignRequest<'_>,
    op: &Operator,
    costs: &Costs,
) -> Option<u32> {
    req.requester?;
    let goal = req.ancestors.first()?;
    let after = planner.project(op, req.view, costs);
    Some(
        planner
            .cost(&planner.h_add(&after), &after, goal)
            .min(REQUESTER_CAP),
    )
}

/// A lower bound of [`requester_remainder`] for every achiever of
/// `req.condition`: 1 where the requester's goal (its nearest ancestor)
/// cannot hold where any achiever leaves the world, else 0.
///
/// The goal does not hold in the view, so it holds after the projection
/// only if the achiever or an action of the relaxed plan of its unmet
/// preconditions makes it true. An action of that plan is there to achieve
/// one of the literals the plan walks; were that the goal itself, the
/// achiever would rely on a condition being achieved above and be no
/// candidate (`Planner::relies_on`). So the goal comes true only as a side
/// effect: of an action that makes it true together with a literal some
/// action needs (or the condition). Where no action of the team's
/// libraries does both (compared by predicate and sign), the goal still
/// fails after the projection, and estimating it costs at least one action
/// (every duration is at least 1).
pub fn remainder_lower_bound(planner: &Planner, req: &AssignRequest<'_>) -> u32 {
    let (Some(_), Some(goal)) = (req.requester, req.ancestors.first()) else {
        return 0;
    };
    if holds(req.view, goal) {
        return 0;
    }
    let d = planner.domain();
    let key = |pred: hbt_protocol::PredId, positive: bool| (pred, positive);
    let mut needed = vec![key(req.condition.atom.pred, req.condition.positive)];
    for a in d.kinds.iter().flat_map(|k| &k.actions) {
        for t in a.pre.iter().chain(a.when.iter().flat_map(|w| &w.cond)) {
            needed.push(key(t.atom.pred, t.positive));
        }
    }
    let target = key(goal.atom.pred, goal.positive);
    for a in d.kinds.iter().flat_map(|k| &k.actions) {
        let effects: Vec<(hbt_protocol::PredId, bool)> = a
            .add
            .iter()
            .chain(a.when.iter().flat_map(|w| &w.add))
            .map(|t| key(t.pred, true))
            .chain(
                a.del
                    .iter()
                    .chain(a.when.iter().flat_map(|w| &w.del))
                    .map(|t| key(t.pred, false)),
            )
            .collect();
        for (i, e) in effects.iter().enumerate() {
            if *e == target
                && effects
                    .iter()
                    .enumerate()
                    .any(|(j, o)| j != i && needed.contains(o))
            {
                return 0;
            }
        }
    }
    1
}
