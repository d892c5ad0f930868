//! Interchangeable robots: two robots of the same kind that a question
//! cannot tell apart get the same answer, up to their names, so only the
//! first of them needs valuing.
//!
//! Robots `a` and `b` are interchangeable in a state when swapping them
//! maps the state onto itself: the same kind and object types, and the same
//! facts about each with the robot's name taken out (of the state and the
//! scenario's fixed facts, and of whatever else the question reads: Alex's
//! protected conditions). Equal such signatures also rule out a fact naming
//! both (it would keep the other's name in one signature and not in the
//! other's), so the swap is a symmetry of the relaxed task: each of `b`'s
//! achievers of a literal that names neither is one of `a`'s with the names
//! swapped, at the same cost. Twenty idle quadrupeds at one dock are one
//! candidate, not twenty: an idle robot more does not make an estimate or
//! a decision slower.

use hbt_protocol::{Atom, AtomSet, ObjId};
use std::collections::HashMap;

/// Stands for the robot itself in its signature.
const SELF: ObjId = ObjId(u16::MAX - 1);

/// Each robot's fixed facts with its name taken out (computed once: the
/// scenario's fixed facts do not change).
#[derive(Clone, Debug, Default)]
pub struct StaticSignatures {
    of: Vec<Vec<(u8, Atom)>>,
}

/// The robot each object is, if any.
pub(crate) fn robot_of_objects(d: &hbt_protocol::Domain) -> Vec<Option<u16>> {
    let mut of = vec![None; d.objects.len()];
    for (i, r) in d.robots.iter().enumerate() {
        of[r.object.0 as usize] = Some(i as u16);
    }
    of
}

/// Adds `atom`, tagged `tag`, to the signature of every robot it names
/// (with that robot's name replaced by [`SELF`]).
fn note(of: &mut [Vec<(u8, Atom)>], robots: &[Option<u16>], tag: u8, atom: Atom) {
    for (k, o) in atom.args.iter().enumerate() {
        if *o == ObjId::NONE {
            continue;
        }
        let Some(Some(r)) = robots.get(o.0 as usize) else {
            continue;
        };
        // Once per robot, even where it is named twice.
        if atom.args[..k].contains(o) {
            continue;
        }
        let mut a = atom;
        for x in a.args.iter_mut() {
            if x == o {
                *x = SELF;
            }
        }
        of[*r as usize].push((tag, a));
    }
}

impl StaticSignatures {
    pub fn new(d: &hbt_protocol::Domain, statics: &AtomSet) -> StaticSignatures {
        let robots = robot_of_objects(d);
        let mut of = vec![Vec::new(); d.robots.len()];
        for atom in statics.iter() {
            note(&mut of, &robots, 0, atom);
        }
        for s in &mut of {
            s.sort_unstable();
        }
        StaticSignatures { of }
    }
}

/// Per robot, whether `lits` name it.
pub fn named_robots<'l>(
    d: &hbt_protocol::Domain,
    lits: impl IntoIterator<Item = &'l hbt_protocol::Literal>,
) -> Vec<bool> {
    let robots = robot_of_objects(d);
    let mut named = vec![false; d.robots.len()];
    for l in lits {
        for o in l.atom.used_args() {
            if let Some(Some(r)) = robots.get(o.0 as usize) {
                named[*r as usize] = true;
            }
        }
    }
    named
}

/// Per robot, the first robot interchangeable with it (itself when none
/// before it is) in `view`, with `protected` (conditions relied on, as
/// facts of their own), `load` (each robot's queued work) and `alive` (empty
/// slices: the same for all) telling robots apart too; a robot `named` is
/// only itself.
pub fn representatives(
    d: &hbt_protocol::Domain,
    statics: &StaticSignatures,
    view: &AtomSet,
    protected: &[hbt_protocol::Literal],
    load: &[u32],
    alive: &[bool],
    named: &[bool],
) -> Vec<usize> {
    let n = d.robots.len();
    let robots = robot_of_objects(d);
    let mut of: Vec<Vec<(u8, Atom)>> = vec![Vec::new(); n];
    for atom in view.iter() {
        note(&mut of, &robots, 1, atom);
    }
    for l in protected {
        note(&mut of, &robots, if l.positive { 2 } else { 3 }, l.atom);
    }
    type Key<'s> = (usize, u64, bool, u32, &'s [(u8, Atom)], Vec<(u8, Atom)>);
    let mut first: HashMap<Key<'_>, usize> = HashMap::new();
    let mut rep: Vec<usize> = (0..n).collect();
    for r in 0..n {
        if named.get(r).copied().unwrap_or(false) {
            continue;
        }
        let mut sig = std::mem::take(&mut of[r]);
        sig.sort_unstable();
        sig.dedup();
        let robot = &d.robots[r];
        let key = (
            robot.kind,
            d.objects[robot.object.0 as usize].types,
            alive.get(r).copied().unwrap_or(true),
            load.get(r).copied().unwrap_or(0),
            statics.of[r].as_slice(),
            sig,
        );
        rep[r] = *first.entry(key).or_insert(r);
    }
    rep
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn self_replaces_the_robot_once_per_fact() {
        let robots = vec![Some(0), None, Some(1)];
        let mut of = vec![Vec::new(); 2];
        let a = Atom::new(hbt_protocol::PredId(0), &[ObjId(0), ObjId(1)]);
        note(&mut of, &robots, 1, a);
        let b = Atom::new(hbt_protocol::PredId(0), &[ObjId(2), ObjId(1)]);
        note(&mut of, &robots, 1, b);
        assert_eq!(of[0], of[1], "the same fact but for the robot's name");
        let both = Atom::new(hbt_protocol::PredId(1), &[ObjId(0), ObjId(2)]);
        note(&mut of, &robots, 1, both);
        assert_ne!(of[0], of[1], "a fact naming both tells them apart");
    }
}
