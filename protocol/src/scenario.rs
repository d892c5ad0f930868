//! A loaded scenario: the domain plus the initial state, the goal, the seeded
//! randomization, scripted disturbances and the limits of the mission.

use crate::atom::{Atom, Literal};
use crate::domain::Domain;
use crate::symbols::{ObjId, PredId, RobotIdx};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Clone, Debug)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub source: PathBuf,
    pub domain: Arc<Domain>,
    /// Initial atoms, static and dynamic, before randomization.
    pub init: Vec<Atom>,
    pub goal: Vec<Literal>,
    pub randomize: Vec<Randomization>,
    pub disturbances: Vec<Disturbance>,
    pub visibility: Visibility,
    pub max_ticks: u32,
    /// Probability that an action fails when it completes (seeded).
    pub action_failure_p: f64,
    /// For a suite's task: the robot kinds it cannot be done without.
    pub needs: Vec<String>,
}

/// "Replace `atom` by the same atom with slot `slot` set to one of `choices`":
/// `at(quad, ?)` with choices `[dock, hall]`. The sim draws one per seed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Randomization {
    pub template: Atom,
    pub slot: usize,
    pub choices: Vec<ObjId>,
}

/// When a disturbance fires.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Trigger {
    /// At the start of this tick.
    AtTick(u32),
    /// At the start of the first tick at which all these literals hold
    /// (e.g. "once the bottle is on the counter").
    When(Vec<Literal>),
}

/// What a disturbance does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DisturbanceEffect {
    /// Set and clear atoms of the world.
    Change { set: Vec<Atom>, clear: Vec<Atom> },
    /// The `nth` action (1-based) this robot starts fails when it completes.
    FailAction { robot: RobotIdx, nth: u32 },
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Disturbance {
    pub trigger: Trigger,
    pub effect: DisturbanceEffect,
}

/// What each robot can see.
///
/// Objects form a "where is it" graph: `located` predicates `p(x, y)` say x is
/// at or in y (`on(cup, table)`, `at(dog, hall)`), `carried` predicates
/// `p(r, x)` say r carries x (`holding(dog, cup)`). A robot sees its sight
/// roots and, transitively, whatever is located at or carried by something it
/// sees, except what lies in something `closed`. The roots are the robot
/// itself and, with `room` set (`room(place, room)`), the places of the room
/// it is in and that room; without `room`, every object that is located
/// nowhere (the places). With no `[observation]` table a robot sees everything.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Visibility {
    pub located: Vec<PredId>,
    pub carried: Vec<PredId>,
    pub closed: Option<PredId>,
    pub room: Option<PredId>,
}

impl Visibility {
    /// Whether the scenario restricts sight at all.
    pub fn is_full(&self) -> bool {
        self.located.is_empty() && self.carried.is_empty()
    }
}
