//! Preconditions quantified over facts that never change: PDDL's `forall`
//! in a precondition, restricted to what a loader can compile away.
//!
//! ```toml
//! [[action]]
//! name = "Stir"
//! params = ["?t - item", "?c - place", "?r - recipe"]
//! pre = ["holding(?self, ?t)", "at(?self, ?c)"]
//!   # Every input of the recipe is in the container.
//!   [[action.each]]
//!   forall = ["?x - substance"]
//!   if = ["needs(?r, ?x)"]
//!   pre = ["contains(?c, ?x)"]
//! ```
//!
//! A recipe has as many inputs as it has, and a schema as many
//! preconditions as it lists: `each` says "for every `?x` with `needs(?r,
//! ?x)`, `contains(?c, ?x)`". Its `if` names only static predicates (no
//! action of the team changes them), so their facts are the scenario's
//! `init`, and the loader writes the action out once per binding of the
//! schema's parameters that the `if` names (`?r`): `Stir_lemonade`, with
//! `?r` the constant `lemonade` and one precondition per input. Everything
//! downstream (grounding, the planner, trees, the LLM's prompt, BT.CPP
//! export) sees plain actions. Done this way rather than as a quantified
//! condition inside the tree because a tree's conditions are literals: a
//! failed "all inputs in the pot" could not be extended input by input.

use crate::action::{ActionSchema, AtomTemplate, CondEffect, LitTemplate, Param, Term};
use crate::atom::Atom;
use crate::domain::ObjectDecl;
use crate::symbols::ObjId;
use std::collections::HashSet;

/// The most actions one schema may be written out to: each binding of its
/// quantified parameters is one (a scenario with thousands of recipes
/// would rather list them as kinds of its own).
pub(crate) const MAX_SPECIALIZED: usize = 4096;

/// One `[[action.each]]` block, parsed: its `forall` variables are numbered
/// after the schema's parameters.
#[derive(Clone, Debug)]
pub(crate) struct EachPre {
    pub forall: Vec<Param>,
    pub cond: Vec<LitTemplate>,
    pub pre: Vec<LitTemplate>,
}

/// What the loader needs of the scenario to write a schema out.
pub(crate) struct Facts<'a> {
    pub init: &'a HashSet<Atom>,
    pub by_type: &'a [Vec<ObjId>],
    pub objects: &'a [ObjectDecl],
}

/// The schema's parameters (beyond `?self`) that the `if`s of `each` name,
/// in order.
pub(crate) fn quantified_params(schema: &ActionSchema, each: &[EachPre]) -> Vec<u8> {
    let n = schema.params.len() as u8;
    let mut out: Vec<u8> = each
        .iter()
        .flat_map(|e| e.cond.iter())
        .flat_map(|l| l.atom.args.iter())
        .filter_map(|t| match *t {
            Term::Param(i) if i < n => Some(i),
            _ => None,
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The actions `schema` stands for: one per binding of its quantified
/// parameters (objects of their types), each with those parameters
/// replaced by the objects, dropped from its parameters, named
/// `Name_obj[_obj...]`, and with the `each` preconditions written out
/// for every binding of the `forall` variables under which the `if`
/// holds in `init`. Err(message) when there are more than
/// [`MAX_SPECIALIZED`].
pub(crate) fn specialize(
    schema: &ActionSchema,
    each: &[EachPre],
    facts: &Facts<'_>,
) -> Result<Vec<ActionSchema>, String> {
    let fixed = quantified_params(schema, each);
    let domains: Vec<&[ObjId]> = fixed
        .iter()
        .map(|&i| facts.by_type[schema.params[i as usize].ty.0 as usize].as_slice())
        .collect();
    let count = domains.iter().try_fold(1usize, |n, d| n.checked_mul(d.len()));
    if count.is_none_or(|c| c > MAX_SPECIALIZED) {
        return Err(format!(
            "`{}` would be written out once per binding of {}: more than {MAX_SPECIALIZED} actions",
            schema.name,
            fixed
                .iter()
                .map(|&i| format!("?{}", schema.params[i as usize].name))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let mut out = Vec::new();
    let mut pick = vec![0usize; fixed.len()];
    if domains.iter().any(|d| d.is_empty()) {
        return Ok(out);
    }
    loop {
        let chosen: Vec<ObjId> = pick.iter().zip(&domains).map(|(&k, d)| d[k]).collect();
        out.push(one(schema, each, &fixed, &chosen, facts));
        // The next binding, the last parameter fastest.
        let mut i = pick.len();
        loop {
            if i == 0 {
                return Ok(out);
            }
            i -= 1;
            pick[i] += 1;
            if pick[i] < domains[i].len() {
                break;
            }
            pick[i] = 0;
        }
    }
}

/// `schema` with `fixed[k]` bound to `chosen[k]`.
fn one(
    schema: &ActionSchema,
    each: &[EachPre],
    fixed: &[u8],
    chosen: &[ObjId],
    facts: &Facts<'_>,
) -> ActionSchema {
    // Old parameter number -> its new term.
    let n = schema.params.len();
    let mut map: Vec<Term> = Vec::with_capacity(n);
    let mut next = 0u8;
    for i in 0..n as u8 {
        match fixed.iter().position(|&f| f == i) {
            Some(k) => map.push(Term::Const(chosen[k])),
            None => {
                map.push(Term::Param(next));
                next += 1;
            }
        }
    }
    // A `when`'s own variables come after the parameters: they move down
    // by the number dropped.
    let shift = fixed.len() as u8;
    let term = |t: &Term| match *t {
        Term::Param(i) if (i as usize) < n => map[i as usize],
        Term::Param(i) => Term::Param(i - shift),
        c => c,
    };
    let atom = |a: &AtomTemplate| AtomTemplate {
        pred: a.pred,
        args: a.args.iter().map(term).collect(),
    };
    let lit = |l: &LitTemplate| LitTemplate {
        atom: atom(&l.atom),
        positive: l.positive,
    };
    let mut pre: Vec<LitTemplate> = schema.pre.iter().map(lit).collect();
    for e in each {
        for binding in satisfying(e, n, &map, facts) {
            let ground = |t: &Term| match *t {
                Term::Param(i) if (i as usize) >= n => Term::Const(binding[i as usize - n]),
                other => term(&other),
            };
            for l in &e.pre {
                let l = LitTemplate {
                    atom: AtomTemplate {
                        pred: l.atom.pred,
                        args: l.atom.args.iter().map(ground).collect(),
                    },
                    positive: l.positive,
                };
                if !pre.contains(&l) {
                    pre.push(l);
                }
            }
        }
    }
    let names: Vec<&str> = chosen
        .iter()
        .map(|o| facts.objects[o.0 as usize].name.as_str())
        .collect();
    // An `if` of constants and its own variables only binds nothing: the
    // action keeps its name.
    let name = if names.is_empty() {
        schema.name.clone()
    } else {
        format!("{}_{}", schema.name, names.join("_"))
    };
    ActionSchema {
        name,
        params: schema
            .params
            .iter()
            .enumerate()
            .filter(|(i, _)| !fixed.contains(&(*i as u8)))
            .map(|(_, p)| p.clone())
            .collect(),
        pre,
        add: schema.add.iter().map(atom).collect(),
        del: schema.del.iter().map(atom).collect(),
        when: schema
            .when
            .iter()
            .map(|w| CondEffect {
                forall: w.forall.clone(),
                cond: w.cond.iter().map(lit).collect(),
                add: w.add.iter().map(atom).collect(),
                del: w.del.iter().map(atom).collect(),
            })
            .collect(),
        duration: schema.duration,
    }
}

/// The bindings of `e`'s `forall` variables under which every `if` holds in
/// `init`, the schema's quantified parameters bound by `map`.
fn satisfying(e: &EachPre, n: usize, map: &[Term], facts: &Facts<'_>) -> Vec<Vec<ObjId>> {
    let mut out = Vec::new();
    let mut binding = vec![ObjId::NONE; e.forall.len()];
    fn go(
        e: &EachPre,
        n: usize,
        map: &[Term],
        facts: &Facts<'_>,
        k: usize,
        b: &mut Vec<ObjId>,
        out: &mut Vec<Vec<ObjId>>,
    ) {
        if k == b.len() {
            let holds = e.cond.iter().all(|l| {
                let mut args = [ObjId::NONE; crate::atom::MAX_ARITY];
                for (slot, t) in args.iter_mut().zip(&l.atom.args) {
                    *slot = match *t {
                        Term::Const(o) => o,
                        Term::Param(i) if (i as usize) >= n => b[i as usize - n],
                        Term::Param(i) => match map[i as usize] {
                            Term::Const(o) => o,
                            // Checked by the loader: an `if` names no
                            // parameter that stays one.
                            Term::Param(_) => ObjId::NONE,
                        },
                    };
                }
                facts.init.contains(&Atom {
                    pred: l.atom.pred,
                    args,
                }) == l.positive
            });
            if holds {
                out.push(b.clone());
            }
            return;
        }
        for &o in &facts.by_type[e.forall[k].ty.0 as usize] {
            b[k] = o;
            go(e, n, map, facts, k + 1, b, out);
        }
    }
    go(e, n, map, facts, 0, &mut binding, &mut out);
    out
}
