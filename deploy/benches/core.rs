//! Core benchmarks (`cargo bench -p hbt-deploy --bench core`): the tick engine's cost
//! per node visited, patch application on a 1000-node tree, and one symbolic
//! assignment on the café scenario. A plain harness (no criterion): each case
//! runs in batches for about 0.2 s, 11 times, and the median batch is reported,
//! so a noisy neighbour on a 2-core machine moves the figure little.
//!
//! Anchors on this kind of machine: BehaviorTree.CPP about 140 ns per node,
//! bonsai-bt 13-21 ns. Goals: at most 25 ns per node; patch apply under 5 us;
//! one assignment under 100 us.

use hbt_agent::{Engine, RobotAdapter};
use hbt_coordinator::{AssignRequest, Reasoner, SymbolicReasoner};
use hbt_protocol::message::{ActionHandle, ActionState};
use hbt_protocol::planning::Planner;
use hbt_protocol::state::AtomIndexer;
use hbt_protocol::tree::{IdAllocator, NodeTag};
use hbt_protocol::{
    Atom, AtomSet, GroundAction, Literal, NodeId, NodeKind, ObjId, Patch, PatchOp, PredId, RobotIdx, Subtree,
    Tree,
};
use std::hint::black_box;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Median over 11 rounds of the time per iteration, in nanoseconds.
fn measure(mut f: impl FnMut(u64)) -> f64 {
    // Calibrate a batch size that takes about 20 ms.
    let mut batch = 1u64;
    loop {
        let t = Instant::now();
        f(batch);
        if t.elapsed() > Duration::from_millis(20) || batch > 1 << 30 {
            break;
        }
        batch *= 2;
    }
    let mut per: Vec<f64> = (0..11)
        .map(|_| {
            let t = Instant::now();
            f(batch);
            t.elapsed().as_nanos() as f64 / batch as f64
        })
        .collect();
    per.sort_by(|a, b| a.partial_cmp(b).unwrap());
    per[5]
}

struct Idle;
impl RobotAdapter for Idle {
    fn start(&mut self, _: ActionHandle, _: &GroundAction) {}
    fn poll(&mut self, _: ActionHandle) -> ActionState {
        ActionState::Running
    }
    fn halt(&mut self, _: ActionHandle) {}
}

fn cond(ids: &mut IdAllocator, k: u16) -> Subtree {
    Subtree::leaf(
        ids.node(),
        NodeKind::Condition(Literal::pos(Atom::new(PredId(0), &[ObjId(k % 64)]))),
    )
}

fn comp(ids: &mut IdAllocator, kind: NodeKind, children: Vec<Subtree>) -> Subtree {
    Subtree {
        id: ids.node(),
        kind,
        tag: NodeTag::None,
        children,
    }
}

/// Atoms p(k) true for even k, false for odd k.
fn belief() -> AtomSet {
    let mut s = AtomSet::new(Arc::new(AtomIndexer::new(&[1], 64, 1 << 20).unwrap()));
    for k in (0..64).step_by(2) {
        s.insert(&Atom::new(PredId(0), &[ObjId(k)]));
    }
    s
}

/// A root Sequence of 100 true conditions: 101 nodes, all visited.
fn flat_100() -> Tree {
    let mut ids = IdAllocator::robot(RobotIdx(0));
    let children = (0..100).map(|i| cond(&mut ids, 2 * i)).collect();
    Tree::from_snapshot(
        1,
        &Subtree {
            id: NodeId::ROOT,
            kind: NodeKind::Sequence,
            tag: NodeTag::None,
            children,
        },
    )
    .unwrap()
}

/// 125 expansions `Fallback(false, Sequence(true x 5))` under the root: 1001
/// nodes of every composite kind the extensions build, all visited.
fn expanded_1000() -> Tree {
    let mut ids = IdAllocator::robot(RobotIdx(0));
    let children = (0..125u16)
        .map(|i| {
            let f = cond(&mut ids, 2 * i + 1);
            let seq = (0..5).map(|j| cond(&mut ids, 2 * (i + j))).collect();
            let s = comp(&mut ids, NodeKind::Sequence, seq);
            comp(&mut ids, NodeKind::Fallback, vec![f, s])
        })
        .collect();
    Tree::from_snapshot(
        1,
        &Subtree {
            id: NodeId::ROOT,
            kind: NodeKind::Sequence,
            tag: NodeTag::None,
            children,
        },
    )
    .unwrap()
}

fn bench_tick(name: &str, tree: &Tree) {
    let b = belief();
    let mut engine = Engine::new(0);
    let mut idle = Idle;
    let visited = engine.tick(tree, &b, &mut idle).visited as f64;
    let ns = measure(|n| {
        for _ in 0..n {
            black_box(engine.tick(black_box(tree), &b, &mut idle));
        }
    });
    println!(
        "tick {name:<28} {:>5} nodes  {:>9.0} ns/tick  {:>6.1} ns/node",
        visited as u32,
        ns,
        ns / visited
    );
}

/// A sequence of `n` patches for `base`: alternately replace the first
/// expansion's condition by a new expansion, and that expansion by a condition.
fn patch_sequence(base: &Tree, n: usize) -> Vec<Patch> {
    let mut tree = base.clone();
    let mut ids = IdAllocator::alex();
    let mut target = tree
        .slot(tree.slot(tree.slot(Tree::ROOT_SLOT).children[0]).children[0])
        .id;
    (0..n)
        .map(|i| {
            let subtree = if i % 2 == 0 {
                let c = cond(&mut ids, 3);
                let p = cond(&mut ids, 4);
                let seq = comp(&mut ids, NodeKind::Sequence, vec![p]);
                comp(&mut ids, NodeKind::Fallback, vec![c, seq])
            } else {
                cond(&mut ids, 3)
            };
            let next = subtree.id;
            let patch = Patch {
                id: ids.patch(),
                base_version: tree.version(),
                ops: vec![PatchOp::Replace { target, subtree }],
            };
            tree.apply(&patch).unwrap();
            target = next;
            patch
        })
        .collect()
}

fn bench_patch() {
    const N: usize = 2000;
    let base = expanded_1000();
    let patches = patch_sequence(&base, N);
    let mut per: Vec<f64> = (0..11)
        .map(|_| {
            let mut tree = base.clone();
            let t = Instant::now();
            for p in &patches {
                black_box(tree.apply(black_box(p)).unwrap());
            }
            t.elapsed().as_nanos() as f64 / N as f64
        })
        .collect();
    per.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!(
        "patch apply on a {}-node tree: {:>7.0} ns per patch (validate + apply)",
        base.len(),
        per[5]
    );
}

fn bench_assign() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/cafe.toml");
    let s = hbt_protocol::load::load_scenario(std::path::Path::new(path), hbt_deploy::builtin::options())
        .unwrap();
    let d = s.domain.clone();
    let mut view = d.empty_set();
    for a in &s.init {
        view.insert(a);
    }
    let planner = Arc::new(Planner::with_statics(d.clone(), &s.init).unwrap());
    let lit = |p: &str, a: &[&str]| {
        Literal::pos(Atom::new(
            d.predicate(p).unwrap(),
            &a.iter().map(|o| d.object(o).unwrap()).collect::<Vec<_>>(),
        ))
    };
    let anc = [
        lit("holding", &["arm", "bottle"]),
        lit("on", &["bottle", "counter_spot"]),
    ];
    let req = AssignRequest {
        condition: lit("on", &["bottle", "counter"]),
        requester: d.robot("arm"),
        ancestors: &anc,
        view: &view,
        load: &[0, 0],
        alive: &[],
        protected: &[],
    };
    // A fresh reasoner each time: no estimate remembered from the last call.
    let ns = measure(|n| {
        for _ in 0..n {
            let mut reasoner = SymbolicReasoner::new(planner.clone());
            black_box(reasoner.assign(black_box(&req)).unwrap());
        }
    });
    println!(
        "symbolic assignment, cafe (estimates from scratch): {:>7.2} us",
        ns / 1000.0
    );
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    bench_tick("100 leaves (flat Sequence)", &flat_100());
    bench_tick("1000 nodes (125 expansions)", &expanded_1000());
    bench_patch();
    bench_assign();
}
