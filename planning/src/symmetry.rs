//! Interchangeable robots: two robots of the same kind that a question
//! cannot tell apart get the same answer, up to their names, so only the
//! first of them needs valuing.
//!
//! Robots `a` and `b` are interchangeable in a state when a renaming that
//! swaps them maps the state onto itself. Standing at the same place, the
//! renaming swaps the two robots only: the same kind and object types, and
//! the same facts about each with the robot's name taken out (of the state
//! and the scenario's fixed facts, and of whatever else the question reads:
//! Alex's protected conditions). Equal such signatures also rule out a fact
//! naming both (it would keep the other's name in one signature and not in
//! the other's), so the swap is a symmetry of the relaxed task: each of
//! `b`'s achievers of a literal that names neither is one of `a`'s with the
//! names swapped, at the same cost. Twenty idle quadrupeds at one dock are
//! one candidate, not twenty.
//!
//! Standing at two places alike, the renaming also swaps the places and
//! the robots standing there, matched one to one. A robot's place is the
//! one object (not a robot) its facts name, where no fact names that
//! object with two robots, no question names it (`fixed`), no named robot's
//! facts name it and the robot's facts name no second such object. Two
//! places are alike when their types, their own facts (place name taken
//! out) and the signatures of the robots there (place name taken out) are
//! the same, which also rules out a fact naming both places. Idle
//! quadrupeds at forty docks, four to a dock, are one candidate then, not
//! forty; a question whose path names any object the renaming moves
//! ([`Twins::moved`]) tells them apart.

use hbt_protocol::atom::MAX_ARITY;
use hbt_protocol::{Atom, AtomSet, ObjId};
use std::borrow::Cow;
use std::collections::HashMap;

/// Stands for the robot itself in its signature.
const SELF: ObjId = ObjId(u16::MAX - 1);
/// Stands for a robot's place in its signature, and for the place itself
/// in the place's own.
const PLACE: ObjId = ObjId(u16::MAX - 2);

/// What the fixed facts say about each robot and object, names taken out
/// (computed once: the scenario's fixed facts do not change).
#[derive(Clone, Debug, Default)]
pub struct StaticSignatures {
    /// Per robot, its fixed facts with its name replaced by [`SELF`].
    of: Vec<Vec<(u8, Atom)>>,
    /// Per object, the fixed facts naming it and no robot, its name
    /// replaced by [`PLACE`].
    place: Vec<Vec<(u8, Atom)>>,
    /// Per robot, the objects (not robots) its fixed facts name.
    objects_of: Vec<Vec<ObjId>>,
    /// Per object, the robots whose fixed facts name it.
    robots_at: Vec<Vec<u16>>,
    /// Per object: a fixed fact names it together with two robots.
    tangled: Vec<bool>,
    /// Per robot: a fixed fact names it together with another robot.
    paired: Vec<bool>,
    /// The robot each object is, if any.
    robots: Vec<Option<u16>>,
}

/// The robot each object is, if any.
pub(crate) fn robot_of_objects(d: &hbt_protocol::Domain) -> Vec<Option<u16>> {
    let mut of = vec![None; d.objects.len()];
    for (i, r) in d.robots.iter().enumerate() {
        of[r.object.0 as usize] = Some(i as u16);
    }
    of
}

/// At most [`MAX_ARITY`] distinct values, without allocating (`parts` runs
/// for every fact of a view, several times a decision).
#[derive(Clone, Copy)]
struct Few<T> {
    items: [T; MAX_ARITY],
    len: usize,
}

impl<T: Copy + PartialEq> Few<T> {
    fn new(fill: T) -> Few<T> {
        Few {
            items: [fill; MAX_ARITY],
            len: 0,
        }
    }

    fn push_unique(&mut self, x: T) {
        if !self.as_slice().contains(&x) {
            self.items[self.len] = x;
            self.len += 1;
        }
    }

    fn as_slice(&self) -> &[T] {
        &self.items[..self.len]
    }
}

/// The distinct robots and the distinct other objects an atom names.
fn parts(atom: &Atom, robots: &[Option<u16>]) -> (Few<u16>, Few<ObjId>) {
    let mut rs = Few::new(0);
    let mut os = Few::new(ObjId::NONE);
    for o in atom.used_args() {
        match robots.get(o.0 as usize) {
            Some(Some(r)) => rs.push_unique(*r),
            _ => os.push_unique(o),
        }
    }
    (rs, os)
}

/// `atom` with `from` replaced by `to`.
fn renamed(mut atom: Atom, from: ObjId, to: ObjId) -> Atom {
    for x in atom.args.iter_mut() {
        if *x == from {
            *x = to;
        }
    }
    atom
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
        of[*r as usize].push((tag, renamed(atom, *o, SELF)));
    }
}

impl StaticSignatures {
    pub fn new(d: &hbt_protocol::Domain, statics: &AtomSet) -> StaticSignatures {
        let robots = robot_of_objects(d);
        let (n, m) = (d.robots.len(), d.objects.len());
        let mut s = StaticSignatures {
            of: vec![Vec::new(); n],
            place: vec![Vec::new(); m],
            objects_of: vec![Vec::new(); n],
            robots_at: vec![Vec::new(); m],
            tangled: vec![false; m],
            paired: vec![false; n],
            robots: robots.clone(),
        };
        for atom in statics.iter() {
            note(&mut s.of, &robots, 0, atom);
            let (rs, os) = parts(&atom, &robots);
            match rs.as_slice() {
                [] => {
                    for o in os.as_slice() {
                        s.place[o.0 as usize].push((0, renamed(atom, *o, PLACE)));
                    }
                }
                [r] => {
                    for o in os.as_slice() {
                        s.objects_of[*r as usize].push(*o);
                        s.robots_at[o.0 as usize].push(*r);
                    }
                }
                _ => {
                    for r in rs.as_slice() {
                        s.paired[*r as usize] = true;
                    }
                    for o in os.as_slice() {
                        s.tangled[o.0 as usize] = true;
                    }
                }
            }
        }
        for v in s.of.iter_mut().chain(s.place.iter_mut()) {
            v.sort_unstable();
        }
        for v in &mut s.objects_of {
            v.sort_unstable();
            v.dedup();
        }
        for v in &mut s.robots_at {
            v.sort_unstable();
            v.dedup();
        }
        s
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

/// The objects `lits` name (robots too: a robot is never a place).
pub fn named_objects<'l>(lits: impl IntoIterator<Item = &'l hbt_protocol::Literal>) -> Vec<ObjId> {
    let mut out: Vec<ObjId> = lits.into_iter().flat_map(|l| l.atom.used_args()).collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// Per robot, the first robot interchangeable with it, and what the
/// renaming between the two moves.
#[derive(Clone, Debug, Default)]
pub struct Twins {
    first: Vec<usize>,
    moved: Vec<Vec<ObjId>>,
}

impl Twins {
    /// Per robot, the first robot interchangeable with it (itself when none
    /// before it is).
    pub fn first(&self) -> &[usize] {
        &self.first
    }

    /// Whether an earlier robot is interchangeable with `r`.
    pub fn is_twin(&self, r: usize) -> bool {
        self.first.get(r).is_some_and(|f| *f != r)
    }

    /// The objects the renaming from `r` to its first twin moves: the two
    /// robots and, where they stand at two places alike, the places and
    /// the robots there. A question whose path names none of them has the
    /// same answer for both, names swapped. Empty for a robot that is its
    /// own first.
    pub fn moved(&self, r: usize) -> &[ObjId] {
        self.moved.get(r).map(Vec::as_slice).unwrap_or(&[])
    }
}

/// A robot's signature: kind, object types, alive, load, its fixed facts
/// and its facts in the view (its name, and its place's, taken out).
type RobotKey<'s, 'v> = (usize, u64, bool, u32, Cow<'s, [(u8, Atom)]>, &'v [(u8, Atom)]);

/// A [`RobotKey`] with its hash, computed once: places and robots are
/// grouped by it several times.
#[derive(PartialEq, Eq, PartialOrd, Ord)]
struct Hashed<'s, 'v>(u64, RobotKey<'s, 'v>);

impl std::hash::Hash for Hashed<'_, '_> {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        h.write_u64(self.0);
    }
}

impl<'s, 'v> Hashed<'s, 'v> {
    fn new(key: RobotKey<'s, 'v>) -> Hashed<'s, 'v> {
        use std::hash::{BuildHasher, BuildHasherDefault, DefaultHasher};
        Hashed(BuildHasherDefault::<DefaultHasher>::default().hash_one(&key), key)
    }
}

/// A place's signature: its types, its fixed facts and its facts in the
/// view (its name taken out), and the signatures of the robots there.
type PlaceKey<'s, 'v, 'k> = (u64, &'s [(u8, Atom)], &'v [(u8, Atom)], Vec<&'k Hashed<'s, 'v>>);

/// The run of `sorted` (by its first field) whose first field is `k`.
fn run_of<K: Ord + Copy, T>(sorted: &[(K, T)], k: K) -> &[(K, T)] {
    let lo = sorted.partition_point(|(x, _)| *x < k);
    let hi = lo + sorted[lo..].partition_point(|(x, _)| *x == k);
    &sorted[lo..hi]
}

/// Per robot, the first robot interchangeable with it in `view` (see the
/// module's doc), with `protected` (conditions relied on, as facts of their
/// own), `load` (each robot's queued work) and `alive` (empty slices: the
/// same for all) telling robots apart too; a robot `named` is only itself,
/// and an object `fixed` (named by the question) is nobody's place.
///
/// One pass over the view into flat lists, sorted: a call costs the view's
/// size, whatever the number of robots and places (Alex asks once per call
/// for help, the estimates once per state).
#[allow(clippy::too_many_arguments)]
pub fn representatives(
    d: &hbt_protocol::Domain,
    statics: &StaticSignatures,
    view: &AtomSet,
    protected: &[hbt_protocol::Literal],
    load: &[u32],
    alive: &[bool],
    named: &[bool],
    fixed: &[ObjId],
) -> Twins {
    let n = d.robots.len();
    let robots = &statics.robots;
    let is_named = |r: usize| named.get(r).copied().unwrap_or(false);
    // (robot, its fact with SELF), (place, its fact with PLACE), (robot,
    // an object its fact names).
    let mut sigs: Vec<(u16, (u8, Atom))> = Vec::new();
    let mut place_facts: Vec<(ObjId, (u8, Atom))> = Vec::new();
    let mut incidence: Vec<(u16, ObjId)> = Vec::new();
    let mut blocked: Vec<bool> = statics.tangled.clone();
    let mut paired: Vec<bool> = statics.paired.clone();
    // Fixed facts are the scenario's, in `statics` already.
    let facts = view.iter().filter(|a| !d.is_static(a.pred)).map(|a| (1u8, a));
    let relied = protected
        .iter()
        .map(|l| (if l.positive { 2u8 } else { 3 }, l.atom));
    for (tag, atom) in facts.chain(relied) {
        let (rs, os) = parts(&atom, robots);
        for r in rs.as_slice() {
            sigs.push((*r, (tag, renamed(atom, d.robots[*r as usize].object, SELF))));
        }
        match rs.as_slice() {
            [] => {
                for o in os.as_slice() {
                    place_facts.push((*o, (tag, renamed(atom, *o, PLACE))));
                }
            }
            [r] => incidence.extend(os.as_slice().iter().map(|o| (*r, *o))),
            _ => {
                for r in rs.as_slice() {
                    paired[*r as usize] = true;
                }
                for o in os.as_slice() {
                    blocked[o.0 as usize] = true;
                }
            }
        }
    }
    for o in fixed {
        if let Some(b) = blocked.get_mut(o.0 as usize) {
            *b = true;
        }
    }
    incidence.sort_unstable();
    incidence.dedup();
    // A place is one robot's only place, and not a named robot's.
    let objects_of = |r: usize| {
        let fixed_ones = statics.objects_of[r].iter().copied();
        fixed_ones.chain(run_of(&incidence, r as u16).iter().map(|(_, o)| *o))
    };
    for (r, &with_robot) in paired.iter().enumerate() {
        let mut free = objects_of(r).filter(|o| !blocked[o.0 as usize]);
        let first = free.next();
        let second = free.find(|o| Some(*o) != first);
        if is_named(r) || with_robot || second.is_some() {
            for o in objects_of(r).collect::<Vec<_>>() {
                blocked[o.0 as usize] = true;
            }
        }
    }
    let place_of: Vec<Option<ObjId>> = (0..n)
        .map(|r| objects_of(r).find(|o| !blocked[o.0 as usize]))
        .collect();
    for (r, f) in sigs.iter_mut() {
        if let Some(p) = place_of[*r as usize] {
            f.1 = renamed(f.1, p, PLACE);
        }
    }
    sigs.sort_unstable();
    sigs.dedup();
    place_facts.sort_unstable();
    place_facts.dedup();
    // Each key reads its run of the facts.
    let sig_facts: Vec<(u8, Atom)> = sigs.iter().map(|(_, f)| *f).collect();
    let own_facts_flat: Vec<(u8, Atom)> = place_facts.iter().map(|(_, f)| *f).collect();
    let run = |r: u16| {
        let lo = sigs.partition_point(|(x, _)| *x < r);
        &sig_facts[lo..lo + sigs[lo..].partition_point(|(x, _)| *x == r)]
    };
    let keys: Vec<Hashed<'_, '_>> = (0..n)
        .map(|r| {
            let robot = &d.robots[r];
            let fixed_facts = statics.of.get(r).map(Vec::as_slice).unwrap_or(&[]);
            let fixed_facts = match place_of[r] {
                Some(p) if statics.objects_of[r].binary_search(&p).is_ok() => {
                    let mut v: Vec<(u8, Atom)> = fixed_facts
                        .iter()
                        .map(|(t, a)| (*t, renamed(*a, p, PLACE)))
                        .collect();
                    v.sort_unstable();
                    Cow::Owned(v)
                }
                _ => Cow::Borrowed(fixed_facts),
            };
            Hashed::new((
                robot.kind,
                d.objects[robot.object.0 as usize].types,
                alive.get(r).copied().unwrap_or(true),
                load.get(r).copied().unwrap_or(0),
                fixed_facts,
                run(r as u16),
            ))
        })
        .collect();
    // Places alike are one class, named by its first place.
    let mut at: Vec<(ObjId, usize)> = place_of
        .iter()
        .enumerate()
        .filter_map(|(r, p)| p.map(|p| (p, r)))
        .collect();
    at.sort_unstable();
    let mut places: Vec<ObjId> = at.iter().map(|(p, _)| *p).collect();
    places.dedup();
    let mut class: HashMap<ObjId, ObjId> = HashMap::new();
    let mut first_place: HashMap<PlaceKey<'_, '_, '_>, ObjId> = HashMap::new();
    for p in places {
        let lo = place_facts.partition_point(|(x, _)| *x < p);
        let own = &own_facts_flat[lo..lo + place_facts[lo..].partition_point(|(x, _)| *x == p)];
        let mut robots_there: Vec<&Hashed<'_, '_>> = run_of(&at, p).iter().map(|(_, r)| &keys[*r]).collect();
        robots_there.sort_unstable();
        let key = (
            d.objects[p.0 as usize].types,
            statics.place[p.0 as usize].as_slice(),
            own,
            robots_there,
        );
        class.insert(p, *first_place.entry(key).or_insert(p));
    }
    let mut first_robot: HashMap<(&Hashed<'_, '_>, Option<ObjId>), usize> = HashMap::new();
    let mut twins = Twins {
        first: (0..n).collect(),
        moved: vec![Vec::new(); n],
    };
    for r in 0..n {
        if is_named(r) {
            continue;
        }
        let a = *first_robot
            .entry((&keys[r], place_of[r].map(|p| class[&p])))
            .or_insert(r);
        if a == r {
            continue;
        }
        twins.first[r] = a;
        let obj = |x: usize| d.robots[x].object;
        let mut moved = vec![obj(a), obj(r)];
        if let (Some(pa), Some(pr)) = (place_of[a], place_of[r])
            && pa != pr
        {
            moved.extend([pa, pr]);
            let there = run_of(&at, pa).iter().chain(run_of(&at, pr));
            moved.extend(there.map(|(_, x)| obj(*x)));
            moved.sort_unstable();
            moved.dedup();
        }
        twins.moved[r] = moved;
    }
    twins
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
