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
//! A goal that holds at the start waits as well when achieving another goal
//! undoes it (the jar is closed, and the sausages go in it; the rag is on
//! its shelf, and it wipes the table): it is achieved again after that one,
//! instead of standing in its way as a goal already passed, which the
//! robot's extension would go around at any price. Not where an equally
//! cheap way of the other keeps it (the oil poured over the pan where it
//! stands, not the pan dipped into the bottle): the goal then stays a goal
//! passed, and the robot's extension takes the way that keeps it. Alex gives a goal held
//! back to the robot that bids best once it may go, right after the goals
//! it waited for in that robot's tree (the jar is closed while the robot is
//! at it).
//!
//! Bounded on purpose, since a projection costs a relaxed pass over the
//! team's actions: only goals that name a common object (not a robot) are
//! compared, where an open goal also names what its cheapest achiever
//! names (the rag it wipes with; not looked up beyond
//! [`MAX_GOALS_WITH_ACHIEVERS`] open goals), an object named by more than
//! [`MAX_GOALS_PER_OBJECT`] goals (a bin every item goes to) pairs none,
//! and at most [`MAX_PROJECTED`] goals are projected; the rest are given
//! out at once, as before.

use hbt_planning::{Costs, Planner};
use hbt_protocol::AtomSet;
use hbt_protocol::Literal;
use hbt_protocol::ObjId;
use hbt_protocol::action::holds;
use std::collections::HashMap;

/// Goals naming one object beyond this many are not paired through it.
pub const MAX_GOALS_PER_OBJECT: usize = 8;

/// At most this many goals are projected (each costs a relaxed pass).
pub const MAX_PROJECTED: usize = 64;

/// Open goals beyond this many are paired by the objects they name alone,
/// not also by their cheapest achiever's (a lookup per goal).
pub const MAX_GOALS_WITH_ACHIEVERS: usize = 1000;

/// Open goals beyond this many are not checked when a held-back goal is
/// about to be given out (see [`undone_after`]).
pub const MAX_CHECKED_AT_RELEASE: usize = 16;

/// Of `others` (goals that do not hold in `state`), those whose cheapest
/// achievement after `g`'s would undo `g`, judged from `state` when `g` is
/// about to be given out. What `g` waited for holds by then and the world
/// has moved: the tupperware is in the freezer now, so putting the pie in
/// it opens the freezer that `closed(freezer)` is to keep closed, which no
/// object the two goals name showed at the start. Empty when there are
/// more than [`MAX_CHECKED_AT_RELEASE`] of them, or when `g` has no
/// achiever (it then waits for nothing more).
pub fn undone_after(planner: &Planner, g: &Literal, others: &[Literal], state: &AtomSet) -> Vec<Literal> {
    if others.is_empty() || others.len() > MAX_CHECKED_AT_RELEASE {
        return Vec::new();
    }
    let costs = planner.h_add(state);
    let after_g = if holds(state, g) {
        state.clone()
    } else {
        let Some((op, _)) = planner.best_any(g, &costs) else {
            return Vec::new();
        };
        let s = planner.project(&op, state, &costs);
        if !holds(&s, g) {
            return Vec::new();
        }
        s
    };
    let costs_g = planner.h_add(&after_g);
    others
        .iter()
        .filter(|h| undone_by(planner, g, &after_g, &costs_g, h))
        .copied()
        .collect()
}

/// For each of `goals`, the indices of the goals it waits for: those whose
/// achievement would undo it, or achieve it on the way. `costs`: h_add of
/// `state` (task initialization has it already).
pub fn waits(planner: &Planner, goals: &[Literal], state: &AtomSet, costs: &Costs) -> Vec<Vec<usize>> {
    let d = planner.domain();
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); goals.len()];
    let is_open: Vec<bool> = goals.iter().map(|g| !holds(state, g)).collect();
    let open: Vec<usize> = (0..goals.len()).filter(|&g| is_open[g]).collect();
    if open.is_empty() || goals.len() < 2 {
        return out;
    }
    // The cheapest achiever of each open goal (any robot), while there are
    // not too many.
    let mut best: Vec<Option<hbt_planning::Operator>> = vec![None; goals.len()];
    if open.len() <= MAX_GOALS_WITH_ACHIEVERS {
        for &g in &open {
            best[g] = planner.best_any(&goals[g], costs).map(|(op, _)| op);
        }
    }
    // Goals by the objects they name (robots aside); an open goal also by
    // those its cheapest achiever names (the rag that wipes the table, whose
    // own goal is to be back on the shelf).
    let mut by_object: HashMap<ObjId, Vec<usize>> = HashMap::new();
    for g in 0..goals.len() {
        let mut named: Vec<ObjId> = goals[g].atom.used_args().collect();
        if let Some(op) = &best[g] {
            named.extend(op.action.args.iter().copied());
        }
        named.retain(|&o| d.robot_of_object(o).is_none());
        named.sort_unstable();
        named.dedup();
        for o in named {
            by_object.entry(o).or_default().push(g);
        }
    }
    // Per goal, the open goals it shares an object with.
    let mut partners: Vec<Vec<usize>> = vec![Vec::new(); goals.len()];
    let mut objects: Vec<_> = by_object.into_iter().collect();
    objects.sort_unstable_by_key(|(o, _)| *o);
    for (_, gs) in objects
        .iter()
        .filter(|(_, gs)| gs.len() > 1 && gs.len() <= MAX_GOALS_PER_OBJECT)
    {
        for &a in gs {
            for &b in gs.iter().filter(|&&b| b != a && is_open[b]) {
                if !partners[a].contains(&b) {
                    partners[a].push(b);
                }
            }
        }
    }
    // Per open goal that is some goal's partner (at most `MAX_PROJECTED`),
    // the state after it is achieved the cheapest way from now.
    let mut wanted = vec![false; goals.len()];
    for p in &partners {
        for &i in p {
            wanted[i] = true;
        }
    }
    let mut after: Vec<Option<AtomSet>> = vec![None; goals.len()];
    for &g in open.iter().filter(|&&g| wanted[g]).take(MAX_PROJECTED) {
        let op = match &best[g] {
            Some(op) => Some(op.clone()),
            None => planner.best_any(&goals[g], costs).map(|(op, _)| op),
        };
        if let Some(op) = op {
            let s = planner.project(&op, state, costs);
            if holds(&s, &goals[g]) {
                after[g] = Some(s);
            }
        }
    }
    let mut projected = 0usize;
    for j in 0..goals.len() {
        if partners[j].is_empty() {
            continue;
        }
        let g2 = goals[j];
        if !is_open[j] {
            // Holds now, and the other goal's achievement undoes it (the
            // rag on its shelf, taken to wipe the table): it is achieved
            // again after that one, not kept in the way of it.
            for &i in &partners[j] {
                if after[i].as_ref().is_some_and(|a| !holds(a, &g2))
                    && !kept_by_a_cheapest_way(planner, &goals[i], &g2, state, costs)
                {
                    out[j].push(i);
                }
            }
            continue;
        }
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
        let Some(after2) = &after[j] else { continue };
        if projected == MAX_PROJECTED {
            continue;
        }
        projected += 1;
        let costs2 = planner.h_add(after2);
        for &i in &partners[j] {
            if !out[j].contains(&i) && undone_by(planner, &g2, after2, &costs2, &goals[i]) {
                out[j].push(i);
            }
        }
    }
    out
}

/// Achievers of a goal looked at, at most, for one that keeps a goal
/// holding (see [`kept_by_a_cheapest_way`]).
const MAX_ACHIEVERS_LOOKED_AT: usize = 64;

/// Whether some achiever of `h` (any robot's) as cheap as its cheapest
/// keeps `g` (which holds in `state`) holding, projected from `state`.
/// The lens is on the camera and to be covered with disinfectant: dipped
/// into the bottle it must come off the camera, but the bottle poured over
/// it where it is costs the same and leaves it there; the lens then does
/// not wait to be put back, and stays a goal passed, which the robot's
/// extension keeps. Looks at the first [`MAX_ACHIEVERS_LOOKED_AT`]
/// achievers only.
fn kept_by_a_cheapest_way(
    planner: &Planner,
    h: &Literal,
    g: &Literal,
    state: &AtomSet,
    costs: &Costs,
) -> bool {
    let Some((_, least)) = planner.best_any(h, costs) else {
        return false;
    };
    let (mut looked, mut kept) = (0usize, false);
    planner.for_each_operator_making(h, &mut |op| {
        looked += 1;
        if planner.op_cost(&op, state, costs) <= least {
            let s = planner.project(&op, state, costs);
            kept = holds(&s, h) && holds(&s, g);
        }
        !kept && looked < MAX_ACHIEVERS_LOOKED_AT
    });
    kept
}

/// Whether achieving `h` the cheapest way from `after_g` (a state where `g`
/// holds, `costs_g` its h_add) would undo `g`; false where `h` holds there
/// already or has no achiever.
fn undone_by(planner: &Planner, g: &Literal, after_g: &AtomSet, costs_g: &Costs, h: &Literal) -> bool {
    !holds(after_g, h)
        && planner
            .best_any(h, costs_g)
            .is_some_and(|(op, _)| !holds(&planner.project(&op, after_g, costs_g), g))
}
