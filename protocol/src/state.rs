//! A set of ground atoms as a dense bitset.
//!
//! The domain gives every possible ground atom a dense index, so membership
//! is a few multiply-adds and a bit test: the tick engine evaluates a
//! condition in a few nanoseconds, with no hashing.
//!
//! The index is typed: each argument of a predicate ranges over the objects
//! that can stand there (its declared type, and whatever the actions'
//! parameters bind there), not over every object. `on(item, place)` in a
//! warehouse of 5000 items and 1000 places is 5 million bits, not the 49
//! million of 7000 objects squared; a set of 1000 robots' facts is a few
//! megabytes, not a few hundred (see docs/decisions/0028).

use crate::atom::{Atom, MAX_ARITY};
use crate::symbols::{ObjId, PredId};
use std::collections::HashMap;
use std::sync::Arc;

/// Not an object of a slot.
const ABSENT: u32 = u32::MAX;

/// The objects that can stand at one argument of one predicate.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Slot {
    /// Per object, its number in this slot ([`ABSENT`]: cannot stand here).
    local: Vec<u32>,
    /// Per number, the object.
    objects: Vec<ObjId>,
}

impl Slot {
    /// The slot of `objects`, sorted and each once.
    fn new(n_objects: u32, objects: &[ObjId]) -> Slot {
        let mut local = vec![ABSENT; n_objects as usize];
        for (i, o) in objects.iter().enumerate() {
            local[o.0 as usize] = i as u32;
        }
        Slot {
            local,
            objects: objects.to_vec(),
        }
    }

    #[inline]
    fn local(&self, o: ObjId) -> Option<usize> {
        match self.local.get(o.0 as usize) {
            Some(&l) if l != ABSENT => Some(l as usize),
            _ => None,
        }
    }
}

/// One predicate's part of the index: where it starts, and per argument
/// the slot it ranges over.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Shape {
    offset: u32,
    arity: u8,
    slots: [u16; MAX_ARITY],
}

/// The shape of the dense index: per predicate, its offset and the objects
/// each argument ranges over.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AtomIndexer {
    shapes: Vec<Shape>,
    /// The predicates' offsets, for [`AtomIndexer::atom`]'s search.
    offsets: Vec<u32>,
    slots: Vec<Slot>,
    total: u32,
}

impl AtomIndexer {
    /// An index where every object may stand at every argument.
    /// Errors with the number of atoms when there are more than `limit`.
    pub fn new(arities: &[u8], n_objects: u32, limit: u64) -> Result<AtomIndexer, u64> {
        let all: Vec<ObjId> = (0..n_objects).map(|o| ObjId(o as u16)).collect();
        let args: Vec<Vec<Vec<ObjId>>> = arities.iter().map(|&a| vec![all.clone(); a as usize]).collect();
        AtomIndexer::typed(n_objects, &args, limit)
    }

    /// An index where argument `i` of predicate `p` ranges over
    /// `args[p][i]`. Errors with the number of atoms when there are more
    /// than `limit`.
    pub fn typed(n_objects: u32, args: &[Vec<Vec<ObjId>>], limit: u64) -> Result<AtomIndexer, u64> {
        let mut slots: Vec<Slot> = Vec::new();
        let mut known: HashMap<Vec<ObjId>, u16> = HashMap::new();
        let mut shapes = Vec::with_capacity(args.len());
        let mut offsets = Vec::with_capacity(args.len());
        let mut total: u64 = 0;
        for pred in args {
            let mut shape = Shape {
                offset: total as u32,
                arity: pred.len() as u8,
                slots: [0; MAX_ARITY],
            };
            let mut size: u64 = 1;
            for (i, objects) in pred.iter().enumerate() {
                let mut key = objects.clone();
                key.sort_unstable();
                key.dedup();
                let id = *known.entry(key).or_insert_with_key(|k| {
                    slots.push(Slot::new(n_objects, k));
                    (slots.len() - 1) as u16
                });
                shape.slots[i] = id;
                size = size.saturating_mul(slots[id as usize].objects.len() as u64);
            }
            offsets.push(shape.offset);
            shapes.push(shape);
            // Every predicate takes at least one slot (an empty product is
            // 1), so offsets strictly increase and `atom`'s search is exact.
            total = total.saturating_add(size.max(1));
            if total > limit {
                return Err(total);
            }
        }
        Ok(AtomIndexer {
            shapes,
            offsets,
            slots,
            total: total as u32,
        })
    }

    /// The atom's index; `None` when an argument cannot stand where it is
    /// (the atom is never true).
    #[inline]
    pub fn index(&self, atom: &Atom) -> Option<usize> {
        let shape = self.shapes.get(atom.pred.0 as usize)?;
        let mut idx = 0usize;
        for i in 0..shape.arity as usize {
            let slot = &self.slots[shape.slots[i] as usize];
            idx = idx * slot.objects.len() + slot.local(atom.args[i])?;
        }
        Some(shape.offset as usize + idx)
    }

    /// The atom at an index (inverse of [`AtomIndexer::index`]).
    pub fn atom(&self, index: usize) -> Atom {
        let p = match self.offsets.binary_search(&(index as u32)) {
            Ok(p) => p,
            Err(p) => p - 1,
        };
        let shape = &self.shapes[p];
        let mut rest = index - shape.offset as usize;
        let mut args = [ObjId::NONE; MAX_ARITY];
        for i in (0..shape.arity as usize).rev() {
            let slot = &self.slots[shape.slots[i] as usize];
            let n = slot.objects.len();
            args[i] = slot.objects[rest % n];
            rest /= n;
        }
        Atom {
            pred: PredId(p as u16),
            args,
        }
    }

    /// How many objects argument `i` of `pred` ranges over.
    fn size(&self, shape: &Shape, i: usize) -> usize {
        self.slots[shape.slots[i] as usize].objects.len()
    }

    pub fn len(&self) -> usize {
        self.total as usize
    }

    pub fn is_empty(&self) -> bool {
        self.total == 0
    }
}

/// A set of ground atoms. Equal sets hash equally (the words alone are
/// hashed: sets of one domain share the indexer).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AtomSet {
    indexer: Arc<AtomIndexer>,
    words: Vec<u64>,
}

impl AtomSet {
    pub fn new(indexer: Arc<AtomIndexer>) -> AtomSet {
        let words = vec![0; indexer.len().div_ceil(64)];
        AtomSet { indexer, words }
    }

    #[inline]
    pub fn contains(&self, atom: &Atom) -> bool {
        match self.indexer.index(atom) {
            Some(i) => self.words[i >> 6] & (1u64 << (i & 63)) != 0,
            None => false,
        }
    }

    /// Adds `atom`. Every atom an action or the scenario can make has an
    /// index (the domain checks what comes from outside with
    /// [`crate::Domain::is_valid_atom`]); one without is a bug, and panics.
    pub fn insert(&mut self, atom: &Atom) {
        let Some(i) = self.indexer.index(atom) else {
            panic!("{atom:?} has no place in the atom index: an argument of a type its predicate never takes")
        };
        self.words[i >> 6] |= 1u64 << (i & 63);
    }

    pub fn remove(&mut self, atom: &Atom) {
        if let Some(i) = self.indexer.index(atom) {
            self.words[i >> 6] &= !(1u64 << (i & 63));
        }
    }

    pub fn set(&mut self, atom: &Atom, value: bool) {
        if value {
            self.insert(atom)
        } else {
            self.remove(atom)
        }
    }

    /// Every atom in the set, in index order.
    pub fn iter(&self) -> impl Iterator<Item = Atom> + '_ {
        self.words.iter().enumerate().flat_map(move |(w, &bits)| {
            let mut bits = bits;
            std::iter::from_fn(move || {
                if bits == 0 {
                    return None;
                }
                let b = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                Some(self.indexer.atom(w * 64 + b))
            })
        })
    }

    pub fn len(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Calls `f` with every atom of predicate `pred` in the set whose
    /// arguments agree with `pattern` (`Some(o)`: that object; `None`: any).
    /// With the first argument given, only that argument's block of the
    /// index is read; otherwise the predicate's whole range, a word at a time.
    pub fn for_each_match(
        &self,
        pred: PredId,
        pattern: [Option<ObjId>; MAX_ARITY],
        f: &mut dyn FnMut(&Atom),
    ) {
        let ix = &self.indexer;
        let Some(shape) = ix.shapes.get(pred.0 as usize) else {
            return;
        };
        let arity = shape.arity as usize;
        let agrees = |a: &Atom| (0..arity).all(|i| pattern[i].is_none_or(|o| a.args[i] == o));
        if (0..arity).all(|i| pattern[i].is_some()) {
            let mut args = [ObjId::NONE; MAX_ARITY];
            for (slot, p) in args.iter_mut().zip(pattern).take(arity) {
                *slot = p.expect("given");
            }
            let a = Atom { pred, args };
            if self.contains(&a) {
                f(&a);
            }
            return;
        }
        let offset = shape.offset as usize;
        let all: usize = (0..arity).map(|i| ix.size(shape, i)).product();
        let (start, len) = match pattern[0] {
            Some(first) if arity >= 1 => {
                let Some(l) = ix.slots[shape.slots[0] as usize].local(first) else {
                    return;
                };
                let block = all / ix.size(shape, 0);
                (offset + l * block, block)
            }
            _ => (offset, all),
        };
        let end = start + len;
        let mut i = start;
        while i < end {
            let w = self.words[i >> 6] >> (i & 63);
            if w == 0 {
                i = (i | 63) + 1;
                continue;
            }
            i += w.trailing_zeros() as usize;
            if i >= end {
                break;
            }
            let a = ix.atom(i);
            if agrees(&a) {
                f(&a);
            }
            i += 1;
        }
    }

    pub fn is_empty(&self) -> bool {
        self.words.iter().all(|w| *w == 0)
    }

    /// A 64-bit fingerprint of the set (FNV-1a over the words), for livelock
    /// detection: equal sets give equal fingerprints.
    pub fn fingerprint(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for w in &self.words {
            h ^= *w;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        h
    }

    pub fn indexer(&self) -> &Arc<AtomIndexer> {
        &self.indexer
    }
}

impl std::hash::Hash for AtomSet {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.words.hash(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn o(k: u16) -> ObjId {
        ObjId(k)
    }

    /// `at(robot, place)` over robots 0-1 and places 2-4, `ready(robot)`:
    /// 6 + 2 atoms, each with its own index, found again from it; an atom
    /// naming a place as the robot has no index and is never contained.
    #[test]
    fn a_typed_index_numbers_only_what_can_stand_there() {
        let robots = vec![o(0), o(1)];
        let places = vec![o(4), o(2), o(3)];
        let ix = AtomIndexer::typed(5, &[vec![robots.clone(), places], vec![robots]], 1 << 10).unwrap();
        assert_eq!(ix.len(), 8);
        let mut seen = std::collections::HashSet::new();
        for r in 0..2 {
            for p in 2..5 {
                let a = Atom::new(PredId(0), &[o(r), o(p)]);
                let i = ix.index(&a).expect("well typed");
                assert!(seen.insert(i));
                assert_eq!(ix.atom(i), a);
            }
            let a = Atom::new(PredId(1), &[o(r)]);
            assert_eq!(ix.atom(ix.index(&a).unwrap()), a);
        }
        let wrong = Atom::new(PredId(0), &[o(2), o(3)]);
        assert_eq!(ix.index(&wrong), None);
        let mut s = AtomSet::new(Arc::new(ix));
        assert!(!s.contains(&wrong));
        s.remove(&wrong);
        s.insert(&Atom::new(PredId(0), &[o(1), o(3)]));
        s.insert(&Atom::new(PredId(0), &[o(0), o(4)]));
        s.insert(&Atom::new(PredId(1), &[o(1)]));
        // In index order: predicate, then arguments by object.
        let all: Vec<Atom> = s.iter().collect();
        assert_eq!(
            all,
            vec![
                Atom::new(PredId(0), &[o(0), o(4)]),
                Atom::new(PredId(0), &[o(1), o(3)]),
                Atom::new(PredId(1), &[o(1)]),
            ]
        );
        let mut found = Vec::new();
        s.for_each_match(PredId(0), [Some(o(1)), None, None], &mut |a| found.push(*a));
        assert_eq!(found, vec![Atom::new(PredId(0), &[o(1), o(3)])]);
        found.clear();
        s.for_each_match(PredId(0), [Some(o(3)), None, None], &mut |a| found.push(*a));
        assert!(found.is_empty(), "a place never stands where a robot does");
        found.clear();
        s.for_each_match(PredId(0), [None, Some(o(4)), None], &mut |a| found.push(*a));
        assert_eq!(found, vec![Atom::new(PredId(0), &[o(0), o(4)])]);
    }

    /// The limit counts typed atoms: 1000 robots at 1000 places is a
    /// million, not (2000 objects)^2.
    #[test]
    fn the_limit_counts_typed_atoms() {
        let robots: Vec<ObjId> = (0..1000).map(o).collect();
        let places: Vec<ObjId> = (1000..2000).map(o).collect();
        assert!(AtomIndexer::typed(2000, &[vec![robots.clone(), places.clone()]], 1_000_000).is_ok());
        assert_eq!(AtomIndexer::new(&[2], 2000, 1_000_000), Err(4_000_000));
    }
}
