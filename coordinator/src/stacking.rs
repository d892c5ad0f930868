//! Stacked goals: a goal that moves a thing on or in which another goal
//! puts something waits until that is there.
//!
//! COHERENT's "the cup on the tray and the tray on the counter" is two
//! goals, `on(cup, tray)` and `on(tray, counter)`, that the auction may give
//! to two robots. Achieved at once, they undo each other: the arm, fixed on
//! its table, needs the tray brought up to put the book on it, while the dog
//! takes the tray down to the counter, and the team livelocks. Achieved in
//! the order "contents first", the tray carries the cup: one robot puts the
//! cup on the tray where the tray stands, then the tray moves with it (8
//! actions against 12 the other way in our fixture, and no livelock across
//! robots). So Alex holds the carrier's goal back until the goals it waits
//! for hold, and then gives it to the robot that bids best at that time.
//!
//! The rule is structural and checked against the team's actions, not
//! named predicates: goal `g2 = r2(y, z)` waits for goal `g1 = r1(x, y)`
//! (both positive, both binary, `x != z`) when `g1` does not hold yet and
//! every action of the team that can make `g1` false names `x` among its
//! arguments: moving `y` leaves `x` on it, so `g1` survives `g2`. A domain
//! where the carrier drops what is on it (say, an action "tip the tray"
//! that clears it) gets no waiting. Waits that form a cycle are dropped:
//! such goals are planned as before.
//!
//! And the carrier's goal waits only when moving the carrier first makes
//! `g1` dearer: from the state the planner projects after `g2`'s cheapest
//! achiever, `g1` costs more than it does now (the tray taken down to the
//! counter is out of the arm's reach). Where it costs the same (BEHAVIOR's
//! plastic wrap goes over the sandwich wherever the sandwich is), both are
//! given out at once and two robots do them side by side. Bounded: beyond
//! [`MAX_CHECKED`] carriers the wait is kept without the check.

use hbt_planning::{Costs, Planner};
use hbt_protocol::AtomSet;
use hbt_protocol::Literal;
use hbt_protocol::action::holds;

/// At most this many carriers' goals are projected to check that moving
/// the carrier first makes the other goal dearer (each costs a relaxed
/// pass); past it, their waits are kept unchecked.
pub const MAX_CHECKED: usize = 32;

/// For each of `goals`, the indices of the goals it waits for (empty: it is
/// given out at once). Cycles are left in: the caller drops them with
/// [`drop_cycles`] once every rule's waits are in. `costs`: h_add of
/// `state`.
pub fn waits(planner: &Planner, goals: &[Literal], state: &AtomSet, costs: &Costs) -> Vec<Vec<usize>> {
    let binary = |g: &Literal| -> Option<[hbt_protocol::ObjId; 2]> {
        let args: Vec<_> = g.atom.used_args().collect();
        match args[..] {
            [a, b] if g.positive => Some([a, b]),
            _ => None,
        }
    };
    let mut carried: Vec<Option<bool>> = vec![None; goals.len()];
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); goals.len()];
    for (j, g2) in goals.iter().enumerate() {
        let Some([y, z]) = binary(g2) else { continue };
        if holds(state, g2) {
            continue;
        }
        for (i, g1) in goals.iter().enumerate() {
            let Some([x, on]) = binary(g1) else { continue };
            if i == j || on != y || x == z || holds(state, g1) {
                continue;
            }
            let survives = *carried[i].get_or_insert_with(|| {
                planner
                    .all_operators_making(&g1.negated())
                    .iter()
                    .all(|op| op.action.args.contains(&x))
            });
            if survives {
                out[j].push(i);
            }
        }
    }
    // Keep a wait only where moving the carrier first makes what waits on
    // it dearer.
    let mut checked = 0usize;
    for (j, w) in out.iter_mut().enumerate() {
        if w.is_empty() || checked == MAX_CHECKED {
            continue;
        }
        checked += 1;
        let Some((op, _)) = planner.best_any(&goals[j], costs) else {
            continue;
        };
        let after = planner.project(&op, state, costs);
        let costs_after = planner.h_add(&after);
        w.retain(|&i| planner.cost(&costs_after, &after, &goals[i]) > planner.cost(costs, state, &goals[i]));
    }
    out
}

/// Removes every wait of a goal that (through the waits) waits for itself.
pub fn drop_cycles(waits: &mut [Vec<usize>]) {
    let n = waits.len();
    let on_cycle: Vec<bool> = (0..n)
        .map(|start| {
            // Depth-first over the waits, bounded by the goal count.
            let mut seen = vec![false; n];
            let mut stack: Vec<usize> = waits[start].clone();
            while let Some(g) = stack.pop() {
                if g == start {
                    return true;
                }
                if !std::mem::replace(&mut seen[g], true) {
                    stack.extend(waits[g].iter().copied());
                }
            }
            false
        })
        .collect();
    for (g, w) in waits.iter_mut().enumerate() {
        if on_cycle[g] {
            w.clear();
        } else {
            w.retain(|&p| !on_cycle[p]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::drop_cycles;

    #[test]
    fn a_cycle_of_waits_is_dropped_and_what_hangs_off_it_too() {
        // 0 <- 1 <- 2 <- 0 is a cycle; 3 waits for 0 (on the cycle), 4 for 3.
        let mut w = vec![vec![2], vec![0], vec![1], vec![0], vec![3]];
        drop_cycles(&mut w);
        assert_eq!(w, vec![vec![], vec![], vec![], vec![], vec![3]]);
    }

    #[test]
    fn a_chain_of_waits_stays() {
        let mut w = vec![vec![], vec![0], vec![1]];
        drop_cycles(&mut w);
        assert_eq!(w, vec![vec![], vec![0], vec![1]]);
    }
}
