//! Alex on an LLM, against a chat-completions server in the test
//! (`hbt_tests::mock_llm`, 127.0.0.1, the OpenAI wire format): good answers
//! are used, hallucinated robots and actions and malformed JSON are sent back
//! with the error and then left to the symbolic reasoner, HTTP 500s are
//! retried, slow replies time out, a missing model stops the start, and a
//! recorded run replays offline with the same result.

use hbt_coordinator::llm::Fallback;
use hbt_deploy::mission::{LlmOptions, MissionResult};
use hbt_llm::LlmConfig;
use hbt_protocol::Event;
use hbt_tests::mock_llm::{MockLlm, Reply};
use std::time::Duration;

const GOOD: &str = r#"{"robot": "rover", "action": "PutOn", "args": ["bottle", "counter"], "reason": "the rover reaches both"}"#;

/// Task initialization asks who achieves the goal first: the arm.
const GOAL: &str = r#"{"robot": "arm", "action": "PutOn", "args": ["bottle", "counter_spot"], "reason": "only the arm reaches the spot"}"#;

/// The goal's answer for the goal's question, `helper` for the rest.
fn answers(helper: &str) -> Reply {
    Reply::ByPrompt(vec![
        ("needs: on(bottle, counter_spot)".into(), GOAL.into()),
        ("".into(), helper.into()),
    ])
}

fn options(url: &str) -> LlmOptions {
    let mut config = LlmConfig::new(url, "mock");
    config.timeout = Duration::from_millis(1500);
    config.backoff = Duration::from_millis(10);
    hbt_tests::llm_options(config)
}

fn cafe(
    llm: LlmOptions,
) -> (
    Result<MissionResult, hbt_deploy::mission::MissionError>,
    Vec<Event>,
) {
    hbt_tests::cafe_with_llm(llm)
}

/// The reasons Alex gave for its delegations.
fn delegation_reasons(events: &[Event]) -> Vec<&str> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Delegated { reason, .. } => Some(reason.as_str()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_good_answer_is_used_and_the_request_is_well_formed() {
    let server = MockLlm::start(&["mock"], vec![answers(GOOD)]);
    let (r, events) = cafe(options(&server.url));
    let r = r.unwrap();
    assert!(r.success, "{}", r.reason);
    let llm = r.llm.clone().unwrap();
    assert_eq!(
        (llm.calls, llm.invalid_answers, llm.fallbacks),
        (2, 0, 0),
        "{llm:?}"
    );
    assert_eq!((llm.prompt_tokens, llm.completion_tokens), (200, 40));
    assert!(
        delegation_reasons(&events)
            .iter()
            .any(|r| r.contains("LLM: the rover reaches both")),
        "{events:#?}"
    );
    let req = &server.chat_requests()[1];
    assert_eq!(req["model"], "mock");
    assert_eq!(req["temperature"], 0);
    assert_eq!(req["response_format"]["type"], "json_schema");
    let prompt = req["messages"][0]["content"].as_str().unwrap();
    assert!(
        prompt.contains("arm needs: on(bottle, counter)") && prompt.contains("rover.PutOn(bottle, counter)"),
        "{prompt}"
    );
    // Each candidate says what the requester has left after it, as the
    // symbolic reasoner weighs it.
    assert!(
        prompt.lines().any(|l| l
            == "- rover.PutOn(bottle, counter) (estimated cost 4; leaves arm about 1 for holding(arm, bottle))"),
        "{prompt}"
    );
}

#[test]
fn a_hallucinated_robot_is_sent_back_with_the_error() {
    let wrong = r#"{"robot": "drone9", "action": "PutOn", "args": ["bottle", "counter"], "reason": "x"}"#;
    let server = MockLlm::start(
        &["mock"],
        vec![
            Reply::Content(GOAL.into()),
            Reply::Content(wrong.into()),
            Reply::Content(GOOD.into()),
        ],
    );
    let (r, _) = cafe(options(&server.url));
    let r = r.unwrap();
    assert!(r.success, "{}", r.reason);
    let llm = r.llm.unwrap();
    assert_eq!((llm.calls, llm.invalid_answers, llm.fallbacks), (3, 1, 0));
    let second = &server.chat_requests()[2]["messages"];
    let feedback = second[2]["content"].as_str().unwrap();
    assert!(
        feedback.contains("there is no robot `drone9` (robots: arm, rover)"),
        "{feedback}"
    );
}

#[test]
fn wrong_actions_and_prose_end_in_the_symbolic_fallback() {
    for bad in [
        r#"{"robot": "rover", "action": "Fly", "args": [], "reason": "x"}"#,
        r#"{"robot": "arm", "action": "Grab", "args": ["bottle", "human"], "reason": "x"}"#,
        r#"{"robot": "rover", "action": "PutOn", "args": ["bottle"], "reason": "x"}"#,
        "Sure! The rover should put the bottle on the counter.",
    ] {
        let server = MockLlm::start(&["mock"], vec![answers(bad)]);
        let (r, events) = cafe(options(&server.url));
        let r = r.unwrap();
        assert!(r.success, "{bad}: {}", r.reason);
        let llm = r.llm.unwrap();
        assert_eq!(
            (llm.calls, llm.invalid_answers, llm.fallbacks),
            (4, 3, 1),
            "{bad}"
        );
        assert!(
            delegation_reasons(&events)
                .iter()
                .any(|r| r.contains("symbolic fallback")),
            "{bad}: {events:#?}"
        );
    }
    // An answer wrapped in prose and a code fence is still found.
    let fenced = format!("Here you go:\n```json\n{GOOD}\n```");
    let server = MockLlm::start(&["mock"], vec![answers(&fenced)]);
    let r = cafe(options(&server.url)).0.unwrap();
    assert_eq!(r.llm.unwrap().invalid_answers, 0);
}

#[test]
fn server_errors_are_retried_then_fall_back() {
    let server = MockLlm::start(
        &["mock"],
        vec![
            Reply::Status(500, "busy".into()),
            Reply::Status(503, "busy".into()),
            answers(GOOD),
        ],
    );
    let r = cafe(options(&server.url)).0.unwrap();
    let llm = r.llm.unwrap();
    assert_eq!(
        (llm.calls, llm.errors, llm.fallbacks),
        (2, 0, 0),
        "two retries, then the answers"
    );
    assert_eq!(server.chat_requests().len(), 4);

    let server = MockLlm::start(&["mock"], vec![Reply::Status(500, "down".into())]);
    let r = cafe(options(&server.url)).0.unwrap();
    assert!(r.success);
    let llm = r.llm.unwrap();
    assert_eq!(
        (llm.calls, llm.errors, llm.fallbacks),
        (0, 2, 2),
        "both questions fell back"
    );
}

/// A server that refuses `json_schema` (llama-cpp-python's answers HTTP
/// 500, naming `json_object`) is asked with `json_object`, one that refuses
/// that too without `response_format`: each refusal once, for the rest of
/// the run, and no answer is lost to it.
#[test]
fn a_server_that_refuses_the_schema_is_asked_with_json_object_then_plainly() {
    let server = MockLlm::start(
        &["mock"],
        vec![
            Reply::Status(
                500,
                r#"{"detail": "Input should be 'text' or 'json_object'"}"#.into(),
            ),
            Reply::Status(400, r#"{"error": "response_format is not supported"}"#.into()),
            answers(GOOD),
        ],
    );
    let r = cafe(options(&server.url)).0.unwrap();
    let llm = r.llm.unwrap();
    assert_eq!((llm.calls, llm.errors, llm.fallbacks), (2, 0, 0), "{llm:?}");
    let formats: Vec<serde_json::Value> = server
        .chat_requests()
        .iter()
        .map(|r| r["response_format"]["type"].clone())
        .collect();
    assert_eq!(
        formats,
        vec![
            serde_json::json!("json_schema"),
            serde_json::json!("json_object"),
            serde_json::Value::Null,
            serde_json::Value::Null
        ]
    );
}

/// The request bounds the answer (`max_tokens`) and its schema's only
/// choices are the listed ground actions (`anyOf` of `const`s), the robot
/// first; an answer
/// cut at the token limit is sent back saying so.
#[test]
fn answers_are_bounded_by_the_schema_and_a_cut_answer_is_named() {
    let server = MockLlm::start(
        &["mock"],
        vec![
            Reply::Truncated(r#"{"robot": "arm", "action": "PutOn", "args": ["bottle", "#.into()),
            Reply::Content(GOAL.into()),
            answers(GOOD),
        ],
    );
    let r = cafe(options(&server.url)).0.unwrap();
    let llm = r.llm.unwrap();
    assert_eq!(
        (llm.calls, llm.invalid_answers, llm.fallbacks),
        (3, 1, 0),
        "{llm:?}"
    );
    let reqs = server.chat_requests();
    assert_eq!(reqs[0]["max_tokens"], 256);
    // The choices are the ground actions the prompt lists, each whole:
    // the goal's only achiever here.
    let schema = &reqs[0]["response_format"]["json_schema"]["schema"];
    let choices = schema["anyOf"].as_array().expect("a choice per candidate");
    assert_eq!(choices.len(), 1, "{schema}");
    let choice = &choices[0]["properties"];
    let keys: Vec<&String> = choice.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["robot", "action", "args", "reason"], "the robot first");
    assert_eq!(
        (
            &choice["robot"]["const"],
            &choice["action"]["const"],
            &choice["args"]["const"]
        ),
        (
            &serde_json::json!("arm"),
            &serde_json::json!("PutOn"),
            &serde_json::json!(["bottle", "counter_spot"])
        )
    );
    assert_eq!(choice["reason"]["maxLength"], 200);
    let prompt = reqs[0]["messages"][0]["content"].as_str().unwrap();
    assert!(prompt.contains("- arm.PutOn(bottle, counter_spot)"), "{prompt}");
    // The second request carries the cut answer back with why.
    let back = reqs[1]["messages"].as_array().unwrap().last().unwrap()["content"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(back.contains("cut at the token limit"), "{back}");
}

#[test]
fn a_slow_reply_times_out_and_fail_mode_says_so() {
    let server = MockLlm::start(
        &["mock"],
        vec![Reply::Slow(Duration::from_millis(2500), GOOD.into())],
    );
    let mut o = options(&server.url);
    o.fallback = Fallback::Fail;
    let r = cafe(o).0.unwrap();
    assert!(!r.success);
    assert!(r.reason.contains("did not answer within 1500 ms"), "{}", r.reason);
    // A timeout is not retried (retries are for errors, which are quick).
    assert_eq!(server.chat_requests().len(), 1);
    // Not the words of an impossible task: the mission stopped because the
    // model gave nothing it could use.
    assert!(
        r.reason
            .starts_with("the mission stopped: no robot was chosen for goal on(bottle, counter_spot)")
            && r.reason.contains("--llm-fallback is fail"),
        "{}",
        r.reason
    );
}

/// A base URL without `/v1` (or any wrong path) gives a 404 that says
/// where OpenAI-compatible servers serve.
#[test]
fn a_wrong_base_url_is_named_with_the_v1_hint() {
    let server = MockLlm::start(&["mock"], vec![Reply::Status(404, "Not Found".into())]);
    let url = server.url.trim_end_matches("/v1").to_string();
    let mut o = options(&url);
    o.fallback = Fallback::Fail;
    let r = cafe(o).0.unwrap();
    assert!(!r.success);
    assert!(
        r.reason.contains("HTTP 404") && r.reason.contains("/v1"),
        "{}",
        r.reason
    );
}

#[test]
fn the_start_up_check_names_a_missing_model_or_server() {
    let server = MockLlm::start(&["llama3", "qwen2"], vec![Reply::Content(GOOD.into())]);
    let err = cafe(options(&server.url)).0.unwrap_err().to_string();
    assert!(
        err.contains("model `mock` is not served") && err.contains("llama3, qwen2"),
        "{err}"
    );
    let port = hbt_tests::free_port();
    let err = cafe(options(&format!("http://127.0.0.1:{port}/v1")))
        .0
        .unwrap_err()
        .to_string();
    assert!(err.contains("cannot reach the LLM server"), "{err}");
}

#[test]
fn a_recorded_run_replays_offline() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("llm.jsonl");
    let server = MockLlm::start(&["mock"], vec![answers(GOOD)]);
    let mut o = options(&server.url);
    o.record = Some(file.clone());
    let (live, live_events) = cafe(o);
    drop(server);
    let mut o = options("http://127.0.0.1:9/v1");
    o.replay = Some(file.clone());
    let (again, again_events) = cafe(o);
    let (live, again) = (live.unwrap(), again.unwrap());
    assert!(live.success && again.success);
    assert_eq!(live_events, again_events);
    assert_eq!(again.llm.unwrap().calls, 2);
    // A transcript that lacks the question: a clear error, not a guess.
    std::fs::write(&file, "").unwrap();
    let mut o = options("http://127.0.0.1:9/v1");
    o.replay = Some(file);
    o.fallback = Fallback::Fail;
    let r = cafe(o).0.unwrap();
    assert!(r.reason.contains("no recorded answer"), "{}", r.reason);
}

#[test]
fn an_instruction_becomes_checked_goal_conditions() {
    let goal = |g: &str| format!(r#"{{"goal": ["{g}"], "reason": "r"}}"#);
    let server = MockLlm::start(
        &["mock"],
        vec![
            // First an object that does not exist, then the right goal.
            Reply::Content(goal("on(bottle, counter_top)")),
            Reply::Content(goal("on(bottle, counter_spot)")),
            answers(GOOD),
        ],
    );
    let mut o = options(&server.url);
    o.instruction = Some("put the bottle on the counter spot".into());
    let r = cafe(o).0.unwrap();
    assert!(r.success, "{}", r.reason);
    assert_eq!(r.goal, vec!["on(bottle, counter_spot)".to_string()]);
    let llm = r.llm.unwrap();
    assert_eq!(llm.invalid_answers, 1);
    let feedback = server.chat_requests()[1]["messages"][2]["content"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(feedback.contains("`on(bottle, counter_top)`"), "{feedback}");
    let prompt = server.chat_requests()[0]["messages"][0]["content"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        prompt.contains("put the bottle on the counter spot") && prompt.contains("- on(item, place)"),
        "{prompt}"
    );
    // An example from another scene, no placeholders to copy, and the
    // facts a goal can name as the schema's choices.
    assert!(
        !prompt.contains("<predicate>") && !prompt.contains("<object>"),
        "{prompt}"
    );
    let schema = &server.chat_requests()[0]["response_format"]["json_schema"]["schema"];
    let choices = schema["properties"]["goal"]["items"]["enum"]
        .as_array()
        .expect("an enum of facts");
    assert!(
        choices.iter().any(|c| c == "on(bottle, counter_spot)"),
        "{schema}"
    );
    assert!(choices.iter().any(|c| c == "not on(bottle, human)"), "{schema}");
    assert!(
        prompt.contains("inside(mug, sink)")
            && !prompt.contains(&format!("[\"{}\"]", choices[0].as_str().unwrap())),
        "the example names none of this scene's facts: {prompt}"
    );

    // Nothing valid: the mission does not start, and says why.
    let server = MockLlm::start(&["mock"], vec![Reply::Content(goal("flying(bottle)"))]);
    let mut o = options(&server.url);
    o.instruction = Some("make the bottle fly".into());
    let err = cafe(o).0.unwrap_err().to_string();
    assert!(
        err.starts_with("the instruction gave no goal: 3 invalid answers")
            && err.contains("unknown predicate `flying`"),
        "{err}"
    );
}

#[test]
fn the_benchmark_runs_hbt_llm_and_records_each_run() {
    use hbt_bench::{BenchOptions, Method, paper::run_one};
    let suites = hbt_deploy::builtin::paper_suites().unwrap();
    let task = std::sync::Arc::new(
        suites[2]
            .iter()
            .find(|s| s.name.ends_with("/T2"))
            .unwrap()
            .clone(),
    );
    let mut opts = BenchOptions {
        methods: vec![],
        trials: 1,
        mcts: Default::default(),
        disturb: false,
        tasks: vec![],
        distributed: None,
        llm: None,
        optimal_budget: hbt_baselines::MAX_EXPANSIONS,
    };
    let r = run_one(&task, 0, Method::HbtLlm, &opts);
    assert!(r.note.starts_with("skipped: no LLM is configured"), "{}", r.note);
    // The model only says nonsense: every question falls back; the mission
    // is done, by the fallback, so it is no success of the model.
    let server = MockLlm::start(&["mock"], vec![Reply::Content("no idea".into())]);
    let dir = tempfile::tempdir().unwrap();
    let mut o = options(&server.url);
    o.record = Some(dir.path().to_path_buf());
    opts.llm = Some(o);
    let r = run_one(&task, 0, Method::HbtLlm, &opts);
    assert!(!r.success, "{}", r.note);
    assert!(r.note.contains("not the model's success"), "{}", r.note);
    let llm = r.llm.unwrap();
    assert!(
        llm.fallbacks >= 1 && llm.invalid_answers == 3 * llm.fallbacks,
        "{llm:?}"
    );
    assert!(
        dir.path()
            .join(format!("{}_{}_t0.jsonl", r.scenario, r.task))
            .exists()
    );
    // LLM-MCTS with the same nonsense: every decision step is searched
    // without a prior, each counted as a fallback.
    opts.mcts.rollouts = 40;
    let r = run_one(&task, 0, Method::LlmMcts, &opts);
    let llm = r.llm.unwrap();
    assert!(
        llm.fallbacks >= 1 && llm.invalid_answers == 3 * llm.fallbacks,
        "{llm:?}"
    );
    opts.llm = None;
    let skipped = run_one(&task, 0, Method::LlmMcts, &opts);
    assert!(
        skipped.note.starts_with("skipped: no LLM is configured"),
        "{}",
        skipped.note
    );
}

#[test]
fn llm_mcts_asks_once_per_decision_step_and_follows_the_choice() {
    use hbt_bench::{BenchOptions, Method, paper::run_one};
    let suites = hbt_deploy::builtin::paper_suites().unwrap();
    let task = std::sync::Arc::new(
        suites[0]
            .iter()
            .find(|s| s.name.ends_with("/T4"))
            .unwrap()
            .clone(),
    );
    let server = MockLlm::start(
        &["mock"],
        vec![Reply::Content(r#"{"choice": 0, "reason": "first"}"#.into())],
    );
    let opts = BenchOptions {
        methods: vec![],
        trials: 1,
        mcts: hbt_baselines::MctsConfig {
            rollouts: 60,
            ..Default::default()
        },
        disturb: false,
        tasks: vec![],
        distributed: None,
        llm: Some(options(&server.url)),
        optimal_budget: hbt_baselines::MAX_EXPANSIONS,
    };
    let a = run_one(&task, 0, Method::LlmMcts, &opts);
    let llm = a.llm.clone().unwrap();
    assert_eq!(llm.fallbacks, 0, "{llm:?}");
    assert_eq!(llm.calls as usize, server.chat_requests().len());
    let prompt = server.chat_requests()[0]["messages"][0]["content"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        prompt.contains("# The candidate moves") && prompt.contains("0: "),
        "{prompt}"
    );
    // The same seed and the same answers: the same run.
    let b = run_one(&task, 0, Method::LlmMcts, &opts);
    assert_eq!((a.success, a.ticks, a.actions), (b.success, b.ticks, b.actions));
}

/// `hbt run cafe` (one process per role) on the model at `url`, with
/// `extra` flags: asserts it exits 0 and returns its `--json` summary.
fn distributed_cafe(url: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["run", "cafe", "--json", "-q", "--llm", url, "--llm-model", "mock"];
    args.extend_from_slice(extra);
    hbt_tests::run_json(&args)
}

#[test]
fn the_distributed_run_passes_the_llm_to_the_coordinator_process() {
    let server = MockLlm::start(&["mock"], vec![answers(GOOD)]);
    let v = distributed_cafe(&server.url, &[]);
    assert_eq!(
        server.chat_requests().len(),
        2,
        "the goal's question and the rover's"
    );
    // The coordinator process's LLM counters reach the run's summary.
    assert_eq!(v["llm"]["calls"], 2, "{v}");
    assert_eq!(v["llm"]["fallbacks"], 0, "{v}");
    assert_eq!(v["llm"]["prompt_tokens"], 200, "{v}");
}

#[test]
fn a_model_slower_than_the_timeout_does_not_end_a_distributed_run() {
    // Every answer takes 1.2 s; the processes give up on a silent peer
    // after 400 ms (the sim) or 1.2 s (the robots). Alex asks the model off
    // its loop and tells the sim it is deciding, which tells the robots:
    // the run waits for the model instead of ending for a silence.
    let server = MockLlm::start(
        &["mock"],
        vec![Reply::Slow(Duration::from_millis(1200), GOOD.into())],
    );
    let t0 = std::time::Instant::now();
    let v = distributed_cafe(&server.url, &["--timeout-ms", "400"]);
    assert_eq!(v["success"], true, "{v}");
    let asked = server.chat_requests().len();
    assert!(asked >= 2, "the model was asked: {asked}");
    assert!(
        t0.elapsed() >= Duration::from_millis(1200) * asked as u32,
        "each of the {asked} answers took 1.2 s, three times the timeout"
    );
}

#[test]
fn a_distributed_run_takes_its_goal_from_the_instruction() {
    // The launcher asks for the goal once and hands it to every role.
    let goal = r#"{"goal": ["on(bottle, counter)"], "reason": "the counter's edge is where it goes"}"#;
    let server = MockLlm::start(&["mock"], vec![Reply::Content(goal.into()), answers(GOOD)]);
    let v = distributed_cafe(
        &server.url,
        &["--instruction", "put the bottle on the counter's edge"],
    );
    assert_eq!(v["success"], true, "{v}");
    assert_eq!(v["goal"], serde_json::json!(["on(bottle, counter)"]), "{v}");
    let first = server.chat_requests()[0]["messages"][0]["content"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(first.contains("put the bottle on the counter's edge"), "{first}");
}

#[test]
fn the_instructions_bench_scores_each_goal_and_checks_its_mission() {
    let goal = |g: &str| format!(r#"{{"goal": ["{g}"], "reason": "r"}}"#);
    let server = MockLlm::start(
        &["mock"],
        vec![Reply::ByPrompt(vec![
            ("Pick up the remote.".into(), goal("holding(dog, remote)")),
            ("Pick up the apple.".into(), goal("holding(dog, cup)")),
            (
                "Put the book on the bed.".into(),
                r#"{"goal": ["on(book, bed)", "not on(book, bed)"], "reason": "r"}"#.into(),
            ),
            // The error sent back for it: the same answer again.
            (
                "cannot both hold".into(),
                r#"{"goal": ["on(book, bed)", "not on(book, bed)"], "reason": "r"}"#.into(),
            ),
            // The fridge's instruction, and every answer sent back: no JSON.
            ("".into(), "the fridge, I think".into()),
        ])],
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let url = server.url.clone();
    let o = hbt_tests::hbt_ok(&[
        "bench",
        "instructions",
        "s1",
        "--limit",
        "4",
        "--llm",
        &url,
        "--llm-model",
        "mock",
        "--llm-timeout-ms",
        "2000",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let runs = hbt_tests::read_json(&out.join("records.json"));
    let runs = runs.as_array().unwrap();
    assert_eq!(runs.len(), 4, "{stdout}");
    let (t1, t2, t3, t4) = (&runs[0], &runs[1], &runs[2], &runs[3]);
    assert_eq!(
        (t1["exact"].as_bool(), t1["f1"].as_f64()),
        (Some(true), Some(1.0))
    );
    assert_eq!(t1["mission_meets_truth"], serde_json::json!(true));
    assert_eq!(
        (t2["exact"].as_bool(), t2["recall"].as_f64()),
        (Some(false), Some(0.0))
    );
    assert_eq!(t2["mission_meets_truth"], serde_json::json!(false), "{t2}");
    assert!(
        t2["mission_note"]
            .as_str()
            .unwrap()
            .contains("holding(dog, apple)"),
        "{t2}"
    );
    assert!(t3["invalid"].is_string(), "{t3}");
    assert_eq!(t3["invalid_answers"], 3, "{t3}");
    assert_eq!(t3["mission_meets_truth"], serde_json::Value::Null);
    // A fact and its negation: no goal, said so.
    assert!(
        t4["invalid"].as_str().unwrap().contains("cannot both hold"),
        "{t4}"
    );
    let s = hbt_tests::read_json(&out.join("summary.json"));
    assert_eq!(
        (
            &s["exact"],
            &s["invalid"],
            &s["missions"],
            &s["missions_meet_truth"]
        ),
        (
            &serde_json::json!(1),
            &serde_json::json!(2),
            &serde_json::json!(2),
            &serde_json::json!(1)
        ),
        "{s}"
    );
    assert!(stdout.contains("4 tasks: 1 exact"), "{stdout}");
}

#[test]
fn a_scene_too_large_to_list_gets_its_objects_spelled_out() {
    // 70 items on 70 more places: more goal facts than the schema lists.
    let items: Vec<String> = (0..70).map(|i| format!("box{i}")).collect();
    let places: Vec<String> = (0..70).map(|i| format!("shelf{i}")).collect();
    let text = hbt_tests::shipped("cafe").replace(
        "\"bottle - item\",",
        &format!(
            "\"bottle {} - item\", \"{} - place\",",
            items.join(" "),
            places.join(" ")
        ),
    );
    let (_dir, s) = hbt_tests::load_variant(&text);
    let s = s.unwrap();
    let goal = |g: &str| format!(r#"{{"goal": ["{g}"], "reason": "r"}}"#);
    let server = MockLlm::start(
        &["mock"],
        vec![
            Reply::Content(goal("inside(mug, sink)")),
            Reply::Content(goal("on(box3, shelf7)")),
        ],
    );
    let mut state = s.domain.empty_set();
    for a in &s.init {
        state.insert(a);
    }
    let planner =
        std::sync::Arc::new(hbt_planning::Planner::with_statics(s.domain.clone(), &s.init).unwrap());
    let mut r = options(&server.url).reasoner(planner).unwrap();
    let g = r.goals_from_instruction(&state, "put box 3 on shelf 7").unwrap();
    assert_eq!(s.domain.fmt_lit(&g[0]), "on(box3, shelf7)");
    let reqs = server.chat_requests();
    let item = &reqs[0]["response_format"]["json_schema"]["schema"]["properties"]["goal"]["items"];
    assert!(item["enum"].is_null(), "{item}");
    let pattern = item["pattern"].as_str().expect("a pattern");
    assert!(
        pattern.starts_with("^(not )?(")
            && pattern.contains("on\\((")
            && pattern.contains("|box69)")
            && pattern.contains("|shelf69|"),
        "{pattern}"
    );
    // What the pattern would not let through is refused by the check too.
    let feedback = reqs[1]["messages"][2]["content"].as_str().unwrap();
    assert!(
        feedback.contains("unknown predicate `inside`") || feedback.contains("`inside(mug, sink)`"),
        "{feedback}"
    );
}
