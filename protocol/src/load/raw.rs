//! The TOML shapes of robot kind files and scenario files, as written.

use serde::Deserialize;
use toml::Spanned;

pub(crate) type S = Spanned<String>;

/// A robot kind file (`deploy/robots/<kind>.toml`).
#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawKind {
    pub kind: S,
    #[serde(default)]
    #[allow(dead_code)]
    pub description: String,
    #[serde(default)]
    pub types: Vec<S>,
    #[serde(default)]
    pub predicates: Vec<S>,
    #[serde(default, rename = "action")]
    pub actions: Vec<RawAction>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawAction {
    pub name: S,
    #[serde(default)]
    pub params: Vec<S>,
    #[serde(default)]
    pub pre: Vec<S>,
    #[serde(default)]
    pub add: Vec<S>,
    #[serde(default)]
    pub del: Vec<S>,
    #[serde(default)]
    pub when: Vec<RawWhen>,
    /// Preconditions for every binding of `forall` under which the static
    /// `if` holds (see `load::each`).
    #[serde(default)]
    pub each: Vec<RawEach>,
    #[serde(default = "one")]
    pub duration: Spanned<u32>,
    /// Free text: where the action comes from, fixes to the source, and so on.
    #[serde(default)]
    #[allow(dead_code)]
    pub note: String,
}

fn one() -> Spanned<u32> {
    Spanned::new(0..0, 1)
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawWhen {
    #[serde(default)]
    pub forall: Vec<S>,
    #[serde(default, rename = "if")]
    pub cond: Vec<S>,
    #[serde(default)]
    pub add: Vec<S>,
    #[serde(default)]
    pub del: Vec<S>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawEach {
    #[serde(default)]
    pub forall: Vec<S>,
    #[serde(default, rename = "if")]
    pub cond: Vec<S>,
    pub pre: Vec<S>,
}

/// A scenario file (`deploy/scenarios/<name>.toml`).
#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub robot_dir: Option<String>,
    #[serde(default = "default_max_ticks")]
    pub max_ticks: u32,
    #[serde(default = "zero")]
    pub action_failure_p: Spanned<f64>,
    #[serde(default)]
    pub types: Vec<S>,
    #[serde(default)]
    pub predicates: Vec<S>,
    #[serde(default)]
    pub objects: Vec<S>,
    #[serde(default)]
    pub init: Vec<S>,
    #[serde(default)]
    pub goal: Vec<S>,
    /// A suite: one world, many tasks (see `load_suite`).
    #[serde(default, rename = "task")]
    pub tasks: Vec<RawTask>,
    #[serde(rename = "robot")]
    pub robots: Vec<RawRobot>,
    #[serde(default)]
    pub randomize: Vec<RawRandomize>,
    #[serde(default, rename = "disturbance")]
    pub disturbances: Vec<RawDisturbance>,
    #[serde(default)]
    pub observation: Option<RawObservation>,
}

fn zero() -> Spanned<f64> {
    Spanned::new(0..0, 0.0)
}

fn default_max_ticks() -> u32 {
    200
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRobot {
    pub name: S,
    pub kind: S,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRandomize {
    pub atom: S,
    pub choices: Vec<S>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawDisturbance {
    #[serde(default)]
    pub at_tick: Option<u32>,
    #[serde(default)]
    pub when: Vec<S>,
    #[serde(default)]
    pub set: Vec<S>,
    #[serde(default)]
    pub clear: Vec<S>,
    #[serde(default)]
    pub fail_action: Option<RawFailAction>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFailAction {
    pub robot: S,
    pub nth: u32,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawObservation {
    #[serde(default)]
    pub located: Vec<S>,
    #[serde(default)]
    pub carried: Vec<S>,
    #[serde(default)]
    pub closed: Option<S>,
    #[serde(default)]
    pub room: Option<S>,
}

/// One task of a suite: a name, its goal, and atoms added to the world's init.
#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTask {
    pub name: S,
    #[serde(default)]
    pub description: String,
    pub goal: Vec<S>,
    #[serde(default)]
    pub init: Vec<S>,
    /// The robot kinds the task cannot be done without (the suite tests check
    /// that it cannot be done without them).
    #[serde(default)]
    pub needs: Vec<S>,
}
