//! One BEHAVIOR-1K activity -> one hbt scenario for team B: BEHAVIOR's own
//! robot, the mobile manipulator (`deploy/robots/manipulator.toml`), whose
//! library is OmniGibson's symbolic action set. Beyond the relations and
//! `open` of the paper's teams (see `convert.rs`, whose goal expansion and
//! choices this shares), it reads the states BEHAVIOR's household tasks ask
//! for:
//!
//! - `covered x s`: cleaning (`not covered`) with a tool the knowledge base
//!   says removes `s`, dry or soaked in a liquid the activity has (a sink
//!   running water, a bottle of detergent); spreading (`covered`) from a
//!   container that holds `s` or a source that gives it;
//! - `filled`, `contains`, `saturated` (`x s`): from a source (a sink) or a
//!   container that holds `s`;
//! - `hot`, `cooked`: at a heat source of the activity (on a stove, in an
//!   oven, in a pan standing on the stove), switched on; `frozen`: at a cold
//!   source (a fridge, a freezer);
//! - `toggled_on`, `folded` / `unfolded`, `attached`, `draped`, `overlaid`.
//!
//! Which objects are kept: those the goal names (substances become objects
//! of type `substance`), and those the goal needs as helpers: cleaning
//! tools, the liquids and their sources or containers, heat and cold
//! sources, containers that carry a substance from a source, knives. Each
//! at its place of `:init`, through what holds it. What one thing becomes
//! (`real` of a `future` object: halves, diced pieces, cooked water, melted
//! butter) is made by the action that makes it, and what a recipe of
//! several inputs makes by stirring, a machine or baking (`recipes.rs`);
//! emptying a container is not expressible yet (no action of the set
//! empties one).
//!
//! The robot starts on the agent's floor and reaches every place it stands
//! at (a Fetch lifts its torso to a shelf): there are no high places.

use super::bddl::Problem;
use super::convert::{
    Converted, Lit, NotExpressible, Scene, category, choose, expand, finish_goal, fmt_lit, is_relation,
    is_self_relation, object_names, predicates,
};
use super::knowledge::{Knowledge, Removal};
use super::recipes;
use std::collections::{BTreeMap, BTreeSet, HashMap};

/// States of one thing.
const UNARY: &[&str] = &["toggled_on", "hot", "cooked", "frozen", "folded", "unfolded"];
/// States of a thing and a substance.
const WITH_SUBSTANCE: &[&str] = &["covered", "filled", "contains", "saturated"];
/// A thing put over or onto another: it stays located there.
const OVER: &[&str] = &["attached", "draped", "overlaid"];

/// The objects `:init` says are made later (`future`): nowhere until then.
fn made_later(p: &Problem) -> BTreeSet<&str> {
    p.init
        .iter()
        .filter(|(a, pos)| *pos && a.pred == "future")
        .filter_map(|(a, _)| a.args.first().map(String::as_str))
        .collect()
}

/// The robot's name in the scenario.
const ROBOT: &str = "robot";

/// Converts one activity for the manipulator alone (`Team::Manipulator`) or
/// with the paper's three (`Team::ManipulatorAndPaper`): the quadruped and
/// the drone start beside the manipulator, the drone lands on surfaces, the
/// arm stands at the first countertop, table or desk and reaches it and
/// the places at its spot. (No place is high here: the quadruped reaches
/// what the manipulator reaches.)
pub fn convert(
    p: &Problem,
    kb: &Knowledge,
    team: super::Team,
    robot_dir: Option<&str>,
) -> Result<Converted, NotExpressible> {
    let activity = p
        .name
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .trim_end_matches('-');
    // What the goal's recipes need and another recipe makes, added as
    // objects to be made (`recipes::intermediates`).
    let augmented;
    let p = {
        let synsets: Vec<&str> = p.objects.iter().map(|(_, t)| t.as_str()).collect();
        let futures = made_later(p);
        let goal_made: Vec<&str> = p
            .objects
            .iter()
            .filter(|(o, _)| futures.contains(o.as_str()))
            .map(|(_, t)| t.as_str())
            .collect();
        let extra = recipes::intermediates(kb, &synsets, &goal_made);
        if extra.is_empty() {
            p
        } else {
            let mut q = p.clone();
            for (id, synset) in extra {
                q.init.push((
                    super::bddl::Atom {
                        pred: "future".into(),
                        args: vec![id.clone()],
                        line: 0,
                    },
                    true,
                ));
                q.objects.push((id, synset));
            }
            augmented = q;
            &augmented
        }
    };
    let fail = |class: &str, reason: String| NotExpressible {
        activity: activity.to_string(),
        reason,
        class: class.to_string(),
    };
    let synset: HashMap<&str, &str> = p.objects.iter().map(|(o, t)| (o.as_str(), t.as_str())).collect();
    let syn = |o: &str| synset.get(o).copied().unwrap_or("");
    for (pred, line) in {
        let mut v = Vec::new();
        predicates(&p.goal, &mut v);
        v
    } {
        if pred == "future" {
            return Err(fail(
                "objects used up",
                format!("line {line}: `future`: the goal uses up objects, which no action does"),
            ));
        }
        if !(is_relation(&pred)
            || pred == "real"
            || pred == "open"
            || UNARY.contains(&pred.as_str())
            || WITH_SUBSTANCE.contains(&pred.as_str())
            || OVER.contains(&pred.as_str()))
        {
            return Err(fail(
                &format!("predicate {pred}"),
                format!("line {line}: `{pred}`: no action of the manipulator changes it"),
            ));
        }
    }
    let (ground, start) = expand(p, activity)?;
    let init_has = |pred: &str, args: &[&str]| {
        start
            .atoms
            .iter()
            .any(|(p, a)| p == pred && a.len() == args.len() && a.iter().zip(args).all(|(x, y)| x == y))
    };

    // Where things are at the start, which are the scene's, what is open.
    let Scene {
        room,
        location,
        open_at_start,
        agent_floor,
    } = Scene::read(p, OVER);
    let fixed = |o: &str| room.contains_key(o);
    let substance = |o: &str| kb.substance(syn(o));

    let mut goal = Vec::new();
    choose(&ground, &start, &mut goal);
    goal.sort();
    goal.dedup();
    if let Some(l) = goal.iter().find(|l| is_self_relation(l)) {
        return Err(fail(
            "contradiction",
            format!("line {}: `{}` relates a thing to itself", l.line, fmt_lit(l)),
        ));
    }
    for l in &goal {
        for a in &l.args {
            if !synset.contains_key(a.as_str()) {
                return Err(fail(
                    "unknown object",
                    format!("line {}: `{a}` is not among the `:objects`", l.line),
                ));
            }
        }
        // A substance is the second argument of a substance's state, and
        // nothing else.
        let with_substance = WITH_SUBSTANCE.contains(&l.pred.as_str());
        for (i, a) in l.args.iter().enumerate() {
            if l.pred != "real" && substance(a) != (with_substance && i == 1) {
                let (class, why) = if substance(a) {
                    (
                        "substance",
                        format!("`{a}` is a substance; the robot carries objects"),
                    )
                } else {
                    (
                        "predicate takes a substance",
                        format!("`{a}` is not a substance (the knowledge base's `substance`)"),
                    )
                };
                return Err(fail(class, format!("line {}: {}: {why}", l.line, fmt_lit(l))));
            }
        }
    }

    // What the goal changes, and the helpers it needs for that.
    // (What is filled with a substance contains it.)
    let changes: Vec<&Lit> = goal
        .iter()
        .filter(|l| {
            !start.holds(l)
                || l.pred == "contains" && !l.positive && init_has("filled", &[&l.args[0], &l.args[1]])
        })
        .collect();
    let mut keep: BTreeSet<&str> = BTreeSet::new();
    // What the robot must carry: the tools.
    let mut carried: BTreeSet<&str> = BTreeSet::new();
    for l in &goal {
        keep.extend(l.args.iter().map(String::as_str));
    }
    let objects: Vec<&str> = p
        .objects
        .iter()
        .map(|(o, _)| o.as_str())
        .filter(|o| category(syn(o)) != "agent")
        .collect();
    let same_category = |a: &str, cat: &str| category(syn(a)) == cat;
    // Who gives a substance: (sources switched on, containers holding it).
    let providers = |s: &str| -> (Vec<&str>, Vec<&str>) {
        let sources = objects
            .iter()
            .copied()
            .filter(|d| init_has("insource", &[d, s]))
            .collect();
        let holders = objects
            .iter()
            .copied()
            .filter(|c| init_has("filled", &[c, s]) || init_has("contains", &[c, s]))
            .collect();
        (sources, holders)
    };
    // Movable things that carry a substance from a source.
    let carriers: Vec<&str> = objects
        .iter()
        .copied()
        .filter(|o| !fixed(o) && !substance(o) && kb.has("fillable", syn(o)))
        .collect();
    let mut removals: Vec<(&str, &str, Removal)> = Vec::new();
    let mut optional: BTreeSet<&str> = BTreeSet::new();
    // Washing machines, what they wash off, and the agents they have.
    let mut washers: Vec<(&str, &str, Vec<&str>)> = Vec::new();
    let mut heated = false;
    let mut chilled = false;
    // What the goal makes: halves and diced pieces cut from a thing with a
    // knife, what a thing or a substance becomes when heated (cooked
    // water, melted butter), what a recipe of several inputs makes.
    let future = made_later(p);
    let mut made: Vec<(&'static str, &str, &str)> = Vec::new();
    let mut chosen: Vec<recipes::Chosen> = Vec::new();
    let slicers: Vec<&str> = objects
        .iter()
        .copied()
        .filter(|o| !fixed(o) && kb.has("slicer", syn(o)))
        .collect();
    // What the recipes of several inputs can use (`recipes.rs`).
    let provided = |s: &str| {
        let (a, b) = providers(s);
        !a.is_empty() || !b.is_empty()
    };
    let goal_containers = |y: &str| -> Vec<&str> {
        goal.iter()
            .filter(|l| l.positive)
            .filter_map(|l| match (l.pred.as_str(), l.args.as_slice()) {
                ("contains" | "filled", [x, s]) if s == y => Some(x.as_str()),
                ("inside" | "ontop", [s, x]) if s == y => Some(x.as_str()),
                _ => None,
            })
            .collect()
    };
    let is_future = |o: &str| future.contains(o);
    let act = recipes::Activity {
        kb,
        objects: &objects,
        synset: &syn,
        fixed: &fixed,
        future: &is_future,
        provided: &provided,
        goal_containers: &goal_containers,
    };
    for l in goal.iter().filter(|l| l.pred == "real") {
        let y = l.args[0].as_str();
        if !l.positive {
            return Err(fail(
                "objects used up",
                format!("line {}: `{}`: no action uses a thing up", l.line, fmt_lit(l)),
            ));
        }
        if !future.contains(y) {
            continue;
        }
        let cat = category(syn(y));
        let simple = cat.split_once("__").and_then(|(how, from)| {
            let (kind, property) = match how {
                "half" => ("slice", "sliceable"),
                "diced" => ("dice", "diceable"),
                "cooked" => ("cook", "cookable"),
                "melted" => ("cook", "meltable"),
                _ => return None,
            };
            Some((kind, property, from))
        });
        let Some((kind, property, from)) = simple else {
            // A recipe of several inputs (`recipes.rs`): one per rule, what
            // it makes gathered (six cookies of one tray).
            if let Some(c) = chosen
                .iter_mut()
                .find(|c| c.rule.outputs.iter().any(|o| o == syn(y)))
            {
                c.outputs.push(y);
                continue;
            }
            let why = match recipes::choose(&act, y) {
                Some(Ok(c)) => {
                    chosen.push(c);
                    continue;
                }
                Some(Err(why)) => why,
                None => format!("`{cat}` is made by no rule of BEHAVIOR's transition maps"),
            };
            return Err(fail(
                "objects made: a recipe",
                format!("line {}: `{}`: {why}", l.line, fmt_lit(l)),
            ));
        };
        let inputs: Vec<&str> = objects
            .iter()
            .copied()
            .filter(|o| !future.contains(o) && category(syn(o)) == from && kb.has(property, syn(o)))
            .collect();
        if inputs.is_empty() {
            return Err(fail(
                "objects made from what is not here",
                format!(
                    "line {}: `{}`: nothing of the activity is a `{from}` that is {property}",
                    l.line,
                    fmt_lit(l)
                ),
            ));
        }
        if kind != "cook" && slicers.is_empty() {
            return Err(fail(
                "cutting without a knife",
                format!("line {}: `{}`: no slicer among the objects", l.line, fmt_lit(l)),
            ));
        }
        keep.insert(y);
        for i in &inputs {
            keep.insert(i);
            if !fixed(i) && !substance(i) {
                carried.insert(i);
            }
            if substance(i) {
                // A substance is heated in what holds it (chickpeas in their
                // bowl), or poured from there into a pot.
                let (sources, holders) = providers(i);
                keep.extend(&sources);
                for h in holders {
                    keep.insert(h);
                    if !fixed(h) {
                        carried.insert(h);
                    }
                }
                optional.extend(carriers.iter().copied());
            }
            made.push((kind, i, y));
        }
        if kind == "cook" {
            heated = true;
        } else {
            keep.extend(&slicers);
            carried.extend(&slicers);
        }
    }
    // What a recipe needs that another makes (the dough for the cookies):
    // chosen in turn, each once.
    for _ in 0..objects.len() {
        let wanted: Vec<&str> = chosen
            .iter()
            .flat_map(|c| c.substances.iter().chain(&c.items).copied())
            .filter(|i| future.contains(i) && !chosen.iter().any(|c| c.outputs.contains(i)))
            .collect();
        let Some(&y) = wanted.first() else { break };
        match recipes::choose(&act, y) {
            Some(Ok(c)) => chosen.push(c),
            Some(Err(why)) => {
                return Err(fail(
                    "objects made: a recipe",
                    format!("`{y}`, which a recipe of the goal needs: {why}"),
                ));
            }
            None => {
                return Err(fail(
                    "objects made: a recipe",
                    format!("`{y}`, which a recipe of the goal needs, is made by no rule"),
                ));
            }
        }
    }
    // What a recipe needs: its inputs and where they come from, its tools,
    // its container, machine or heat source.
    for c in &chosen {
        keep.extend(c.outputs.iter().copied());
        let mut from_fixture = false;
        for s in &c.substances {
            keep.insert(s);
            let (sources, holders) = providers(s);
            from_fixture |= sources.iter().any(|d| fixed(d));
            keep.extend(&sources);
            for h in holders {
                keep.insert(h);
                if !fixed(h) {
                    carried.insert(h);
                }
            }
        }
        for i in &c.items {
            keep.insert(i);
            carried.insert(i);
        }
        let poured_out = |m: &str| {
            c.outputs.iter().any(|y| {
                goal.iter().any(|l| {
                    l.positive
                        && matches!(l.pred.as_str(), "contains" | "filled")
                        && l.args[1] == *y
                        && l.args[0] != m
                })
            })
        };
        match &c.at {
            recipes::Made::Stirred { tools, containers } => {
                keep.extend(tools.iter().copied());
                carried.extend(tools.iter().copied());
                // Carried to the sink when what goes in runs from it; else
                // stirred where it stands.
                if from_fixture {
                    for k in containers.iter().copied().filter(|k| !fixed(k)) {
                        carried.insert(k);
                    }
                }
            }
            recipes::Made::Machine(machines) => {
                let used = c
                    .outputs
                    .iter()
                    .any(|y| substance(y) && chosen.iter().any(|d| d.substances.contains(y)));
                for m in machines
                    .iter()
                    .copied()
                    .filter(|m| !fixed(m) && (poured_out(m) || used))
                {
                    carried.insert(m);
                }
            }
            recipes::Made::Heated { containers, sources } => {
                heated = true;
                keep.extend(sources.iter().copied());
                for k in containers.iter().copied().filter(|k| !fixed(k)) {
                    let on_source = location.get(k).is_some_and(|(_, y)| sources.contains(y));
                    if !on_source {
                        carried.insert(k);
                    }
                }
            }
        }
        keep.extend(c.at.containers().iter().copied());
        if from_fixture {
            optional.extend(
                carriers
                    .iter()
                    .copied()
                    .filter(|k| !c.at.containers().contains(k)),
            );
        }
    }
    let is_made =
        |o: &str| made.iter().any(|(_, _, y)| *y == o) || chosen.iter().any(|c| c.outputs.contains(&o));
    // A pan that is to hold what the heat makes or cooks, and stands at no
    // heat source, is carried to one.
    let cooked_things: BTreeSet<&str> = goal
        .iter()
        .filter(|l| l.positive && matches!(l.pred.as_str(), "hot" | "cooked"))
        .map(|l| l.args[0].as_str())
        .collect();
    for l in goal.iter().filter(|l| l.positive && l.args.len() == 2) {
        let (x, c) = (l.args[0].as_str(), l.args[1].as_str());
        let heated_in = match l.pred.as_str() {
            "contains" | "filled" => made.iter().any(|(k, _, y)| *k == "cook" && *y == c),
            "inside" | "ontop" => cooked_things.contains(x),
            _ => false,
        };
        let pan = if matches!(l.pred.as_str(), "contains" | "filled") {
            x
        } else {
            c
        };
        let on_heat = location
            .get(pan)
            .is_some_and(|(_, y)| kb.has("heatSource", syn(y)));
        if heated_in && !fixed(pan) && !on_heat && kb.has("fillable", syn(pan)) {
            carried.insert(pan);
        }
    }
    for l in &changes {
        let args: Vec<&str> = l.args.iter().map(String::as_str).collect();
        match (l.pred.as_str(), args.as_slice(), l.positive) {
            ("covered", [_, s], false) => {
                if !kb.knows_removers() {
                    return Err(fail(
                        "cleaning",
                        format!(
                            "line {}: no remover_synset_mapping.json beside the knowledge base: which tool removes `{s}` is not known",
                            l.line
                        ),
                    ));
                }
                let mut any = false;
                // A washing machine washes it off what is put in it.
                if let Some(agents) = kb.washing(syn(s)) {
                    for w in objects.iter().copied().filter(|w| category(syn(w)) == "washer") {
                        let usable: Vec<&str> = objects
                            .iter()
                            .copied()
                            .filter(|a| substance(a) && agents.iter().any(|g| g == syn(a)))
                            .filter(|a| {
                                let (s, h) = providers(a);
                                !s.is_empty() || !h.is_empty()
                            })
                            .collect();
                        if agents.is_empty() || !usable.is_empty() {
                            keep.insert(w);
                            washers.push((w, *s, usable.clone()));
                            any = true;
                        }
                        for a in usable {
                            let (sources, holders) = providers(a);
                            keep.insert(a);
                            keep.extend(sources);
                            keep.extend(holders);
                        }
                    }
                }
                // A thing does not clean itself, nor one cleaned of the same
                // (a towel is a remover too: two dirty towels do not wipe
                // each other clean).
                let targets: Vec<&str> = changes
                    .iter()
                    .filter(|m| m.pred == "covered" && !m.positive && m.args.get(1) == l.args.get(1))
                    .map(|m| m.args[0].as_str())
                    .collect();
                for t in objects
                    .iter()
                    .copied()
                    .filter(|t| !fixed(t) && !substance(t) && !targets.contains(t))
                {
                    match kb.removal(syn(t), syn(s)) {
                        Some(Removal::Dry) => {
                            removals.push((t, s, Removal::Dry));
                            keep.insert(t);
                            carried.insert(t);
                            any = true;
                        }
                        Some(Removal::Soaked(liquids)) => {
                            let usable: Vec<&str> = objects
                                .iter()
                                .copied()
                                .filter(|x| substance(x) && liquids.iter().any(|c| same_category(x, c)))
                                .filter(|x| {
                                    let (s, h) = providers(x);
                                    !s.is_empty() || !h.is_empty()
                                })
                                .collect();
                            for x in &usable {
                                let (sources, holders) = providers(x);
                                keep.insert(x);
                                keep.extend(sources);
                                keep.extend(holders);
                                any = true;
                            }
                            if !usable.is_empty() {
                                keep.insert(t);
                                carried.insert(t);
                                let names = usable.iter().map(|u| category(syn(u)).to_string()).collect();
                                removals.push((t, s, Removal::Soaked(names)));
                            }
                        }
                        None => {}
                    }
                }
                if !any {
                    return Err(fail(
                        "cleaning without a tool",
                        format!(
                            "line {}: no object of the activity removes `{s}` (the knowledge base's removers, soaked in a liquid the activity has)",
                            l.line
                        ),
                    ));
                }
            }
            // What is made where it is made (water boiled in the kettle).
            ("covered" | "filled" | "contains" | "saturated", [_, s], true) if is_made(s) => {}
            ("covered" | "filled" | "contains" | "saturated", [x, s], true) => {
                let (sources, holders) = providers(s);
                if sources.is_empty() && holders.is_empty() {
                    return Err(fail(
                        &format!("no source of a substance ({})", l.pred),
                        format!("line {}: nothing of the activity gives or holds `{s}`", l.line),
                    ));
                }
                keep.extend(&holders);
                keep.extend(&sources);
                if !sources.is_empty() && (fixed(x) || l.pred == "covered") {
                    // A fixture is filled, and a thing covered, from a
                    // container filled at the source.
                    optional.extend(carriers.iter().copied().filter(|c| c != x));
                }
                if !sources.is_empty() && !fixed(x) && l.pred != "covered" {
                    // A glass is filled, a sponge soaked, at the sink.
                    carried.insert(x);
                }
            }
            ("filled" | "contains" | "saturated", [_, s], false) => {
                return Err(fail(
                    &format!("emptying ({})", l.pred),
                    format!(
                        "line {}: `{}`: no action of the manipulator empties a container or dries a thing (of `{s}`)",
                        l.line,
                        fmt_lit(l)
                    ),
                ));
            }
            ("hot" | "cooked" | "frozen", [x], true)
                if !kb.has(
                    if l.pred == "cooked" {
                        "cookable"
                    } else {
                        "heatable"
                    },
                    syn(x),
                ) =>
            {
                // BEHAVIOR's `heatable` is also what freezes.
                return Err(fail(
                    &format!("cannot be {}", l.pred),
                    format!(
                        "line {}: `{x}` is not {} (the knowledge base)",
                        l.line,
                        if l.pred == "cooked" {
                            "cookable"
                        } else {
                            "heatable"
                        }
                    ),
                ));
            }
            ("hot" | "cooked", [x], true) => {
                heated = true;
                // What is heated goes to the heat source.
                if !fixed(x) {
                    carried.insert(x);
                }
            }
            ("cooked", [x], false) => {
                return Err(fail(
                    "uncooking",
                    format!(
                        "line {}: `{x}` is cooked at the start and cannot be uncooked",
                        l.line
                    ),
                ));
            }
            ("frozen", [x], true) => {
                chilled = true;
                if !fixed(x) {
                    carried.insert(x);
                }
            }
            ("hot", [_], false) => chilled = true,
            ("frozen", [_], false) => heated = true,
            ("toggled_on", [x], _) if !kb.has("toggleable", syn(x)) => {
                return Err(fail(
                    "cannot toggle",
                    format!("line {}: `{x}` cannot be switched on or off", l.line),
                ));
            }
            _ => {}
        }
    }
    // What heats what it holds when it stands on a heat source: a
    // container (a pan, a pot, a kettle) that is not itself to be heated or
    // a heat source.
    let heated_things: BTreeSet<&str> = goal
        .iter()
        .filter(|l| matches!(l.pred.as_str(), "hot" | "cooked" | "frozen"))
        .map(|l| l.args[0].as_str())
        .collect();
    let pan =
        |o: &str| kb.has("fillable", syn(o)) && !kb.has("heatSource", syn(o)) && !heated_things.contains(o);
    let heat_sources: Vec<&str> = objects
        .iter()
        .copied()
        .filter(|o| kb.has("heatSource", syn(o)))
        .collect();
    let cold_sources: Vec<&str> = objects
        .iter()
        .copied()
        .filter(|o| kb.has("coldSource", syn(o)))
        .collect();
    if heated {
        if heat_sources.is_empty() {
            return Err(fail(
                "no heat source",
                "the goal heats or cooks, and the activity has no heat source (the knowledge base's `heatSource`)".into(),
            ));
        }
        keep.extend(&heat_sources);
        // A pan standing on the stove is heated by it.
        for (o, (_, y)) in &location {
            if heat_sources.contains(y) && pan(o) {
                keep.insert(o);
            }
        }
    }
    if chilled {
        if cold_sources.is_empty() {
            return Err(fail(
                "no cold source",
                "the goal freezes or cools, and the activity has no cold source (the knowledge base's `coldSource`)".into(),
            ));
        }
        keep.extend(&cold_sources);
    }
    // Substances: the goal's and the liquids kept; a thing's substance
    // states at the start are kept where both are.
    let subs: BTreeSet<&str> = keep.iter().copied().filter(|o| substance(o)).collect();
    keep.retain(|o| !substance(o));

    // Places: the scene's, what the goal puts things at, what holds a kept
    // thing at the start, heat and cold sources, and what a heat source
    // heats (a pan on the stove).
    let mut holders: BTreeSet<&str> = BTreeSet::new();
    let mut movers: BTreeSet<&str> = carried;
    for l in &goal {
        if (is_relation(&l.pred) || OVER.contains(&l.pred.as_str())) && l.args.len() == 2 {
            let (x, y) = (l.args[0].as_str(), l.args[1].as_str());
            let (x, y) = if l.pred == "nextto" && fixed(x) && !fixed(y) {
                (y, x)
            } else {
                (x, y)
            };
            holders.insert(y);
            if !start.holds(l) {
                movers.insert(x);
            }
        }
    }
    holders.extend(heat_sources.iter().copied().filter(|h| keep.contains(h)));
    holders.extend(washers.iter().map(|(w, ..)| *w));
    holders.extend(chosen.iter().flat_map(|c| c.at.containers().iter().copied()));
    holders.extend(cold_sources.iter().copied().filter(|h| keep.contains(h)));
    let mut pans: Vec<(&str, &str)> = Vec::new();
    if heated {
        for (o, (_, y)) in &location {
            if heat_sources.contains(y) && pan(o) && !movers.contains(o) {
                holders.insert(o);
                pans.push((o, y));
            }
        }
    }
    // Containers that may carry a substance from a source, where they
    // neither hold nor receive anything.
    for c in optional {
        if !holders.contains(c) {
            keep.insert(c);
        }
    }
    for m in &movers {
        if fixed(m) {
            return Err(fail(
                "scene object moved",
                format!("`{m}` belongs to the scene (inroom) and does not move"),
            ));
        }
    }
    // What holds a kept item at the start stays, as a place. A thing that
    // holds or receives others and is carried too (a bowl of apples taken
    // to the table) is an item and a place at once: what is at it goes
    // where it goes.
    let item = |o: &str, holders: &BTreeSet<&str>| !fixed(o) && (!holders.contains(o) || movers.contains(o));
    for _ in 0..p.objects.len() + 1 {
        let mut grew = false;
        for o in keep.clone() {
            if item(o, &holders)
                && let Some((_, y)) = location.get(o)
                && !fixed(y)
            {
                grew |= holders.insert(y);
                keep.insert(y);
            }
        }
        if !grew {
            break;
        }
    }
    keep.extend(holders.iter().copied());
    let is_item = |o: &str| item(o, &holders);
    let is_place = |o: &str| fixed(o) || holders.contains(o);

    let names = object_names(p);
    let name = |o: &str| {
        names
            .get(o)
            .cloned()
            .unwrap_or_else(|| o.replace(['.', '*'], "_"))
    };
    let openable = |o: &str| kb.openable(syn(o));
    let inside_targets: BTreeSet<&str> = goal
        .iter()
        .filter(|l| l.pred == "inside" && l.args.len() == 2)
        .map(|l| l.args[1].as_str())
        .collect();
    // Place name -> (container?, the object it belongs to).
    let mut places: BTreeMap<String, (bool, String)> = BTreeMap::new();
    let place_of = |rel: &str, y: &str, places: &mut BTreeMap<String, (bool, String)>| -> String {
        let (n, container) = match rel {
            "inside" => (name(y), true),
            "under" => (format!("{}_under", name(y)), false),
            "nextto" => (format!("{}_side", name(y)), false),
            _ if openable(y) || inside_targets.contains(y) => (format!("{}_top", name(y)), false),
            _ => (name(y), false),
        };
        places.entry(n.clone()).or_insert((false, y.to_string())).0 |= container;
        n
    };
    // The place that is the thing itself (where the robot stands to work on
    // it): its inside for what opens or receives, else its top.
    let home = |y: &str| {
        if openable(y) || inside_targets.contains(y) {
            "inside"
        } else {
            "ontop"
        }
    };
    for o in keep.iter().copied().filter(|o| is_place(o)) {
        place_of(home(o), o, &mut places);
    }

    // The goal in hbt's terms.
    let mut notes = Vec::new();
    let mut hbt_goal: Vec<String> = Vec::new();
    let mut goal_place: BTreeMap<&str, String> = BTreeMap::new();
    let not = |l: &Lit| if l.positive { "" } else { "not " };
    for l in &goal {
        let args: Vec<&str> = l.args.iter().map(String::as_str).collect();
        match (l.pred.as_str(), args.as_slice()) {
            ("open", [c]) => {
                if !openable(c) {
                    if l.positive {
                        return Err(fail(
                            "cannot open",
                            format!("line {}: `{}` cannot be opened", l.line, name(c)),
                        ));
                    }
                    continue;
                }
                if !is_place(c) {
                    if start.holds(l) {
                        notes.push(format!("`{}` holds at the start: dropped", fmt_lit(l)));
                        continue;
                    }
                    return Err(fail(
                        "moved and opened",
                        format!(
                            "line {}: `{}` is carried and opened or closed: the robot opens containers that stay in place",
                            l.line,
                            name(c)
                        ),
                    ));
                }
                let c_place = place_of("inside", c, &mut places);
                hbt_goal.push(format!(
                    "{}closed({c_place})",
                    if l.positive { "not " } else { "" }
                ));
            }
            (rel, [x, y]) if is_relation(rel) || OVER.contains(&rel) => {
                let (x, y) = if rel == "nextto" && fixed(x) && !fixed(y) {
                    (*y, *x)
                } else {
                    (*x, *y)
                };
                if !is_item(x) {
                    if start.holds(l) {
                        notes.push(format!(
                            "`{}` holds at the start and cannot change: dropped",
                            fmt_lit(l)
                        ));
                        continue;
                    }
                    return Err(fail(
                        "scene object moved",
                        format!(
                            "line {}: `{}` relates two objects that do not move",
                            l.line,
                            fmt_lit(l)
                        ),
                    ));
                }
                let at = place_of(if OVER.contains(&rel) { "ontop" } else { rel }, y, &mut places);
                if l.positive
                    && let Some(prev) = goal_place.insert(x, at.clone())
                    && prev != at
                {
                    return Err(fail(
                        "contradiction",
                        format!(
                            "line {}: the goal puts `{}` at `{prev}` and at `{at}`",
                            l.line,
                            name(x)
                        ),
                    ));
                }
                let pred = if OVER.contains(&rel) { rel } else { "on" };
                hbt_goal.push(format!("{}{pred}({}, {at})", not(l), name(x)));
            }
            ("folded" | "unfolded", [x]) if !is_item(x) => {
                return Err(fail(
                    "folding a place",
                    format!("line {}: `{}` holds things and cannot be folded", l.line, name(x)),
                ));
            }
            // What exists at the start is real.
            ("real", [y]) if !future.contains(y) => {}
            ("unfolded", [x]) => hbt_goal.push(format!(
                "{}folded({})",
                if l.positive { "not " } else { "" },
                name(x)
            )),
            (pred, [x]) => hbt_goal.push(format!("{}{pred}({})", not(l), name(x))),
            (pred, [x, s]) => hbt_goal.push(format!("{}{pred}({}, {})", not(l), name(x), name(s))),
            _ => {
                return Err(fail(
                    &format!("predicate {}", l.pred),
                    format!("line {}: `{}` takes other arguments", l.line, fmt_lit(l)),
                ));
            }
        }
    }
    finish_goal(&mut hbt_goal).map_err(|(class, reason)| fail(class, reason))?;

    // Items, each at its start place (through what holds it, when that is
    // left out).
    let mut init: Vec<String> = Vec::new();
    let mut items: Vec<&str> = Vec::new();
    for m in keep.iter().copied().filter(|o| is_item(o)) {
        if future.contains(m) {
            // Nowhere until it is made.
            items.push(m);
            continue;
        }
        let mut cur = m;
        let mut at = None;
        for _ in 0..8 {
            match location.get(cur) {
                Some((rel, y)) if is_place(y) => {
                    let rel = if OVER.contains(rel) { "ontop" } else { rel };
                    at = Some(place_of(rel, y, &mut places));
                    break;
                }
                Some((_, y)) => cur = y,
                None => break,
            }
        }
        let Some(at) = at else {
            return Err(fail(
                "nowhere",
                format!("`{}` is on, in, under or next to nothing at the start", name(m)),
            ));
        };
        items.push(m);
        init.push(format!("on({}, {at})", name(m)));
    }
    // Containers that open start closed unless `:init` says open.
    for (n, (container, owner)) in &places {
        if *container && openable(owner) && !open_at_start.contains(owner.as_str()) && *n == name(owner) {
            init.push(format!("closed({n})"));
        }
    }
    // The states of `:init` of what is kept.
    let kept = |o: &str| keep.contains(o) || subs.contains(o);
    for (a, pos) in &p.init {
        let args: Vec<&str> = a.args.iter().map(String::as_str).collect();
        if !pos || !args.iter().all(|o| kept(o)) {
            continue;
        }
        match (a.pred.as_str(), args.as_slice()) {
            ("folded", [x]) if !is_item(x) => {}
            (pred, [x]) if UNARY.contains(&pred) && pred != "unfolded" => {
                init.push(format!("{pred}({})", name(x)));
            }
            (pred, [x, s]) if WITH_SUBSTANCE.contains(&pred) => {
                init.push(format!("{pred}({}, {})", name(x), name(s)));
                // What is filled with a substance contains it.
                if pred == "filled" {
                    init.push(format!("contains({}, {})", name(x), name(s)));
                }
            }
            // A fixture gives its substance while switched on (a sink); a
            // source that is carried (an atomizer, a watering can) holds it.
            ("insource", [d, s]) if !is_item(d) => init.push(format!("source({}, {})", name(d), name(s))),
            ("insource", [d, s]) => init.push(format!("contains({}, {})", name(d), name(s))),
            (pred, [x, y]) if OVER.contains(&pred) && is_place(y) && is_item(x) => {
                init.push(format!(
                    "{pred}({}, {})",
                    name(x),
                    place_of("ontop", y, &mut places)
                ));
            }
            _ => {}
        }
    }
    // What the knowledge base says of them.
    for (t, s, how) in &removals {
        match how {
            Removal::Dry => init.push(format!("removes({}, {})", name(t), name(s))),
            Removal::Soaked(liquids) => {
                for l in subs
                    .iter()
                    .filter(|l| liquids.iter().any(|c| category(syn(l)) == c))
                {
                    init.push(format!("removes_soaked({}, {}, {})", name(t), name(s), name(l)));
                }
            }
        }
    }
    for k in slicers.iter().copied().filter(|k| keep.contains(k)) {
        init.push(format!("slicer({})", name(k)));
    }
    // A thing cut in halves makes two of them: the halves are dealt to the
    // inputs in order, two each (the last input takes any left over).
    for (kind, i, y) in &made {
        let pred = match *kind {
            "slice" => {
                let inputs: Vec<&str> = made
                    .iter()
                    .filter(|(k, _, z)| *k == "slice" && z == y)
                    .map(|(_, i, _)| *i)
                    .collect();
                let outputs: Vec<&str> = made
                    .iter()
                    .filter(|(k, _, z)| *k == "slice" && category(syn(z)) == category(syn(y)))
                    .map(|(_, _, z)| *z)
                    .collect::<BTreeSet<&str>>()
                    .into_iter()
                    .collect();
                let at = outputs.iter().position(|z| z == y).unwrap_or(0);
                if inputs.get((at / 2).min(inputs.len() - 1)) != Some(i) {
                    continue;
                }
                "slices_into"
            }
            "dice" => "dices_into",
            _ if substance(i) => "boils_into",
            _ => "cooks_into",
        };
        init.push(format!("{pred}({}, {})", name(i), name(y)));
    }
    let mut devices: BTreeSet<String> = BTreeSet::new();
    let mut recipe_names: Vec<String> = Vec::new();
    for c in &chosen {
        let r = format!(
            "{}_recipe",
            c.rule.name.replace(|ch: char| !ch.is_ascii_alphanumeric(), "_")
        );
        for s in &c.substances {
            init.push(format!("needs({r}, {})", name(s)));
        }
        for i in &c.items {
            init.push(format!("needs_item({r}, {})", name(i)));
        }
        for y in &c.outputs {
            init.push(format!("makes({r}, {})", name(y)));
        }
        for k in c.at.containers() {
            let at = place_of("inside", k, &mut places);
            init.push(format!("fillable({at})"));
            match &c.at {
                recipes::Made::Stirred { .. } => {}
                recipes::Made::Machine(_) => {
                    devices.insert(at.clone());
                    init.push(format!("runs_in({r}, {at})"));
                }
                recipes::Made::Heated { .. } => init.push(format!("bakes_in({r}, {at})")),
            }
        }
        match &c.at {
            recipes::Made::Stirred { tools, .. } => {
                init.push(format!("stirred({r})"));
                for t in tools {
                    init.push(format!("stirs({})", name(t)));
                }
            }
            recipes::Made::Heated { sources, .. } => {
                for d in sources {
                    init.push(format!("bakes_at({r}, {})", name(d)));
                }
            }
            recipes::Made::Machine(_) => {}
        }
        recipe_names.push(r);
    }
    for (w, s, agents) in &washers {
        devices.insert(name(w));
        init.push(format!("fillable({})", name(w)));
        if agents.is_empty() {
            init.push(format!("washes({}, {})", name(w), name(s)));
        }
        for a in agents {
            init.push(format!("washes_with({}, {}, {})", name(w), name(s), name(a)));
        }
    }
    for o in keep.iter().copied() {
        if kb.has("toggleable", syn(o)) || heat_sources.contains(&o) {
            devices.insert(name(o));
        }
        if kb.has("cookable", syn(o)) {
            init.push(format!("cookable({})", name(o)));
        }
        if kb.has("fillable", syn(o)) {
            init.push(format!("fillable({})", name(o)));
        }
        if is_item(o) && (kb.has("cloth", syn(o)) || kb.has("deformable", syn(o))) {
            init.push(format!("foldable({})", name(o)));
        }
    }
    for l in &goal {
        if (l.pred == "folded" || l.pred == "unfolded") && is_item(&l.args[0]) {
            init.push(format!("foldable({})", name(&l.args[0])));
        }
    }
    for h in heat_sources.iter().copied().filter(|h| keep.contains(h)) {
        let at = place_of(home(h), h, &mut places);
        init.push(format!("heats({}, {at})", name(h)));
    }
    for (pan, stove) in &pans {
        init.push(format!("heats({}, {})", name(stove), name(pan)));
        place_of("inside", pan, &mut places);
    }
    for c in cold_sources.iter().copied().filter(|h| keep.contains(h)) {
        init.push(format!("chills({})", place_of(home(c), c, &mut places)));
    }

    // Places at one spot: an object's own places (its top, its inside,
    // beside it), and a place that never moves with the place it stands at.
    let mut spot: BTreeMap<String, String> = BTreeMap::new();
    fn root(spot: &BTreeMap<String, String>, mut p: String) -> String {
        while let Some(q) = spot.get(&p) {
            if *q == p {
                break;
            }
            p = q.clone();
        }
        p
    }
    let union = |spot: &mut BTreeMap<String, String>, a: String, b: String| {
        let (ra, rb) = (root(spot, a), root(spot, b));
        if ra != rb {
            spot.insert(ra, rb);
        }
    };
    let owned: Vec<(String, String)> = places.iter().map(|(n, (_, o))| (n.clone(), o.clone())).collect();
    for (n, owner) in &owned {
        union(&mut spot, n.clone(), name(owner));
        if is_place(owner)
            && !is_item(owner)
            && !fixed(owner)
            && let Some((rel, y)) = location.get(owner.as_str())
            && is_place(y)
        {
            let rel = if OVER.contains(rel) { "ontop" } else { rel };
            let under = place_of(rel, y, &mut places);
            union(&mut spot, n.clone(), under);
        }
    }
    let mut groups: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for n in places.keys() {
        groups.entry(root(&spot, n.clone())).or_default().push(n.clone());
    }
    for g in groups.values() {
        for a in g {
            for b in g.iter().filter(|b| *b != a) {
                init.push(format!("colocated({a}, {b})"));
            }
        }
    }

    // The robot's start.
    let floors: Vec<&str> = objects
        .iter()
        .copied()
        .filter(|o| category(syn(o)) == "floor" && fixed(o))
        .collect();
    let start_place = match agent_floor.or(floors.first().copied()) {
        Some(f) => place_of("ontop", f, &mut places),
        None => match places.keys().next() {
            Some(p) => p.clone(),
            None => return Err(fail("no place", "the activity has no place to stand on".into())),
        },
    };
    for f in &floors {
        place_of("ontop", f, &mut places);
    }
    init.push(format!("handempty({ROBOT})"));
    init.push(format!("at({ROBOT}, {start_place})"));
    let paper = team == super::Team::ManipulatorAndPaper;
    if paper {
        init.push("handempty(dog)".into());
        init.push(format!("at(dog, {start_place})"));
        init.push(format!("at(drone, {start_place})"));
        init.push("handempty(arm)".into());
        for (n, (container, _)) in &places {
            if !container {
                init.push(format!("landable({n})"));
            }
        }
        let stand = super::convert::ARM_SURFACES.iter().find_map(|c| {
            objects
                .iter()
                .copied()
                .find(|o| fixed(o) && category(syn(o)) == *c && places.contains_key(&name(o)))
        });
        let surface = stand.map_or(start_place.clone(), name);
        let arm_spot = root(&spot, surface);
        for n in places.keys().filter(|n| root(&spot, (*n).clone()) == arm_spot) {
            init.push(format!("reaches(arm, {n})"));
        }
    }
    init.sort();
    init.dedup();
    let holds = |g: &String| match g.strip_prefix("not ") {
        Some(a) => !init.contains(&a.to_string()),
        None => init.contains(g),
    };
    if hbt_goal.iter().all(holds) {
        return Err(fail(
            "holds at the start",
            format!(
                "the goal holds at the start for this robot ({})",
                hbt_goal.join(", ")
            ),
        ));
    }

    // The file: objects grouped by their types.
    let mut types_of: BTreeMap<String, BTreeSet<&str>> = BTreeMap::new();
    for m in &items {
        types_of.entry(name(m)).or_default().extend(["item", "thing"]);
    }
    for (n, (container, _)) in &places {
        let t = types_of.entry(n.clone()).or_default();
        t.extend(["place", "thing"]);
        if *container {
            t.insert("container");
        }
    }
    for d in &devices {
        if let Some(t) = types_of.get_mut(d) {
            t.insert("device");
        }
    }
    for s in &subs {
        types_of.entry(name(s)).or_default().insert("substance");
    }
    for f in future.iter().filter(|f| keep.contains(*f) || subs.contains(*f)) {
        types_of.entry(name(f)).or_default().insert("made");
    }
    for r in &recipe_names {
        types_of.entry(r.clone()).or_default().insert("recipe");
    }
    let mut typed: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for (n, t) in types_of {
        // In the order the kind declares them.
        let order = [
            "item",
            "place",
            "container",
            "thing",
            "device",
            "substance",
            "made",
            "recipe",
        ];
        let t: Vec<&str> = order.into_iter().filter(|x| t.contains(x)).collect();
        typed.entry(t.join(" ")).or_default().push(n);
    }
    let q = |s: &str| format!("{s:?}");
    // A recipe's inputs are steps the goal does not list: each counts as a
    // goal for the tick bound.
    let steps = hbt_goal.len()
        + chosen
            .iter()
            .map(|c| c.substances.len() + c.items.len())
            .sum::<usize>();
    let mut out = super::convert::file_header(activity, team, &notes, robot_dir, steps);
    out.push_str("objects = [\n");
    for (ty, names) in &typed {
        out.push_str(&format!("  {},\n", q(&format!("{} - {ty}", names.join(" ")))));
    }
    out.push_str("]\ninit = [\n");
    for a in &init {
        out.push_str(&format!("  {},\n", q(a)));
    }
    out.push_str("]\ngoal = [\n");
    for g in &hbt_goal {
        out.push_str(&format!("  {},\n", q(g)));
    }
    out.push_str("]\n");
    out.push_str(&format!(
        "\n[[robot]]\nname = {}\nkind = \"manipulator\"\n",
        q(ROBOT)
    ));
    if paper {
        for (r, kind) in [("dog", "quadruped"), ("drone", "drone"), ("arm", "arm")] {
            out.push_str(&format!("\n[[robot]]\nname = {}\nkind = {}\n", q(r), q(kind)));
        }
    }
    if floors.len() > 1 {
        let choices: Vec<String> = floors.iter().map(|f| q(&name(f))).collect();
        out.push_str(&format!(
            "\n[[randomize]]\natom = \"at({ROBOT}, ?)\"\nchoices = [{}]\n",
            choices.join(", ")
        ));
    }
    Ok(Converted {
        activity: activity.to_string(),
        text: out,
        goal: hbt_goal,
        notes,
    })
}
