//! What the requester still has to do once a helper's action is done: the
//! drone that lands with the basket in the dog's room spares the dog a walk
//! there and back, which the helper's own cost does not show. Both
//! reasoners use it: the symbolic one to choose, the LLM's prompt to show.

use crate::reasoner::AssignRequest;
use hbt_planning::{Costs, Operator, Planner};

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
