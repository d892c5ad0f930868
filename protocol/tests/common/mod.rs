// Shared by this crate's tests: a small domain loaded from inline files.
use hbt_protocol::Scenario;
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use std::path::PathBuf;

pub const MOVER: &str = r#"
kind = "mover"
types = ["robot", "place", "item"]
predicates = ["at(robot, place)", "on(item, place)", "holding(robot, item)", "handempty(robot)"]

[[action]]
name = "Move"
params = ["?from - place", "?to - place"]
pre = ["at(?self, ?from)"]
add = ["at(?self, ?to)"]
del = ["at(?self, ?from)"]

[[action]]
name = "Grab"
params = ["?o - item", "?p - place"]
pre = ["at(?self, ?p)", "on(?o, ?p)", "handempty(?self)"]
add = ["holding(?self, ?o)"]
del = ["on(?o, ?p)", "handempty(?self)"]
"#;

#[allow(dead_code)]
pub fn scenario(text: &str) -> Result<Scenario, hbt_protocol::load::LoadError> {
    load_scenario_text(
        PathBuf::from("test.toml"),
        text.to_string(),
        LoadOptions {
            builtin_kinds: &[("mover", MOVER)],
            ..Default::default()
        },
    )
}

#[allow(dead_code)]
pub const BASIC: &str = r#"
name = "basic"
objects = ["a b c - place", "box - item"]
init = ["at(r1, a)", "on(box, b)", "handempty(r1)"]
goal = ["holding(r1, box)"]

[[robot]]
name = "r1"
kind = "mover"
"#;
