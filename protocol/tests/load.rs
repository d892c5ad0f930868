//! Scenario and robot-file loading: good files load, bad ones give a message
//! with the file, the line and the offending name.

mod common;
use common::{BASIC, scenario};

fn err(text: &str) -> String {
    scenario(text).expect_err("should not load").to_string()
}

#[test]
fn basic_scenario_loads_with_static_detection() {
    let s = scenario(BASIC).unwrap();
    let d = &s.domain;
    assert_eq!(d.robots.len(), 1);
    assert_eq!(d.objects.len(), 5, "the robot is an object too");
    assert!(!d.is_static(d.predicate("at").unwrap()));
    assert_eq!(s.goal.len(), 1);
    assert_eq!(d.fmt_lit(&s.goal[0]), "holding(r1, box)");
}

#[test]
fn unknown_predicate_names_line_and_valid_names() {
    let e = err(&BASIC.replace("\"on(box, b)\"", "\"onn(box, b)\""));
    assert!(e.starts_with("test.toml:4:"), "{e}");
    assert!(e.contains("unknown predicate `onn`"), "{e}");
    assert!(e.contains("at, on, holding, handempty"), "{e}");
}

#[test]
fn unknown_object_and_wrong_type() {
    let e = err(&BASIC.replace("holding(r1, box)", "holding(r1, boxx)"));
    assert!(
        e.contains("test.toml:5:") && e.contains("unknown object `boxx`"),
        "{e}"
    );
    assert!(e.contains("objects: r1, a, b, c, box"), "{e}");
    let e = err(&BASIC.replace("holding(r1, box)", "holding(r1, a)"));
    assert!(
        e.contains("must be of type `item`") && e.contains("objects of that type: box"),
        "{e}"
    );
    // And the way out: the object with both types.
    assert!(e.contains("declare it as `a - item place`"), "{e}");
}

#[test]
fn unknown_robot_kind_lists_kinds() {
    let e = err(&BASIC.replace("kind = \"mover\"", "kind = \"flyer\""));
    assert!(e.contains("test.toml:9:"), "{e}");
    assert!(
        e.contains("unknown robot kind `flyer`") && e.contains("known kinds: mover"),
        "{e}"
    );
}

/// A near-miss name gets the name it likely meant; a path where a kind's
/// name belongs gets the name and where its file is looked for.
#[test]
fn near_miss_names_and_kind_paths_suggest_the_fix() {
    let e = err(&BASIC.replace("\"on(box, b)\"", "\"onn(box, b)\""));
    assert!(e.contains("unknown predicate `onn`: did you mean `on`?"), "{e}");
    let e = err(&BASIC.replace("holding(r1, box)", "holding(r1, bxo)"));
    assert!(e.contains("unknown object `bxo`: did you mean `box`?"), "{e}");
    let e = err(&BASIC.replace("kind = \"mover\"", "kind = \"mvoer\""));
    assert!(e.contains("did you mean `mover`?"), "{e}");
    let e = err(&BASIC.replace("holding(r1, box)", "holding(r1, table)"));
    assert!(!e.contains("did you mean"), "nothing is near `table`: {e}");
    let e = err(&BASIC.replace("kind = \"mover\"", "kind = \"robots/mover.toml\""));
    assert!(
        e.contains("not a valid kind name") && e.contains("`kind = \"mover\"`") && e.contains("mover.toml"),
        "{e}"
    );
}

#[test]
fn malformed_toml_gives_position() {
    let e = err("name = \"x\"\ngoal = [\n");
    assert!(e.starts_with("test.toml:"), "{e}");
    let e = err(&BASIC
        .replace("max_ticks", "x")
        .replace("name = \"basic\"", "name = \"basic\"\nmax_tick = 3"));
    assert!(e.contains("unknown field `max_tick`"), "{e}");
}

#[test]
fn wrong_arity_and_bad_literal() {
    let e = err(&BASIC.replace("\"at(r1, a)\"", "\"at(r1)\""));
    assert!(e.contains("takes 2 arguments"), "{e}");
    let e = err(&BASIC.replace("\"at(r1, a)\"", "\"at r1 a\""));
    assert!(e.contains("not of the form"), "{e}");
}

#[test]
fn empty_goal_is_an_error() {
    let e = err(&BASIC.replace("goal = [\"holding(r1, box)\"]", "goal = []"));
    assert!(e.contains("goal is empty"), "{e}");
}

#[test]
fn kind_file_errors_name_the_kind_file() {
    use hbt_protocol::load::{LoadOptions, load_scenario_text};
    let bad = common::MOVER.replace("\"at(?self, ?to)\"", "\"at(?self, ?too)\"");
    let e = load_scenario_text(
        "test.toml".into(),
        BASIC.to_string(),
        LoadOptions {
            builtin_kinds: &[("mover", &bad)],
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("<built-in>/robots/mover.toml:"), "{e}");
    assert!(
        e.contains("unknown parameter `?too`") && e.contains("?self, ?from, ?to"),
        "{e}"
    );
}

#[test]
fn ground_literals_parse_against_the_domain() {
    let s = scenario(BASIC).unwrap();
    let d = &s.domain;
    assert_eq!(
        d.fmt_lit(&d.parse_literal("not on(box, b)").unwrap()),
        "not on(box, b)"
    );
    assert!(
        d.parse_literal("onn(box, b)")
            .unwrap_err()
            .contains("unknown predicate `onn`")
    );
    assert!(
        d.parse_literal("on(boxx, b)")
            .unwrap_err()
            .contains("unknown object `boxx`")
    );
    assert!(
        d.parse_literal("on(a, b)")
            .unwrap_err()
            .contains("`a` is not a item")
    );
    assert!(
        d.parse_literal("on(box)")
            .unwrap_err()
            .contains("takes 2 arguments")
    );
}

/// Names an exported BehaviorTree.CPP file cannot carry are refused where
/// they are declared: `?name` gave `<Grab name="r0.11" ... name="counter"/>`
/// (malformed XML), `Sleep` is one of BT.CPP's own nodes, `?_p` a reserved
/// port, and a robot named `Root`, `Sequence` or like an action or a
/// condition would clash with them as a `<BehaviorTree ID>`.
#[test]
fn names_an_exported_tree_cannot_carry_are_refused_with_their_place() {
    use hbt_protocol::load::{LoadOptions, load_scenario_text};
    let with_kind = |kind: &str| {
        load_scenario_text(
            "test.toml".into(),
            BASIC.to_string(),
            LoadOptions {
                builtin_kinds: &[("mover", kind)],
                ..Default::default()
            },
        )
        .unwrap_err()
        .to_string()
    };
    let e = with_kind(
        &common::MOVER
            .replace("?p - place\"]", "?name - place\"]")
            .replace("?p)", "?name)"),
    );
    assert!(
        e.starts_with("<built-in>/robots/mover.toml:") && e.contains("`?name`"),
        "{e}"
    );
    let e = with_kind(&common::MOVER.replace("name = \"Grab\"", "name = \"Sleep\""));
    assert!(
        e.contains("`Sleep` is the name of a BehaviorTree.CPP node"),
        "{e}"
    );
    let e = with_kind(
        &common::MOVER
            .replace("?p - place\"]", "?_p - place\"]")
            .replace("?p)", "?_p)"),
    );
    assert!(e.contains("reserves ports that begin with `_`"), "{e}");
    for robot in ["Root", "Sequence", "Grab", "on"] {
        let e = err(&BASIC.replace("r1", robot));
        assert!(
            e.starts_with("test.toml:") && e.contains(&format!("a robot cannot be called `{robot}`")),
            "{e}"
        );
    }
}

/// A kind whose action needs every input of a recipe, however many: the
/// `each` block is written out over the scenario's facts.
const COOK: &str = r#"
kind = "cook"
types = ["robot", "place", "stuff", "recipe"]
predicates = ["at(robot, place)", "in(stuff, place)", "needs(recipe, stuff)", "makes(recipe, stuff)"]

[[action]]
name = "Stir"
params = ["?p - place", "?r - recipe"]
pre = ["at(?self, ?p)"]
  [[action.each]]
  forall = ["?x - stuff"]
  if = ["needs(?r, ?x)"]
  pre = ["in(?x, ?p)"]
  [[action.when]]
  forall = ["?y - stuff"]
  if = ["makes(?r, ?y)"]
  add = ["in(?y, ?p)"]
"#;

fn cook(text: &str) -> Result<hbt_protocol::Scenario, hbt_protocol::load::LoadError> {
    hbt_protocol::load::load_scenario_text(
        std::path::PathBuf::from("test.toml"),
        text.to_string(),
        hbt_protocol::load::LoadOptions {
            builtin_kinds: &[("cook", COOK)],
            ..Default::default()
        },
    )
}

const KITCHEN: &str = r#"
name = "kitchen"
objects = ["pot - place", "water salt sugar lemon brine lemonade - stuff", "brine_r lemonade_r - recipe"]
init = ["at(c, pot)", "needs(brine_r, water)", "needs(brine_r, salt)", "makes(brine_r, brine)",
        "needs(lemonade_r, water)", "needs(lemonade_r, sugar)", "needs(lemonade_r, lemon)", "makes(lemonade_r, lemonade)"]
goal = ["in(lemonade, pot)"]

[[robot]]
name = "c"
kind = "cook"
"#;

#[test]
fn each_precondition_is_written_out_per_recipe() {
    let s = cook(KITCHEN).unwrap();
    let d = &s.domain;
    let actions = &d.kinds[0].actions;
    let names: Vec<&str> = actions.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["Stir_brine_r", "Stir_lemonade_r"]);
    let lemonade = &actions[1];
    // ?r is gone: ?self and ?p are left.
    assert_eq!(lemonade.params.len(), 2);
    let pre: Vec<String> = lemonade
        .pre
        .iter()
        .map(|l| {
            let args: Vec<String> = l
                .atom
                .args
                .iter()
                .map(|t| match t {
                    hbt_protocol::action::Term::Param(i) => format!("?{}", lemonade.params[*i as usize].name),
                    hbt_protocol::action::Term::Const(o) => d.objects[o.0 as usize].name.clone(),
                })
                .collect();
            format!(
                "{}({})",
                d.predicates[l.atom.pred.0 as usize].name,
                args.join(", ")
            )
        })
        .collect();
    assert_eq!(
        pre,
        ["at(?self, ?p)", "in(water, ?p)", "in(sugar, ?p)", "in(lemon, ?p)"]
    );
    // The conditional effect keeps its own variable, after the parameters.
    assert_eq!(
        lemonade.when[0].add[0].args,
        [
            hbt_protocol::action::Term::Param(2),
            hbt_protocol::action::Term::Param(1)
        ]
    );
}

#[test]
fn each_condition_that_an_action_changes_is_refused() {
    let kind = COOK.replace(
        "add = [\"in(?y, ?p)\"]",
        "add = [\"in(?y, ?p)\", \"needs(?r, ?y)\"]",
    );
    let e = hbt_protocol::load::load_scenario_text(
        std::path::PathBuf::from("test.toml"),
        KITCHEN.to_string(),
        hbt_protocol::load::LoadOptions {
            builtin_kinds: &[("cook", &kind)],
            ..Default::default()
        },
    )
    .expect_err("needs is not static")
    .to_string();
    assert!(
        e.contains("`Stir`") && e.contains("names `needs`, which an action changes"),
        "{e}"
    );
    let e = cook(&KITCHEN.replace(
        "[[robot]]",
        "[[randomize]]\natom = \"needs(?, salt)\"\nchoices = [\"brine_r\"]\n\n[[robot]]",
    ))
    .map(|_| String::new())
    .unwrap_or_else(|e| e.to_string());
    assert!(e.contains("names `needs`"), "{e}");
}

/// An `each` whose condition names only constants and its own variables
/// binds no parameter: the action is written once, under its own name.
#[test]
fn each_of_constants_keeps_the_actions_name() {
    let kind = COOK.replace("if = [\"needs(?r, ?x)\"]", "if = [\"needs(brine_r, ?x)\"]");
    let s = hbt_protocol::load::load_scenario_text(
        std::path::PathBuf::from("test.toml"),
        KITCHEN.to_string(),
        hbt_protocol::load::LoadOptions {
            builtin_kinds: &[("cook", &kind)],
            ..Default::default()
        },
    )
    .unwrap();
    let actions = &s.domain.kinds[0].actions;
    let names: Vec<&str> = actions.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["Stir"]);
    // ?r stays a parameter (the when names it); the brine's two inputs.
    assert_eq!(actions[0].params.len(), 3);
    assert_eq!(actions[0].pre.len(), 3);
}
