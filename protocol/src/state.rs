//! A set of ground atoms as a dense bitset.
//!
//! The domain gives every possible ground atom a dense index (mixed radix over
//! the objects, see [`crate::domain::Domain::atom_index`]), so membership is one
//! multiply-add and a bit test: the tick engine evaluates a condition in a few
//! nanoseconds, with no hashing.

use crate::atom::{Atom, MAX_ARITY};
use crate::symbols::{ObjId, PredId};
use std::sync::Arc;

/// The shape of the dense index: per predicate, its offset and arity.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AtomIndexer {
    pub(crate) offsets: Vec<u32>,
    pub(crate) arities: Vec<u8>,
    pub(crate) n_objects: u32,
    pub(crate) total: u32,
}

impl AtomIndexer {
    /// Builds the index. Errors when the atom space exceeds `limit` bits.
    pub fn new(arities: &[u8], n_objects: u32, limit: u64) -> Result<AtomIndexer, u64> {
        let mut offsets = Vec::with_capacity(arities.len());
        let mut total: u64 = 0;
        for &a in arities {
            offsets.push(total as u32);
            total += (n_objects as u64).pow(a as u32);
            if total > limit {
                return Err(total);
            }
        }
        Ok(AtomIndexer {
            offsets,
            arities: arities.to_vec(),
            n_objects,
            total: total as u32,
        })
    }

    #[inline]
    pub fn index(&self, atom: &Atom) -> usize {
        let p = atom.pred.0 as usize;
        let n = self.n_objects as usize;
        let mut idx = 0usize;
        for i in 0..self.arities[p] as usize {
            idx = idx * n + atom.args[i].0 as usize;
        }
        self.offsets[p] as usize + idx
    }

    /// The atom at a dense index (inverse of [`AtomIndexer::index`]).
    pub fn atom(&self, index: usize) -> Atom {
        // Every predicate takes at least one slot (n^0 = 1), so offsets are
        // strictly increasing and the search is exact.
        let p = match self.offsets.binary_search(&(index as u32)) {
            Ok(p) => p,
            Err(p) => p - 1,
        };
        let arity = self.arities[p] as usize;
        let mut rest = index - self.offsets[p] as usize;
        let n = self.n_objects as usize;
        let mut args = [ObjId::NONE; MAX_ARITY];
        for i in (0..arity).rev() {
            args[i] = ObjId((rest % n) as u16);
            rest /= n;
        }
        Atom {
            pred: PredId(p as u16),
            args,
        }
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
        let i = self.indexer.index(atom);
        self.words[i >> 6] & (1u64 << (i & 63)) != 0
    }

    pub fn insert(&mut self, atom: &Atom) {
        let i = self.indexer.index(atom);
        self.words[i >> 6] |= 1u64 << (i & 63);
    }

    pub fn remove(&mut self, atom: &Atom) {
        let i = self.indexer.index(atom);
        self.words[i >> 6] &= !(1u64 << (i & 63));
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
        let Some(&arity) = ix.arities.get(pred.0 as usize) else {
            return;
        };
        let arity = arity as usize;
        let n = ix.n_objects as usize;
        let offset = ix.offsets[pred.0 as usize] as usize;
        let agrees = |a: &Atom| (0..arity).all(|i| pattern[i].is_none_or(|o| a.args[i] == o));
        if (0..arity).all(|i| pattern[i].is_some()) {
            let mut args = [ObjId::NONE; MAX_ARITY];
            for (slot, p) in args.iter_mut().zip(pattern).take(arity) {
                *slot = p.expect("given");
            }
            let a = Atom { pred, args };
            if a.args[..arity].iter().all(|o| (o.0 as usize) < n) && self.contains(&a) {
                f(&a);
            }
            return;
        }
        let (start, len) = match pattern[0] {
            Some(first) if arity >= 1 => {
                if first.0 as usize >= n {
                    return;
                }
                let block = n.pow(arity as u32 - 1);
                (offset + first.0 as usize * block, block)
            }
            _ => (offset, n.pow(arity as u32)),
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
