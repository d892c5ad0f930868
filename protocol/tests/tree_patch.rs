//! Patch application: replace, insert, remove; stale versions, unknown nodes,
//! duplicate patches and duplicate node ids are refused and change nothing.

mod common;
use hbt_protocol::ObjId;
use hbt_protocol::tree::{IdAllocator, NodeTag};
use hbt_protocol::{
    Atom, Literal, NodeId, NodeKind, Patch, PatchError, PatchId, PatchOp, PredId, Subtree, Tree,
};

fn cond(id: u64, n: u16) -> Subtree {
    Subtree::leaf(
        NodeId(id),
        NodeKind::Condition(Literal::pos(Atom::new(PredId(0), &[ObjId(n), ObjId(0)]))),
    )
}

fn patch(id: u64, base: u64, ops: Vec<PatchOp>) -> Patch {
    Patch {
        id: PatchId(id),
        base_version: base,
        ops,
    }
}

fn tree_with_two() -> Tree {
    let mut t = Tree::new();
    t.apply(&patch(
        1,
        0,
        vec![
            PatchOp::Insert {
                parent: NodeId::ROOT,
                index: 0,
                subtree: cond(10, 1),
            },
            PatchOp::Insert {
                parent: NodeId::ROOT,
                index: 1,
                subtree: cond(11, 2),
            },
        ],
    ))
    .unwrap();
    t
}

fn ids(t: &Tree) -> Vec<u64> {
    t.preorder().into_iter().map(|s| t.slot(s).id.0).collect()
}

#[test]
fn insert_replace_remove() {
    let mut t = tree_with_two();
    assert_eq!(t.version(), 1);
    assert_eq!(ids(&t), vec![0, 10, 11]);
    let sub = Subtree {
        id: NodeId(20),
        kind: NodeKind::Fallback,
        tag: NodeTag::None,
        children: vec![cond(21, 3), cond(22, 4)],
    };
    let applied = t
        .apply(&patch(
            2,
            1,
            vec![PatchOp::Replace {
                target: NodeId(10),
                subtree: sub,
            }],
        ))
        .unwrap();
    assert_eq!(applied.removed, vec![NodeId(10)]);
    assert_eq!(ids(&t), vec![0, 20, 21, 22, 11]);
    let applied = t
        .apply(&patch(3, 2, vec![PatchOp::Remove { target: NodeId(20) }]))
        .unwrap();
    assert_eq!(applied.removed.len(), 3);
    assert_eq!(ids(&t), vec![0, 11]);
    assert_eq!(t.version(), 3);
    assert_eq!(t.len(), 2);
    // Snapshots round-trip.
    let back = Tree::from_snapshot(t.version(), &t.snapshot()).unwrap();
    assert_eq!(back.snapshot(), t.snapshot());
}

#[test]
fn stale_version_is_refused_and_changes_nothing() {
    let mut t = tree_with_two();
    let before = t.snapshot();
    let e = t
        .apply(&patch(2, 0, vec![PatchOp::Remove { target: NodeId(10) }]))
        .unwrap_err();
    assert_eq!(
        e,
        PatchError::Stale {
            patch: PatchId(2),
            base: 0,
            current: 1
        }
    );
    assert_eq!(t.snapshot(), before);
    assert_eq!(t.version(), 1);
}

#[test]
fn unknown_node_is_refused_atomically() {
    let mut t = tree_with_two();
    let before = t.snapshot();
    // The first op is fine, the second names no node: nothing at all applies.
    let e = t
        .apply(&patch(
            2,
            1,
            vec![
                PatchOp::Remove { target: NodeId(10) },
                PatchOp::Remove { target: NodeId(99) },
            ],
        ))
        .unwrap_err();
    assert_eq!(e, PatchError::UnknownNode(NodeId(99)));
    assert_eq!(t.snapshot(), before);
}

#[test]
fn duplicate_patch_changes_nothing() {
    let mut t = tree_with_two();
    let p = patch(
        2,
        1,
        vec![PatchOp::Insert {
            parent: NodeId::ROOT,
            index: 0,
            subtree: cond(30, 5),
        }],
    );
    t.apply(&p).unwrap();
    let after = t.snapshot();
    let again = Patch {
        base_version: t.version(),
        ..p.clone()
    };
    assert_eq!(t.apply(&p).unwrap_err(), PatchError::Duplicate(PatchId(2)));
    assert_eq!(t.apply(&again).unwrap_err(), PatchError::Duplicate(PatchId(2)));
    assert_eq!(t.snapshot(), after);
    assert_eq!(t.version(), 2);
}

#[test]
fn duplicate_node_id_and_bad_targets() {
    let mut t = tree_with_two();
    let e = t.apply(&patch(
        2,
        1,
        vec![PatchOp::Insert {
            parent: NodeId::ROOT,
            index: 0,
            subtree: cond(11, 5),
        }],
    ));
    assert_eq!(e.unwrap_err(), PatchError::DuplicateNodeId(NodeId(11)));
    let e = t.apply(&patch(
        3,
        1,
        vec![PatchOp::Insert {
            parent: NodeId(10),
            index: 0,
            subtree: cond(40, 5),
        }],
    ));
    assert_eq!(e.unwrap_err(), PatchError::NotComposite(NodeId(10)));
    let e = t.apply(&patch(
        4,
        1,
        vec![PatchOp::Insert {
            parent: NodeId::ROOT,
            index: 7,
            subtree: cond(40, 5),
        }],
    ));
    assert!(matches!(
        e.unwrap_err(),
        PatchError::IndexOutOfRange { index: 7, len: 2, .. }
    ));
    let e = t.apply(&patch(5, 1, vec![PatchOp::Remove { target: NodeId::ROOT }]));
    assert_eq!(e.unwrap_err(), PatchError::RootImmutable);
    assert_eq!(t.version(), 1);
}

#[test]
fn id_allocators_do_not_collide() {
    let mut alex = IdAllocator::alex();
    let mut r0 = IdAllocator::robot(hbt_protocol::RobotIdx(0));
    let a = alex.node();
    let b = r0.node();
    assert_ne!(a, b);
    assert_ne!(a, NodeId::ROOT);
    assert_eq!(b.to_string(), "r0.0");
}

/// Root -> [a: Sequence -> [x], b: Sequence].
fn tree_with_two_sequences() -> Tree {
    let seq = |id| Subtree::leaf(NodeId(id), NodeKind::Sequence);
    let mut a = seq(30);
    a.children.push(cond(32, 1));
    let mut t = Tree::new();
    t.apply(&patch(
        1,
        0,
        vec![
            PatchOp::Insert {
                parent: NodeId::ROOT,
                index: 0,
                subtree: a,
            },
            PatchOp::Insert {
                parent: NodeId::ROOT,
                index: 1,
                subtree: seq(31),
            },
        ],
    ))
    .unwrap();
    t
}

/// Found by `cargo fuzz run apply_patch`: the ops of one patch see the moves
/// of the ops before them (a node moved into a subtree goes with it, one
/// moved out stays, child counts follow the move); before, such a patch
/// passed the check and panicked while being applied.
#[test]
fn ops_after_a_move_see_the_moved_tree() {
    let mv = |target, parent, index| PatchOp::Move {
        target: NodeId(target),
        parent: NodeId(parent),
        index,
    };
    let rm = |target| PatchOp::Remove {
        target: NodeId(target),
    };
    let refused = |ops: Vec<PatchOp>, want: PatchError| {
        let mut t = tree_with_two_sequences();
        let before = t.snapshot();
        assert_eq!(t.apply(&patch(2, 1, ops)).unwrap_err(), want);
        assert_eq!(t.snapshot(), before, "refused whole");
    };
    // x moved into b, b removed: x went with it.
    refused(
        vec![mv(32, 31, 0), rm(31), rm(32)],
        PatchError::UnknownNode(NodeId(32)),
    );
    // A node moved into itself.
    refused(
        vec![mv(32, 31, 0), mv(30, 30, 0)],
        PatchError::MoveIntoItself(NodeId(30)),
    );
    // a gave x to b: it has no child left, so no index 1.
    refused(
        vec![
            mv(32, 31, 0),
            PatchOp::Insert {
                parent: NodeId(30),
                index: 1,
                subtree: cond(40, 3),
            },
        ],
        PatchError::IndexOutOfRange {
            parent: NodeId(30),
            index: 1,
            len: 0,
        },
    );
    // b moved under a, then a moved under b: a cycle.
    refused(
        vec![mv(31, 30, 0), mv(30, 31, 0)],
        PatchError::MoveIntoItself(NodeId(30)),
    );
    // Moved out before its old subtree goes: it stays, and is applied.
    let mut t = tree_with_two_sequences();
    t.apply(&patch(
        2,
        1,
        vec![mv(32, 31, 0), rm(30), mv(32, NodeId::ROOT.0, 1)],
    ))
    .unwrap();
    assert_eq!(ids(&t), vec![0, 31, 32]);
}
