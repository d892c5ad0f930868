//! The vocabulary of one mission: types, objects, predicates, robot kinds and
//! robots, plus the dense atom index and the names used to print everything.

use crate::action::{ActionSchema, GroundAction};
use crate::atom::{Atom, Literal};
use crate::state::{AtomIndexer, AtomSet};
use crate::symbols::{ObjId, PredId, RobotIdx, TypeId};
use std::path::PathBuf;
use std::sync::Arc;

/// A declared object with its type tags (a bit mask over [`Domain::types`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObjectDecl {
    pub name: String,
    pub types: u64,
}

/// A predicate; `is_static` when no action of the team adds or deletes it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Predicate {
    pub name: String,
    pub params: Vec<TypeId>,
    pub is_static: bool,
}

/// A robot kind: a library of actions, loaded from one file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RobotKind {
    pub name: String,
    pub source: PathBuf,
    pub actions: Vec<ActionSchema>,
}

/// A robot of the team.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Robot {
    pub name: String,
    pub kind: usize,
    /// The robot as an object (what `?self` binds to).
    pub object: ObjId,
}

/// Everything the processes of a mission share about its vocabulary.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Domain {
    pub types: Vec<String>,
    pub objects: Vec<ObjectDecl>,
    pub predicates: Vec<Predicate>,
    pub kinds: Vec<RobotKind>,
    pub robots: Vec<Robot>,
    pub(crate) indexer: Arc<AtomIndexer>,
    /// Per type, its objects in declaration order (a type's objects are
    /// listed in every grounding; a scan over all objects per call cost a
    /// thousand-robot warehouse most of its time).
    pub(crate) by_type: Vec<Vec<ObjId>>,
}

impl Domain {
    /// An empty set over this domain's atoms.
    pub fn empty_set(&self) -> AtomSet {
        AtomSet::new(self.indexer.clone())
    }

    /// The atom's place in the dense index (`None`: an argument of a type
    /// its predicate never takes; such an atom is never true).
    pub fn atom_index(&self, atom: &Atom) -> Option<usize> {
        self.indexer.index(atom)
    }

    /// Whether an atom that came from outside (a message) fits this domain:
    /// a known predicate, that many arguments, known objects, each where
    /// its predicate's argument can take it. Anything else has no place in
    /// the atom index.
    pub fn is_valid_atom(&self, a: &Atom) -> bool {
        let Some(p) = self.predicates.get(a.pred.0 as usize) else {
            return false;
        };
        let n = p.params.len();
        a.args[..n].iter().all(|o| (o.0 as usize) < self.objects.len())
            && a.args[n..].iter().all(|o| *o == ObjId::NONE)
            && self.indexer.index(a).is_some()
    }

    /// Whether a ground action from outside fits this domain: a known robot, one
    /// of its kind's actions, one object per parameter of the right type,
    /// `?self` bound to the robot.
    pub fn check_action(&self, a: &GroundAction) -> Result<(), String> {
        let robot = self
            .robots
            .get(a.robot.index())
            .ok_or_else(|| format!("no robot #{}", a.robot.0))?;
        let schema = self.kinds[robot.kind]
            .actions
            .get(a.schema as usize)
            .ok_or_else(|| format!("{} has no action #{}", robot.name, a.schema))?;
        if a.args.len() != schema.params.len() || a.args[0] != robot.object {
            return Err(format!(
                "{}.{} takes {} arguments",
                robot.name,
                schema.name,
                schema.params.len() - 1
            ));
        }
        for (o, p) in a.args.iter().zip(&schema.params).skip(1) {
            if (o.0 as usize) >= self.objects.len() || !self.has_type(*o, p.ty) {
                return Err(format!(
                    "{}.{}: ?{} must be a {}",
                    robot.name, schema.name, p.name, self.types[p.ty.0 as usize]
                ));
            }
        }
        Ok(())
    }

    /// A ground literal from text, `on(bottle, counter)` or `not closed(fridge)`,
    /// checked against this domain (for goals typed by people or models).
    pub fn parse_literal(&self, text: &str) -> Result<Literal, String> {
        let syn = crate::load::parse_literal_syntax(text)?;
        let pred = self.predicate(syn.name).ok_or_else(|| {
            format!(
                "unknown predicate `{}` (predicates: {})",
                syn.name,
                Domain::list_names(self.predicates.iter().map(|p| p.name.as_str()))
            )
        })?;
        let decl = &self.predicates[pred.0 as usize];
        if syn.args.len() != decl.params.len() {
            return Err(format!(
                "`{}` takes {} arguments, `{text}` gives {}",
                syn.name,
                decl.params.len(),
                syn.args.len()
            ));
        }
        let mut args = Vec::with_capacity(syn.args.len());
        for (a, ty) in syn.args.iter().zip(&decl.params) {
            let o = self.object(a).ok_or_else(|| {
                format!(
                    "unknown object `{a}` (objects: {})",
                    Domain::list_names(self.objects.iter().map(|o| o.name.as_str()))
                )
            })?;
            if !self.has_type(o, *ty) {
                return Err(format!("`{a}` is not a {}", self.types[ty.0 as usize]));
            }
            args.push(o);
        }
        let atom = Atom::new(pred, &args);
        Ok(if syn.positive {
            Literal::pos(atom)
        } else {
            Literal::neg(atom)
        })
    }

    pub fn object(&self, name: &str) -> Option<ObjId> {
        self.objects
            .iter()
            .position(|o| o.name == name)
            .map(|i| ObjId(i as u16))
    }

    pub fn predicate(&self, name: &str) -> Option<PredId> {
        self.predicates
            .iter()
            .position(|p| p.name == name)
            .map(|i| PredId(i as u16))
    }

    pub fn type_id(&self, name: &str) -> Option<TypeId> {
        self.types.iter().position(|t| t == name).map(|i| TypeId(i as u8))
    }

    pub fn robot(&self, name: &str) -> Option<RobotIdx> {
        self.robots
            .iter()
            .position(|r| r.name == name)
            .map(|i| RobotIdx(i as u16))
    }

    pub fn robot_of_object(&self, obj: ObjId) -> Option<RobotIdx> {
        self.robots
            .iter()
            .position(|r| r.object == obj)
            .map(|i| RobotIdx(i as u16))
    }

    pub fn has_type(&self, obj: ObjId, ty: TypeId) -> bool {
        self.objects[obj.0 as usize].types & (1u64 << ty.0) != 0
    }

    /// The objects of a type, in declaration order.
    pub fn objects_of(&self, ty: TypeId) -> impl Iterator<Item = ObjId> + '_ {
        self.by_type
            .get(ty.0 as usize)
            .map(Vec::as_slice)
            .unwrap_or_default()
            .iter()
            .copied()
    }

    /// Per type, its objects in declaration order.
    pub(crate) fn objects_by_type(types: usize, objects: &[ObjectDecl]) -> Vec<Vec<ObjId>> {
        (0..types)
            .map(|t| {
                (0..objects.len())
                    .filter(|&o| objects[o].types & (1u64 << t) != 0)
                    .map(|o| ObjId(o as u16))
                    .collect()
            })
            .collect()
    }

    pub fn is_static(&self, pred: PredId) -> bool {
        self.predicates[pred.0 as usize].is_static
    }

    pub fn robot_kind(&self, robot: RobotIdx) -> &RobotKind {
        &self.kinds[self.robots[robot.index()].kind]
    }

    pub fn schema(&self, action: &GroundAction) -> &ActionSchema {
        &self.robot_kind(action.robot).actions[action.schema as usize]
    }

    /// Whether some action of `robot`'s library could ever make `lit` false
    /// (in some state, with some arguments). Schema-level and sound: false
    /// means no ground action of the robot undoes `lit`, whatever the state
    /// (a quadruped cannot undo `handempty(arm0)` nor another's `at`), so
    /// the conditions others rely on need not be sent to it.
    pub fn may_ever_undo(&self, robot: RobotIdx, lit: &Literal) -> bool {
        let me = [self.robots[robot.index()].object];
        self.robot_kind(robot)
            .actions
            .iter()
            .any(|a| self.schema_may_undo(a, &me, lit))
    }

    /// Whether `action` could make `lit` false in some state: an effect of
    /// its schema of the opposite sign (plain or conditional) unifies with
    /// `lit` under its arguments. A cheap test before the planner grounds
    /// the action's operators (false: it never does).
    pub fn action_may_ever_undo(&self, action: &GroundAction, lit: &Literal) -> bool {
        self.schema_may_undo(self.schema(action), &action.args, lit)
    }

    /// `schema`'s effects of the opposite sign to `lit`, with the first
    /// parameters bound to `bound` (the rest free, of their types), unify
    /// with it.
    fn schema_may_undo(&self, schema: &ActionSchema, bound: &[ObjId], lit: &Literal) -> bool {
        let fits = |forall: &[crate::action::Param], t: &crate::action::AtomTemplate| {
            let mut binding = vec![ObjId::NONE; schema.params.len() + forall.len()];
            binding[..bound.len()].copy_from_slice(bound);
            t.unify(&lit.atom, &mut binding)
                && schema
                    .params
                    .iter()
                    .chain(forall)
                    .zip(&binding)
                    .all(|(p, o)| *o == ObjId::NONE || self.has_type(*o, p.ty))
        };
        let plain = if lit.positive { &schema.del } else { &schema.add };
        plain.iter().any(|t| fits(&[], t))
            || schema.when.iter().any(|w| {
                let cond = if lit.positive { &w.del } else { &w.add };
                cond.iter().any(|t| fits(&w.forall, t))
            })
    }

    pub fn obj_name(&self, o: ObjId) -> &str {
        self.objects
            .get(o.0 as usize)
            .map(|d| d.name.as_str())
            .unwrap_or("?")
    }

    /// `on(bottle, counter)`. Never panics: what the domain does not have
    /// (a message checked by nobody) shows as `?`.
    pub fn fmt_atom(&self, a: &Atom) -> String {
        let Some(p) = self.predicates.get(a.pred.0 as usize) else {
            return format!("?#{}(...)", a.pred.0);
        };
        let args: Vec<&str> = a.args[..p.params.len().min(a.args.len())]
            .iter()
            .map(|o| self.obj_name(*o))
            .collect();
        format!("{}({})", p.name, args.join(", "))
    }

    /// `on(bottle, counter)` or `not closed(fridge)`.
    pub fn fmt_lit(&self, l: &Literal) -> String {
        if l.positive {
            self.fmt_atom(&l.atom)
        } else {
            format!("not {}", self.fmt_atom(&l.atom))
        }
    }

    /// `quad.Grab(bottle, human)`. Never panics, as [`Domain::fmt_atom`].
    pub fn fmt_action(&self, a: &GroundAction) -> String {
        let robot = self.robots.get(a.robot.index());
        let schema = robot
            .and_then(|r| self.kinds.get(r.kind))
            .and_then(|k| k.actions.get(a.schema as usize))
            .map_or("?", |s| s.name.as_str());
        let args: Vec<&str> = a.args.iter().skip(1).map(|o| self.obj_name(*o)).collect();
        format!(
            "{}.{}({})",
            robot.map_or("?", |r| r.name.as_str()),
            schema,
            args.join(", ")
        )
    }

    /// A comma-separated list of names, for "valid names are ..." messages.
    pub fn list_names<'a>(names: impl Iterator<Item = &'a str>) -> String {
        let v: Vec<&str> = names.collect();
        v.join(", ")
    }
}
