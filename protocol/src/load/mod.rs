//! Loading robot kind files and scenario files (TOML) into a [`Scenario`].
//!
//! Every error names the file, the line and column, and the offending name, and
//! lists the valid names. See `deploy/robots/*.toml` and
//! `deploy/scenarios/*.toml` for the format; each file documents itself.

mod btcpp_names;
mod each;
mod error;
mod raw;
mod suggest;
mod syntax;

pub use btcpp_names::is_btcpp_node;
pub use error::LoadError;

/// The literal syntax `not name(arg, ...)`, for `Domain::parse_literal`.
pub(crate) fn parse_literal_syntax(s: &str) -> Result<syntax::LitSyntax<'_>, String> {
    syntax::parse_literal(s)
}

use crate::action::{ActionSchema, AtomTemplate, CondEffect, LitTemplate, Param, Term};
use crate::atom::{Atom, Literal, MAX_ARITY};
use crate::domain::{Domain, ObjectDecl, Predicate, Robot, RobotKind};
use crate::scenario::{Disturbance, DisturbanceEffect, Randomization, Scenario, Trigger, Visibility};
use crate::state::AtomIndexer;
use crate::symbols::{ObjId, PredId, RobotIdx, TypeId};
use error::SourceFile;
use raw::{RawAction, RawKind, RawScenario, S};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use suggest::did_you_mean;

/// The largest atom space (in bits) a scenario may have: 64 Mbit = 8 MiB per state.
const MAX_ATOM_SPACE: u64 = 1 << 26;

/// Where robot kinds come from besides the scenario's `robot_dir`.
#[derive(Clone, Copy, Debug, Default)]
pub struct LoadOptions<'a> {
    /// `(kind name, file text)` pairs shipped inside the binary, used when the
    /// kind's file is not found on disk.
    pub builtin_kinds: &'a [(&'a str, &'a str)],
    /// Where those kinds live in the repository, under `deploy/` (messages
    /// name `<built-in>/<dir>/<kind>.toml`); `robots` when empty.
    pub builtin_dir: &'a str,
}

/// Loads a scenario file and the robot kind files it names.
pub fn load_scenario(path: &Path, opts: LoadOptions<'_>) -> Result<Scenario, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    load_scenario_text(path.to_path_buf(), text, opts)
}

/// Loads a scenario from text; `path` names it in messages and anchors `robot_dir`.
pub fn load_scenario_text(path: PathBuf, text: String, opts: LoadOptions<'_>) -> Result<Scenario, LoadError> {
    let file = SourceFile { path, text };
    let raw: RawScenario = file.parse()?;
    if !raw.tasks.is_empty() {
        return Err(
            file.err("this file is a suite ([[task]] entries): load it with `hbt bench` (load_suite)")
        );
    }
    let kinds = load_kinds(&file, &raw, opts)?;
    Builder::new(&file, raw, kinds)?.build()
}

/// Loads a scenario file or a suite (see [`load_suite`]), whichever it is:
/// one scenario, or a suite's tasks (for benches that take either).
pub fn load_scenarios(path: &Path, opts: LoadOptions<'_>) -> Result<Vec<Scenario>, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let raw: RawScenario = SourceFile {
        path: path.to_path_buf(),
        text: text.clone(),
    }
    .parse()?;
    if raw.tasks.is_empty() {
        Ok(vec![load_scenario_text(path.to_path_buf(), text, opts)?])
    } else {
        load_suite_text(path.to_path_buf(), text, opts)
    }
}

/// Loads a suite: a scenario file whose `[[task]]` entries each give a name, a
/// goal and atoms to add to the world's `init`. Every task becomes a scenario
/// named `<suite>/<task>`; an error names the file and the task's line.
pub fn load_suite(path: &Path, opts: LoadOptions<'_>) -> Result<Vec<Scenario>, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    load_suite_text(path.to_path_buf(), text, opts)
}

pub fn load_suite_text(
    path: PathBuf,
    text: String,
    opts: LoadOptions<'_>,
) -> Result<Vec<Scenario>, LoadError> {
    let file = SourceFile { path, text };
    let raw: RawScenario = file.parse()?;
    if raw.tasks.is_empty() {
        return Err(file.err("a suite needs at least one [[task]]"));
    }
    let kinds = load_kinds(&file, &raw, opts)?;
    let mut out = Vec::new();
    for t in &raw.tasks {
        let mut one = raw.clone();
        one.tasks.clear();
        one.name = format!("{}/{}", raw.name, t.name.get_ref());
        if !t.description.is_empty() {
            one.description = t.description.clone();
        }
        one.goal = t.goal.clone();
        one.init.extend(t.init.iter().cloned());
        if one.goal.is_empty() {
            return Err(file.err_at(t.name.span(), format!("task `{}` has no goal", t.name.get_ref())));
        }
        let needs: Vec<String> = t.needs.iter().map(|n| n.get_ref().clone()).collect();
        for (n, raw) in needs.iter().zip(&t.needs) {
            if !kinds.iter().any(|(_, k)| k.kind.get_ref() == n) {
                let known: Vec<&str> = kinds.iter().map(|(_, k)| k.kind.get_ref().as_str()).collect();
                let msg = format!(
                    "task `{}` needs kind `{n}`, which no robot has (kinds: {})",
                    t.name.get_ref(),
                    known.join(", ")
                );
                return Err(file.err_at(raw.span(), msg));
            }
        }
        let mut task = Builder::new(
            &file,
            one,
            kinds
                .iter()
                .map(|(f, k)| {
                    (
                        SourceFile {
                            path: f.path.clone(),
                            text: f.text.clone(),
                        },
                        k.clone(),
                    )
                })
                .collect(),
        )?
        .build()?;
        task.needs = needs;
        out.push(task);
    }
    Ok(out)
}

/// Reads every distinct kind the scenario's robots name, in first-use order.
fn load_kinds(
    file: &SourceFile,
    raw: &RawScenario,
    opts: LoadOptions<'_>,
) -> Result<Vec<(SourceFile, RawKind)>, LoadError> {
    let base = file.path.parent().unwrap_or(Path::new("."));
    let dir = base.join(raw.robot_dir.as_deref().unwrap_or("../robots"));
    let mut out: Vec<(SourceFile, RawKind)> = Vec::new();
    for r in &raw.robots {
        let name = r.kind.get_ref();
        if out.iter().any(|(_, k)| k.kind.get_ref() == name) {
            continue;
        }
        if !syntax::is_ident(name) {
            // A path where a name belongs: say which name and where its
            // file is looked for.
            let stem = Path::new(name).file_stem().and_then(|s| s.to_str()).unwrap_or("");
            let hint = if syntax::is_ident(stem) {
                format!(
                    ": a kind is named by its file's name without `.toml` (`kind = \"{stem}\"`), looked for as {} (or set `robot_dir` to the folder of its file)",
                    dir.join(format!("{stem}.toml")).display()
                )
            } else {
                String::new()
            };
            return Err(file.err_at(r.kind.span(), format!("`{name}` is not a valid kind name{hint}")));
        }
        let on_disk = dir.join(format!("{name}.toml"));
        let src = if let Ok(text) = std::fs::read_to_string(&on_disk) {
            SourceFile { path: on_disk, text }
        } else if let Some((_, text)) = opts.builtin_kinds.iter().find(|(k, _)| k == name) {
            SourceFile {
                path: PathBuf::from(format!(
                    "<built-in>/{}/{name}.toml",
                    if opts.builtin_dir.is_empty() {
                        "robots"
                    } else {
                        opts.builtin_dir
                    }
                )),
                text: text.to_string(),
            }
        } else {
            let mut known: Vec<String> = std::fs::read_dir(&dir)
                .into_iter()
                .flatten()
                .flatten()
                .filter_map(|e| {
                    let p = e.path();
                    (p.extension()? == "toml").then(|| p.file_stem()?.to_str().map(String::from))?
                })
                .chain(opts.builtin_kinds.iter().map(|(k, _)| k.to_string()))
                .collect();
            known.sort();
            known.dedup();
            return Err(file.err_at(
                r.kind.span(),
                format!(
                    "unknown robot kind `{name}`: no file {} and no built-in kind of that name{} (known kinds: {})",
                    on_disk.display(),
                    did_you_mean(name, known.iter().map(String::as_str)).replacen(": ", "; ", 1),
                    known.join(", ")
                ),
            ));
        };
        let mut kind: RawKind = src.parse()?;
        if kind.kind.get_ref() != name {
            return Err(src.err_at(
                kind.kind.span(),
                format!(
                    "this file declares kind `{}` but is loaded as kind `{name}`",
                    kind.kind.get_ref()
                ),
            ));
        }
        kind.kind = S::new(kind.kind.span(), name.clone());
        out.push((src, kind));
    }
    Ok(out)
}

/// Assembles the domain and scenario from the raw files, resolving every name.
struct Builder<'a> {
    file: &'a SourceFile,
    raw: RawScenario,
    kinds: Vec<(SourceFile, RawKind)>,
    types: Vec<String>,
    predicates: Vec<Predicate>,
    /// Where each predicate was declared first, for conflict messages.
    pred_origin: Vec<PathBuf>,
    objects: Vec<ObjectDecl>,
    obj_index: HashMap<String, ObjId>,
}

impl<'a> Builder<'a> {
    fn new(
        file: &'a SourceFile,
        raw: RawScenario,
        kinds: Vec<(SourceFile, RawKind)>,
    ) -> Result<Builder<'a>, LoadError> {
        let mut b = Builder {
            file,
            raw,
            kinds,
            types: vec!["robot".to_string()],
            predicates: Vec::new(),
            pred_origin: Vec::new(),
            objects: Vec::new(),
            obj_index: HashMap::new(),
        };
        b.collect_types()?;
        b.collect_predicates()?;
        b.collect_objects()?;
        Ok(b)
    }

    fn collect_types(&mut self) -> Result<(), LoadError> {
        let lists = self
            .kinds
            .iter()
            .map(|(f, k)| (f, &k.types))
            .chain(std::iter::once((self.file, &self.raw.types)));
        for (f, list) in lists {
            for t in list {
                if !syntax::is_ident(t.get_ref()) {
                    return Err(f.err_at(t.span(), format!("`{}` is not a valid type name", t.get_ref())));
                }
                if !self.types.contains(t.get_ref()) {
                    self.types.push(t.get_ref().clone());
                }
            }
        }
        if self.types.len() > 64 {
            return Err(self.file.err(format!(
                "{} types declared; at most 64 are supported",
                self.types.len()
            )));
        }
        Ok(())
    }

    fn type_id(&self, f: &SourceFile, name: &str, span: std::ops::Range<usize>) -> Result<TypeId, LoadError> {
        self.types
            .iter()
            .position(|t| t == name)
            .map(|i| TypeId(i as u8))
            .ok_or_else(|| {
                f.err_at(
                    span,
                    format!(
                        "unknown type `{name}`{} (declared types: {})",
                        did_you_mean(name, self.types.iter().map(String::as_str)),
                        self.types.join(", ")
                    ),
                )
            })
    }

    fn collect_predicates(&mut self) -> Result<(), LoadError> {
        let mut decls: Vec<(usize, S)> = Vec::new();
        for (i, (_, k)) in self.kinds.iter().enumerate() {
            decls.extend(k.predicates.iter().map(|p| (i, p.clone())));
        }
        let scenario_idx = self.kinds.len();
        decls.extend(self.raw.predicates.iter().map(|p| (scenario_idx, p.clone())));
        for (i, decl) in decls {
            let f = if i == scenario_idx {
                self.file
            } else {
                &self.kinds[i].0
            };
            let syn = syntax::parse_literal(decl.get_ref()).map_err(|m| f.err_at(decl.span(), m))?;
            if let Some(why) = btcpp_names::node_name_refused(syn.name) {
                return Err(f.err_at(decl.span(), why));
            }
            if !syn.positive {
                return Err(f.err_at(decl.span(), "a predicate declaration cannot be negated"));
            }
            if syn.args.len() > MAX_ARITY {
                return Err(f.err_at(
                    decl.span(),
                    format!(
                        "predicate `{}` has {} parameters; at most {MAX_ARITY} are supported",
                        syn.name,
                        syn.args.len()
                    ),
                ));
            }
            let params = syn
                .args
                .iter()
                .map(|t| self.type_id(f, t, decl.span()))
                .collect::<Result<Vec<_>, _>>()?;
            if let Some(j) = self.predicates.iter().position(|p| p.name == syn.name) {
                if self.predicates[j].params != params {
                    return Err(f.err_at(
                        decl.span(),
                        format!(
                            "predicate `{}` is declared differently in {}",
                            syn.name,
                            self.pred_origin[j].display()
                        ),
                    ));
                }
                continue;
            }
            self.predicates.push(Predicate {
                name: syn.name.to_string(),
                params,
                is_static: true,
            });
            self.pred_origin.push(f.path.clone());
        }
        Ok(())
    }

    fn add_object(&mut self, name: &str, types: u64, span: std::ops::Range<usize>) -> Result<(), LoadError> {
        if self.obj_index.contains_key(name) {
            return Err(self
                .file
                .err_at(span, format!("object `{name}` is declared twice")));
        }
        if self.objects.len() >= u16::MAX as usize - 1 {
            return Err(self.file.err_at(span, "too many objects"));
        }
        self.obj_index
            .insert(name.to_string(), ObjId(self.objects.len() as u16));
        self.objects.push(ObjectDecl {
            name: name.to_string(),
            types,
        });
        Ok(())
    }

    fn collect_objects(&mut self) -> Result<(), LoadError> {
        let robots: Vec<S> = self.raw.robots.iter().map(|r| r.name.clone()).collect();
        if robots.is_empty() {
            return Err(self.file.err("the scenario has no [[robot]]"));
        }
        for r in robots {
            if !syntax::is_ident(r.get_ref()) {
                return Err(self
                    .file
                    .err_at(r.span(), format!("`{}` is not a valid robot name", r.get_ref())));
            }
            if let Some(why) = btcpp_names::tree_name_refused(r.get_ref()) {
                return Err(self.file.err_at(r.span(), why));
            }
            let name = r.get_ref().as_str();
            let leaf = self.predicates.iter().any(|p| p.name == name)
                || self
                    .kinds
                    .iter()
                    .any(|(_, k)| k.actions.iter().any(|a| a.name.get_ref() == name));
            if leaf {
                return Err(self.file.err_at(
                    r.span(),
                    format!(
                        "a robot cannot be called `{name}`: an action or condition has that name, and the \
                         exported tree (`<BehaviorTree ID=\"{name}\">`) would clash with it; rename it"
                    ),
                ));
            }
            self.add_object(r.get_ref(), 1, r.span())?;
        }
        let decls = self.raw.objects.clone();
        for d in decls {
            let (names, types) =
                syntax::parse_objects(d.get_ref()).map_err(|m| self.file.err_at(d.span(), m))?;
            let mut mask = 0u64;
            for t in types {
                mask |= 1 << self.type_id(self.file, t, d.span())?.0;
            }
            for n in names {
                self.add_object(n, mask, d.span())?;
            }
        }
        Ok(())
    }

    fn object_names_of(&self, ty: TypeId) -> String {
        let v: Vec<&str> = self
            .objects
            .iter()
            .filter(|o| o.types & (1 << ty.0) != 0)
            .map(|o| o.name.as_str())
            .collect();
        if v.is_empty() { "none".into() } else { v.join(", ") }
    }

    fn pred(&self, f: &SourceFile, name: &str, span: std::ops::Range<usize>) -> Result<PredId, LoadError> {
        self.predicates
            .iter()
            .position(|p| p.name == name)
            .map(|i| PredId(i as u16))
            .ok_or_else(|| {
                let names: Vec<&str> = self.predicates.iter().map(|p| p.name.as_str()).collect();
                f.err_at(
                    span,
                    format!(
                        "unknown predicate `{name}`{} (declared predicates: {})",
                        did_you_mean(name, names.iter().copied()),
                        names.join(", ")
                    ),
                )
            })
    }

    fn object(&self, f: &SourceFile, name: &str, span: std::ops::Range<usize>) -> Result<ObjId, LoadError> {
        self.obj_index.get(name).copied().ok_or_else(|| {
            let names: Vec<&str> = self.objects.iter().map(|o| o.name.as_str()).collect();
            f.err_at(
                span,
                format!(
                    "unknown object `{name}`{} (objects: {})",
                    did_you_mean(name, names.iter().copied()),
                    names.join(", ")
                ),
            )
        })
    }

    /// A template literal inside an action; `params` are the names in scope.
    fn lit_template(&self, f: &SourceFile, s: &S, params: &[Param]) -> Result<LitTemplate, LoadError> {
        let syn = syntax::parse_literal(s.get_ref()).map_err(|m| f.err_at(s.span(), m))?;
        let pred = self.pred(f, syn.name, s.span())?;
        let arity = self.predicates[pred.0 as usize].params.len();
        if syn.args.len() != arity {
            return Err(f.err_at(
                s.span(),
                format!(
                    "`{}` takes {arity} arguments, `{}` gives {}",
                    syn.name,
                    s.get_ref(),
                    syn.args.len()
                ),
            ));
        }
        let mut args = Vec::with_capacity(arity);
        for a in syn.args {
            let t = if let Some(p) = a.strip_prefix('?') {
                match params.iter().position(|q| q.name == p) {
                    Some(i) => Term::Param(i as u8),
                    None => {
                        let names: Vec<String> = params.iter().map(|q| format!("?{}", q.name)).collect();
                        return Err(f.err_at(
                            s.span(),
                            format!(
                                "unknown parameter `?{p}` in `{}`{} (parameters in scope: {})",
                                s.get_ref(),
                                did_you_mean(&format!("?{p}"), names.iter().map(String::as_str)),
                                names.join(", ")
                            ),
                        ));
                    }
                }
            } else {
                Term::Const(self.object(f, a, s.span())?)
            };
            args.push(t);
        }
        Ok(LitTemplate {
            atom: AtomTemplate { pred, args },
            positive: syn.positive,
        })
    }

    fn atom_template(&self, f: &SourceFile, s: &S, params: &[Param]) -> Result<AtomTemplate, LoadError> {
        let l = self.lit_template(f, s, params)?;
        if !l.positive {
            return Err(f.err_at(
                s.span(),
                "effects are atoms: write deletions under `del`, not as `not ...`",
            ));
        }
        Ok(l.atom)
    }

    fn params(&self, f: &SourceFile, list: &[S], into: &mut Vec<Param>) -> Result<(), LoadError> {
        for p in list {
            let (name, ty) = syntax::parse_param(p.get_ref()).map_err(|m| f.err_at(p.span(), m))?;
            if into.iter().any(|q| q.name == name) {
                return Err(f.err_at(p.span(), format!("parameter `?{name}` is declared twice")));
            }
            into.push(Param {
                name: name.to_string(),
                ty: self.type_id(f, ty, p.span())?,
            });
        }
        if into.len() > u8::MAX as usize {
            return Err(f.err("too many parameters"));
        }
        Ok(())
    }

    fn action(&self, f: &SourceFile, a: &RawAction) -> Result<(ActionSchema, Vec<each::EachPre>), LoadError> {
        let mut params = vec![Param {
            name: "self".into(),
            ty: TypeId(0),
        }];
        self.params(f, &a.params, &mut params)?;
        if let Some(why) = btcpp_names::node_name_refused(a.name.get_ref()) {
            return Err(f.err_at(a.name.span(), why));
        }
        for (p, s) in params[1..].iter().zip(&a.params) {
            if let Some(why) = btcpp_names::port_name_refused(&p.name) {
                return Err(f.err_at(s.span(), why));
            }
        }
        let lits = |list: &[S], ps: &[Param]| {
            list.iter()
                .map(|s| self.lit_template(f, s, ps))
                .collect::<Result<Vec<_>, _>>()
        };
        let atoms = |list: &[S], ps: &[Param]| {
            list.iter()
                .map(|s| self.atom_template(f, s, ps))
                .collect::<Result<Vec<_>, _>>()
        };
        let mut when = Vec::new();
        for w in &a.when {
            let mut scope = params.clone();
            self.params(f, &w.forall, &mut scope)?;
            when.push(CondEffect {
                forall: scope[params.len()..].to_vec(),
                cond: lits(&w.cond, &scope)?,
                add: atoms(&w.add, &scope)?,
                del: atoms(&w.del, &scope)?,
            });
        }
        let mut eaches = Vec::new();
        for e in &a.each {
            let mut scope = params.clone();
            self.params(f, &e.forall, &mut scope)?;
            let cond = lits(&e.cond, &scope)?;
            for (l, s) in cond.iter().zip(&e.cond) {
                if l.atom.args.contains(&Term::Param(0)) {
                    return Err(f.err_at(
                        s.span(),
                        "an `each` condition is a fact of the scenario: it cannot name `?self`",
                    ));
                }
            }
            if e.pre.is_empty() {
                return Err(f.err("an `[[action.each]]` needs `pre`: the preconditions it adds"));
            }
            eaches.push(each::EachPre {
                forall: scope[params.len()..].to_vec(),
                cond,
                pre: lits(&e.pre, &scope)?,
            });
        }
        if *a.duration.get_ref() == 0 {
            return Err(f.err_at(a.duration.span(), "duration must be at least 1 tick"));
        }
        let schema = ActionSchema {
            name: a.name.get_ref().clone(),
            pre: lits(&a.pre, &params)?,
            add: atoms(&a.add, &params)?,
            del: atoms(&a.del, &params)?,
            when,
            duration: *a.duration.get_ref(),
            params,
        };
        Ok((schema, eaches))
    }

    /// A ground literal of the scenario (init, goal, disturbances), type-checked.
    fn ground_lit(&self, s: &S, allow_slot: bool) -> Result<(Literal, Option<usize>), LoadError> {
        let f = self.file;
        let syn = syntax::parse_literal(s.get_ref()).map_err(|m| f.err_at(s.span(), m))?;
        let pred = self.pred(f, syn.name, s.span())?;
        let decl = &self.predicates[pred.0 as usize];
        if syn.args.len() != decl.params.len() {
            return Err(f.err_at(
                s.span(),
                format!(
                    "`{}` takes {} arguments, `{}` gives {}",
                    syn.name,
                    decl.params.len(),
                    s.get_ref(),
                    syn.args.len()
                ),
            ));
        }
        let mut args = [ObjId::NONE; MAX_ARITY];
        let mut slot = None;
        for (i, a) in syn.args.iter().enumerate() {
            if *a == "?" && allow_slot && slot.is_none() {
                slot = Some(i);
                continue;
            }
            if a.starts_with('?') {
                return Err(f.err_at(
                    s.span(),
                    format!("`{a}`: a ground atom names objects, not parameters"),
                ));
            }
            let o = self.object(f, a, s.span())?;
            let ty = decl.params[i];
            if self.objects[o.0 as usize].types & (1 << ty.0) == 0 {
                // The way out: an object may have several types.
                let has: Vec<&str> = (0..self.types.len())
                    .filter(|t| self.objects[o.0 as usize].types & (1 << t) != 0)
                    .map(|t| self.types[t].as_str())
                    .collect();
                let want = &self.types[ty.0 as usize];
                return Err(f.err_at(
                    s.span(),
                    format!(
                        "argument {} of `{}` must be of type `{want}`, and `{a}` is not (objects of that type: {}); \
                         `{a}` is of type {}: to give it type `{want}` too, declare it as `{a} - {want} {}` in `objects` \
                         (an object may have several types)",
                        i + 1,
                        syn.name,
                        self.object_names_of(ty),
                        has.join(" and "),
                        has.join(" "),
                    ),
                ));
            }
            args[i] = o;
        }
        if allow_slot && slot.is_none() {
            return Err(f.err_at(
                s.span(),
                "a randomized atom needs one `?` slot, e.g. `at(quad, ?)`",
            ));
        }
        Ok((
            Literal {
                atom: Atom { pred, args },
                positive: syn.positive,
            },
            slot,
        ))
    }

    fn ground_atoms(&self, list: &[S]) -> Result<Vec<Atom>, LoadError> {
        list.iter()
            .map(|s| {
                let (l, _) = self.ground_lit(s, false)?;
                if !l.positive {
                    return Err(self
                        .file
                        .err_at(s.span(), "list the atoms that are true; `not` has no place here"));
                }
                Ok(l.atom)
            })
            .collect()
    }

    fn ground_lits(&self, list: &[S]) -> Result<Vec<Literal>, LoadError> {
        list.iter().map(|s| Ok(self.ground_lit(s, false)?.0)).collect()
    }

    fn build(self) -> Result<Scenario, LoadError> {
        // Actions, per kind.
        let mut kinds = Vec::new();
        for (f, k) in &self.kinds {
            let mut actions = Vec::new();
            for a in &k.actions {
                if actions.iter().any(
                    |(x, _, _): &(ActionSchema, Vec<each::EachPre>, std::ops::Range<usize>)| {
                        &x.name == a.name.get_ref()
                    },
                ) {
                    return Err(f.err_at(
                        a.name.span(),
                        format!("action `{}` is declared twice", a.name.get_ref()),
                    ));
                }
                let (schema, eaches) = self.action(f, a)?;
                actions.push((schema, eaches, a.name.span()));
            }
            kinds.push((
                f,
                RobotKind {
                    name: k.kind.get_ref().clone(),
                    source: f.path.clone(),
                    actions: Vec::new(),
                },
                actions,
            ));
        }
        // A predicate is static when no action of the team changes it.
        let mut predicates = self.predicates.clone();
        for (_, _, actions) in &kinds {
            for (a, _, _) in actions {
                let changed = a
                    .add
                    .iter()
                    .chain(&a.del)
                    .chain(a.when.iter().flat_map(|w| w.add.iter().chain(&w.del)));
                for t in changed {
                    predicates[t.pred.0 as usize].is_static = false;
                }
            }
        }
        // Actions with preconditions for each fact of a kind: written out
        // over the scenario's facts (`each`).
        let init = self.ground_atoms(&self.raw.init)?;
        let init_set: std::collections::HashSet<Atom> = init.iter().copied().collect();
        let by_type = Domain::objects_by_type(self.types.len(), &self.objects);
        let facts = each::Facts {
            init: &init_set,
            by_type: &by_type,
            objects: &self.objects,
        };
        let kinds: Vec<RobotKind> = kinds
            .into_iter()
            .map(|(f, mut kind, actions)| {
                for (schema, eaches, span) in actions {
                    if eaches.is_empty() {
                        kind.actions.push(schema);
                        continue;
                    }
                    for l in eaches.iter().flat_map(|e| &e.cond) {
                        let p = &predicates[l.atom.pred.0 as usize];
                        if !p.is_static {
                            return Err(f.err_at(
                                span.clone(),
                                format!(
                                    "`{}`: an `each` condition names `{}`, which an action changes; it must be a fact that never changes",
                                    schema.name, p.name
                                ),
                            ));
                        }
                        if self.raw.randomize.iter().any(|r| {
                            syntax::parse_literal(r.atom.get_ref()).is_ok_and(|x| x.name == p.name)
                        }) {
                            return Err(f.err_at(
                                span.clone(),
                                format!(
                                    "`{}`: an `each` condition names `{}`, which the scenario randomizes",
                                    schema.name, p.name
                                ),
                            ));
                        }
                    }
                    let written = each::specialize(&schema, &eaches, &facts).map_err(|m| f.err_at(span.clone(), m))?;
                    for w in written {
                        if kind.actions.iter().any(|x| x.name == w.name) {
                            return Err(f.err_at(
                                span.clone(),
                                format!("`{}`, written out for the scenario's facts, is also the name of another action", w.name),
                            ));
                        }
                        kind.actions.push(w);
                    }
                }
                Ok(kind)
            })
            .collect::<Result<_, LoadError>>()?;
        let robots: Vec<Robot> = self
            .raw
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| Robot {
                name: r.name.get_ref().clone(),
                kind: kinds
                    .iter()
                    .position(|k| &k.name == r.kind.get_ref())
                    .expect("kind loaded"),
                object: ObjId(i as u16),
            })
            .collect();
        let indexer = AtomIndexer::typed(
            self.objects.len() as u32,
            &argument_ranges(&predicates, &kinds, &self.objects),
            MAX_ATOM_SPACE,
        )
        .map_err(|n| {
            self.file.err(format!(
                "the scenario has {n} possible ground atoms (each predicate's arguments over the objects of their types); at most {MAX_ATOM_SPACE} are supported (fewer objects, narrower types or lower arities)"
            ))
        })?;
        // Scenario parts.
        let goal = self.ground_lits(&self.raw.goal)?;
        if goal.is_empty() {
            return Err(self
                .file
                .err("the goal is empty: list at least one atom under `goal`"));
        }
        let mut randomize = Vec::new();
        for r in &self.raw.randomize {
            let (lit, slot) = self.ground_lit(&r.atom, true)?;
            let slot = slot.expect("checked");
            if r.choices.is_empty() {
                return Err(self
                    .file
                    .err_at(r.atom.span(), "a randomization needs at least one choice"));
            }
            let ty = self.predicates[lit.atom.pred.0 as usize].params[slot];
            let mut choices = Vec::new();
            for c in &r.choices {
                let o = self.object(self.file, c.get_ref(), c.span())?;
                if self.objects[o.0 as usize].types & (1 << ty.0) == 0 {
                    return Err(self.file.err_at(
                        c.span(),
                        format!(
                            "choice `{}` is not of type `{}` (objects of that type: {})",
                            c.get_ref(),
                            self.types[ty.0 as usize],
                            self.object_names_of(ty)
                        ),
                    ));
                }
                choices.push(o);
            }
            randomize.push(Randomization {
                template: lit.atom,
                slot,
                choices,
            });
        }
        let robot_idx = |s: &S| -> Result<RobotIdx, LoadError> {
            robots
                .iter()
                .position(|r| &r.name == s.get_ref())
                .map(|i| RobotIdx(i as u16))
                .ok_or_else(|| {
                    let names: Vec<&str> = robots.iter().map(|r| r.name.as_str()).collect();
                    self.file.err_at(
                        s.span(),
                        format!(
                            "unknown robot `{}`{} (robots: {})",
                            s.get_ref(),
                            did_you_mean(s.get_ref(), names.iter().copied()),
                            names.join(", ")
                        ),
                    )
                })
        };
        let mut disturbances = Vec::new();
        for d in &self.raw.disturbances {
            let trigger = match (d.at_tick, d.when.is_empty()) {
                (Some(t), true) => Trigger::AtTick(t),
                (None, false) => Trigger::When(self.ground_lits(&d.when)?),
                _ => {
                    return Err(self
                        .file
                        .err("each [[disturbance]] needs exactly one of `at_tick` or `when`"));
                }
            };
            let effect = match &d.fail_action {
                Some(fa) if d.set.is_empty() && d.clear.is_empty() => DisturbanceEffect::FailAction {
                    robot: robot_idx(&fa.robot)?,
                    nth: fa.nth.max(1),
                },
                Some(fa) => {
                    return Err(self.file.err_at(
                        fa.robot.span(),
                        "a disturbance either fails an action or sets/clears atoms, not both",
                    ));
                }
                None => DisturbanceEffect::Change {
                    set: self.ground_atoms(&d.set)?,
                    clear: self.ground_atoms(&d.clear)?,
                },
            };
            disturbances.push(Disturbance { trigger, effect });
        }
        let mut visibility = Visibility::default();
        if let Some(o) = &self.raw.observation {
            let binary = |name: &S| -> Result<PredId, LoadError> {
                let p = self.pred(self.file, name.get_ref(), name.span())?;
                if self.predicates[p.0 as usize].params.len() != 2 {
                    return Err(self.file.err_at(
                        name.span(),
                        format!("`{}` must be a predicate of two arguments here", name.get_ref()),
                    ));
                }
                Ok(p)
            };
            visibility.located = o.located.iter().map(binary).collect::<Result<_, _>>()?;
            visibility.carried = o.carried.iter().map(binary).collect::<Result<_, _>>()?;
            visibility.room = o.room.as_ref().map(binary).transpose()?;
            visibility.closed = match &o.closed {
                Some(c) => {
                    let p = self.pred(self.file, c.get_ref(), c.span())?;
                    if self.predicates[p.0 as usize].params.len() != 1 {
                        return Err(self.file.err_at(
                            c.span(),
                            format!("`{}` must be a predicate of one argument", c.get_ref()),
                        ));
                    }
                    Some(p)
                }
                None => None,
            };
            if visibility.located.is_empty() {
                return Err(self
                    .file
                    .err("[observation] needs `located`: the predicates that say where things are"));
            }
        }
        let p = *self.raw.action_failure_p.get_ref();
        if !(0.0..=1.0).contains(&p) {
            return Err(self.file.err_at(
                self.raw.action_failure_p.span(),
                "action_failure_p must be between 0 and 1",
            ));
        }
        let by_type = Domain::objects_by_type(self.types.len(), &self.objects);
        let domain = Domain {
            by_type,
            types: self.types,
            objects: self.objects,
            predicates,
            kinds,
            robots,
            indexer: Arc::new(indexer),
        };
        Ok(Scenario {
            name: self.raw.name,
            description: self.raw.description,
            source: self.file.path.clone(),
            domain: Arc::new(domain),
            init,
            goal,
            randomize,
            disturbances,
            visibility,
            max_ticks: self.raw.max_ticks,
            action_failure_p: p,
            needs: Vec::new(),
        })
    }
}

/// Per predicate and argument, the objects that can stand there: those of
/// the argument's declared type, and those an action's template can bind
/// there (a parameter's objects, a constant), so every atom an action makes
/// has a place in the typed index.
fn argument_ranges(
    predicates: &[Predicate],
    kinds: &[RobotKind],
    objects: &[ObjectDecl],
) -> Vec<Vec<Vec<ObjId>>> {
    // Per predicate and argument: a mask of types, and constants.
    let mut masks: Vec<Vec<(u64, Vec<ObjId>)>> = predicates
        .iter()
        .map(|p| p.params.iter().map(|t| (1u64 << t.0, Vec::new())).collect())
        .collect();
    let mut note = |t: &AtomTemplate, scope: &[&Param]| {
        for (i, term) in t.args.iter().enumerate() {
            let m = &mut masks[t.pred.0 as usize][i];
            match *term {
                Term::Param(j) => m.0 |= 1u64 << scope[j as usize].ty.0,
                Term::Const(o) => m.1.push(o),
            }
        }
    };
    for a in kinds.iter().flat_map(|k| &k.actions) {
        let scope: Vec<&Param> = a.params.iter().collect();
        for t in a.pre.iter().map(|l| &l.atom).chain(&a.add).chain(&a.del) {
            note(t, &scope);
        }
        for w in &a.when {
            let scope: Vec<&Param> = a.params.iter().chain(&w.forall).collect();
            for t in w.cond.iter().map(|l| &l.atom).chain(&w.add).chain(&w.del) {
                note(t, &scope);
            }
        }
    }
    masks
        .into_iter()
        .map(|args| {
            args.into_iter()
                .map(|(mask, mut consts)| {
                    consts.extend(
                        (0..objects.len())
                            .filter(|&o| objects[o].types & mask != 0)
                            .map(|o| ObjId(o as u16)),
                    );
                    // (AtomIndexer::typed sorts them and keeps each once.)
                    consts
                })
                .collect()
        })
        .collect()
}
