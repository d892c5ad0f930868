//! Random worlds against the optimum: small scenes in COHERENT's format
//! (rooms joined by doors, low and high tables, cabinets open and closed,
//! trash cans, objects on and in them), with a mixed team of the shipped
//! COHERENT kinds (robot dogs, drones with a basket, arms fixed on high
//! tables) and a few goals, drawn from a seed. Each is converted by the same
//! rules as COHERENT's own scenes (`super::coherent`), so hbt and the
//! optimum see exactly what they see on a real benchmark scene.
//!
//! A spec's counts bound what is drawn, so a property test can shrink a
//! failing world towards fewer rooms, robots, objects and goals; every draw
//! comes from the seed (SplitMix64), so a spec is the same world in every
//! version of hbt.

use super::coherent::format::{Edge, Graph, Node, Task};
use hbt_sim::SplitMix64;

/// What to draw: counts and a seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WorldSpec {
    /// Rooms in a row, each door between two of them open, closed or open
    /// for ever (1-3).
    pub rooms: u32,
    pub dogs: u32,
    pub drones: u32,
    /// Each arm stands on a high table of its own.
    pub arms: u32,
    /// Movable objects on and in the furniture (1-8): where somebody
    /// reaches them (a high table only where an arm stands).
    pub objects: u32,
    /// Goals: an object onto or into a place somebody can put it (low
    /// furniture with a dog on the team, an arm's own table), or the drone
    /// landed somewhere (1-8; fewer when there are not enough objects).
    pub goals: u32,
    pub seed: u64,
}

impl WorldSpec {
    /// A spec of `seed` within the ranges: 1-3 rooms, 1-`max_robots`
    /// robots of mixed kinds, 1-8 objects, 1-`max_goals` goals.
    pub fn draw(seed: u64, max_robots: u32, max_goals: u32) -> WorldSpec {
        let mut rng = SplitMix64::new(seed ^ 0x5eed_0fa0_0001);
        let robots = 1 + rng.below(max_robots.max(1) as u64) as u32;
        // COHERENT's scenes have one drone at most (its importer refuses
        // more): a second draw of a drone is a dog or an arm.
        let (mut dogs, mut drones, mut arms) = (0, 0, 0);
        for _ in 0..robots {
            match rng.below(3) {
                1 if drones == 0 => drones += 1,
                0 | 1 => dogs += 1,
                _ => arms += 1,
            }
        }
        // Arms alone move nothing anywhere (each reaches its own table).
        if dogs + drones == 0 {
            arms -= 1;
            dogs += 1;
        }
        WorldSpec {
            rooms: 1 + rng.below(3) as u32,
            dogs,
            drones,
            arms,
            objects: 1 + rng.below(8) as u32,
            goals: 1 + rng.below(max_goals.max(1) as u64) as u32,
            seed,
        }
    }

    pub fn name(&self) -> String {
        format!(
            "random_r{}_d{}_q{}_a{}_o{}_g{}_s{}",
            self.rooms, self.dogs, self.drones, self.arms, self.objects, self.goals, self.seed
        )
    }

    /// The spec a world's [`name`](Self::name) stands for
    /// (`random_r2_d1_q0_a1_o4_g3_s7013`), so a world reported at fault can
    /// be run again on its own; `None` if `name` is not such a name.
    pub fn parse(name: &str) -> Option<WorldSpec> {
        let rest = name.strip_prefix("random_")?;
        let mut fields = rest.split('_');
        let mut field = |tag: char| fields.next()?.strip_prefix(tag)?.parse::<u64>().ok();
        let spec = WorldSpec {
            rooms: field('r')? as u32,
            dogs: field('d')? as u32,
            drones: field('q')? as u32,
            arms: field('a')? as u32,
            objects: field('o')? as u32,
            goals: field('g')? as u32,
            seed: field('s')?,
        };
        fields.next().is_none().then_some(spec)
    }

    pub fn robots(&self) -> u32 {
        self.dogs + self.drones + self.arms
    }

    /// The world as one COHERENT task.
    pub fn generate(&self) -> Task {
        World::new(self).build()
    }
}

/// Kinds of furniture a room may hold.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Furniture {
    LowTable,
    HighTable,
    Cabinet,
    TrashCan,
}

struct World<'a> {
    spec: &'a WorldSpec,
    rng: SplitMix64,
    nodes: Vec<Node>,
    edges: Vec<Edge>,
    /// Per room: its node id and its floor's.
    rooms: Vec<(i64, i64)>,
    /// Furniture: id, kind, room index.
    furniture: Vec<(i64, Furniture, usize)>,
}

const OBJECT_NAMES: &[&str] = &["cup", "book", "apple", "plate", "bottle", "towel", "box", "toy"];

impl<'a> World<'a> {
    fn new(spec: &'a WorldSpec) -> World<'a> {
        World {
            spec,
            rng: SplitMix64::new(spec.seed),
            nodes: Vec::new(),
            edges: Vec::new(),
            rooms: Vec::new(),
            furniture: Vec::new(),
        }
    }

    fn node(&mut self, category: &str, class: &str, properties: &[&str], states: &[&str]) -> i64 {
        let id = self.nodes.len() as i64;
        self.nodes.push(Node {
            id,
            category: category.to_string(),
            class_name: class.to_string(),
            properties: properties.iter().map(|s| s.to_string()).collect(),
            states: states.iter().map(|s| s.to_string()).collect(),
        });
        id
    }

    fn edge(&mut self, from: i64, to: i64, relation: &str) {
        self.edges.push(Edge {
            from_id: from,
            to_id: to,
            relation_type: relation.to_string(),
        });
    }

    fn pick<T: Copy>(&mut self, from: &[T]) -> T {
        from[self.rng.below(from.len() as u64) as usize]
    }

    fn furnish(&mut self, kind: Furniture, room: usize) -> i64 {
        let (_, floor) = self.rooms[room];
        let id = match kind {
            Furniture::LowTable => self.node("Furniture", "table", &["SURFACES", "LOW_HEIGHT"], &[]),
            Furniture::HighTable => self.node(
                "Furniture",
                "high table",
                &["SURFACES", "HIGH_HEIGHT", "LANDABLE"],
                &[],
            ),
            Furniture::Cabinet => {
                let state = self.pick(&["CLOSED", "OPEN"]);
                self.node(
                    "Furniture",
                    "cabinet",
                    &["CONTAINERS", "CAN_OPEN", "LOW_HEIGHT"],
                    &[state],
                )
            }
            Furniture::TrashCan => self.node("Furniture", "trash can", &["CONTAINERS", "LOW_HEIGHT"], &[]),
        };
        self.edge(id, floor, "ON");
        self.furniture.push((id, kind, room));
        id
    }

    fn build(mut self) -> Task {
        let spec = *self.spec;
        let rooms = spec.rooms.clamp(1, 3) as usize;
        for r in 0..rooms {
            let room = self.node("Rooms", &format!("room{r}"), &[], &[]);
            let floor = self.node(
                "Floor",
                &format!("room{r} floor"),
                &["SURFACES", "LANDABLE", "LOW_HEIGHT"],
                &[],
            );
            self.edge(floor, room, "INSIDE");
            self.rooms.push((room, floor));
        }
        for r in 1..rooms {
            let state = self.pick(&["OPEN", "CLOSED", "OPEN_FOREVER"]);
            let door = self.node("Doors", "door", &[], &[state]);
            let (a, b) = (self.rooms[r - 1].0, self.rooms[r].0);
            self.edge(door, a, "LEADING TO");
            self.edge(door, b, "LEADING TO");
        }
        // Every room has two pieces of furniture or three.
        for r in 0..rooms {
            let n = 2 + self.rng.below(2) as usize;
            for _ in 0..n {
                let kind = self.pick(&[
                    Furniture::LowTable,
                    Furniture::LowTable,
                    Furniture::Cabinet,
                    Furniture::TrashCan,
                    Furniture::HighTable,
                ]);
                self.furnish(kind, r);
            }
        }
        // Enough to ask of whoever carries: two low pieces a dog reaches,
        // and a high table a drone lands on besides the floor it stands on
        // (else a world could draw no goal at all).
        let low = self
            .furniture
            .iter()
            .filter(|f| f.1 != Furniture::HighTable)
            .count();
        for _ in low..2 {
            if spec.dogs > 0 {
                self.furnish(Furniture::LowTable, 0);
            }
        }
        if spec.drones > 0 && !self.furniture.iter().any(|f| f.1 == Furniture::HighTable) {
            self.furnish(Furniture::HighTable, rooms - 1);
        }
        // The robots: an arm on a high table of its own.
        let mut arm_tables = Vec::new();
        for _ in 0..spec.arms {
            let room = self.rng.below(rooms as u64) as usize;
            let table = self.furnish(Furniture::HighTable, room);
            arm_tables.push(table);
            let arm = self.node("Agents", "robot arm", &["ON_HIGH_SURFACE"], &[]);
            self.edge(arm, table, "ON");
            self.edge(arm, self.rooms[room].0, "INSIDE");
        }
        for _ in 0..spec.dogs {
            let room = self.rng.below(rooms as u64) as usize;
            let dog = self.node("Agents", "robot dog", &["MOVABLE"], &[]);
            let (room_id, floor) = self.rooms[room];
            self.edge(dog, floor, "ON");
            self.edge(dog, room_id, "INSIDE");
        }
        for _ in 0..spec.drones {
            let room = self.rng.below(rooms as u64) as usize;
            let (room_id, floor) = self.rooms[room];
            let drone = self.node(
                "Agents",
                "quadrotor",
                &["MOVABLE", "FLYABLE", "HAVE_A_BASKET"],
                &["LAND"],
            );
            let basket = self.node(
                "AgentTool",
                "basket",
                &["MOVABLE", "CONTAINERS", "WITH_QUADROTOR"],
                &["OPEN_FOREVER"],
            );
            self.edge(drone, floor, "ON");
            self.edge(drone, room_id, "INSIDE");
            self.edge(drone, basket, "WITH");
            self.edge(basket, floor, "ON");
        }
        // The objects, on or in the furniture.
        // Where somebody reaches: low furniture with a dog on the team, the
        // arms' own tables (a high table with no arm is out of everyone's
        // reach: the drone carries, it does not grab).
        let reachable: Vec<(i64, Furniture, usize)> = self
            .furniture
            .iter()
            .copied()
            .filter(|(id, kind, _)| {
                if *kind == Furniture::HighTable {
                    // Only the drone carries to and from an arm's table.
                    arm_tables.contains(id) && spec.drones > 0
                } else {
                    spec.dogs > 0
                }
            })
            .collect();
        let mut objects: Vec<(i64, i64)> = Vec::new();
        for i in 0..spec.objects.clamp(1, 8) as usize {
            if reachable.is_empty() {
                break;
            }
            let (place, kind, _) = self.pick(&reachable);
            let name = OBJECT_NAMES[i % OBJECT_NAMES.len()];
            let high = kind == Furniture::HighTable;
            let props: &[&str] = if high {
                &["GRABABLE", "MOVABLE", "ON_HIGH_SURFACE"]
            } else {
                &["GRABABLE", "MOVABLE"]
            };
            let o = self.node("Objects", name, props, &[]);
            let relation = match kind {
                Furniture::Cabinet | Furniture::TrashCan => "INSIDE",
                _ => "ON",
            };
            self.edge(o, place, relation);
            objects.push((o, place));
        }
        // The goals: each object at most once, somewhere it is not.
        let mut goal = serde_json::Map::new();
        let drones: Vec<i64> = self
            .nodes
            .iter()
            .filter(|n| n.class_name == "quadrotor")
            .map(|n| n.id)
            .collect();
        let landable: Vec<i64> = self
            .nodes
            .iter()
            .filter(|n| n.has_property("LANDABLE"))
            .map(|n| n.id)
            .collect();
        let mut used_drones = Vec::new();
        let wanted = spec.goals.clamp(1, 8) as usize;
        for _ in 0..wanted * 4 {
            if goal.len() == wanted {
                break;
            }
            let drone_goal = !drones.is_empty() && used_drones.len() < drones.len() && self.rng.below(4) == 0;
            if drone_goal || objects.is_empty() || reachable.len() < 2 {
                let Some(&d) = drones.iter().find(|d| !used_drones.contains(*d)) else {
                    break;
                };
                used_drones.push(d);
                // Somewhere it is not: a goal true from the start asks nothing.
                let at: Vec<i64> = self
                    .edges
                    .iter()
                    .filter(|e| e.from_id == d && e.relation_type == "ON")
                    .map(|e| e.to_id)
                    .collect();
                let targets: Vec<i64> = landable.iter().copied().filter(|t| !at.contains(t)).collect();
                if targets.is_empty() {
                    continue;
                }
                let target = self.pick(&targets);
                goal.insert(self.key("on", d, target), serde_json::json!([1, []]));
                continue;
            }
            let k = self.rng.below(objects.len() as u64) as usize;
            let (o, from) = objects.remove(k);
            let targets: Vec<(i64, Furniture, usize)> =
                reachable.iter().copied().filter(|f| f.0 != from).collect();
            if targets.is_empty() {
                continue;
            }
            let (to, kind, _) = self.pick(&targets);
            let relation = match kind {
                Furniture::Cabinet | Furniture::TrashCan => "inside",
                _ => "on",
            };
            goal.insert(self.key(relation, o, to), serde_json::json!([1, []]));
        }
        Task {
            task_id: 0,
            task_name: self.spec.name(),
            env_id: serde_json::Value::from(0),
            init_graph: Graph {
                nodes: self.nodes,
                edges: self.edges,
            },
            task_goal: goal,
            ground_truth_step_num: Vec::new(),
            goal_instruction: Vec::new(),
        }
    }

    fn key(&self, relation: &str, a: i64, b: i64) -> String {
        let name = |id: i64| self.nodes[id as usize].class_name.clone();
        format!("{relation}_<{}>({a})_<{}>({b})", name(a), name(b))
    }
}

/// What one world gave: hbt's run against the optimum's ticks.
#[derive(Clone, Debug, serde::Serialize)]
pub struct WorldCheck {
    pub world: String,
    pub robots: u32,
    pub goals: usize,
    /// Why the world is no benchmark task (the conversion refused it).
    pub not_expressible: Option<String>,
    /// The optimum's ticks, when its search found them.
    pub optimal_ticks: Option<u32>,
    /// The search ran out of budget; a proven lower bound.
    pub optimal_bound: Option<u32>,
    /// The optimum proved that no plan exists.
    pub unreachable: bool,
    pub hbt_success: bool,
    pub hbt_ticks: Option<u64>,
    pub hbt_note: String,
    /// Estimates of hbt's planner that reached their budget.
    pub budget_hits: u64,
    pub hbt_ms: f64,
    pub optimal_ms: f64,
}

impl WorldCheck {
    /// hbt's ticks over the optimum's, where both are known.
    pub fn ratio(&self) -> Option<f64> {
        let (h, o) = (self.hbt_ticks?, self.optimal_ticks?);
        Some(if o == 0 {
            if h == 0 { 1.0 } else { f64::INFINITY }
        } else {
            h as f64 / o as f64
        })
    }

    /// hbt failed where the optimum neither found a plan nor proved there
    /// is none within its search budget: not a fault (the world may be
    /// impossible), but a world to look at, printed and written as the
    /// faults are.
    pub fn undecided_failure(&self) -> Option<String> {
        if self.not_expressible.is_some()
            || self.unreachable
            || self.hbt_success
            || self.optimal_ticks.is_some()
        {
            return None;
        }
        Some(format!(
            "hbt failed, and the optimum neither found a plan nor proved none within its budget: {}",
            self.hbt_note
        ))
    }

    /// What is wrong with hbt on this world (`max_ratio` per world), if
    /// anything: failing where the optimum found a plan, too many ticks, an
    /// estimate over its budget.
    pub fn fault(&self, max_ratio: f64) -> Option<String> {
        if self.not_expressible.is_some() || self.unreachable {
            return None;
        }
        if !self.hbt_success && self.optimal_ticks.is_some() {
            return Some(format!(
                "hbt failed where the optimum has a plan: {}",
                self.hbt_note
            ));
        }
        if let Some(r) = self.ratio()
            && r > max_ratio
        {
            return Some(format!(
                "hbt took {} ticks against the optimum's {} ({r:.2}x > {max_ratio}x)",
                self.hbt_ticks.unwrap_or(0),
                self.optimal_ticks.unwrap_or(0)
            ));
        }
        if self.budget_hits > 0 {
            return Some(format!(
                "{} estimate(s) reached the decision budget",
                self.budget_hits
            ));
        }
        None
    }
}

/// Converts `task` as COHERENT's scenes are and loads it.
pub fn scenario_of(spec: &WorldSpec, task: &Task) -> Result<hbt_protocol::Scenario, String> {
    super::coherent::scenario(&spec.name(), task).map_err(|e| e.to_string())
}

/// Successor states the optimal search may generate per expansion of its
/// budget: many robots give a state thousands of joint successors, and a
/// world the search cannot finish in its budget of states generated is
/// reported with its lower bound, not waited for.
pub const GENERATED_PER_EXPANSION: usize = 200;

/// States the optimal search may cost with LM-cut per expansion of its
/// budget (its estimates are deferred: only the states that reach the
/// front of its queue are costed).
pub const ESTIMATED_PER_EXPANSION: usize = 2;

/// Runs hbt (in process) and the optimal tick search (`optimal_budget`
/// expansions, [`GENERATED_PER_EXPANSION`] times as many states generated)
/// on the world of `spec`.
pub fn check(spec: &WorldSpec, optimal_budget: usize) -> WorldCheck {
    use hbt_baselines::{Limits, Model, Optimum, optimal_ticks_limited};
    use hbt_deploy::mission::{MissionOptions, planner_for, run_in_process};
    use std::sync::Arc;
    let task = spec.generate();
    let mut rec = WorldCheck {
        world: spec.name(),
        robots: spec.robots(),
        goals: task.task_goal.len(),
        not_expressible: None,
        optimal_ticks: None,
        optimal_bound: None,
        unreachable: false,
        hbt_success: false,
        hbt_ticks: None,
        hbt_note: String::new(),
        budget_hits: 0,
        hbt_ms: 0.0,
        optimal_ms: 0.0,
    };
    let s = match scenario_of(spec, &task) {
        Ok(s) => Arc::new(s),
        Err(e) => {
            rec.not_expressible = Some(e);
            return rec;
        }
    };
    let t0 = std::time::Instant::now();
    let sim = hbt_sim::Sim::new(s.clone(), 0);
    match planner_for(&s.domain, &sim.statics()).and_then(|p| Model::new(Arc::new(p), &s)) {
        Ok(m) => match optimal_ticks_limited(
            &m,
            sim.state(),
            Limits {
                expanded: optimal_budget,
                generated: optimal_budget.saturating_mul(GENERATED_PER_EXPANSION),
                estimated: optimal_budget.saturating_mul(ESTIMATED_PER_EXPANSION),
            },
        ) {
            Optimum::Found { cost, .. } => rec.optimal_ticks = Some(cost),
            Optimum::Budget { bound } => rec.optimal_bound = Some(bound),
            Optimum::Unreachable { .. } => rec.unreachable = true,
        },
        Err(e) => {
            rec.not_expressible = Some(e.to_string());
            return rec;
        }
    }
    rec.optimal_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t0 = std::time::Instant::now();
    let hits = hbt_planning::budget_hits_on_this_thread();
    let opts = MissionOptions {
        seed: 0,
        max_ticks: None,
        record: false,
        llm: None,
    };
    match run_in_process(s, &opts, &mut |_| {}) {
        Ok(r) => {
            rec.hbt_success = r.success;
            rec.hbt_ticks = r.success.then_some(r.ticks);
            if !r.success {
                rec.hbt_note = r.reason;
            }
        }
        Err(e) => rec.hbt_note = e.to_string(),
    }
    rec.budget_hits = hbt_planning::budget_hits_on_this_thread() - hits;
    rec.hbt_ms = t0.elapsed().as_secs_f64() * 1e3;
    rec
}

/// The world of `spec` as files a user can run: the COHERENT task
/// (`<name>.json`, for `hbt bench coherent` and `hbt import coherent`), the
/// scenario it converts to (`<name>_t0.toml`) and the COHERENT kinds under
/// `robots/`, as `hbt import coherent` writes them.
pub fn write_world(spec: &WorldSpec, dir: &std::path::Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    use anyhow::Context;
    let task = spec.generate();
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let json = dir.join(format!("{}.json", spec.name()));
    std::fs::write(&json, serde_json::to_string_pretty(&vec![&task])?)
        .with_context(|| format!("cannot write {}", json.display()))?;
    let imported = super::coherent::import(&json, &[], dir)?;
    let mut out = vec![json];
    out.extend(
        imported
            .written
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "toml") && p.parent() == Some(dir)),
    );
    Ok(out)
}

/// The summary line of many checks: how many worlds, solved, ratios.
pub fn summary(checks: &[WorldCheck], max_ratio: f64) -> String {
    let expressible: Vec<&WorldCheck> = checks.iter().filter(|c| c.not_expressible.is_none()).collect();
    let solvable = expressible.iter().filter(|c| c.optimal_ticks.is_some()).count();
    let solved = expressible
        .iter()
        .filter(|c| c.optimal_ticks.is_some() && c.hbt_success)
        .count();
    let ratios: Vec<f64> = expressible.iter().filter_map(|c| c.ratio()).collect();
    let (mean, worst) = if ratios.is_empty() {
        ("-".to_string(), "-".to_string())
    } else {
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        let worst = ratios.iter().copied().fold(0.0, f64::max);
        (format!("{mean:.3}"), format!("{worst:.2}"))
    };
    let at_opt = ratios.iter().filter(|r| **r <= 1.0 + 1e-9).count();
    let faults = checks.iter().filter(|c| c.fault(max_ratio).is_some()).count();
    let undecided = checks.iter().filter(|c| c.undecided_failure().is_some()).count();
    format!(
        "{} worlds: {} expressible, {} with an optimum found ({} over its search budget, {} unreachable); \
         hbt solved {solved}/{solvable}; ticks/optimum mean {mean}, worst {worst}, at the optimum {at_opt}/{}; \
         {faults} world(s) at fault (ratio > {max_ratio}, a failure, or a budget reached); \
         {undecided} failure(s) where the optimum decided nothing",
        checks.len(),
        expressible.len(),
        solvable,
        expressible.iter().filter(|c| c.optimal_bound.is_some()).count(),
        expressible.iter().filter(|c| c.unreachable).count(),
        ratios.len(),
    )
}

#[cfg(test)]
mod tests {
    use super::WorldCheck;

    fn check(optimal: Option<u32>, unreachable: bool, hbt: bool) -> WorldCheck {
        WorldCheck {
            world: "w".into(),
            robots: 2,
            goals: 1,
            not_expressible: None,
            optimal_ticks: optimal,
            optimal_bound: optimal.is_none().then_some(5),
            unreachable,
            hbt_success: hbt,
            hbt_ticks: hbt.then_some(optimal.unwrap_or(5) as u64),
            hbt_note: if hbt { String::new() } else { "livelock".into() },
            budget_hits: 0,
            hbt_ms: 1.0,
            optimal_ms: 1.0,
        }
    }

    #[test]
    fn a_failure_the_optimum_did_not_decide_is_reported_but_no_fault() {
        let undecided = check(None, false, false);
        assert!(undecided.fault(1.5).is_none());
        assert!(undecided.undecided_failure().unwrap().contains("livelock"));
        // Where the optimum has a plan it is a fault; where it proved none,
        // or hbt succeeded, nothing.
        assert!(check(Some(4), false, false).fault(1.5).is_some());
        assert!(check(Some(4), false, false).undecided_failure().is_none());
        assert!(check(None, true, false).undecided_failure().is_none());
        assert!(check(None, false, true).undecided_failure().is_none());
    }
}
