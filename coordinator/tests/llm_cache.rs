//! The LLM reasoner's cache: the same question in the same state is answered
//! once; a changed state asks again. (The model here is a scripted backend:
//! the HTTP path is tested end to end against a server in `tests/tests/llm.rs`.)

use hbt_coordinator::llm::{ChatBackend, ChatMessage, ChatReply, Fallback, LlmError, LlmReasoner};
use hbt_coordinator::{AssignRequest, Reasoner};
use hbt_planning::Planner;
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

struct Counting(Arc<Mutex<u32>>);

impl ChatBackend for Counting {
    fn chat(&mut self, _: &[ChatMessage], _: Option<&serde_json::Value>) -> Result<ChatReply, LlmError> {
        *self.0.lock().unwrap() += 1;
        Ok(ChatReply {
            content: r#"{"robot": "rover", "action": "PutOn", "args": ["bottle", "counter"], "reason": "r"}"#
                .into(),
            prompt_tokens: 1,
            completion_tokens: 1,
            latency_ms: 0.0,
            finish_reason: None,
        })
    }
}

/// The café from its file: the scenario, its initial state as Alex's view, the planner.
fn cafe() -> (hbt_protocol::Scenario, hbt_protocol::AtomSet, Arc<Planner>) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/cafe.toml");
    let s = load_scenario_text(
        path.clone(),
        std::fs::read_to_string(&path).unwrap(),
        LoadOptions::default(),
    )
    .unwrap();
    let mut view = s.domain.empty_set();
    for a in &s.init {
        view.insert(a);
    }
    let planner = Arc::new(Planner::with_statics(s.domain.clone(), &s.init).unwrap());
    (s, view, planner)
}

#[test]
fn the_same_question_in_the_same_state_is_asked_once() {
    let (s, mut view, planner) = cafe();
    let calls = Arc::new(Mutex::new(0));
    let mut r = LlmReasoner::new(planner, Box::new(Counting(calls.clone())), Fallback::Symbolic);
    let condition = s.domain.parse_literal("on(bottle, counter)").unwrap();
    let ask = |r: &mut LlmReasoner, view: &hbt_protocol::AtomSet| {
        r.assign(&AssignRequest {
            condition,
            requester: s.domain.robot("arm"),
            ancestors: &[],
            view,
            load: &[0, 0],
            alive: &[],
            protected: &[],
        })
        .unwrap()
    };
    let a = ask(&mut r, &view);
    let b = ask(&mut r, &view);
    assert_eq!(a, b);
    assert_eq!(*calls.lock().unwrap(), 1);
    assert_eq!(r.stats().cache_hits, 1);
    // The rover has moved: a new question.
    view.insert(&s.domain.parse_literal("at(rover, entrance)").unwrap().atom);
    ask(&mut r, &view);
    assert_eq!(*calls.lock().unwrap(), 2);
}

#[test]
fn a_robot_that_is_not_there_is_refused() {
    let (s, view, planner) = cafe();
    let r = LlmReasoner::new(
        planner,
        Box::new(Counting(Arc::new(Mutex::new(0)))),
        Fallback::Symbolic,
    );
    let answer: serde_json::Value =
        serde_json::from_str(r#"{"robot": "rover", "action": "PutOn", "args": ["bottle", "counter"]}"#)
            .unwrap();
    let mut req = AssignRequest {
        condition: s.domain.parse_literal("on(bottle, counter)").unwrap(),
        requester: s.domain.robot("arm"),
        ancestors: &[],
        view: &view,
        load: &[0, 0],
        alive: &[true, true],
        protected: &[],
    };
    assert!(r.validate(&answer, &req).is_ok());
    req.alive = &[true, false];
    let e = r.validate(&answer, &req).unwrap_err();
    assert!(e.contains("robot `rover` is not there to help"), "{e}");
}
