//! Ground atoms and literals: the facts of the world and the conditions of trees.

use crate::symbols::{ObjId, PredId};
use serde::{Deserialize, Serialize};

/// The largest arity a predicate may have. Three covers Table I and COHERENT
/// (`on(x, y)`, `at(robot, place)`) and keeps an atom at 8 bytes, `Copy`, and
/// densely indexable (see [`crate::domain::Domain::atom_index`]).
pub const MAX_ARITY: usize = 3;

/// A ground atom `pred(a, b, c)`; slots past the predicate's arity hold [`ObjId::NONE`].
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Atom {
    pub pred: PredId,
    pub args: [ObjId; MAX_ARITY],
}

impl Atom {
    /// Builds an atom from its arguments; panics on more than [`MAX_ARITY`] (a
    /// programming error: the loader rejects such predicates with a message).
    pub fn new(pred: PredId, args: &[ObjId]) -> Atom {
        assert!(args.len() <= MAX_ARITY, "atom with {} arguments", args.len());
        let mut a = [ObjId::NONE; MAX_ARITY];
        a[..args.len()].copy_from_slice(args);
        Atom { pred, args: a }
    }

    /// The arguments actually used.
    pub fn used_args(&self) -> impl Iterator<Item = ObjId> + '_ {
        self.args.iter().copied().filter(|a| *a != ObjId::NONE)
    }
}

/// A positive or negative literal: `on(bottle, counter)` or `not closed(fridge)`.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Literal {
    pub atom: Atom,
    pub positive: bool,
}

impl Literal {
    pub fn pos(atom: Atom) -> Literal {
        Literal { atom, positive: true }
    }
    pub fn neg(atom: Atom) -> Literal {
        Literal {
            atom,
            positive: false,
        }
    }
    pub fn negated(self) -> Literal {
        Literal {
            atom: self.atom,
            positive: !self.positive,
        }
    }
}
