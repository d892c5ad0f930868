//! Where an achiever leaves the world: an estimate of the state after a
//! helper has achieved a condition, so that Alex can weigh what the
//! requester still has to do from there (the drone that lands with the
//! basket in the dog's room spares the dog a walk there and back).

use super::{Costs, Operator, Planner};
use hbt_protocol::action::holds;
use hbt_protocol::state::AtomSet;

impl Planner {
    /// The state after `op` from `state`, estimated: the relaxed plan of
    /// each unmet precondition applied deepest step first (so the basket is
    /// in the room the drone flew to), the preconditions then made to hold,
    /// then `op`'s action with its conditional effects evaluated there.
    ///
    /// An estimate, not a plan: the relaxed plan's order is not checked and
    /// its actions' preconditions are not made to hold; it answers "which
    /// room does the thing end up in", not "is this reachable".
    pub fn project(&self, op: &Operator, state: &AtomSet, costs: &Costs) -> AtomSet {
        debug_assert!(costs.state() == state, "costs of another state");
        let d = self.domain();
        let mut s = state.clone();
        for p in op.pre.iter().filter(|p| !holds(state, p)) {
            for a in self.relaxed_plan_actions(p, state, costs).iter().rev() {
                a.apply(d, &mut s);
            }
        }
        for p in &op.pre {
            if p.positive {
                s.insert(&p.atom);
            } else {
                s.remove(&p.atom);
            }
        }
        op.action.apply(d, &mut s);
        s
    }
}
