//! Patch application (`cargo bench -p hbt-protocol --bench patch`): one
//! patch validated and applied to a 1000-node tree, alternately replacing a
//! condition by an expansion and the expansion by a condition, as Alex's
//! delegations and retirements do. Goal: under 5 us.

use divan::{Bencher, black_box};
use hbt_protocol::tree::IdAllocator;
use hbt_protocol::{NodeKind, Patch, PatchOp, Tree, sample};

fn main() {
    divan::main();
}

/// `n` patches for `base`, each on the tree the one before made.
fn patches(base: &Tree, n: usize) -> Vec<Patch> {
    let mut tree = base.clone();
    let mut ids = IdAllocator::alex();
    let first = tree.slot(Tree::ROOT_SLOT).children[0];
    let mut target = tree.slot(tree.slot(first).children[0]).id;
    (0..n)
        .map(|i| {
            let subtree = if i % 2 == 0 {
                let c = sample::condition(&mut ids, 3);
                let p = sample::condition(&mut ids, 4);
                let seq = sample::composite(&mut ids, NodeKind::Sequence, vec![p]);
                sample::composite(&mut ids, NodeKind::Fallback, vec![c, seq])
            } else {
                sample::condition(&mut ids, 3)
            };
            let next = subtree.id;
            let patch = Patch {
                id: ids.patch(),
                base_version: tree.version(),
                ops: vec![PatchOp::Replace { target, subtree }],
            };
            tree.apply(&patch).expect("each patch fits the tree before it");
            target = next;
            patch
        })
        .collect()
}

/// 2000 patches in order on a fresh copy of the tree; the time is per patch.
#[divan::bench(sample_count = 20)]
fn apply_on_1000_nodes(bencher: Bencher) {
    const N: usize = 2000;
    let base = sample::expansions(125);
    let patches = patches(&base, N);
    bencher
        .counter(divan::counter::ItemsCount::new(N))
        .with_inputs(|| base.clone())
        .bench_local_values(|mut tree| {
            for p in &patches {
                black_box(tree.apply(black_box(p)).expect("the patch fits"));
            }
            tree
        });
}
