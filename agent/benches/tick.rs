//! The tick engine's cost (`cargo bench -p hbt-agent --bench tick`): one
//! tick of a tree whose every node is visited, per tick and (the counter)
//! per node. Anchors on this kind of machine: BehaviorTree.CPP about 140 ns
//! per node, bonsai-bt 13-21 ns. Goal: at most 25 ns per node.

use divan::counter::ItemsCount;
use divan::{Bencher, black_box};
use hbt_agent::{Engine, RobotAdapter};
use hbt_protocol::message::{ActionHandle, ActionState};
use hbt_protocol::{GroundAction, Tree, sample};

fn main() {
    divan::main();
}

/// An adapter whose actions never end (the sample trees start none).
struct Idle;

impl RobotAdapter for Idle {
    fn start(&mut self, _: ActionHandle, _: &GroundAction) {}
    fn poll(&mut self, _: ActionHandle) -> ActionState {
        ActionState::Running
    }
    fn halt(&mut self, _: ActionHandle) {}
}

fn tick(bencher: Bencher, tree: Tree) {
    let belief = sample::belief();
    let mut engine = Engine::new(0);
    let visited = engine.tick(&tree, &belief, &mut Idle).visited;
    bencher
        .counter(ItemsCount::new(visited))
        .bench_local(|| black_box(engine.tick(black_box(&tree), &belief, &mut Idle)));
}

/// A flat Sequence of 100 conditions (101 nodes).
#[divan::bench]
fn flat_100(bencher: Bencher) {
    tick(bencher, sample::flat(100));
}

/// 125 expansions (1001 nodes).
#[divan::bench]
fn expansions_1000(bencher: Bencher) {
    tick(bencher, sample::expansions(125));
}
