//! Messages from outside checked against the mission's domain.
//!
//! A payload that decodes is well-formed, not valid: a literal may name a
//! predicate, object or robot index the domain does not have (or give the
//! wrong number of arguments), and the state machines index their atom
//! space with it (a panic, or an alias of another atom). Every message that
//! comes from the network goes through [`validate`] before any role sees
//! it; both drivers use it (the Zenoh bus on every payload, the in-process
//! driver's tests on the roles' own output), and a refusal names the field
//! at fault.

use crate::action::GroundAction;
use crate::atom::{Atom, Literal};
use crate::domain::Domain;
use crate::message::{
    ActionCommand, CallHelp, Embodied, Join, LocalExtension, Message, Observation, PatchAck, TickReport,
};
use crate::patch::{Patch, PatchOp};
use crate::symbols::{ObjId, RobotIdx};
use crate::tree::{ExpandedBy, NodeKind, NodeTag, Subtree};

/// The deepest tree a message may carry (BehaviorTree.CPP stops at 256
/// levels too): deeper nesting would exhaust the stack of the recursive
/// code that walks trees.
pub const MAX_TREE_DEPTH: usize = 256;

/// Why a decoded message is not valid for the domain: the field at fault
/// (`report.local[0].patches[1]`) and what is wrong with it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct Invalid {
    pub field: String,
    pub reason: String,
}

type Check = Result<(), Invalid>;

fn bad(field: &str, reason: impl Into<String>) -> Invalid {
    Invalid {
        field: field.to_string(),
        reason: reason.into(),
    }
}

/// Checks every robot index, object, atom, literal, action and tree in
/// `msg` against `d`.
pub fn validate(msg: &Message, d: &Domain) -> Check {
    match msg {
        Message::Tick(t) => {
            observation("tick.observation", &t.observation, d)?;
            for (i, s) in t.statuses.iter().enumerate() {
                robot(&format!("tick.statuses[{i}].robot"), s.robot, d)?;
            }
            literals("tick.protect", &t.protect, d)
        }
        Message::Command(c) => command("command", c, d),
        Message::Trace(t) => robot("trace.robot", t.robot, d),
        Message::Event(e) => event(e, d),
        Message::Report(r) => report("report", r, d),
        Message::Join(j) => join(j, d),
        Message::Patch(p) => {
            robot("patch.robot", p.robot, d)?;
            patch("patch.patch", &p.patch, d)?;
            if let Some(l) = &p.act_now {
                literals("patch.act_now", l, d)?;
            }
            Ok(())
        }
        Message::Ack(a) => ack(a, d),
        Message::Commands(c) => {
            robot("commands.robot", c.robot, d)?;
            for (i, cmd) in c.cmds.iter().enumerate() {
                command(&format!("commands.cmds[{i}]"), cmd, d)?;
            }
            for (i, e) in c.embodied.iter().enumerate() {
                let f = format!("commands.embodied[{i}]");
                match e {
                    Embodied::Started { action: a, .. } => {
                        action(&f, a, d)?;
                        if a.robot != c.robot {
                            return Err(bad(&f, "an action of another robot"));
                        }
                    }
                    Embodied::Perceived(atoms) => {
                        for (j, (a, _)) in atoms.iter().enumerate() {
                            atom(&format!("{f}[{j}]"), a, d)?;
                        }
                    }
                    Embodied::Halted { .. } | Embodied::Finished { .. } => {}
                }
            }
            Ok(())
        }
        Message::AlexDone(a) => {
            for (i, (r, _)) in a.halts.iter().enumerate() {
                robot(&format!("alex_done.halts[{i}]"), *r, d)?;
            }
            for (i, (r, l)) in a.protect.iter().enumerate() {
                let f = format!("alex_done.protect[{i}]");
                robot(&f, *r, d)?;
                literals(&f, l, d)?;
            }
            Ok(())
        }
        Message::End(e) => {
            for (i, (_, a)) in e.completed.iter().enumerate() {
                action(&format!("end.completed[{i}]"), a, d)?;
            }
            Ok(())
        }
        Message::FinalTree(f) => {
            robot("final_tree.robot", f.robot, d)?;
            subtree("final_tree.tree", &f.tree, d, 0)
        }
        Message::Perception(p) => {
            robot("perception.robot", p.robot, d)?;
            for (i, (a, _)) in p.atoms.iter().enumerate() {
                atom(&format!("perception.atoms[{i}]"), a, d)?;
            }
            Ok(())
        }
        Message::NotJoined(n) => robot("not_joined.robot", n.robot, d),
        Message::AlexSummary(_) | Message::AlexBusy(_) => Ok(()),
        Message::Roster(r) => {
            for (i, x) in r.absent.iter().chain(&r.lost).enumerate() {
                robot(&format!("roster.robots[{i}]"), *x, d)?;
            }
            Ok(())
        }
        Message::TreeState(t) => {
            robot("tree_state.robot", t.robot, d)?;
            subtree("tree_state.tree", &t.tree, d, 0)
        }
    }
}

/// Every robot, literal and action an event names.
fn event(e: &crate::event::Event, d: &Domain) -> Check {
    use crate::event::Event as E;
    match e {
        E::Initialized { robot: r, goals, .. } => {
            robot("event.robot", *r, d)?;
            literals("event.goals", goals, d)
        }
        E::Disturbance { .. } => Ok(()),
        E::FailureNode {
            robot: r, condition, ..
        }
        | E::CallHelp {
            robot: r, condition, ..
        } => {
            robot("event.robot", *r, d)?;
            literal("event.condition", condition, d)
        }
        E::LocalExtension {
            robot: r,
            condition,
            action: a,
            moved_before,
            ..
        } => {
            robot("event.robot", *r, d)?;
            literal("event.condition", condition, d)?;
            action("event.action", a, d)?;
            literals("event.moved_before", moved_before.as_slice(), d)
        }
        E::Delegated {
            requester,
            helper,
            condition,
            action: a,
            ..
        }
        | E::HelpOffered {
            requester,
            helper,
            condition,
            action: a,
            ..
        } => {
            robot("event.requester", *requester, d)?;
            robot("event.helper", *helper, d)?;
            literal("event.condition", condition, d)?;
            action("event.action", a, d)
        }
        E::Retired {
            helper,
            requester,
            condition,
            ..
        } => {
            robot("event.requester", *requester, d)?;
            robot("event.helper", *helper, d)?;
            literal("event.condition", condition, d)
        }
        E::ActionStarted { action: a, .. } | E::ActionFinished { action: a, .. } => {
            action("event.action", a, d)
        }
        E::PatchRefused { robot: r, .. } => robot("event.robot", *r, d),
        E::GoalMoved { goal, from, to, .. } => {
            robot("event.from", *from, d)?;
            robot("event.to", *to, d)?;
            literal("event.goal", goal, d)
        }
        E::GoalDeferred { goal, after, .. } => {
            literal("event.goal", goal, d)?;
            for (i, l) in after.iter().enumerate() {
                literal(&format!("event.after[{i}]"), l, d)?;
            }
            Ok(())
        }
        E::GoalReleased { goal, robot: r, .. } => {
            robot("event.robot", *r, d)?;
            literal("event.goal", goal, d)
        }
        E::RobotLost {
            robot: r,
            goals_to,
            redelegated,
            ..
        } => {
            robot("event.robot", *r, d)?;
            for (i, (g, to)) in goals_to.iter().enumerate() {
                literal(&format!("event.goals_to[{i}]"), g, d)?;
                robot(&format!("event.goals_to[{i}]"), *to, d)?;
            }
            literals("event.redelegated", redelegated, d)
        }
        E::Perceived {
            robot: r, changed, ..
        } => {
            robot("event.robot", *r, d)?;
            literals("event.changed", changed, d)
        }
    }
}

fn robot(field: &str, r: RobotIdx, d: &Domain) -> Check {
    if r.index() < d.robots.len() {
        Ok(())
    } else {
        Err(bad(
            field,
            format!("no robot #{} (the team has {})", r.0, d.robots.len()),
        ))
    }
}

fn object(field: &str, o: ObjId, d: &Domain) -> Check {
    if (o.0 as usize) < d.objects.len() {
        Ok(())
    } else {
        Err(bad(field, format!("no object #{}", o.0)))
    }
}

fn atom(field: &str, a: &Atom, d: &Domain) -> Check {
    let Some(p) = d.predicates.get(a.pred.0 as usize) else {
        return Err(bad(field, format!("no predicate #{}", a.pred.0)));
    };
    let n = p.params.len();
    let known = a.args[..n].iter().all(|o| (o.0 as usize) < d.objects.len())
        && a.args[n..].iter().all(|o| *o == ObjId::NONE);
    if !known {
        return Err(bad(
            field,
            format!(
                "{} takes {} known objects, not {:?}",
                p.name,
                n,
                a.args.iter().map(|o| o.0).collect::<Vec<_>>()
            ),
        ));
    }
    if d.is_valid_atom(a) {
        Ok(())
    } else {
        Err(bad(
            field,
            format!(
                "{}: an argument is an object that never stands there ({} takes {})",
                d.fmt_atom(a),
                p.name,
                p.params
                    .iter()
                    .map(|t| d.types[t.0 as usize].as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ))
    }
}

fn literal(field: &str, l: &Literal, d: &Domain) -> Check {
    atom(field, &l.atom, d)
}

fn literals(field: &str, ls: &[Literal], d: &Domain) -> Check {
    for (i, l) in ls.iter().enumerate() {
        literal(&format!("{field}[{i}]"), l, d)?;
    }
    Ok(())
}

fn action(field: &str, a: &GroundAction, d: &Domain) -> Check {
    d.check_action(a).map_err(|e| bad(field, e))
}

fn command(field: &str, c: &ActionCommand, d: &Domain) -> Check {
    match c {
        ActionCommand::Start {
            robot: r, action: a, ..
        } => {
            robot(field, *r, d)?;
            action(field, a, d)
        }
        ActionCommand::Halt { robot: r, .. } => robot(field, *r, d),
    }
}

fn observation(field: &str, o: &Observation, d: &Domain) -> Check {
    robot(&format!("{field}.robot"), o.robot, d)?;
    for (i, v) in o.visible.iter().enumerate() {
        object(&format!("{field}.visible[{i}]"), *v, d)?;
    }
    for (i, a) in o.atoms.iter().enumerate() {
        atom(&format!("{field}.atoms[{i}]"), a, d)?;
    }
    Ok(())
}

fn join(j: &Join, d: &Domain) -> Check {
    robot("join.robot", j.robot, d)?;
    observation("join.observation", &j.observation, d)?;
    for (i, a) in j.statics.iter().enumerate() {
        atom(&format!("join.statics[{i}]"), a, d)?;
    }
    Ok(())
}

fn report(field: &str, r: &TickReport, d: &Domain) -> Check {
    robot(&format!("{field}.robot"), r.robot, d)?;
    observation(&format!("{field}.observation"), &r.observation, d)?;
    for (i, f) in r.failures.iter().enumerate() {
        literal(&format!("{field}.failures[{i}]"), &f.condition, d)?;
    }
    for (i, l) in r.local.iter().enumerate() {
        local(&format!("{field}.local[{i}]"), l, d)?;
    }
    for (i, h) in r.call_help.iter().enumerate() {
        call_help(&format!("{field}.call_help[{i}]"), h, d)?;
    }
    for (i, a) in r.started.iter().enumerate() {
        action(&format!("{field}.started[{i}]"), a, d)?;
    }
    Ok(())
}

fn local(field: &str, l: &LocalExtension, d: &Domain) -> Check {
    literal(&format!("{field}.condition"), &l.condition, d)?;
    action(&format!("{field}.action"), &l.action, d)?;
    for (i, p) in l.patches.iter().enumerate() {
        patch(&format!("{field}.patches[{i}]"), p, d)?;
    }
    if let Some(m) = &l.moved_before {
        literal(&format!("{field}.moved_before"), m, d)?;
    }
    Ok(())
}

fn call_help(field: &str, h: &CallHelp, d: &Domain) -> Check {
    literal(&format!("{field}.condition"), &h.condition, d)?;
    literals(&format!("{field}.ancestors"), &h.ancestors, d)
}

fn ack(a: &PatchAck, d: &Domain) -> Check {
    robot("ack.robot", a.robot, d)?;
    if let Some((_, t)) = &a.snapshot {
        subtree("ack.snapshot", t, d, 0)?;
    }
    if let Some(p) = &a.pass {
        report("ack.pass", p, d)?;
    }
    Ok(())
}

fn patch(field: &str, p: &Patch, d: &Domain) -> Check {
    for (i, op) in p.ops.iter().enumerate() {
        if let PatchOp::Replace { subtree: s, .. } | PatchOp::Insert { subtree: s, .. } = op {
            subtree(&format!("{field}.ops[{i}]"), s, d, 0)?;
        }
    }
    Ok(())
}

fn subtree(field: &str, s: &Subtree, d: &Domain, depth: usize) -> Check {
    if depth >= MAX_TREE_DEPTH {
        return Err(bad(field, format!("a tree deeper than {MAX_TREE_DEPTH} levels")));
    }
    match &s.kind {
        NodeKind::Sequence | NodeKind::Fallback | NodeKind::Parallel { .. } => {}
        NodeKind::Condition(l) => literal(field, l, d)?,
        NodeKind::Action(a) => action(field, a, d)?,
        NodeKind::Wait {
            condition, helper, ..
        } => {
            literal(field, condition, d)?;
            robot(field, *helper, d)?;
        }
    }
    if let NodeTag::Expansion { condition, by } = &s.tag {
        literal(field, condition, d)?;
        if let ExpandedBy::Delegated { requester, .. } = by {
            robot(field, *requester, d)?;
        }
    }
    for c in &s.children {
        subtree(field, c, d, depth + 1)?;
    }
    Ok(())
}
