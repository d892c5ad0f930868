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

/// Answers with the first candidate the prompt lists, giving the prompt
/// example's reason, and keeps every prompt.
struct CopiesTheFirst(Arc<Mutex<Vec<String>>>);

/// The candidate lines of a prompt, in order.
fn candidate_lines(prompt: &str) -> Vec<String> {
    let at = prompt
        .find("# Ground actions that have the condition")
        .expect("a candidate list");
    prompt[at..]
        .lines()
        .skip(1)
        .skip_while(|l| l.is_empty())
        .take_while(|l| l.starts_with("- "))
        .map(String::from)
        .collect()
}

impl ChatBackend for CopiesTheFirst {
    fn chat(&mut self, m: &[ChatMessage], _: Option<&serde_json::Value>) -> Result<ChatReply, LlmError> {
        let prompt = m[0].content.clone();
        let first = candidate_lines(&prompt)[0].clone();
        // `- rover.MoveToNoObject(counter) (estimated cost ...)`
        let call = first[2..].split(" (").next().unwrap();
        let (who, rest) = call.split_once('.').unwrap();
        let (action, args) = rest.trim_end_matches(')').split_once('(').unwrap();
        let args: Vec<&str> = args.split(", ").filter(|a| !a.is_empty()).collect();
        let reason = "the crane is free and needs 3 ticks, the forklift would be done only at 8";
        self.0.lock().unwrap().push(prompt);
        Ok(ChatReply {
            content: serde_json::json!({"robot": who, "action": action, "args": args, "reason": reason})
                .to_string(),
            prompt_tokens: 1,
            completion_tokens: 1,
            latency_ms: 0.0,
            finish_reason: None,
        })
    }
}

/// A model that copies the first candidate and the example's reason is
/// counted as such; `--llm-shuffle` lists the same candidates in a seeded
/// order (the same seed the same order), and the example names none of
/// them.
#[test]
fn copying_is_counted_and_the_candidates_can_be_shuffled() {
    let (s, view, planner) = cafe();
    let condition = s.domain.parse_literal("at(rover, counter)").unwrap();
    let ask = |shuffle: Option<u64>| {
        let prompts = Arc::new(Mutex::new(Vec::new()));
        let mut r = LlmReasoner::new(
            planner.clone(),
            Box::new(CopiesTheFirst(prompts.clone())),
            Fallback::Symbolic,
        );
        if let Some(seed) = shuffle {
            r = r.with_shuffle(seed);
        }
        r.assign(&AssignRequest {
            condition,
            requester: s.domain.robot("arm"),
            ancestors: &[],
            view: &view,
            load: &[0, 0],
            alive: &[],
            protected: &[],
        })
        .unwrap();
        let prompt = prompts.lock().unwrap()[0].clone();
        (r.stats().clone(), prompt)
    };
    let (stats, prompt) = ask(None);
    let listed = candidate_lines(&prompt);
    assert!(listed.len() > 1, "several candidates: {listed:?}");
    assert_eq!(
        (
            stats.decided,
            stats.among_several,
            stats.first_listed,
            stats.reason_copied
        ),
        (1, 1, 1, 1),
        "{stats:?}"
    );
    // The example is another team's: no candidate of this one in it.
    let example = &prompt[prompt.find("For example,").unwrap()..];
    assert!(
        example.contains("crane") && !example.contains("rover"),
        "{example}"
    );
    let mut sorted = listed.clone();
    sorted.sort();
    let mut orders = Vec::new();
    for seed in 1..=8 {
        let (_, p) = ask(Some(seed));
        let order = candidate_lines(&p);
        let mut same = order.clone();
        same.sort();
        assert_eq!(same, sorted, "seed {seed}: the same candidates");
        assert_eq!(
            candidate_lines(&ask(Some(seed)).1),
            order,
            "seed {seed}: the same order again"
        );
        orders.push(order);
    }
    assert!(orders.iter().any(|o| *o != listed), "no seed changed the order");
}
