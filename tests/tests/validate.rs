//! Messages that decode but name what the mission does not have (a
//! predicate, object or robot index outside the domain, the wrong arity, a
//! tree too deep) are refused by `hbt_protocol::validate`, naming the field.

use hbt_protocol::message::{CallHelp, Message, PatchMsg, TickReport};
use hbt_protocol::validate::{MAX_TREE_DEPTH, validate};
use hbt_protocol::{
    Atom, Literal, NodeId, NodeKind, ObjId, Patch, PatchId, PatchOp, PredId, RobotIdx, Status, Subtree,
};

fn cafe() -> hbt_protocol::Scenario {
    hbt_deploy::builtin::load("cafe").unwrap()
}

fn report(robot: RobotIdx, help: Literal) -> Message {
    Message::Report(TickReport {
        robot,
        tick: 1,
        tree_version: 0,
        status: Status::Failure,
        observation: hbt_protocol::message::Observation {
            robot,
            tick: 1,
            visible: vec![],
            atoms: vec![],
        },
        failures: vec![],
        local: vec![],
        call_help: vec![CallHelp {
            node: NodeId(1),
            condition: help,
            ancestors: vec![],
        }],
        served: vec![],
        started: vec![],
    })
}

#[test]
fn literals_outside_the_domain_are_refused_with_the_field() {
    let s = cafe();
    let d = &s.domain;
    let good = s.goal[0];
    validate(&report(RobotIdx(0), good), d).unwrap();
    let no_pred = Literal::pos(Atom::new(PredId(999), &[ObjId(0)]));
    let e = validate(&report(RobotIdx(0), no_pred), d).unwrap_err();
    assert_eq!(e.field, "report.call_help[0].condition");
    assert!(e.reason.contains("no predicate #999"), "{e}");
    let mut no_obj = good;
    no_obj.atom.args[0] = ObjId(4000);
    assert!(validate(&report(RobotIdx(0), no_obj), d).is_err());
    // One argument too many for a two-place predicate.
    let mut arity = good;
    arity.atom.args[2] = ObjId(0);
    assert!(validate(&report(RobotIdx(0), arity), d).is_err());
    let e = validate(&report(RobotIdx(9), good), d).unwrap_err();
    assert_eq!(e.field, "report.robot");
    assert!(e.reason.contains("no robot #9"), "{e}");
}

fn patch_with(subtree: Subtree) -> Message {
    Message::Patch(PatchMsg {
        robot: RobotIdx(0),
        patch: Patch {
            id: PatchId(1),
            base_version: 0,
            ops: vec![PatchOp::Insert {
                parent: NodeId::ROOT,
                index: 0,
                subtree,
            }],
        },
        act_now: None,
    })
}

#[test]
fn trees_in_patches_are_checked_to_their_leaves_and_their_depth() {
    let s = cafe();
    let d = &s.domain;
    let bad = Literal::pos(Atom::new(PredId(999), &[ObjId(0)]));
    let mut seq = Subtree::leaf(NodeId(2), NodeKind::Sequence);
    seq.children
        .push(Subtree::leaf(NodeId(3), NodeKind::Condition(s.goal[0])));
    validate(&patch_with(seq.clone()), d).unwrap();
    seq.children
        .push(Subtree::leaf(NodeId(4), NodeKind::Condition(bad)));
    let e = validate(&patch_with(seq), d).unwrap_err();
    assert_eq!(e.field, "patch.patch.ops[0]");
    // A chain of Sequences deeper than the limit.
    let mut deep = Subtree::leaf(NodeId(10), NodeKind::Condition(s.goal[0]));
    for i in 0..MAX_TREE_DEPTH as u64 + 5 {
        let mut up = Subtree::leaf(NodeId(11 + i), NodeKind::Sequence);
        up.children.push(deep);
        deep = up;
    }
    let e = validate(&patch_with(deep), d).unwrap_err();
    assert!(e.reason.contains("deeper than"), "{e}");
}
