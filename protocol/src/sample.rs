//! Trees and beliefs of a known shape, for benchmarks and tests: a flat
//! Sequence of conditions, and a Sequence of the expansions local extension
//! builds (`Fallback(c, Sequence(pre...))`), over a belief where `p(k)` holds
//! for even `k` only.

use crate::state::AtomIndexer;
use crate::tree::{IdAllocator, NodeTag};
use crate::{Atom, AtomSet, Literal, NodeId, NodeKind, ObjId, PredId, RobotIdx, Subtree, Tree};
use std::sync::Arc;

/// How many objects the sample belief knows (`p(0)` to `p(63)`).
pub const OBJECTS: u16 = 64;

/// The condition `p(k mod 64)`.
pub fn condition(ids: &mut IdAllocator, k: u16) -> Subtree {
    Subtree::leaf(
        ids.node(),
        NodeKind::Condition(Literal::pos(Atom::new(PredId(0), &[ObjId(k % OBJECTS)]))),
    )
}

/// A composite node.
pub fn composite(ids: &mut IdAllocator, kind: NodeKind, children: Vec<Subtree>) -> Subtree {
    Subtree {
        id: ids.node(),
        kind,
        tag: NodeTag::None,
        children,
    }
}

/// `p(k)` holds for even `k`, not for odd.
pub fn belief() -> AtomSet {
    let indexer = AtomIndexer::new(&[1], u32::from(OBJECTS), 1 << 20).expect("a small domain");
    let mut s = AtomSet::new(Arc::new(indexer));
    for k in (0..OBJECTS).step_by(2) {
        s.insert(&Atom::new(PredId(0), &[ObjId(k)]));
    }
    s
}

fn rooted(children: Vec<Subtree>) -> Tree {
    let root = Subtree {
        id: NodeId::ROOT,
        kind: NodeKind::Sequence,
        tag: NodeTag::None,
        children,
    };
    Tree::from_snapshot(1, &root).expect("a well-formed sample tree")
}

/// A root Sequence of `n` conditions that hold: `n + 1` nodes, all visited.
pub fn flat(n: u16) -> Tree {
    let mut ids = IdAllocator::robot(RobotIdx(0));
    rooted((0..n).map(|i| condition(&mut ids, 2 * i)).collect())
}

/// `n` expansions `Fallback(false, Sequence(true x 5))` under the root:
/// `8n + 1` nodes of every composite kind the extensions build, all visited
/// (125 give 1001).
pub fn expansions(n: u16) -> Tree {
    let mut ids = IdAllocator::robot(RobotIdx(0));
    let children = (0..n)
        .map(|i| {
            let failing = condition(&mut ids, 2 * i + 1);
            let pre = (0..5).map(|j| condition(&mut ids, 2 * (i + j))).collect();
            let seq = composite(&mut ids, NodeKind::Sequence, pre);
            composite(&mut ids, NodeKind::Fallback, vec![failing, seq])
        })
        .collect();
    rooted(children)
}
