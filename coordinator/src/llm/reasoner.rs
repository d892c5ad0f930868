//! [`LlmReasoner`]: the prompt, validation of every answer, retries with the
//! error, a bounded cache, the symbolic fallback, the counters.

use super::chat::ChatBackend;
use super::{ASSIGN_PROMPT_V1, GOAL_PROMPT_V1, LlmStats};
use crate::reasoner::{AssignRequest, Assignment, NoAchiever, Reasoner};
use crate::symbolic::SymbolicReasoner;
use hbt_planning::{INF, Planner};
use hbt_protocol::action::{LitTemplate, Term, holds};
use hbt_protocol::{GroundAction, Literal, ObjId, RobotIdx};
use std::collections::VecDeque;
use std::sync::Arc;

/// What happens when the model gives no valid answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fallback {
    /// The symbolic reasoner decides (counted in `LlmStats::fallbacks`).
    Symbolic,
    /// The question stays unanswered: the mission ends with the reason.
    Fail,
}

/// Questions the cache remembers (oldest dropped first).
pub const CACHE_CAPACITY: usize = 256;

/// The most ground candidates the prompt lists.
const MAX_CANDIDATES: usize = 24;

pub struct LlmReasoner {
    planner: Arc<Planner>,
    backend: Box<dyn ChatBackend>,
    symbolic: SymbolicReasoner,
    fallback: Fallback,
    template: String,
    cache: VecDeque<(CacheKey, Assignment)>,
    stats: LlmStats,
    /// Lists the candidates in an order drawn from this seed instead of
    /// cheapest first (`--llm-shuffle`): a model that copies a position is
    /// then seen as such.
    shuffle: Option<u64>,
}

#[derive(Clone, PartialEq, Eq)]
struct CacheKey {
    condition: Literal,
    requester: Option<RobotIdx>,
    ancestors: Vec<Literal>,
    view: u64,
}

impl LlmReasoner {
    pub fn new(planner: Arc<Planner>, backend: Box<dyn ChatBackend>, fallback: Fallback) -> LlmReasoner {
        LlmReasoner {
            symbolic: SymbolicReasoner::new(planner.clone()),
            planner,
            backend,
            fallback,
            template: ASSIGN_PROMPT_V1.to_string(),
            cache: VecDeque::new(),
            stats: LlmStats::default(),
            shuffle: None,
        }
    }

    /// Candidates in an order drawn from `seed` (see `shuffle`).
    pub fn with_shuffle(mut self, seed: u64) -> LlmReasoner {
        self.shuffle = Some(seed);
        self
    }

    /// A user's prompt template instead of the built-in one.
    pub fn with_template(mut self, template: String) -> LlmReasoner {
        self.template = template;
        self
    }

    pub fn stats(&self) -> &LlmStats {
        &self.stats
    }

    fn fmt_template(&self, t: &LitTemplate, params: &[String]) -> String {
        let d = self.planner.domain();
        let args: Vec<String> = t
            .atom
            .args
            .iter()
            .map(|a| match a {
                Term::Param(i) => format!("?{}", params.get(*i as usize).map(String::as_str).unwrap_or("?")),
                Term::Const(o) => d.objects[o.0 as usize].name.clone(),
            })
            .collect();
        let atom = format!(
            "{}({})",
            d.predicates[t.atom.pred.0 as usize].name,
            args.join(", ")
        );
        if t.positive { atom } else { format!("not {atom}") }
    }

    fn libraries(&self) -> String {
        let d = self.planner.domain();
        let mut out = String::new();
        for r in &d.robots {
            let kind = &d.kinds[r.kind];
            out.push_str(&format!("## {} ({})\n", r.name, kind.name));
            for a in &kind.actions {
                let params: Vec<String> = a.params.iter().map(|p| p.name.clone()).collect();
                let sig: Vec<String> = a
                    .params
                    .iter()
                    .skip(1)
                    .map(|p| format!("?{} - {}", p.name, d.types[p.ty.0 as usize]))
                    .collect();
                let pre: Vec<String> = a.pre.iter().map(|l| self.fmt_template(l, &params)).collect();
                let add: Vec<String> = a
                    .add
                    .iter()
                    .map(|t| {
                        self.fmt_template(
                            &LitTemplate {
                                atom: t.clone(),
                                positive: true,
                            },
                            &params,
                        )
                    })
                    .collect();
                let del: Vec<String> = a
                    .del
                    .iter()
                    .map(|t| {
                        self.fmt_template(
                            &LitTemplate {
                                atom: t.clone(),
                                positive: false,
                            },
                            &params,
                        )
                    })
                    .collect();
                out.push_str(&format!(
                    "- {}({}): needs {}; makes {}\n",
                    a.name,
                    sig.join(", "),
                    if pre.is_empty() {
                        "nothing".into()
                    } else {
                        pre.join(", ")
                    },
                    add.into_iter().chain(del).collect::<Vec<_>>().join(", ")
                ));
            }
        }
        out
    }

    /// The ground actions that make the condition true and that validation
    /// would accept (of a robot that is there, preconditions reachable, no
    /// cycle), cheapest first, at most [`MAX_CANDIDATES`]: listed in the
    /// prompt and, as the answer's only choices, in its schema.
    fn candidates(&self, req: &AssignRequest<'_>) -> Vec<Candidate> {
        let d = self.planner.domain();
        let costs = self.planner.h_add(req.view);
        let mut candidates: Vec<(Candidate, hbt_planning::Operator)> = Vec::new();
        for op in self.planner.achievers(&req.condition) {
            if req.alive.get(op.action.robot.index()) == Some(&false) {
                continue;
            }
            let c = self.planner.op_cost(&op, req.view, &costs);
            // Only what validation would take: reachable preconditions and
            // none the condition is itself needed for (a cycle).
            if c >= INF
                || op
                    .pre
                    .iter()
                    .any(|p| req.ancestors.contains(p) && !holds(req.view, p))
            {
                continue;
            }
            // The same information the symbolic reasoner decides by: what
            // the robot has queued, and so when it would be done.
            let load = req.load.get(op.action.robot.index()).copied().unwrap_or(0);
            let line = format!(
                "- {} (estimated cost {c}{})",
                d.fmt_action(&op.action),
                if load > 0 {
                    format!(
                        "; {} has {load} queued, done by about {}",
                        d.robots[op.action.robot.index()].name,
                        load.saturating_add(c)
                    )
                } else {
                    String::new()
                }
            );
            if !candidates.iter().any(|(c, _)| c.line == line) {
                candidates.push((
                    Candidate {
                        cost: c,
                        line,
                        action: op.action.clone(),
                    },
                    op,
                ));
            }
        }
        candidates.sort_by(|(a, _), (b, _)| (a.cost, &a.line).cmp(&(b.cost, &b.line)));
        candidates.truncate(MAX_CANDIDATES);
        if let Some(seed) = self.shuffle {
            // The same question gets the same order on every run.
            let salt = seed ^ req.view.fingerprint() ^ u64::from(req.condition.atom.pred.0);
            candidates.sort_by_cached_key(|(c, _)| mix(salt, &c.line));
        }
        // And what the requester has left after each, as the symbolic
        // reasoner weighs it.
        candidates
            .into_iter()
            .map(|(mut c, op)| {
                // Not for the requester's own actions (it is not waiting
                // for itself); the remainder is only computed for the others.
                if let (Some(q), Some(g)) = (req.requester, req.ancestors.first())
                    && q != op.action.robot
                    && let Some(n) = crate::remainder::requester_remainder(&self.planner, req, &op, &costs)
                {
                    // Inside the line's parentheses.
                    let open = c.line.strip_suffix(')').unwrap_or(&c.line);
                    c.line = format!(
                        "{open}; leaves {} about {n} for {})",
                        d.robots[q.index()].name,
                        d.fmt_lit(g)
                    );
                }
                c
            })
            .collect()
    }

    fn prompt(&self, req: &AssignRequest<'_>, candidates: &[Candidate]) -> String {
        let d = self.planner.domain();
        let requester = req
            .requester
            .map(|r| d.robots[r.index()].name.clone())
            .unwrap_or_else(|| "the task".into());
        let ancestors: Vec<String> = req.ancestors.iter().map(|l| d.fmt_lit(l)).collect();
        self.template
            .replace("{{libraries}}", self.libraries().trim_end())
            .replace("{{state}}", &super::facts(d, req.view))
            .replace("{{requester}}", &requester)
            .replace("{{condition}}", &d.fmt_lit(&req.condition))
            .replace(
                "{{ancestors}}",
                &if ancestors.is_empty() {
                    "the goal".into()
                } else {
                    ancestors.join(" <- ")
                },
            )
            .replace("{{example}}", EXAMPLE)
            .replace(
                "{{candidates}}",
                &candidates
                    .iter()
                    .map(|c| c.line.as_str())
                    .collect::<Vec<_>>()
                    .join("\n"),
            )
    }

    /// Checks an answer against the domain: the robot exists and is alive, the action is
    /// in its library, the arguments are known objects of the right types,
    /// the ground action makes the condition true, needs nothing the
    /// requester is achieving undone, and its preconditions can be achieved.
    pub fn validate(
        &self,
        answer: &serde_json::Value,
        req: &AssignRequest<'_>,
    ) -> Result<Assignment, String> {
        validate_answer(&self.planner, answer, req)
    }

    fn ask(&mut self, req: &AssignRequest<'_>, symbolic: &Assignment) -> Result<Assignment, String> {
        let candidates = self.candidates(req);
        let schema = answer_schema(self.planner.domain(), req, &candidates);
        let prompt = self.prompt(req, &candidates);
        let planner = &self.planner;
        let answer = super::converse(&mut *self.backend, &mut self.stats, &prompt, &schema, |v| {
            validate_answer(planner, v, req)
        })?;
        // What the choice was: the model's own, or a copy.
        let s = &mut self.stats;
        s.decided += 1;
        s.same_as_symbolic += u64::from(answer.action == symbolic.action);
        if candidates.len() > 1 {
            s.among_several += 1;
            s.first_listed += u64::from(answer.action == candidates[0].action);
        }
        let reason = answer.reason.strip_prefix("LLM: ").unwrap_or(&answer.reason);
        s.reason_copied += u64::from(reason.trim().trim_end_matches('.') == EXAMPLE_REASON);
        Ok(answer)
    }
}

/// The prompt's example: a worked answer from another team, so that it
/// shows the form without naming any candidate (it used to be the first
/// candidate, which a small model copied 124 times in 129, reason and
/// all; the constrained decoding's schema already keeps answers valid).
const EXAMPLE: &str = "in a warehouse where robot `crane` needs `on(crate, truck)` and the candidates are\n\
- forklift.Load(crate, truck) (estimated cost 6; forklift has 2 queued, done by about 8)\n\
- crane.Lift(crate, truck) (estimated cost 3)\n\
one answer is\n\
{\"robot\": \"crane\", \"action\": \"Lift\", \"args\": [\"crate\", \"truck\"], \"reason\": \"the crane is free and needs 3 ticks, the forklift would be done only at 8\"}";

/// The example's reason: an answer that repeats it copied it.
const EXAMPLE_REASON: &str = "the crane is free and needs 3 ticks, the forklift would be done only at 8";

/// A seeded hash of `line` (FNV-1a, then SplitMix64's finalizer): the order
/// `--llm-shuffle` lists candidates in.
fn mix(seed: u64, line: &str) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ seed;
    for b in line.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    h ^= h >> 30;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^ (h >> 31)
}

/// A ground action the prompt offers.
#[derive(Clone, Debug)]
pub struct Candidate {
    cost: u32,
    line: String,
    action: GroundAction,
}

/// The answer's JSON Schema, as tight as the question allows, so that a
/// server that constrains decoding to it (llama.cpp's grammars) can only
/// produce a valid choice: one of the listed ground actions (`anyOf`, each
/// with its robot, action and arguments as `const`s), with a bounded reason.
/// With no candidate listed it falls back to the team's robots that are
/// there, the libraries' action names and the scene's objects as `enum`s.
/// The robot comes first (the keys keep this order on the wire), so the
/// model names the robot before it picks its action.
pub fn answer_schema(
    d: &hbt_protocol::Domain,
    req: &AssignRequest<'_>,
    candidates: &[Candidate],
) -> serde_json::Value {
    let reason = serde_json::json!({"type": "string", "maxLength": 200});
    if !candidates.is_empty() {
        let choices: Vec<serde_json::Value> = candidates
            .iter()
            .map(|c| {
                let robot = &d.robots[c.action.robot.index()];
                let args: Vec<&str> = c.action.args[1..].iter().map(|o| d.obj_name(*o)).collect();
                serde_json::json!({
                    "type": "object",
                    "properties": {
                        "robot": {"const": robot.name},
                        "action": {"const": d.schema(&c.action).name},
                        "args": {"const": args},
                        "reason": reason,
                    },
                    "required": ["robot", "action", "args", "reason"],
                    "additionalProperties": false
                })
            })
            .collect();
        return serde_json::json!({ "anyOf": choices });
    }
    let robots: Vec<&str> = d
        .robots
        .iter()
        .enumerate()
        .filter(|(i, _)| req.alive.get(*i).copied().unwrap_or(true))
        .map(|(_, r)| r.name.as_str())
        .collect();
    let mut actions: Vec<&str> = Vec::new();
    let mut arity = 0;
    for k in &d.kinds {
        for a in &k.actions {
            if !actions.contains(&a.name.as_str()) {
                actions.push(&a.name);
            }
            arity = arity.max(a.params.len().saturating_sub(1));
        }
    }
    let objects: Vec<&str> = d.objects.iter().map(|o| o.name.as_str()).collect();
    serde_json::json!({
        "type": "object",
        "properties": {
            "robot": {"type": "string", "enum": robots},
            "action": {"type": "string", "enum": actions},
            "args": {"type": "array", "items": {"type": "string", "enum": objects}, "maxItems": arity},
            "reason": reason
        },
        "required": ["robot", "action", "args", "reason"],
        "additionalProperties": false
    })
}

impl LlmReasoner {
    /// Task initialization from a sentence: the model names the goal
    /// conditions; each must parse in the domain (known predicate, objects of
    /// the right types). An invalid answer goes back with the error at most
    /// [`super::MAX_INVALID`] times; then the error is returned (there is no
    /// symbolic way to read a sentence).
    pub fn goals_from_instruction(
        &mut self,
        state: &hbt_protocol::AtomSet,
        instruction: &str,
    ) -> Result<Vec<Literal>, String> {
        let d = self.planner.domain().clone();
        let predicates: Vec<String> = d
            .predicates
            .iter()
            .map(|p| {
                let args: Vec<&str> = p.params.iter().map(|t| d.types[t.0 as usize].as_str()).collect();
                format!("- {}({})", p.name, args.join(", "))
            })
            .collect();
        let objects: Vec<String> = d
            .objects
            .iter()
            .map(|o| {
                let types: Vec<&str> = (0..d.types.len())
                    .filter(|t| o.types & (1 << t) != 0)
                    .map(|t| d.types[t].as_str())
                    .collect();
                format!("{} ({})", o.name, types.join(" "))
            })
            .collect();
        // The facts a goal can name, as a constrained decoder takes them: a
        // list of every one while it is short, else their shape. The
        // prompt's example is from another scene: a small model copied
        // `<predicate>(<object>)` placeholders literally, and then, given
        // this scene's first fact as the example, answered that fact for
        // every instruction (SmolLM2-135M, `hbt bench instructions`).
        let facts = goal_facts(&d);
        let item = if facts.len() <= GOAL_ENUM_MAX {
            let mut all: Vec<String> = facts.clone();
            all.extend(facts.iter().map(|f| format!("not {f}")));
            serde_json::json!({"type": "string", "enum": all})
        } else {
            serde_json::json!({
                "type": "string",
                "pattern": goal_pattern(&d),
                "maxLength": 200
            })
        };
        let prompt = GOAL_PROMPT_V1
            .replace("{{predicates}}", &predicates.join("\n"))
            .replace("{{objects}}", &objects.join(", "))
            .replace("{{state}}", &super::facts(&d, state))
            .replace("{{instruction}}", instruction);
        let schema = serde_json::json!({
            "type": "object",
            "properties": {
                "goal": {"type": "array", "items": item, "minItems": 1, "maxItems": GOAL_MAX_FACTS, "uniqueItems": true},
                "reason": {"type": "string", "maxLength": 300}
            },
            "required": ["goal", "reason"],
            "additionalProperties": false
        });
        super::converse(&mut *self.backend, &mut self.stats, &prompt, &schema, |v| {
            let goals = v
                .get("goal")
                .and_then(|g| g.as_array())
                .ok_or("the answer has no \"goal\" list")?;
            if goals.is_empty() {
                return Err("the goal list is empty".to_string());
            }
            let mut out: Vec<Literal> = Vec::new();
            for g in goals {
                let s = g.as_str().ok_or("every goal must be a string")?;
                let l = d.parse_literal(s).map_err(|e| format!("`{s}`: {e}"))?;
                // A fact and its negation cannot both hold: no mission
                // reaches such a goal (a small model lists `on(book, bed)`
                // and `not on(book, bed)`). A repeated fact is the same goal.
                if out.contains(&l.negated()) {
                    return Err(format!(
                        "`{}` and `{}` cannot both hold",
                        d.fmt_lit(&l.negated()),
                        d.fmt_lit(&l)
                    ));
                }
                if !out.contains(&l) {
                    out.push(l);
                }
            }
            Ok(out)
        })
    }
}

impl Reasoner for LlmReasoner {
    fn name(&self) -> &str {
        "llm"
    }

    fn assign(&mut self, req: &AssignRequest<'_>) -> Result<Assignment, NoAchiever> {
        // Whether anyone can at all is the symbolic reasoner's to say (and
        // why not); the model is asked only when there is a choice to make.
        let symbolic = self.symbolic.assign(req)?;
        let key = CacheKey {
            condition: req.condition,
            requester: req.requester,
            ancestors: req.ancestors.to_vec(),
            view: req.view.fingerprint(),
        };
        if let Some((_, a)) = self.cache.iter().find(|(k, _)| *k == key) {
            self.stats.cache_hits += 1;
            return Ok(a.clone());
        }
        let answer = match self.ask(req, &symbolic) {
            Ok(a) => a,
            Err(why) => match self.fallback {
                Fallback::Symbolic => {
                    self.stats.fallbacks += 1;
                    Assignment {
                        reason: format!("symbolic fallback ({why}): {}", symbolic.reason),
                        ..symbolic
                    }
                }
                Fallback::Fail => {
                    return Err(NoAchiever {
                        why: format!("the LLM gave no valid answer ({why}) and --llm-fallback is fail"),
                        gave_up: true,
                    });
                }
            },
        };
        if self.cache.len() >= CACHE_CAPACITY {
            self.cache.pop_front();
        }
        self.cache.push_back((key, answer.clone()));
        Ok(answer)
    }

    fn llm_stats(&self) -> Option<LlmStats> {
        Some(self.stats.clone())
    }
}

/// The most ground facts the goal schema lists one by one (each also with
/// `not `); past it the schema gives their shape (a pattern, which
/// llama-server's constrained decoding did not hold SmolLM2 to: it
/// answered the prompt's example's objects). COHERENT's scenes have about
/// 2 000.
const GOAL_ENUM_MAX: usize = 4096;

/// The most facts a goal answer may list: COHERENT's goals have at most 4,
/// the paper's 6; a small model otherwise fills the list to the token limit.
const GOAL_MAX_FACTS: usize = 8;

/// Every fact of `d` a goal may name (dynamic predicates on objects of the
/// right types), in the domain's order, as text; at most
/// `GOAL_ENUM_MAX + 1` (enough to tell the schema's form).
fn goal_facts(d: &hbt_protocol::Domain) -> Vec<String> {
    let mut out = Vec::new();
    for (name, choices) in goal_arguments(d) {
        // Every combination, the last argument fastest (an odometer).
        let mut idx = vec![0usize; choices.len()];
        'combinations: loop {
            let args: Vec<&str> = idx.iter().zip(&choices).map(|(i, c)| c[*i]).collect();
            out.push(format!("{name}({})", args.join(", ")));
            if out.len() > GOAL_ENUM_MAX {
                return out;
            }
            let mut k = idx.len();
            loop {
                if k == 0 {
                    break 'combinations;
                }
                k -= 1;
                idx[k] += 1;
                if idx[k] < choices[k].len() {
                    break;
                }
                idx[k] = 0;
            }
        }
    }
    out
}

/// The predicates a goal may name (the dynamic ones), each with, per
/// argument, the names of the objects of its type; those with an argument
/// no object fits are left out.
fn goal_arguments(d: &hbt_protocol::Domain) -> Vec<(&str, Vec<Vec<&str>>)> {
    d.predicates
        .iter()
        .enumerate()
        .filter(|(pi, _)| !d.is_static(hbt_protocol::PredId(*pi as u16)))
        .map(|(_, p)| {
            let args: Vec<Vec<&str>> = p
                .params
                .iter()
                .map(|t| d.objects_of(*t).map(|o| d.obj_name(o)).collect())
                .collect();
            (p.name.as_str(), args)
        })
        .filter(|(_, args)| !args.iter().any(Vec::is_empty))
        .collect()
}

/// The most characters [`goal_pattern`] spells out objects in; past it,
/// only the predicates are (a decoder's grammar grows with the pattern).
const GOAL_PATTERN_MAX: usize = 16_000;

/// The shape of a goal fact for a scene with too many to list: each
/// dynamic predicate with, per argument, the alternatives of the objects
/// of its type, so a constrained decoder can only name this scene's
/// objects (SmolLM2 otherwise answered the prompt's example's objects).
fn goal_pattern(d: &hbt_protocol::Domain) -> String {
    let arguments = goal_arguments(d);
    // Names are spelled into the regex as they are: only plain ones.
    let plain = |n: &str| n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    let all_plain = arguments
        .iter()
        .all(|(name, args)| plain(name) && args.iter().flatten().all(|o| plain(o)));
    let alts: Vec<String> = arguments
        .into_iter()
        .map(|(name, args)| {
            let args: Vec<String> = args.iter().map(|a| format!("({})", a.join("|"))).collect();
            format!("{name}\\({}\\)", args.join(", "))
        })
        .collect();
    let full = format!("^(not )?({})$", alts.join("|"));
    if all_plain && full.len() <= GOAL_PATTERN_MAX {
        return full;
    }
    let names: Vec<&str> = d.predicates.iter().map(|p| p.name.as_str()).collect();
    format!("^(not )?({})\\(.*\\)$", names.join("|"))
}

/// See [`LlmReasoner::validate`].
fn validate_answer(
    planner: &Planner,
    answer: &serde_json::Value,
    req: &AssignRequest<'_>,
) -> Result<Assignment, String> {
    let d = planner.domain();
    let text = |k: &str| answer.get(k).and_then(|v| v.as_str());
    let robot_name = text("robot").ok_or("the answer has no \"robot\" string")?;
    let Some(ri) = d.robots.iter().position(|r| r.name == robot_name) else {
        let names: Vec<&str> = d.robots.iter().map(|r| r.name.as_str()).collect();
        return Err(format!(
            "there is no robot `{robot_name}` (robots: {})",
            names.join(", ")
        ));
    };
    if req.alive.get(ri) == Some(&false) {
        return Err(format!(
            "robot `{robot_name}` is not there to help (it has not joined or was lost)"
        ));
    }
    let robot = &d.robots[ri];
    let kind = &d.kinds[robot.kind];
    let action_name = text("action").ok_or("the answer has no \"action\" string")?;
    let Some(si) = kind.actions.iter().position(|a| a.name == action_name) else {
        let names: Vec<&str> = kind.actions.iter().map(|a| a.name.as_str()).collect();
        return Err(format!(
            "robot `{robot_name}` has no action `{action_name}` (its actions: {})",
            names.join(", ")
        ));
    };
    let schema = &kind.actions[si];
    let args: Vec<&str> = answer
        .get("args")
        .and_then(|v| v.as_array())
        .ok_or("the answer has no \"args\" list")?
        .iter()
        .map(|v| v.as_str().ok_or("every argument must be an object's name"))
        .collect::<Result<_, _>>()?;
    if args.len() + 1 != schema.params.len() {
        return Err(format!(
            "`{action_name}` takes {} arguments after ?self, the answer gives {}",
            schema.params.len() - 1,
            args.len()
        ));
    }
    let mut objs = vec![robot.object];
    for (a, p) in args.iter().zip(&schema.params[1..]) {
        let o: ObjId = d.object(a).ok_or_else(|| format!("there is no object `{a}`"))?;
        if !d.has_type(o, p.ty) {
            return Err(format!(
                "`{a}` is not a {} (parameter ?{})",
                d.types[p.ty.0 as usize], p.name
            ));
        }
        objs.push(o);
    }
    let action = GroundAction {
        robot: RobotIdx(ri as u16),
        schema: si as u16,
        args: objs,
    };
    let cond = d.fmt_lit(&req.condition);
    let Some(op) = planner.operators_of(&action, &req.condition).into_iter().next() else {
        return Err(format!(
            "{} does not make {cond} true (or its fixed preconditions do not hold)",
            d.fmt_action(&action)
        ));
    };
    if let Some(l) = op
        .pre
        .iter()
        .find(|p| req.ancestors.contains(p) && !holds(req.view, p))
    {
        return Err(format!(
            "{} needs {} first, which {cond} is needed for (a cycle)",
            d.fmt_action(&action),
            d.fmt_lit(l)
        ));
    }
    let costs = planner.h_add(req.view);
    let cost = planner.op_cost(&op, req.view, &costs);
    if cost >= INF {
        return Err(format!(
            "no robot can achieve the preconditions of {}",
            d.fmt_action(&action)
        ));
    }
    let why = text("reason").unwrap_or("no reason given");
    Ok(Assignment {
        robot: action.robot,
        pre: planner.ordered_pre(&op, req.view, &costs),
        cost,
        reason: format!("LLM: {why}"),
        action,
    })
}
