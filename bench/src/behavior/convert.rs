//! One BEHAVIOR-1K activity -> one hbt scenario for one of the paper's teams
//! (the robot kinds of Table I: `deploy/robots/{quadruped,drone,arm}.toml`).
//!
//! The kinds know one relation of place, `on(item, place)` ("is at"), and
//! `closed(container)`; BEHAVIOR's relations become them:
//!
//! - `ontop x y` -> `on(x, y)`; for a `y` that opens (a cabinet, a fridge)
//!   `on(x, y_top)`, its top, a surface of its own;
//! - `inside x y` -> `on(x, y)`, `y` a container;
//! - `under x y` -> `on(x, y_under)`; `nextto x y` -> `on(x, y_side)`
//!   (`nextto` is symmetric: the movable one of the two moves);
//! - `open y` -> `not closed(y)`, for what the knowledge base calls openable.
//!
//! Which objects are places: the scene's (`inroom`), and the movable ones
//! the goal puts something on, in, under or next to, or that hold in `:init`
//! something the goal moves (a sack on the checkout, a bag holding the
//! apples). They stay where they are. An object that the goal both moves and
//! fills cannot be expressed: the robots carry one object, not what it holds.
//! Objects the goal does not name are left out, and so are substances.
//!
//! Quantifiers are expanded over the activity's objects of the named type.
//! hbt's goals are conjunctions, so each choice (`exists`, `or`, `imply`,
//! `forn`, `forpairs`) is made here, once: the branch with the fewest
//! literals not holding at the start, the first on a tie (`forn` takes the
//! `n` best, `forpairs` pairs greedily in order).
//!
//! The team: the quadruped `dog`, then the `drone`, then the `arm`. They
//! start on the agent's floor (`ontop agent.n.01_1 floor`). High places:
//! shelves, top cabinets and what hangs on a wall, and the tops of tall
//! furniture (a fridge, a wardrobe, a bookcase): the quadruped does not
//! reach them. The drone lands on surfaces (not containers, not under
//! things); Table I gives it no way to load its basket, so it starts loaded
//! with the goal's objects bound for a high surface, as the paper's drone
//! brings its parcel. The arm stands on the first countertop, checkout,
//! table or desk of the agent's room (else of any room; else on the agent's
//! floor) and reaches that surface, what stands on it, and the high places
//! of its room.

use super::bddl::{Atom, Formula, Problem, Var};
use super::knowledge::Knowledge;
use std::collections::{BTreeMap, BTreeSet, HashMap};

/// The paper's three teams.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Team {
    /// S1: one quadruped.
    Quadruped,
    /// S2: a quadruped and a drone.
    QuadrupedDrone,
    /// S3: a quadruped, a drone and an arm.
    QuadrupedDroneArm,
    /// B: BEHAVIOR's own robot, a mobile manipulator whose library is
    /// OmniGibson's symbolic action set (`household.rs`).
    Manipulator,
    /// B+S3: the manipulator with the paper's three (a quadruped, a drone
    /// and an arm), on the manipulator's conversion.
    ManipulatorAndPaper,
}

impl Team {
    pub const ALL: [Team; 3] = [Team::Quadruped, Team::QuadrupedDrone, Team::QuadrupedDroneArm];

    /// `S1`, `S2`, `S3`, the paper's names.
    pub fn scenario(self) -> &'static str {
        match self {
            Team::Quadruped => "S1",
            Team::QuadrupedDrone => "S2",
            Team::QuadrupedDroneArm => "S3",
            Team::Manipulator => "B",
            Team::ManipulatorAndPaper => "B+S3",
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Team::Quadruped => "a quadruped",
            Team::QuadrupedDrone => "a quadruped and a drone",
            Team::QuadrupedDroneArm => "a quadruped, a drone and an arm",
            Team::Manipulator => "a mobile manipulator",
            Team::ManipulatorAndPaper => "a mobile manipulator, a quadruped, a drone and an arm",
        }
    }

    fn drone(self) -> bool {
        matches!(self, Team::QuadrupedDrone | Team::QuadrupedDroneArm)
    }

    fn arm(self) -> bool {
        self == Team::QuadrupedDroneArm
    }
}

impl std::str::FromStr for Team {
    type Err = String;
    fn from_str(s: &str) -> Result<Team, String> {
        match s {
            "S1" | "s1" | "quadruped" => Ok(Team::Quadruped),
            "S2" | "s2" | "quadruped+drone" => Ok(Team::QuadrupedDrone),
            "S3" | "s3" | "quadruped+drone+arm" => Ok(Team::QuadrupedDroneArm),
            "B" | "b" | "manipulator" => Ok(Team::Manipulator),
            "B+S3" | "b+s3" | "manipulator+paper" => Ok(Team::ManipulatorAndPaper),
            _ => Err(format!(
                "`{s}`: a team is S1 (quadruped), S2 (quadruped+drone), S3 (quadruped+drone+arm), B (manipulator) or B+S3 (manipulator+paper)"
            )),
        }
    }
}

/// Why an activity cannot be expressed for the robots' libraries.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{activity}: {reason}")]
pub struct NotExpressible {
    pub activity: String,
    /// The reason, with the line of the BDDL at fault where there is one.
    pub reason: String,
    /// A short class of the reason, for the bench's counts (`predicate
    /// cooked`, `nesting`, ...).
    pub class: String,
}

/// The relations the robots change, and `open`.
const RELATIONS: &[&str] = &["ontop", "inside", "nextto", "under"];

/// Predicates BDDL's init holds that no goal the robots pursue depends on;
/// they are dropped from the world. (Any predicate in a goal other than the
/// relations and `open` makes the activity inexpressible.)
pub(super) fn is_relation(p: &str) -> bool {
    RELATIONS.contains(&p)
}

/// `apple.n.01` -> `apple`.
pub(super) fn category(synset: &str) -> &str {
    synset.split('.').next().unwrap_or(synset)
}

/// Places the quadruped cannot reach (the category, from BEHAVIOR's synset).
fn is_high_category(c: &str) -> bool {
    c == "shelf"
        || c == "top_cabinet"
        || c.starts_with("wall")
        || c.ends_with("_shelf") && c != "grocery_shelf"
}

/// Tall furniture: its top is high.
fn is_tall_category(c: &str) -> bool {
    matches!(
        c,
        "electric_refrigerator" | "refrigerator" | "wardrobe" | "bookcase" | "grocery_fridge" | "armoire"
    )
}

/// Where the arm stands, in this order of preference.
pub(super) const ARM_SURFACES: &[&str] = &[
    "countertop",
    "checkout",
    "table",
    "breakfast_table",
    "kitchen_table",
    "coffee_table",
    "desk",
    "console_table",
    "conference_table",
    "tabletop",
];

/// A ground literal of BDDL (after quantifiers are expanded).
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(super) struct Lit {
    pub(super) pred: String,
    pub(super) args: Vec<String>,
    pub(super) positive: bool,
    pub(super) line: usize,
}

/// An expanded goal: ground literals under choices.
#[derive(Clone, Debug)]
pub(super) enum Ground {
    Lit(Lit),
    And(Vec<Ground>),
    Or(Vec<Ground>),
    AtLeast(usize, Vec<Ground>),
    /// Rows of `a`, columns of `b`; `n` pairs (all rows when `None`).
    Pairs(Option<usize>, Vec<Vec<Ground>>),
}

pub(super) struct Expander<'a> {
    pub(super) activity: &'a str,
    /// Objects by type, in declaration order.
    pub(super) by_type: HashMap<&'a str, Vec<&'a str>>,
}

impl<'a> Expander<'a> {
    fn fail(&self, line: usize, class: &str, reason: String) -> NotExpressible {
        NotExpressible {
            activity: self.activity.to_string(),
            reason: format!("line {line}: {reason}"),
            class: class.to_string(),
        }
    }

    fn objects(&self, v: &Var) -> Vec<&'a str> {
        self.by_type.get(v.ty.as_str()).cloned().unwrap_or_default()
    }

    pub(super) fn ground(
        &self,
        f: &Formula,
        env: &[(String, String)],
        positive: bool,
    ) -> Result<Ground, NotExpressible> {
        let bind = |env: &[(String, String)], v: &Var, o: &str| {
            let mut e = env.to_vec();
            e.push((v.name.clone(), o.to_string()));
            e
        };
        Ok(match f {
            Formula::Atom(a) => {
                let mut args = Vec::new();
                for x in &a.args {
                    if x.starts_with('?') {
                        match env.iter().rev().find(|(n, _)| n == x) {
                            Some((_, o)) => args.push(o.clone()),
                            // BDDL writes a declared object as `?apple.n.01_1`.
                            None => args.push(x.trim_start_matches('?').to_string()),
                        }
                    } else {
                        args.push(x.clone());
                    }
                }
                Ground::Lit(Lit {
                    pred: a.pred.clone(),
                    args,
                    positive,
                    line: a.line,
                })
            }
            Formula::Not(g) => self.ground(g, env, !positive)?,
            Formula::And(v) | Formula::Or(v) => {
                let parts = v
                    .iter()
                    .map(|g| self.ground(g, env, positive))
                    .collect::<Result<Vec<_>, _>>()?;
                if matches!(f, Formula::And(_)) == positive {
                    Ground::And(parts)
                } else {
                    Ground::Or(parts)
                }
            }
            Formula::Imply(a, b) => {
                // a -> b  ==  not a or b.
                let na = self.ground(a, env, !positive)?;
                let b = self.ground(b, env, positive)?;
                if positive {
                    Ground::Or(vec![na, b])
                } else {
                    Ground::And(vec![na, b])
                }
            }
            Formula::Forall(v, g) | Formula::Exists(v, g) => {
                let parts = self
                    .objects(v)
                    .into_iter()
                    .map(|o| self.ground(g, &bind(env, v, o), positive))
                    .collect::<Result<Vec<_>, _>>()?;
                if matches!(f, Formula::Forall(..)) == positive {
                    Ground::And(parts)
                } else {
                    Ground::Or(parts)
                }
            }
            Formula::ForN(n, v, g) | Formula::ForNPairs(n, v, _, g) if !positive => {
                let _ = (n, v, g);
                return Err(self.fail(
                    formula_line(f),
                    "negated counting",
                    "a negated `forn`/`fornpairs` (at most n-1) is not a conjunction of goals".into(),
                ));
            }
            Formula::ForPairs(..) if !positive => {
                return Err(self.fail(
                    formula_line(f),
                    "negated counting",
                    "a negated `forpairs` is not a conjunction of goals".into(),
                ));
            }
            Formula::ForN(n, v, g) => {
                let objs = self.objects(v);
                if objs.len() < *n {
                    return Err(self.fail(
                        formula_line(f),
                        "unsatisfiable",
                        format!("`forn ({n})` over {} but there are {} of them", v.ty, objs.len()),
                    ));
                }
                let parts = objs
                    .into_iter()
                    .map(|o| self.ground(g, &bind(env, v, o), true))
                    .collect::<Result<Vec<_>, _>>()?;
                Ground::AtLeast(*n, parts)
            }
            Formula::ForPairs(a, b, g) | Formula::ForNPairs(_, a, b, g) => {
                let n = match f {
                    Formula::ForNPairs(n, ..) => Some(*n),
                    _ => None,
                };
                let (rows, cols) = (self.objects(a), self.objects(b));
                let need = n.unwrap_or(rows.len());
                if need > rows.len().min(cols.len()) {
                    return Err(self.fail(
                        formula_line(f),
                        "unsatisfiable",
                        format!(
                            "pairs {need} of {} ({}) with {} ({})",
                            a.ty,
                            rows.len(),
                            b.ty,
                            cols.len()
                        ),
                    ));
                }
                let mut m = Vec::new();
                for r in &rows {
                    let mut row = Vec::new();
                    for c in &cols {
                        let e = bind(&bind(env, a, r), b, c);
                        row.push(self.ground(g, &e, true)?);
                    }
                    m.push(row);
                }
                Ground::Pairs(n, m)
            }
        })
    }
}

fn formula_line(f: &Formula) -> usize {
    match f {
        Formula::Atom(a) => a.line,
        Formula::Not(g) | Formula::Forall(_, g) | Formula::Exists(_, g) | Formula::ForN(_, _, g) => {
            formula_line(g)
        }
        Formula::ForPairs(_, _, g) | Formula::ForNPairs(_, _, _, g) => formula_line(g),
        Formula::Imply(a, _) => formula_line(a),
        Formula::And(v) | Formula::Or(v) => v.first().map_or(0, formula_line),
    }
}

/// Every predicate a formula names, with a line.
pub(super) fn predicates(f: &Formula, out: &mut Vec<(String, usize)>) {
    match f {
        Formula::Atom(a) => out.push((a.pred.clone(), a.line)),
        Formula::Not(g) | Formula::Forall(_, g) | Formula::Exists(_, g) | Formula::ForN(_, _, g) => {
            predicates(g, out)
        }
        Formula::ForPairs(_, _, g) | Formula::ForNPairs(_, _, _, g) => predicates(g, out),
        Formula::Imply(a, b) => {
            predicates(a, out);
            predicates(b, out);
        }
        Formula::And(v) | Formula::Or(v) => v.iter().for_each(|g| predicates(g, out)),
    }
}

/// The start as BDDL atoms (for choosing branches that already hold).
pub(super) struct Start {
    pub(super) atoms: BTreeSet<(String, Vec<String>)>,
}

impl Start {
    pub(super) fn holds(&self, l: &Lit) -> bool {
        let mut key = (l.pred.clone(), l.args.clone());
        let mut present = self.atoms.contains(&key);
        if !present && l.pred == "nextto" {
            key.1.reverse();
            present = self.atoms.contains(&key);
        }
        present == l.positive
    }
}

/// Whether `l` cannot hold together with `m`: one atom both ways, or one
/// object in two places.
fn conflicts(l: &Lit, m: &Lit) -> bool {
    if l.pred == m.pred && l.args == m.args {
        return l.positive != m.positive;
    }
    l.positive
        && m.positive
        && is_relation(&l.pred)
        && is_relation(&m.pred)
        && l.pred != "nextto"
        && m.pred != "nextto"
        && l.args.first() == m.args.first()
}

/// Whether `l` relates a thing to itself (on, in, covered by, next to
/// itself), which no BEHAVIOR predicate allows:
/// `exists ?slice (ontop ?slice bread_slice_1)` may not pick
/// `bread_slice_1` for `?slice`.
pub(super) fn is_self_relation(l: &Lit) -> bool {
    l.positive && l.args.len() == 2 && l.args[0] == l.args[1]
}

/// Appends a conjunction for `g` to `chosen`, choosing at every choice (see
/// the module's doc): the branch that contradicts least of what is chosen,
/// then the one with the fewest literals not holding at the start, then the
/// first. An `and`'s plain literals are taken before its choices, so that
/// choices fit around them.
pub(super) fn choose(g: &Ground, start: &Start, chosen: &mut Vec<Lit>) {
    let score = |option: &[Lit], chosen: &[Lit]| {
        let clashes = option
            .iter()
            .filter(|l| is_self_relation(l) || chosen.iter().any(|m| conflicts(l, m)))
            .count();
        (clashes, option.iter().filter(|l| !start.holds(l)).count())
    };
    let try_branch = |g: &Ground, chosen: &[Lit]| {
        let mut v = chosen.to_vec();
        let n = v.len();
        choose(g, start, &mut v);
        v.split_off(n)
    };
    match g {
        Ground::Lit(l) => chosen.push(l.clone()),
        Ground::And(v) => {
            for g in v.iter().filter(|g| matches!(g, Ground::Lit(_))) {
                choose(g, start, chosen);
            }
            for g in v.iter().filter(|g| !matches!(g, Ground::Lit(_))) {
                choose(g, start, chosen);
            }
        }
        Ground::Or(v) => {
            let best = v
                .iter()
                .map(|g| try_branch(g, chosen))
                .min_by_key(|o| score(o, chosen))
                .unwrap_or_default();
            chosen.extend(best);
        }
        Ground::AtLeast(n, v) => {
            for _ in 0..*n {
                let best = v
                    .iter()
                    .map(|g| try_branch(g, chosen))
                    .filter(|o| !o.iter().all(|l| chosen.contains(l)))
                    .min_by_key(|o| score(o, chosen));
                match best {
                    Some(b) => chosen.extend(b),
                    None => break,
                }
            }
        }
        Ground::Pairs(n, m) => {
            let cols = m.first().map_or(0, Vec::len);
            let mut used = vec![false; cols];
            let rows = n.unwrap_or(m.len());
            let mut done = vec![false; m.len()];
            for _ in 0..rows {
                // The best pair of an unpaired row and an unused column.
                let best = (0..m.len())
                    .filter(|r| !done[*r])
                    .flat_map(|r| (0..cols).filter(|c| !used[*c]).map(move |c| (r, c)))
                    .map(|(r, c)| (r, c, try_branch(&m[r][c], chosen)))
                    .min_by_key(|(r, c, o)| (score(o, chosen), *r, *c));
                match best {
                    Some((r, c, o)) => {
                        done[r] = true;
                        used[c] = true;
                        chosen.extend(o);
                    }
                    None => break,
                }
            }
        }
    }
}

/// The goal with its quantifiers expanded over the activity's objects by
/// type (the agent is the team's own), and the start's atoms.
pub(super) fn expand(p: &Problem, activity: &str) -> Result<(Ground, Start), NotExpressible> {
    let mut by_type: HashMap<&str, Vec<&str>> = HashMap::new();
    for (o, t) in &p.objects {
        if category(t) != "agent" {
            by_type.entry(t.as_str()).or_default().push(o.as_str());
        }
    }
    let ex = Expander { activity, by_type };
    let ground = ex.ground(&p.goal, &[], true)?;
    let start = Start {
        atoms: p
            .init
            .iter()
            .filter(|(_, pos)| *pos)
            .map(|(a, _)| (a.pred.clone(), a.args.clone()))
            .collect(),
    };
    Ok((ground, start))
}

/// The scene at the start: which objects are the scene's (`inroom`), where
/// each other thing is (the first relation of `:init` that places it), what
/// is open, and the floor the agent stands on.
pub(super) struct Scene<'a> {
    pub(super) room: BTreeMap<&'a str, &'a str>,
    pub(super) location: BTreeMap<&'a str, (&'a str, &'a str)>,
    pub(super) open_at_start: BTreeSet<&'a str>,
    pub(super) agent_floor: Option<&'a str>,
}

impl<'a> Scene<'a> {
    /// `also` names predicates that place a thing besides the relations.
    pub(super) fn read(p: &'a Problem, also: &[&str]) -> Scene<'a> {
        let synset: HashMap<&str, &str> = p.objects.iter().map(|(o, t)| (o.as_str(), t.as_str())).collect();
        let mut scene = Scene {
            room: BTreeMap::new(),
            location: BTreeMap::new(),
            open_at_start: BTreeSet::new(),
            agent_floor: None,
        };
        for (a, pos) in &p.init {
            match (a.pred.as_str(), a.args.as_slice(), pos) {
                ("inroom", [o, r], true) => {
                    scene.room.insert(o, r);
                }
                ("open", [o], true) => {
                    scene.open_at_start.insert(o);
                }
                (rel, [x, y], true) if is_relation(rel) || also.contains(&rel) => {
                    if category(synset.get(x.as_str()).copied().unwrap_or("")) == "agent" {
                        scene.agent_floor = Some(y.as_str());
                    } else {
                        scene.location.entry(x).or_insert((rel, y));
                    }
                }
                _ => {}
            }
        }
        scene
    }
}

/// Sorts the goal's literals and refuses an empty or contradictory goal
/// (the reason's class and text).
pub(super) fn finish_goal(goal: &mut Vec<String>) -> Result<(), (&'static str, String)> {
    goal.sort();
    goal.dedup();
    if goal.is_empty() {
        return Err((
            "empty goal",
            "nothing of the goal is left for the robots to do".into(),
        ));
    }
    if let Some(g) = goal.iter().find(|g| goal.contains(&format!("not {g}"))) {
        return Err((
            "contradiction",
            format!("the goal asks for `{g}` and its negation"),
        ));
    }
    Ok(())
}

/// A converted scenario file's first lines: what it is, the choices made
/// (comments), its name, description, robot folder and tick bound.
pub(super) fn file_header(
    activity: &str,
    team: Team,
    notes: &[String],
    robot_dir: Option<&str>,
    goal_len: usize,
) -> String {
    let q = |s: &str| format!("{s:?}");
    let mut out = format!(
        "# BEHAVIOR-1K activity `{activity}` for {}, converted by `hbt import bddl`.\n",
        team.describe()
    );
    for n in notes {
        out.push_str(&format!("# {n}\n"));
    }
    out.push_str(&format!(
        "name = {}\n",
        q(&format!("{}/{activity}", team.scenario()))
    ));
    out.push_str(&format!(
        "description = {}\n",
        q(&format!("BEHAVIOR-1K `{activity}` for {}", team.describe()))
    ));
    if let Some(dir) = robot_dir {
        out.push_str(&format!("robot_dir = {}\n", q(dir)));
    }
    out.push_str(&format!("max_ticks = {}\n", 40 + 12 * goal_len as u64));
    out
}

/// What an activity became.
#[derive(Debug, Clone)]
pub struct Converted {
    /// The activity's name (the problem's, without `-0`).
    pub activity: String,
    /// The scenario file's text (robot kinds built in: `robot_dir` is the
    /// caller's).
    pub text: String,
    /// The goal, as hbt literals.
    pub goal: Vec<String>,
    /// The choices and simplifications made, for the README's reader.
    pub notes: Vec<String>,
}

/// Object kinds the conversion tells apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Place,
    Item,
}

/// Converts one activity for one team. `robot_dir` goes into the file
/// (where the kinds are, relative to it; `None` for the built-in kinds).
pub fn convert(
    p: &Problem,
    kb: &Knowledge,
    team: Team,
    robot_dir: Option<&str>,
) -> Result<Converted, NotExpressible> {
    if matches!(team, Team::Manipulator | Team::ManipulatorAndPaper) {
        return super::household::convert(p, kb, team, robot_dir);
    }
    let activity = p
        .name
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .trim_end_matches('-');
    let fail = |class: &str, reason: String| NotExpressible {
        activity: activity.to_string(),
        reason,
        class: class.to_string(),
    };
    let synset: HashMap<&str, &str> = p.objects.iter().map(|(o, t)| (o.as_str(), t.as_str())).collect();
    for (pred, line) in {
        let mut v = Vec::new();
        predicates(&p.goal, &mut v);
        v
    } {
        if pred == "real" || pred == "future" {
            return Err(fail(
                "objects made or used up",
                format!(
                    "line {line}: `{pred}`: the goal makes or uses up objects, which no robot action does"
                ),
            ));
        }
        if !is_relation(&pred) && pred != "open" {
            return Err(fail(
                &format!("predicate {pred}"),
                format!("line {line}: `{pred}`: no robot's action changes it"),
            ));
        }
    }
    let (ground, start) = expand(p, activity)?;
    // Where things are at the start, and which are the scene's. A berry
    // attached to its bush is picked from there.
    let Scene {
        room,
        location,
        open_at_start,
        agent_floor,
    } = Scene::read(p, &["attached"]);
    let fixed = |o: &str| room.contains_key(o);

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
    // "On the floor, next to the fireplace": the side of a thing is on the
    // floor, so the floor says nothing more of what moves there (`nextto`
    // is symmetric: the one that can move moves).
    let beside: BTreeSet<String> = goal
        .iter()
        .filter(|l| l.pred == "nextto" && l.positive && l.args.len() == 2)
        .map(|l| {
            let (x, y) = (&l.args[0], &l.args[1]);
            if fixed(x) && !fixed(y) {
                y.clone()
            } else {
                x.clone()
            }
        })
        .collect();
    goal.retain(|l| {
        !(l.pred == "ontop"
            && l.positive
            && l.args.len() == 2
            && beside.contains(&l.args[0])
            && category(synset.get(l.args[1].as_str()).copied().unwrap_or("")) == "floor")
    });
    for l in &goal {
        for a in &l.args {
            if !synset.contains_key(a.as_str()) {
                return Err(fail(
                    "unknown object",
                    format!("line {}: `{a}` is not among the `:objects`", l.line),
                ));
            }
            if kb.substance(synset[a.as_str()]) {
                return Err(fail(
                    "substance",
                    format!("line {}: `{a}` is a substance; the robots carry objects", l.line),
                ));
            }
        }
    }

    // Roles: the goal's movers and the places.
    let mut movers: BTreeSet<&str> = BTreeSet::new();
    let mut holders: BTreeSet<&str> = BTreeSet::new();
    for l in &goal {
        if is_relation(&l.pred) && l.args.len() == 2 {
            let (x, y) = (l.args[0].as_str(), l.args[1].as_str());
            // `nextto` is symmetric: the one that can move moves.
            let (x, y) = if l.pred == "nextto" && fixed(x) && !fixed(y) {
                (y, x)
            } else {
                (x, y)
            };
            holders.insert(y);
            // What already is where the goal wants it need not move (and
            // may stay as a place, a shoe a sock goes next to).
            if !start.holds(l) {
                movers.insert(x);
            }
        }
    }
    // An object the goal wants where it already is moves only if it holds
    // nothing: an item to keep there, else a place.
    for l in &goal {
        if is_relation(&l.pred) && l.args.len() == 2 {
            let x = l.args[0].as_str();
            if !holders.contains(x) && !fixed(x) {
                movers.insert(x);
            }
        }
    }
    // What holds a mover at the start stays, as a place.
    for m in &movers {
        if let Some((_, y)) = location.get(m)
            && !fixed(y)
        {
            holders.insert(y);
        }
    }
    for m in &movers {
        if holders.contains(m) {
            return Err(fail(
                "nesting",
                format!(
                    "`{m}` is to be moved and also holds or receives another object: the robots carry one object, not what it holds"
                ),
            ));
        }
        if fixed(m) {
            // A scene object: the relation must already hold.
            if let Some(l) = goal
                .iter()
                .find(|l| l.args.first().map(String::as_str) == Some(m) && !start.holds(l))
            {
                return Err(fail(
                    "scene object moved",
                    format!(
                        "line {}: `{m}` belongs to the scene (inroom) and does not move",
                        l.line
                    ),
                ));
            }
        }
    }
    let role = |o: &str| -> Role {
        if fixed(o) || holders.contains(o) {
            Role::Place
        } else {
            Role::Item
        }
    };

    let names = object_names(p);
    let name = |o: &str| {
        names
            .get(o)
            .cloned()
            .unwrap_or_else(|| o.replace(['.', '*'], "_"))
    };

    // The places a relation puts things at.
    #[derive(Default)]
    struct Places {
        /// name -> (container?, high?, landable?, room)
        all: BTreeMap<String, (bool, bool, bool, Option<String>)>,
    }
    let mut places = Places::default();
    let openable = |o: &str| kb.openable(synset.get(o).copied().unwrap_or(""));
    let room_of = |o: &str| -> Option<String> {
        let mut cur = o;
        for _ in 0..8 {
            if let Some(r) = room.get(cur) {
                return Some(r.to_string());
            }
            cur = location.get(cur)?.1;
        }
        None
    };
    let is_high_object = |o: &str| -> bool {
        let mut cur = o;
        for _ in 0..8 {
            if is_high_category(category(synset.get(cur).copied().unwrap_or(""))) {
                return true;
            }
            match location.get(cur) {
                Some((_, y)) => cur = y,
                None => return false,
            }
        }
        false
    };
    // (relation, holder) -> the place's name, registering the place.
    // What the goal puts things inside has a top apart from its inside.
    let inside_targets: BTreeSet<&str> = goal
        .iter()
        .filter(|l| l.pred == "inside" && l.args.len() == 2)
        .map(|l| l.args[1].as_str())
        .collect();
    let place_of = |rel: &str, y: &str, places: &mut Places| -> String {
        let cat = category(synset.get(y).copied().unwrap_or(""));
        let (n, container, high, landable) = match rel {
            "inside" => (name(y), true, is_high_object(y), false),
            "under" => (format!("{}_under", name(y)), false, false, false),
            "nextto" => (format!("{}_side", name(y)), false, false, true),
            _ if openable(y) || inside_targets.contains(y) => (
                format!("{}_top", name(y)),
                false,
                is_high_object(y) || is_tall_category(cat),
                true,
            ),
            _ => (
                name(y),
                openable(y),
                is_high_object(y),
                !openable(y) && cat != "sink",
            ),
        };
        let e = places
            .all
            .entry(n.clone())
            .or_insert((false, high, landable, room_of(y)));
        e.0 |= container;
        e.2 &= landable;
        n
    };

    // The goal in hbt's terms.
    let mut notes = Vec::new();
    let mut hbt_goal: Vec<String> = Vec::new();
    let mut goal_place: BTreeMap<&str, String> = BTreeMap::new();
    for l in &goal {
        match (l.pred.as_str(), l.args.as_slice()) {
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
                if movers.contains(c.as_str()) {
                    // The kinds open and close containers that stay put.
                    if start.holds(l) {
                        notes.push(format!("`{}` holds at the start: dropped", fmt_lit(l)));
                        continue;
                    }
                    return Err(fail(
                        "moved and opened",
                        format!(
                            "line {}: `{}` is to be moved and opened or closed: the robots open containers that stay in place",
                            l.line,
                            name(c)
                        ),
                    ));
                }
                place_of("inside", c, &mut places);
                hbt_goal.push(format!(
                    "{}closed({})",
                    if l.positive { "not " } else { "" },
                    name(c)
                ));
            }
            (rel, [x, y]) if is_relation(rel) => {
                let (x, y) = if rel == "nextto" && fixed(x) && !fixed(y) {
                    (y.as_str(), x.as_str())
                } else {
                    (x.as_str(), y.as_str())
                };
                if role(x) == Role::Place {
                    // Both stay where they are (two scene objects): the
                    // relation holds or never will.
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
                let at = place_of(rel, y, &mut places);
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
                hbt_goal.push(format!(
                    "{}on({}, {at})",
                    if l.positive { "" } else { "not " },
                    name(x)
                ));
            }
            _ => {
                return Err(fail(
                    &format!("predicate {}", l.pred),
                    format!("line {}: `{}` takes other arguments", l.line, fmt_lit(l)),
                ));
            }
        }
    }
    finish_goal(&mut hbt_goal).map_err(|(class, reason)| fail(class, reason))?;

    // Items: the movers; each at its start place (through what holds it,
    // when that is an item left out).
    let mut init: Vec<String> = Vec::new();
    let mut items: Vec<String> = Vec::new();
    let mut loaded: Vec<String> = Vec::new();
    for m in &movers {
        let mut cur = *m;
        let mut at = None;
        for _ in 0..8 {
            match location.get(cur) {
                Some((rel, y)) if role(y) == Role::Place => {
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
        items.push(name(m));
        let high_goal = goal_place
            .get(m)
            .is_some_and(|g| places.all.get(g).is_some_and(|(c, h, l, _)| *h && *l && !*c));
        if team.drone() && high_goal {
            loaded.push(name(m));
            notes.push(format!(
                "`{}` is bound for a high surface: it starts in the drone's basket",
                name(m)
            ));
        } else {
            init.push(format!("on({}, {at})", name(m)));
        }
    }
    // Containers that open start closed unless `:init` says open.
    for (o, _) in &p.objects {
        let n = name(o);
        if let Some((true, ..)) = places.all.get(&n)
            && openable(o)
            && !open_at_start.contains(o.as_str())
        {
            init.push(format!("closed({n})"));
        }
    }

    // The team's start.
    let floors: Vec<&str> = p
        .objects
        .iter()
        .filter(|(o, t)| category(t) == "floor" && fixed(o))
        .map(|(o, _)| o.as_str())
        .collect();
    let start_place = match agent_floor.or(floors.first().copied()) {
        Some(f) => place_of("ontop", f, &mut places),
        None => match places.all.keys().next() {
            Some(p) => p.clone(),
            None => return Err(fail("no place", "the activity has no place to stand on".into())),
        },
    };
    for f in &floors {
        place_of("ontop", f, &mut places);
    }
    let agent_room = agent_floor.and_then(room_of);
    let mut robots = vec![("dog", "quadruped")];
    init.push("handempty(dog)".into());
    init.push(format!("at(dog, {start_place})"));
    if team.drone() {
        robots.push(("drone", "drone"));
        init.push(format!("at(drone, {start_place})"));
        for l in &loaded {
            init.push(format!("loaded({l}, drone)"));
        }
    }
    if team.arm() {
        robots.push(("arm", "arm"));
        init.push("handempty(arm)".into());
        let stand = ARM_SURFACES
            .iter()
            .find_map(|c| {
                let mut of_cat = p.objects.iter().filter(|(o, t)| category(t) == *c && fixed(o));
                of_cat
                    .clone()
                    .find(|(o, _)| agent_room.is_some() && room_of(o) == agent_room)
                    .or_else(|| of_cat.next())
            })
            .map(|(o, _)| o.as_str());
        let (surface, arm_room) = match stand {
            Some(s) => (place_of("ontop", s, &mut places), room_of(s)),
            None => {
                notes.push(
                    "no countertop, checkout, table or desk: the arm stands on the agent's floor".into(),
                );
                (start_place.clone(), agent_room.clone())
            }
        };
        notes.push(format!("the arm stands on `{surface}`"));
        let mut reach: BTreeSet<String> = BTreeSet::new();
        reach.insert(surface.clone());
        if let Some(s) = stand {
            for (o, (_, y)) in &location {
                if *y == s && role(o) == Role::Place {
                    reach.insert(name(o));
                    reach.insert(format!("{}_top", name(o)));
                }
            }
        }
        for (n, (_, high, _, r)) in &places.all {
            if *high && arm_room.is_some() && *r == arm_room {
                reach.insert(n.clone());
            }
        }
        for r in reach.into_iter().filter(|r| places.all.contains_key(r)) {
            init.push(format!("reaches(arm, {r})"));
        }
    }
    for (n, (container, high, landable, _)) in &places.all {
        if *high {
            init.push(format!("high({n})"));
        }
        if team.drone() && *landable && !*container {
            init.push(format!("landable({n})"));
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
                "the goal holds at the start for these robots ({})",
                hbt_goal.join(", ")
            ),
        ));
    }

    // The file.
    let q = |s: &str| format!("{s:?}");
    let mut out = file_header(activity, team, &notes, robot_dir, hbt_goal.len());
    let containers: Vec<&String> = places.all.iter().filter(|(_, v)| v.0).map(|(k, _)| k).collect();
    let surfaces: Vec<&String> = places.all.iter().filter(|(_, v)| !v.0).map(|(k, _)| k).collect();
    out.push_str("objects = [\n");
    if !items.is_empty() {
        out.push_str(&format!("  {},\n", q(&format!("{} - item", items.join(" ")))));
    }
    if !surfaces.is_empty() {
        let s: Vec<&str> = surfaces.iter().map(|s| s.as_str()).collect();
        out.push_str(&format!("  {},\n", q(&format!("{} - place", s.join(" ")))));
    }
    if !containers.is_empty() {
        let s: Vec<&str> = containers.iter().map(|s| s.as_str()).collect();
        out.push_str(&format!(
            "  {},\n",
            q(&format!("{} - place container", s.join(" ")))
        ));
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
    for (r, kind) in &robots {
        out.push_str(&format!("\n[[robot]]\nname = {}\nkind = {}\n", q(r), q(kind)));
    }
    if floors.len() > 1 {
        // Trials start the quadruped on another floor (the paper randomizes
        // where the robots start).
        let choices: Vec<String> = floors.iter().map(|f| q(&name(f))).collect();
        out.push_str(&format!(
            "\n[[randomize]]\natom = \"at(dog, ?)\"\nchoices = [{}]\n",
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

/// hbt names of the activity's objects: `apple.n.01_1` -> `apple_1`
/// (`apple_n02_1` when two senses of one word meet; `_*`, BEHAVIOR's "and
/// the others", -> `_more`).
pub(super) fn object_names(p: &Problem) -> BTreeMap<&str, String> {
    let mut categories: HashMap<&str, BTreeSet<&str>> = HashMap::new();
    for (_, t) in &p.objects {
        categories.entry(category(t)).or_default().insert(t.as_str());
    }
    let mut names: BTreeMap<&str, String> = BTreeMap::new();
    for (o, t) in &p.objects {
        let c = category(t);
        let sense = t.rsplit('.').next().unwrap_or("");
        let base = if categories[c].len() > 1 {
            format!("{c}_n{sense}")
        } else {
            c.to_string()
        };
        let inst = o.rsplit('_').next().unwrap_or("");
        let inst = if inst == "*" { "more" } else { inst };
        let mut name = format!("{base}_{inst}");
        if !name.starts_with(|c: char| c.is_ascii_alphabetic()) {
            name.insert(0, 'x');
        }
        name = name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        names.insert(o, name);
    }
    names
}

pub(super) fn fmt_lit(l: &Lit) -> String {
    let a = Atom {
        pred: l.pred.clone(),
        args: l.args.clone(),
        line: l.line,
    };
    if l.positive {
        a.to_string()
    } else {
        format!("(not {a})")
    }
}
