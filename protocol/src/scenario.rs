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

/// What each robot can see. By default everything; with `hide_inside`, objects
/// located in a closed container (transitively) are hidden, and so are the atoms
/// that mention them.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Visibility {
    pub hide_inside: Option<HideInside>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HideInside {
    /// `located(object, container)`, e.g. `on`.
    pub located: PredId,
    /// `closed(container)`.
    pub closed: PredId,
}
