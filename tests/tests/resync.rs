//! A patch that meets a tree that moved on is refused as stale, comes back
//! with the robot's tree, and Alex resyncs its mirror and sends it again:
//! nothing is lost and nothing is applied twice.

use hbt_deploy::mission::Team;
use hbt_protocol::message::PatchMsg;
use hbt_protocol::tree::{IdAllocator, NodeTag};
use hbt_protocol::{NodeId, NodeKind, Patch, PatchError, PatchOp, RobotIdx, Subtree};
use hbt_tests::{cafe_initialized, scenarios_dir};
use std::sync::Arc;

#[test]
fn stale_patch_is_resynced_and_resent() {
    let (
        _,
        Team {
            mut sim,
            mut agents,
            mut alex,
            ..
        },
    ) = cafe_initialized();
    let report = agents[0].on_tick(&sim.tick_msg(RobotIdx(0)));
    alex.on_report(&report);
    let patches = alex.end_tick().unwrap();
    let to_rover: &PatchMsg = patches.iter().find(|p| p.robot == RobotIdx(1)).unwrap();

    // Meanwhile the rover's tree moved on (as if it had extended itself).
    let mut ids = IdAllocator::robot(RobotIdx(1));
    let rover = &mut agents[1];
    let own = Patch {
        id: ids.patch(),
        base_version: rover.tree().version(),
        ops: vec![PatchOp::Insert {
            parent: NodeId::ROOT,
            index: 0,
            subtree: Subtree {
                id: ids.node(),
                kind: NodeKind::Sequence,
                tag: NodeTag::None,
                children: vec![],
            },
        }],
    };
    assert!(
        rover
            .on_patch(&PatchMsg {
                robot: RobotIdx(1),
                patch: own,
                act_now: None,
            })
            .result
            .is_ok()
    );
    let before = rover.tree().len();

    let ack = rover.on_patch(to_rover);
    assert!(
        matches!(ack.result, Err(PatchError::Stale { .. })),
        "{:?}",
        ack.result
    );
    assert_eq!(rover.tree().len(), before, "a refused patch changes nothing");
    let (version, tree) = ack.snapshot.clone().expect("a stale refusal carries the tree");
    alex.on_ack(&ack);
    let again = alex.resync(RobotIdx(1), version, &tree, ack.patch);
    assert_eq!(again.len(), 1);
    assert_eq!(again[0].patch.base_version, version);
    assert_ne!(again[0].patch.id, to_rover.patch.id);
    let ack = rover.on_patch(&again[0]);
    assert!(ack.result.is_ok(), "{:?}", ack.result);
    alex.on_ack(&ack);
    // The delegated subtree is in the rover's tree once, and Alex's mirror agrees.
    let n = rover
        .tree()
        .preorder()
        .iter()
        .filter(|s| matches!(rover.tree().slot(**s).tag, NodeTag::Expansion { .. }))
        .count();
    assert_eq!(n, 1);
    assert_eq!(alex.mirror(RobotIdx(1)).snapshot(), rover.tree().snapshot());
    // The same refused patch once more is not sent twice.
    assert!(
        alex.resync(RobotIdx(1), version, &tree, to_rover.patch.id)
            .is_empty()
    );
}

#[test]
fn a_world_that_keeps_coming_back_is_called_a_livelock() {
    let scn =
        Arc::new(hbt_deploy::builtin::load(scenarios_dir().join("cafe.toml").to_str().unwrap()).unwrap());
    let d = scn.domain.clone();
    let Team {
        mut sim,
        mut agents,
        mut alex,
        ..
    } = Team::assemble(&scn, 0).unwrap();
    let arm = &mut agents[0];
    alex.initialize().unwrap();
    let base = arm.on_tick(&sim.tick_msg(RobotIdx(0)));
    // The bottle goes back and forth between the human and the counter.
    let on = d.predicate("on").unwrap();
    let (bottle, human, counter) = (
        d.object("bottle").unwrap(),
        d.object("human").unwrap(),
        d.object("counter").unwrap(),
    );
    let mut outcome = Ok(Vec::new());
    for i in 0..12 {
        let mut rep = base.clone();
        rep.local.clear();
        rep.call_help.clear();
        rep.tick = i;
        rep.observation.atoms.retain(|a| a.pred != on);
        let place = if i % 2 == 0 { human } else { counter };
        rep.observation
            .atoms
            .push(hbt_protocol::Atom::new(on, &[bottle, place]));
        alex.on_report(&rep);
        outcome = alex.end_tick();
        if outcome.is_err() {
            break;
        }
    }
    let e = outcome.expect_err("a livelock");
    assert!(
        e.reason
            .starts_with("livelock: the world came back to the same state"),
        "{}",
        e.reason
    );
    assert!(e.reason.contains("on(bottle, counter_spot)"), "{}", e.reason);
}
