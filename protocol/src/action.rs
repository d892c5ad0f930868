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
    pub fn effects(&self, domain: &crate::Domain, state: &AtomSet) -> Effects {
        let schema = domain.schema(self);
        let mut add: Vec<Atom> = schema.add.iter().map(|t| t.ground(&self.args)).collect();
        let mut del: Vec<Atom> = schema.del.iter().map(|t| t.ground(&self.args)).collect();
        for w in &schema.when {
            for b in satisfying_bindings(domain, state, &self.args, w) {
                add.extend(w.add.iter().map(|t| t.ground(&b)));
                del.extend(w.del.iter().map(|t| t.ground(&b)));
            }
        }
        Effects { add, del }
    }

    /// Whether completing the action in `state` would make `lit` false.
    /// (To test many literals, take [`GroundAction::effects`] once.)
    pub fn undoes(&self, domain: &crate::Domain, state: &AtomSet, lit: &Literal) -> bool {
        self.effects(domain, state).undoes(lit)
    }

    /// Applies the effects to `state`: deletions first, then additions (PDDL's
    /// rule: an atom both added and deleted ends up true).
    pub fn apply(&self, domain: &crate::Domain, state: &mut AtomSet) {
        let e = self.effects(domain, state);
        for a in &e.del {
            state.remove(a);
        }
        for a in &e.add {
            state.insert(a);
        }
    }
}

/// What a ground action does when it completes in one state: the atoms it
/// adds and deletes, conditional effects evaluated.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Effects {
    pub add: Vec<Atom>,
    pub del: Vec<Atom>,
}

impl Effects {
    /// Whether these effects make `lit` false (an atom both added and
    /// deleted ends up true).
    pub fn undoes(&self, lit: &Literal) -> bool {
        if lit.positive {
            self.del.contains(&lit.atom) && !self.add.contains(&lit.atom)
        } else {
            self.add.contains(&lit.atom)
        }
    }
}

/// The bindings of `w`'s `forall` variables (after `args`) under which its
/// condition holds in `state`, in the order of nested loops over the
/// variables' objects (lexicographic by object).
///
/// A variable that a positive literal of the condition names is bound by the
/// atoms of `state` that match that literal, not by every object of its type:
/// `forall ?p - place: if at(?self, ?p), del at(?self, ?p)` reads the robot's
/// one place, not a thousand shelves. Any binding where the whole condition
/// holds makes that literal true, so none is missed.
fn satisfying_bindings(
    domain: &crate::Domain,
    state: &AtomSet,
    args: &[ObjId],
    w: &CondEffect,
) -> Vec<Vec<ObjId>> {
    let mut binding = args.to_vec();
    binding.resize(args.len() + w.forall.len(), ObjId::NONE);
    let mut found = Vec::new();
    bind_rest(domain, state, args.len(), w, &mut binding, &mut found);
    if found.len() > 1 {
        found.sort_unstable_by(|a: &Vec<ObjId>, b: &Vec<ObjId>| a[args.len()..].cmp(&b[args.len()..]));
    }
    found
}

fn bind_rest(
    domain: &crate::Domain,
    state: &AtomSet,
    first_var: usize,
    w: &CondEffect,
    binding: &mut Vec<ObjId>,
    found: &mut Vec<Vec<ObjId>>,
) {
    let unbound = |t: &Term| matches!(t, Term::Param(i) if binding[*i as usize] == ObjId::NONE);
    let Some(var) = (first_var..binding.len()).find(|&i| binding[i] == ObjId::NONE) else {
        if w.cond.iter().all(|c| holds(state, &c.ground(binding))) {
            found.push(binding.clone());
        }
        return;
    };
    if let Some(lit) = w
        .cond
        .iter()
        .find(|c| c.positive && c.atom.args.iter().any(unbound))
    {
        let mut pattern = [None; MAX_ARITY];
        for (slot, t) in pattern.iter_mut().zip(&lit.atom.args) {
            *slot = match *t {
                Term::Const(o) => Some(o),
                Term::Param(i) => Some(binding[i as usize]).filter(|o| *o != ObjId::NONE),
            };
        }
        let mut matches = Vec::new();
        state.for_each_match(lit.atom.pred, pattern, &mut |a| matches.push(*a));
        for a in matches {
            let before = binding.clone();
            let typed = lit.atom.unify(&a, binding)
                && (first_var..binding.len()).all(|i| {
                    before[i] != ObjId::NONE
                        || binding[i] == ObjId::NONE
                        || domain.has_type(binding[i], w.forall[i - first_var].ty)
                });
            if typed {
                bind_rest(domain, state, first_var, w, binding, found);
            }
            binding.copy_from_slice(&before);
        }
        return;
    }
    // Named by no positive literal: every object of its type.
    let ty = w.forall[var - first_var].ty;
    for o in domain.objects_of(ty) {
        binding[var] = o;
        bind_rest(domain, state, first_var, w, binding, found);
    }
    binding[var] = ObjId::NONE;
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
