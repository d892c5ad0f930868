//! Achievers on demand: the ground operators that make one literal true,
//! found from the action schemas when the literal is asked about, never by
//! grounding the whole team up front.
//!
//! A literal unifies with an effect template of a schema (an add for a
//! positive literal, a delete for a negative one, of the schema itself or of
//! one of its conditional effects); that binds some parameters (a *source*).
//! The others are enumerated over the objects of their types, pruned by the
//! static preconditions, and *anchored* where a positive precondition
//! mentions them: matched against the facts that hold instead of every
//! object (`reaches(?self, ?p)` gives the arm's places; `holding(?self, ?o)`
//! the object a robot carries). The bindings where every anchor holds are the
//! *supported* ones; a binding that is not has an unmet precondition more,
//! which is what lets the estimates skip the other bindings (see
//! `relaxed.rs`).

use super::{Operator, Planner};
use hbt_protocol::action::{LitTemplate, Term};
use hbt_protocol::atom::{Literal, MAX_ARITY};
use hbt_protocol::state::AtomSet;
use hbt_protocol::symbols::{ObjId, RobotIdx, TypeId};

/// How the supported bindings of a source relate to the others.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Coverage {
    /// They are all of them.
    Complete,
    /// Every other binding has at least this many more unmet preconditions.
    Partial(u32),
    /// Nothing anchors some free parameter: no supported bindings were
    /// given; enumerate them all.
    Unanchored,
}

/// One way a literal can come about: a robot's schema (or one of its
/// conditional effects) with the parameters the literal binds.
#[derive(Clone, Debug)]
pub(super) struct Source {
    pub robot: RobotIdx,
    pub schema: u16,
    /// Index into the schema's conditional effects.
    pub cond: Option<u16>,
    /// Schema parameters, then the conditional effect's `forall` variables;
    /// `ObjId::NONE` where the literal does not bind them.
    pub binding: Vec<ObjId>,
}

/// A source before its robot is known: what a schema of a kind gives any
/// robot of that kind (`binding[0]`, `?self`, filled in per robot).
#[derive(Clone, Debug)]
pub(super) struct KindSource {
    pub schema: u16,
    pub cond: Option<u16>,
    pub binding: Vec<ObjId>,
}

impl KindSource {
    /// The source of `robot` (whose object is `me`).
    pub fn of(&self, robot: RobotIdx, me: ObjId) -> Source {
        let mut binding = self.binding.clone();
        binding[0] = me;
        Source {
            robot,
            schema: self.schema,
            cond: self.cond,
            binding,
        }
    }
}

/// Every source of one literal, kept once per kind, not once per robot:
/// `on(item7, bin3)` comes from any quadruped's `PutOn(item7, bin3)`, the
/// same for each of a thousand of them (kept per robot, the memo of a
/// thousand-robot warehouse held gigabytes). Only a source whose effect
/// names `?self` (`at(?self, ?to)`) belongs to one robot, the one the
/// literal names.
#[derive(Clone, Debug, Default)]
pub(super) struct SourceSet {
    /// Per kind, the sources every robot of it has.
    any: Vec<Vec<KindSource>>,
    /// The robots the literal names at `?self`, by robot: all their
    /// sources (their kind's too), in order.
    named: Vec<(RobotIdx, Vec<KindSource>)>,
}

impl SourceSet {
    /// Every source, in the order of the team's operators (robot, schema,
    /// the schema's own effects before its conditional ones); with
    /// `robot`, that robot's alone.
    pub fn entries<'a>(
        &'a self,
        d: &hbt_protocol::Domain,
        robot: Option<RobotIdx>,
    ) -> Vec<(RobotIdx, &'a KindSource)> {
        let mut out: Vec<(RobotIdx, &'a KindSource)> = Vec::new();
        let of_robot = |r: RobotIdx, out: &mut Vec<(RobotIdx, &'a KindSource)>| {
            if let Ok(i) = self.named.binary_search_by_key(&r, |(n, _)| *n) {
                out.extend(self.named[i].1.iter().map(|k| (r, k)));
            } else if let Some(list) = self.any.get(d.robots[r.index()].kind) {
                out.extend(list.iter().map(|k| (r, k)));
            }
        };
        match robot {
            Some(r) => of_robot(r, &mut out),
            None if self.any.iter().all(Vec::is_empty) => {
                for (r, list) in &self.named {
                    out.extend(list.iter().map(|k| (*r, k)));
                }
            }
            None => {
                for r in 0..d.robots.len() {
                    of_robot(RobotIdx(r as u16), &mut out);
                }
            }
        }
        out
    }

    /// Every source, each with its robot filled in.
    pub fn expanded(&self, d: &hbt_protocol::Domain) -> Vec<Source> {
        self.entries(d, None)
            .into_iter()
            .map(|(r, k)| k.of(r, d.robots[r.index()].object))
            .collect()
    }
}

impl Planner {
    /// Every source of `lit`, in the order of the team's operators (robot,
    /// schema, the schema's own effects before its conditional ones).
    pub(super) fn make_sources(&self, lit: &Literal) -> Vec<Source> {
        self.make_source_set(lit).expanded(&self.domain)
    }

    /// [`Planner::make_sources`], kept per kind (see [`SourceSet`]).
    pub(super) fn make_source_set(&self, lit: &Literal) -> SourceSet {
        let d = &*self.domain;
        let mut set = SourceSet {
            any: vec![Vec::new(); d.kinds.len()],
            named: Vec::new(),
        };
        // Per kind, with `?self` unbound: what any of its robots gets;
        // per robot the literal names, with `?self` bound: what it gets.
        let mut named: Vec<RobotIdx> = lit
            .atom
            .used_args()
            .filter_map(|o| d.robot_of_object(o))
            .collect();
        named.sort_unstable();
        named.dedup();
        for (ki, kind) in d.kinds.iter().enumerate() {
            set.any[ki] = self.kind_sources(lit, &kind.actions, ObjId::NONE);
        }
        for r in named {
            let robot = &d.robots[r.index()];
            let own = self.kind_sources(lit, &d.kinds[robot.kind].actions, robot.object);
            set.named.push((r, own));
        }
        // A kind's sources are every one of its robots': `?self` is of
        // type `robot`, which the loader gives every robot (and only them).
        set
    }

    /// The sources of `lit` among `actions` with `?self` bound to `me`
    /// (`ObjId::NONE`: unbound, and then no template naming `?self` gives
    /// one), in order, each once.
    fn kind_sources(
        &self,
        lit: &Literal,
        actions: &[hbt_protocol::ActionSchema],
        me: ObjId,
    ) -> Vec<KindSource> {
        let mut out: Vec<KindSource> = Vec::new();
        let names_self = |t: &hbt_protocol::action::AtomTemplate| t.args.contains(&Term::Param(0));
        for (si, schema) in actions.iter().enumerate() {
            let first = out.len();
            let n = schema.params.len();
            let own = if lit.positive { &schema.add } else { &schema.del };
            for t in own.iter().filter(|t| t.pred == lit.atom.pred) {
                if me == ObjId::NONE && names_self(t) {
                    continue;
                }
                let mut b = vec![ObjId::NONE; n];
                b[0] = me;
                if t.unify(&lit.atom, &mut b) && self.typed(&b, &|i| schema.params[i].ty) {
                    push_unique(
                        &mut out,
                        first,
                        KindSource {
                            schema: si as u16,
                            cond: None,
                            binding: b,
                        },
                    );
                }
            }
            for (wi, w) in schema.when.iter().enumerate() {
                let eff = if lit.positive { &w.add } else { &w.del };
                for t in eff.iter().filter(|t| t.pred == lit.atom.pred) {
                    if me == ObjId::NONE && names_self(t) {
                        continue;
                    }
                    let mut b = vec![ObjId::NONE; n + w.forall.len()];
                    b[0] = me;
                    let ty = |i: usize| {
                        if i < n {
                            schema.params[i].ty
                        } else {
                            w.forall[i - n].ty
                        }
                    };
                    if t.unify(&lit.atom, &mut b) && self.typed(&b, &ty) {
                        push_unique(
                            &mut out,
                            first,
                            KindSource {
                                schema: si as u16,
                                cond: Some(wi as u16),
                                binding: b,
                            },
                        );
                    }
                }
            }
        }
        out
    }

    fn typed(&self, b: &[ObjId], ty: &dyn Fn(usize) -> TypeId) -> bool {
        b.iter().enumerate().all(|(i, o)| {
            *o == ObjId::NONE
                || ((o.0 as usize) < self.domain.objects.len() && self.domain.has_type(*o, ty(i)))
        })
    }

    /// The templates that constrain a source's binding: the schema's
    /// preconditions, and for a conditional effect its condition too.
    fn constraints<'a>(&'a self, src: &Source) -> (Vec<&'a LitTemplate>, Vec<TypeId>) {
        let schema = &self.domain.robot_kind(src.robot).actions[src.schema as usize];
        let mut lits: Vec<&LitTemplate> = schema.pre.iter().collect();
        let mut types: Vec<TypeId> = schema.params.iter().map(|p| p.ty).collect();
        if let Some(wi) = src.cond {
            let w = &schema.when[wi as usize];
            lits.extend(w.cond.iter());
            types.extend(w.forall.iter().map(|p| p.ty));
        }
        (lits, types)
    }

    /// Calls `f` with every valid full binding of `src` (right types, static
    /// preconditions hold), until `f` returns false. With `supported`, only
    /// the *supported* bindings in that state, and says how the others
    /// compare (see [`Coverage`]):
    ///
    /// - one free parameter: the values under which some positive
    ///   precondition mentioning it holds (the robot's place or the item's,
    ///   for a grab); any other value leaves all of them unmet;
    /// - several: the bindings under which every positive precondition
    ///   that mentions a free parameter holds; any other leaves one unmet.
    pub(super) fn for_each_binding(
        &self,
        src: &Source,
        supported: Option<&AtomSet>,
        f: &mut dyn FnMut(&[ObjId]) -> bool,
    ) -> Coverage {
        let (lits, types) = self.constraints(src);
        let free: Vec<usize> = (0..src.binding.len())
            .filter(|&i| src.binding[i] == ObjId::NONE)
            .collect();
        let mentions = |t: &LitTemplate, i: usize| t.atom.args.contains(&Term::Param(i as u8));
        let is_static = |t: &LitTemplate| self.domain.is_static(t.atom.pred);
        if let (Some(state), [i]) = (supported, free.as_slice()) {
            let i = *i;
            let dynamic: Vec<&LitTemplate> = lits
                .iter()
                .copied()
                .filter(|t| t.positive && !is_static(t) && mentions(t, i))
                .collect();
            if !dynamic.is_empty() {
                let mut values: Vec<ObjId> = Vec::new();
                let mut b = src.binding.clone();
                for t in &dynamic {
                    self.matches(t, &b, state, &mut |o| values.push(o[i]));
                }
                values.sort();
                values.dedup();
                let mut go = true;
                for v in values {
                    if !self.domain.has_type(v, types[i]) {
                        continue;
                    }
                    b[i] = v;
                    self.bind_rest(&[], 0, &types, &lits, &mut b, &mut go, f);
                    if !go {
                        break;
                    }
                }
                return Coverage::Partial(dynamic.len() as u32);
            }
        }
        // Anchors: positive static preconditions always (they must hold);
        // with `supported`, positive dynamic ones too, against that state.
        let mut anchors: Vec<(&LitTemplate, bool)> = Vec::new();
        let mut covered = vec![false; src.binding.len()];
        for pass_static in [true, false] {
            if !pass_static && supported.is_none() {
                break;
            }
            for t in lits
                .iter()
                .copied()
                .filter(|t| t.positive && is_static(t) == pass_static)
            {
                if free.iter().any(|&i| !covered[i] && mentions(t, i)) {
                    for &i in &free {
                        covered[i] |= mentions(t, i);
                    }
                    anchors.push((t, pass_static));
                }
            }
        }
        let rest: Vec<usize> = free.iter().copied().filter(|&i| !covered[i]).collect();
        if supported.is_some() && !rest.is_empty() {
            return Coverage::Unanchored;
        }
        let dynamic_anchors = anchors.iter().any(|(_, st)| !st);
        let mut b = src.binding.clone();
        let mut go = true;
        self.bind_anchors(&anchors, 0, &rest, &types, &lits, supported, &mut b, &mut go, f);
        if supported.is_some() && dynamic_anchors {
            Coverage::Partial(1)
        } else {
            Coverage::Complete
        }
    }

    /// Calls `f` with `b` extended by each fact of `set` (the statics for a
    /// static template) that `t` matches under `b`.
    fn matches(&self, t: &LitTemplate, b: &[ObjId], state: &AtomSet, f: &mut dyn FnMut(&[ObjId])) {
        let set = if self.domain.is_static(t.atom.pred) {
            &self.statics
        } else {
            state
        };
        let mut pattern = [None; MAX_ARITY];
        for (slot, a) in pattern.iter_mut().zip(&t.atom.args) {
            *slot = match *a {
                Term::Const(o) => Some(o),
                Term::Param(i) if b[i as usize] != ObjId::NONE => Some(b[i as usize]),
                Term::Param(_) => None,
            };
        }
        let mut ext = b.to_vec();
        set.for_each_match(t.atom.pred, pattern, &mut |a| {
            ext.copy_from_slice(b);
            let mut ok = true;
            for (arg, o) in t.atom.args.iter().zip(a.args) {
                if let Term::Param(i) = *arg {
                    let i = i as usize;
                    if ext[i] == ObjId::NONE {
                        ext[i] = o;
                    } else {
                        ok &= ext[i] == o;
                    }
                }
            }
            if ok {
                f(&ext);
            }
        });
    }

    #[allow(clippy::too_many_arguments)]
    fn bind_anchors(
        &self,
        anchors: &[(&LitTemplate, bool)],
        k: usize,
        rest: &[usize],
        types: &[TypeId],
        lits: &[&LitTemplate],
        state: Option<&AtomSet>,
        b: &mut Vec<ObjId>,
        go: &mut bool,
        f: &mut dyn FnMut(&[ObjId]) -> bool,
    ) {
        if !*go {
            return;
        }
        let Some(&(t, _)) = anchors.get(k) else {
            self.bind_rest(rest, 0, types, lits, b, go, f);
            return;
        };
        let mut found: Vec<Vec<ObjId>> = Vec::new();
        self.matches(t, b, state.unwrap_or(&self.statics), &mut |x| {
            found.push(x.to_vec())
        });
        for x in found {
            if x.iter().zip(b.iter()).enumerate().any(|(i, (n, o))| {
                *o == ObjId::NONE && *n != ObjId::NONE && !self.domain.has_type(*n, types[i])
            }) {
                continue;
            }
            let saved = std::mem::replace(b, x);
            self.bind_anchors(anchors, k + 1, rest, types, lits, state, b, go, f);
            *b = saved;
            if !*go {
                return;
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn bind_rest(
        &self,
        rest: &[usize],
        k: usize,
        types: &[TypeId],
        lits: &[&LitTemplate],
        b: &mut Vec<ObjId>,
        go: &mut bool,
        f: &mut dyn FnMut(&[ObjId]) -> bool,
    ) {
        if !*go {
            return;
        }
        // Static preconditions whose parameters are all bound must hold.
        let bound = |t: &LitTemplate| {
            t.atom
                .args
                .iter()
                .all(|a| !matches!(a, Term::Param(i) if b[*i as usize] == ObjId::NONE))
        };
        for t in lits.iter().filter(|t| self.domain.is_static(t.atom.pred)) {
            if bound(t) && !super::holds(&self.statics, &t.ground(b)) {
                return;
            }
        }
        let Some(&i) = rest.get(k) else {
            *go = f(b);
            return;
        };
        for o in self.domain.objects_of(types[i]).collect::<Vec<_>>() {
            b[i] = o;
            self.bind_rest(rest, k + 1, types, lits, b, go, f);
            if !*go {
                break;
            }
        }
        b[i] = ObjId::NONE;
    }

    /// The operator of `src` under a full `binding`: the action's own
    /// effects, or (for a conditional effect) the effect's, with its
    /// condition added to the preconditions. Static preconditions are left
    /// out (they hold: the binding was checked).
    pub(super) fn operator(&self, src: &Source, binding: &[ObjId]) -> Operator {
        let schema = &self.domain.robot_kind(src.robot).actions[src.schema as usize];
        let n = schema.params.len();
        let action = hbt_protocol::action::GroundAction {
            robot: src.robot,
            schema: src.schema,
            args: binding[..n].to_vec(),
        };
        let mut pre: Vec<Literal> = schema
            .pre
            .iter()
            .map(|t| t.ground(&action.args))
            .filter(|l| !self.domain.is_static(l.atom.pred))
            .collect();
        let effects: Vec<Literal> = match src.cond {
            None => schema
                .add
                .iter()
                .map(|t| Literal::pos(t.ground(&action.args)))
                .chain(schema.del.iter().map(|t| Literal::neg(t.ground(&action.args))))
                .collect(),
            Some(wi) => {
                let w = &schema.when[wi as usize];
                for c in &w.cond {
                    let l = c.ground(binding);
                    if !self.domain.is_static(l.atom.pred) && !pre.contains(&l) {
                        pre.push(l);
                    }
                }
                w.add
                    .iter()
                    .map(|t| Literal::pos(t.ground(binding)))
                    .chain(w.del.iter().map(|t| Literal::neg(t.ground(binding))))
                    .collect()
            }
        };
        Operator {
            duration: schema.duration,
            action,
            pre,
            effects,
            cond: src.cond.map(|wi| (wi, binding[n..].to_vec())),
        }
    }

    /// Every operator that makes `lit` true, in the team's order (robot,
    /// schema, arguments; an action's own effects before its conditional
    /// ones). Built on demand; meant for listing (prompts, explanations),
    /// not for the estimates, which never list them all.
    pub fn achievers(&self, lit: &Literal) -> Vec<Operator> {
        let mut out: Vec<Operator> = Vec::new();
        for src in self.make_sources(lit) {
            self.for_each_binding(&src, None, &mut |b| {
                out.push(self.operator(&src, b));
                true
            });
        }
        out.sort_by(|a, b| a.order_key().cmp(&b.order_key()));
        out.dedup_by(|a, b| a.order_key() == b.order_key());
        out
    }

    /// Whether any action of the team can make `lit` true at all.
    pub fn can_achieve(&self, lit: &Literal) -> bool {
        if let Some(&known) = self.achievable.lock().expect("achievable cache").get(lit) {
            return known;
        }
        let mut any = false;
        for src in self.make_sources(lit) {
            self.for_each_binding(&src, None, &mut |_| {
                any = true;
                false
            });
            if any {
                break;
            }
        }
        self.achievable
            .lock()
            .expect("achievable cache")
            .insert(*lit, any);
        any
    }

    /// Every ground action of `robot` whose static preconditions hold: what
    /// the exhaustive baselines search over. Errors past `limit`.
    pub fn ground_actions(
        &self,
        robot: RobotIdx,
        limit: usize,
    ) -> Result<Vec<hbt_protocol::action::GroundAction>, super::PlanningError> {
        let d = &*self.domain;
        let r = &d.robots[robot.index()];
        let mut out = Vec::new();
        for (si, schema) in d.kinds[r.kind].actions.iter().enumerate() {
            let mut b = vec![ObjId::NONE; schema.params.len()];
            b[0] = r.object;
            let src = Source {
                robot,
                schema: si as u16,
                cond: None,
                binding: b,
            };
            let mut over = false;
            self.for_each_binding(&src, None, &mut |b| {
                out.push(hbt_protocol::action::GroundAction {
                    robot,
                    schema: si as u16,
                    args: b.to_vec(),
                });
                over = out.len() > limit;
                !over
            });
            if over {
                return Err(super::PlanningError::TooLarge {
                    limit,
                    schema: schema.name.clone(),
                });
            }
        }
        out.sort();
        Ok(out)
    }
}

/// Adds `s` unless the same schema gave it already (only one schema's
/// sources, from `first` on, can be the same).
fn push_unique(out: &mut Vec<KindSource>, first: usize, s: KindSource) {
    if !out[first..]
        .iter()
        .any(|x| x.schema == s.schema && x.cond == s.cond && x.binding == s.binding)
    {
        out.push(s);
    }
}
