//! Goals in a reasonable order: a goal that achieving another one would
//! undo waits until that one holds.
//!
//! BEHAVIOR's "cook the brisket and put it on the chopping board" is two
//! goals, `cooked(brisket)` and `on(brisket, board)`. Given to two robots
//! (or the second moved to an idle one), they undo each other: the dog puts
//! the brisket on the board while the manipulator, which needs it in the
//! oven, asks for it back, and the team livelocks. Achieved in the order
//! "cooked first", nothing is undone: the brisket leaves the oven cooked
//! and stays cooked. This is Koehler and Hoffmann's *reasonable order*
//! (2000): `g1` comes before `g2` when achieving `g1` from a state where
//! `g2` holds must destroy `g2`.
//!
//! The test is an estimate, made with the planner's projection (see
//! [`hbt_planning::Planner::project`]) rather than read off named
//! predicates: from the team's state, `g2` is achieved the cheapest way
//! (any robot), then `g1` the cheapest way from there; `g2` waits for `g1`
//! when `g2` no longer holds at the end. Pairs that undo each other either
//! way are left alone (the cycle is dropped, as for stacked goals).
//!
//! The same projection shows a goal achieved on the way to another
//! (`frozen(quiche)` puts the quiche in the freezer, which is another
//! goal): that one waits too, so that two robots do not both set about
//! it, one to freeze the quiche and one to put it away, and take it from
//! each other.
//!
//! Bounded on purpose, since a projection costs a relaxed pass over the
//! team's actions: only goals that name a common object (not a robot) are
//! compared, an object named by more than [`MAX_GOALS_PER_OBJECT`] goals
//! (a bin every item goes to) pairs none, and at most [`MAX_PROJECTED`]
//! goals are projected; the rest are given out at once, as before.

use hbt_planning::Planner;
use hbt_protocol::AtomSet;
use hbt_protocol::Literal;
use hbt_protocol::ObjId;
use hbt_protocol::action::holds;
use std::collections::HashMap;

/// Goals naming one object beyond this many are not paired through it.
pub const MAX_GOALS_PER_OBJECT: usize = 8;

/// At most this many goals are projected (each costs a relaxed pass).
pub const MAX_PROJECTED: usize = 64;

/// For each of `goals`, the indices of the goals it waits for: those whose
/// achievement, estimated after its own, would undo it.
pub fn waits(planner: &Planner, goals: &[Literal], state: &AtomSet) -> Vec<Vec<usize>> {
    let d = planner.domain();
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); goals.len()];
    let open: Vec<usize> = (0..goals.len()).filter(|&g| !holds(state, &goals[g])).collect();
    if open.len() < 2 {
        return out;
    }
    // Open goals by the objects they name (robots aside).
    let mut by_object: HashMap<ObjId, Vec<usize>> = HashMap::new();
    for &g in &open {
        let mut named: Vec<ObjId> = goals[g]
            .atom
            .used_args()
            .filter(|&o| d.robot_of_object(o).is_none())
            .collect();
        named.sort_unstable();
        named.dedup();
        for o in named {
            by_object.entry(o).or_default().push(g);
        }
    }
    // Per goal, the other goals it shares an object with.
    let mut partners: Vec<Vec<usize>> = vec![Vec::new(); goals.len()];
    let mut objects: Vec<_> = by_object.into_iter().collect();
    objects.sort_unstable_by_key(|(o, _)| *o);
    for (_, gs) in objects
        .iter()
        .filter(|(_, gs)| gs.len() > 1 && gs.len() <= MAX_GOALS_PER_OBJECT)
    {
        for &a in gs {
            for &b in gs.iter().filter(|&&b| b != a) {
                if !partners[a].contains(&b) {
                    partners[a].push(b);
                }
            }
        }
    }
    let costs = planner.h_add(state);
    // Per goal with partners (at most `MAX_PROJECTED`), the state after it
    // is achieved the cheapest way from now.
    let mut after: Vec<Option<AtomSet>> = vec![None; goals.len()];
    for &g in open
        .iter()
        .filter(|&&g| !partners[g].is_empty())
        .take(MAX_PROJECTED)
    {
        if let Some((op, _)) = planner.best_any(&goals[g], &costs) {
            let s = planner.project(&op, state, &costs);
            if holds(&s, &goals[g]) {
                after[g] = Some(s);
            }
        }
    }
    for &j in &open {
        let Some(after2) = &after[j] else { continue };
        let g2 = goals[j];
        // Achieved on the way: the goal that gets `g2` done as a step of
        // its own goes first (the quiche is put in the freezer to be
        // frozen), so that two robots do not both set about it.
        for &i in &partners[j] {
            if after[i].as_ref().is_some_and(|a| holds(a, &g2)) {
                out[j].push(i);
            }
        }
        // Undone on the way: the goal whose achievement, after `g2`'s,
        // would undo `g2` goes first.
        let costs2 = planner.h_add(after2);
        for &i in &partners[j] {
            let g1 = goals[i];
            if holds(after2, &g1) || out[j].contains(&i) {
                continue;
            }
            let Some((op1, _)) = planner.best_any(&g1, &costs2) else {
                continue;
            };
            let after1 = planner.project(&op1, after2, &costs2);
            if !holds(&after1, &g2) {
                out[j].push(i);
            }
        }
    }
    out
}
