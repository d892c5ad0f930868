//! Action schemas (typed parameters, preconditions, add/delete effects,
//! conditional and universally quantified effects, a duration) and their
//! ground instances.

use crate::atom::{Atom, Literal, MAX_ARITY};
use crate::state::AtomSet;
use crate::symbols::{ObjId, PredId, RobotIdx, TypeId};
use serde::{Deserialize, Serialize};

/// A term of a schema: a parameter (by index into the binding) or a constant object.
///
/// Parameter 0 of every schema is `?self`, the robot that executes the action;
/// the variables of a `forall` are numbered after the schema's own parameters.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum Term {
    Param(u8),
    Const(ObjId),
}

/// An atom with terms instead of objects.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AtomTemplate {
    pub pred: PredId,
    pub args: Vec<Term>,
}

/// A literal template.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LitTemplate {
    pub atom: AtomTemplate,
    pub positive: bool,
}

/// A typed parameter.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Param {
    pub name: String,
    pub ty: TypeId,
}

/// PDDL's `forall (?v...) (when (cond) (effects))`: for every binding of the
/// variables under which `cond` holds in the state before the action, the
/// effects apply too.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CondEffect {
    pub forall: Vec<Param>,
    pub cond: Vec<LitTemplate>,
    pub add: Vec<AtomTemplate>,
    pub del: Vec<AtomTemplate>,
}

/// One action of a robot kind's library.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ActionSchema {
    pub name: String,
    /// `params[0]` is `?self`.
    pub params: Vec<Param>,
    pub pre: Vec<LitTemplate>,
    pub add: Vec<AtomTemplate>,
    pub del: Vec<AtomTemplate>,
    pub when: Vec<CondEffect>,
    /// Ticks the action takes; at least 1.
    pub duration: u32,
}

/// A ground action: robot, schema (index into its kind's library) and the
/// objects bound to the schema's parameters (`args[0]` is the robot's object).
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct GroundAction {
    pub robot: RobotIdx,
    pub schema: u16,
    pub args: Vec<ObjId>,
}

impl AtomTemplate {
    /// Grounds the template under `binding` (indexed by parameter number).
    pub fn ground(&self, binding: &[ObjId]) -> Atom {
        let mut args = [ObjId::NONE; MAX_ARITY];
        for (slot, t) in args.iter_mut().zip(&self.args) {
            *slot = match *t {
                Term::Param(i) => binding[i as usize],
                Term::Const(o) => o,
            };
        }
        Atom {
            pred: self.pred,
            args,
        }
    }

    /// Unifies the template with `atom`, extending `binding` (unbound slots hold
    /// [`ObjId::NONE`]). Returns false, leaving `binding` possibly extended, when
    /// they do not unify.
    pub fn unify(&self, atom: &Atom, binding: &mut [ObjId]) -> bool {
        if self.pred != atom.pred {
            return false;
        }
        for (t, &o) in self.args.iter().zip(&atom.args) {
            match *t {
                Term::Const(c) if c != o => return false,
                Term::Const(_) => {}
                Term::Param(i) => {
                    let slot = &mut binding[i as usize];
                    if *slot == ObjId::NONE {
                        *slot = o;
                    } else if *slot != o {
                        return false;
                    }
                }
            }
        }
        true
    }
}

impl LitTemplate {
    pub fn ground(&self, binding: &[ObjId]) -> Literal {
        Literal {
            atom: self.atom.ground(binding),
            positive: self.positive,
        }
    }
}

/// Whether `lit` holds in `state`.
pub fn holds(state: &AtomSet, lit: &Literal) -> bool {
    state.contains(&lit.atom) == lit.positive
}

impl GroundAction {
    /// The objects bound to the schema's parameters (`?self` first).
    pub fn binding(&self) -> &[ObjId] {
        &self.args
    }

    /// The first precondition that does not hold in `state`, if any.
    pub fn unmet_pre(&self, domain: &crate::Domain, state: &AtomSet) -> Option<Literal> {
        domain
            .schema(self)
            .pre
            .iter()
            .map(|p| p.ground(&self.args))
            .find(|l| !holds(state, l))
    }

    /// The atoms the action adds and deletes when it completes in `state`
    /// (conditional effects evaluated in `state`, before any change).
    pub fn effects(&self, domain: &crate::Domain, state: &AtomSet) -> (Vec<Atom>, Vec<Atom>) {
        let schema = domain.schema(self);
        let mut add: Vec<Atom> = schema.add.iter().map(|t| t.ground(&self.args)).collect();
        let mut del: Vec<Atom> = schema.del.iter().map(|t| t.ground(&self.args)).collect();
        for w in &schema.when {
            let mut binding = self.args.clone();
            for_each_binding(domain, &w.forall, &mut binding, &mut |b| {
                if w.cond.iter().all(|c| holds(state, &c.ground(b))) {
                    add.extend(w.add.iter().map(|t| t.ground(b)));
                    del.extend(w.del.iter().map(|t| t.ground(b)));
                }
            });
        }
        (add, del)
    }

    /// Whether completing the action in `state` would make `lit` false.
    pub fn undoes(&self, domain: &crate::Domain, state: &AtomSet, lit: &Literal) -> bool {
        let (add, del) = self.effects(domain, state);
        if lit.positive {
            del.contains(&lit.atom) && !add.contains(&lit.atom)
        } else {
            add.contains(&lit.atom)
        }
    }

    /// Applies the effects to `state`: deletions first, then additions (PDDL's
    /// rule: an atom both added and deleted ends up true).
    pub fn apply(&self, domain: &crate::Domain, state: &mut AtomSet) {
        let (add, del) = self.effects(domain, state);
        for a in &del {
            state.remove(a);
        }
        for a in &add {
            state.insert(a);
        }
    }
}

/// Calls `f` with `binding` extended by every combination of objects for `vars`
/// (each of its type).
pub fn for_each_binding(
    domain: &crate::Domain,
    vars: &[Param],
    binding: &mut Vec<ObjId>,
    f: &mut dyn FnMut(&[ObjId]),
) {
    match vars.split_first() {
        None => f(binding),
        Some((v, rest)) => {
            for o in domain.objects_of(v.ty) {
                binding.push(o);
                for_each_binding(domain, rest, binding, f);
                binding.pop();
            }
        }
    }
}
