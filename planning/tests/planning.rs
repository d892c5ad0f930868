//! Grounding, h_add, achiever choice, and conditional/quantified effects.

// The scenario texts the protocol crate's tests share.
#[path = "../../protocol/tests/common/mod.rs"]
mod common;
use hbt_planning::{INF, Planner};
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use hbt_protocol::{Literal, RobotIdx, action::holds};

fn planner(text: &str, kinds: &[(&str, &str)]) -> (Planner, hbt_protocol::Scenario) {
    let s = load_scenario_text(
        "t.toml".into(),
        text.into(),
        LoadOptions {
            builtin_kinds: kinds,
            ..Default::default()
        },
    )
    .unwrap();
    (Planner::with_statics(s.domain.clone(), &s.init).unwrap(), s)
}

fn lit(s: &hbt_protocol::Scenario, text: &str) -> Literal {
    s.domain.parse_literal(text).unwrap()
}

#[test]
fn h_add_counts_the_relaxed_chain() {
    let (p, s) = planner(common::BASIC, &[("mover", common::MOVER)]);
    let state = p.state_with(s.init.iter().copied());
    let costs = p.h_add(&state);
    // holding(r1, box) needs at(r1, b) (one Move) and Grab: 2.
    assert_eq!(p.cost(&costs, &state, &lit(&s, "holding(r1, box)")), 2);
    assert_eq!(p.cost(&costs, &state, &lit(&s, "at(r1, a)")), 0);
    let (op, c) = p
        .best_achiever(RobotIdx(0), &lit(&s, "holding(r1, box)"), &state, &costs, &[])
        .expect("an achiever");
    assert_eq!(s.domain.fmt_action(&op.action), "r1.Grab(box, b)");
    assert_eq!(c, 2);
    // The unmet precondition comes first in the expansion's order.
    let pre = p.ordered_pre(&op, &state, &costs);
    assert_eq!(s.domain.fmt_lit(&pre[0]), "at(r1, b)");
    // Excluding the unmet precondition (a cycle) leaves no achiever.
    let ex = [lit(&s, "at(r1, b)")];
    assert!(
        p.best_achiever(RobotIdx(0), &lit(&s, "holding(r1, box)"), &state, &costs, &ex)
            .is_none()
    );
}

const REACHER: &str = r#"
kind = "reacher"
types = ["robot", "place", "item"]
predicates = ["at(robot, place)", "on(item, place)", "near(robot, item)", "door(place)"]

[[action]]
name = "MoveTowards"
params = ["?from - place", "?to - place"]
pre = ["at(?self, ?from)", "door(?to)"]
add = ["at(?self, ?to)"]
del = ["at(?self, ?from)"]
  [[action.when]]
  forall = ["?o - item"]
  if = ["on(?o, ?to)"]
  add = ["near(?self, ?o)"]
  [[action.when]]
  forall = ["?o - item"]
  if = ["on(?o, ?from)"]
  del = ["near(?self, ?o)"]
"#;

const ROOMS: &str = r#"
name = "rooms"
objects = ["a b c - place", "cup plate - item"]
init = ["at(r, a)", "on(cup, b)", "on(plate, b)", "door(b)", "door(a)"]
goal = ["near(r, plate)"]

[[robot]]
name = "r"
kind = "reacher"
"#;

#[test]
fn forall_when_effects_apply_and_count_as_achievers() {
    let (p, s) = planner(ROOMS, &[("reacher", REACHER)]);
    let d = &s.domain;
    // door(c) is false and static: moving to c is never grounded.
    let all = p.ground_actions(RobotIdx(0), 1000).unwrap();
    assert!(all.iter().all(|a| d.fmt_action(a) != "r.MoveTowards(a, c)"));
    let mut state = p.state_with(s.init.iter().copied());
    let costs = p.h_add(&state);
    assert_eq!(p.cost(&costs, &state, &lit(&s, "near(r, plate)")), 1);
    let (op, _) = p
        .best_achiever(RobotIdx(0), &lit(&s, "near(r, plate)"), &state, &costs, &[])
        .unwrap();
    assert_eq!(d.fmt_action(&op.action), "r.MoveTowards(a, b)");
    // Applying it brings everything on b within reach.
    op.action.clone().apply(d, &mut state);
    assert!(holds(&state, &lit(&s, "near(r, cup)")));
    assert!(holds(&state, &lit(&s, "near(r, plate)")));
    // Moving away takes it out of reach again.
    let back = all
        .iter()
        .find(|a| d.fmt_action(a) == "r.MoveTowards(b, a)")
        .unwrap()
        .clone();
    back.apply(d, &mut state);
    assert!(!holds(&state, &lit(&s, "near(r, cup)")));
    assert_eq!(p.cost(&p.h_add(&state), &state, &lit(&s, "at(r, c)")), INF);
}

const FLIER: &str = r#"
kind = "flier"
types = ["robot", "place", "item"]
predicates = ["at(robot, place)", "in(item, place)", "carries(robot, item)", "landed(robot)", "link(place, place)"]

[[action]]
name = "Fly"
params = ["?from - place", "?to - place"]
pre = ["at(?self, ?from)", "link(?from, ?to)"]
add = ["at(?self, ?to)"]
del = ["at(?self, ?from)", "landed(?self)"]
  [[action.when]]
  forall = ["?i - item"]
  if = ["carries(?self, ?i)"]
  add = ["in(?i, ?to)"]
  del = ["in(?i, ?from)"]

[[action]]
name = "Land"
params = ["?p - place"]
pre = ["at(?self, ?p)"]
add = ["landed(?self)"]
"#;

/// Where an achiever leaves the world: the drone asked to land in the next
/// room but one flies there first, and its basket with it.
#[test]
fn projection_applies_the_relaxed_plan_then_the_achiever() {
    let (p, s) = planner(
        r#"
name = "fly"
objects = ["a b c - place", "basket - item"]
init = ["at(d, a)", "landed(d)", "carries(d, basket)", "in(basket, a)", "link(a, b)", "link(b, c)"]
goal = ["landed(d)"]

[[robot]]
name = "d"
kind = "flier"
"#,
        &[("flier", FLIER)],
    );
    let state = p.state_with(s.init.iter().copied());
    let costs = p.h_add(&state);
    let land_c = p
        .achievers(&lit(&s, "landed(d)"))
        .into_iter()
        .find(|op| s.domain.fmt_action(&op.action) == "d.Land(c)")
        .expect("Land(c) achieves landed(d)");
    let after = p.project(&land_c, &state, &costs);
    for (l, want) in [
        ("at(d, c)", true),
        ("at(d, a)", false),
        ("landed(d)", true),
        ("in(basket, c)", true),
        ("in(basket, a)", false),
    ] {
        assert_eq!(holds(&after, &lit(&s, l)), want, "{l} after d.Land(c)");
    }
    // The state asked about is left as it was.
    assert!(holds(&state, &lit(&s, "in(basket, a)")));
}

/// A search bounded by `Rank::below` finds only what is cheaper than the
/// bound: nothing when the cheapest achiever costs as much.
#[test]
fn a_bounded_search_finds_only_cheaper_achievers() {
    use hbt_planning::Rank;
    let (p, s) = planner(common::BASIC, &[("mover", common::MOVER)]);
    let state = p.state_with(s.init.iter().copied());
    let costs = p.h_add(&state);
    let goal = lit(&s, "holding(r1, box)");
    let with = |below| Rank {
        below,
        ..Rank::default()
    };
    assert!(
        p.best_achiever_by(RobotIdx(0), &goal, &state, &costs, &[], &with(2))
            .is_none()
    );
    let (op, c) = p
        .best_achiever_by(RobotIdx(0), &goal, &state, &costs, &[], &with(3))
        .expect("the achiever of cost 2");
    assert_eq!(
        (s.domain.fmt_action(&op.action).as_str(), c),
        ("r1.Grab(box, b)", 2)
    );
}

/// The bounded search of one robot's plan keeps the deletes the relaxed
/// estimate drops: to hold the box *and* stand at `a` again, the robot
/// walks back (3 ticks), where h_add counts `at(r1, a)` as held (2).
#[test]
fn a_searched_plan_walks_back_where_the_relaxed_estimate_stays() {
    let (p, s) = planner(common::BASIC, &[("mover", common::MOVER)]);
    let state = p.state_with(s.init.iter().copied());
    let goal = [lit(&s, "holding(r1, box)"), lit(&s, "at(r1, a)")];
    let costs = p.h_add(&state);
    let relaxed: u32 = goal.iter().map(|l| p.cost(&costs, &state, l)).sum();
    assert_eq!(relaxed, 2);
    let actions = p
        .own_actions(RobotIdx(0))
        .expect("a small world's ground actions");
    let plan = p
        .search_plan(RobotIdx(0), &actions, &goal, &state, 64, &|_| 0)
        .expect("a plan");
    let named: Vec<String> = plan.actions.iter().map(|a| s.domain.fmt_action(a)).collect();
    assert_eq!(named, ["r1.Move(a, b)", "r1.Grab(box, b)", "r1.Move(b, a)"]);
    assert_eq!(plan.ticks, 3);
    assert!(goal.iter().all(|l| holds(&plan.end, l)));
    // Bounded: with no state to expand, no plan.
    assert!(
        p.search_plan(RobotIdx(0), &actions, &goal, &state, 0, &|_| 0)
            .is_none()
    );
}
