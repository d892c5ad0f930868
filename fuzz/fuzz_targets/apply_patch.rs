//! Any bytes as a patch (postcard, as on the wire) applied to a small real
//! tree: applied whole, or refused with the tree as it was.
#![no_main]

use hbt_protocol::{NodeId, NodeKind, Patch, PatchId, PatchOp, Subtree, Tree};
use libfuzzer_sys::fuzz_target;

fn tree() -> Tree {
    let mut t = Tree::new();
    let seq = Subtree {
        id: NodeId(1),
        kind: NodeKind::Sequence,
        tag: hbt_protocol::tree::NodeTag::None,
        children: vec![
            Subtree::leaf(NodeId(2), NodeKind::Fallback),
            Subtree::leaf(NodeId(3), NodeKind::Sequence),
        ],
    };
    t.apply(&Patch {
        id: PatchId(1),
        base_version: 0,
        ops: vec![PatchOp::Insert {
            parent: NodeId::ROOT,
            index: 0,
            subtree: seq,
        }],
    })
    .expect("the base tree builds");
    t
}

fuzz_target!(|data: &[u8]| {
    let Ok(patch) = postcard::from_bytes::<Patch>(data) else {
        return;
    };
    let mut t = tree();
    let (before, version) = (t.snapshot(), t.version());
    match t.apply(&patch) {
        Ok(a) => assert_eq!(a.version, version + 1),
        Err(_) => {
            assert_eq!(t.snapshot(), before, "a refused patch changes nothing");
            assert_eq!(t.version(), version);
        }
    }
});
