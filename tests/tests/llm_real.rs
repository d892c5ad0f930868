//! Alex on a real model: llama.cpp's `llama-server` serving SmolLM2-135M,
//! both built from PyPI by `deploy/llm/real-model.sh build` (which .ci/run
//! runs) into `$HBT_LLAMA_DIR`. The test starts the server on loopback and
//! ends it.
//!
//! It asserts what holds for any model, however small: the mission ends in
//! success (an invalid answer goes back, then the symbolic reasoner
//! decides), every delegation is a ground action of the helper's own
//! library that achieves the failed condition, no patch is refused, the
//! counters add up against the transcript, and the transcript replays to the
//! same run offline. How often the model itself decided is a figure, printed
//! here and reported by `deploy/llm/real-model.sh bench`, not asserted.

use hbt_deploy::mission::{LlmOptions, MissionResult};
use hbt_llm::LlmConfig;
use hbt_planning::Planner;
use hbt_protocol::Event;
use hbt_tests::real_llm::LlamaServer;
use std::time::Duration;

fn options(url: &str) -> LlmOptions {
    let mut config = LlmConfig::new(url, "smollm2");
    // A cold CPU and two cores: a question may take seconds.
    config.timeout = Duration::from_secs(120);
    hbt_tests::llm_options(config)
}

fn cafe(llm: LlmOptions) -> (MissionResult, Vec<Event>) {
    let (r, events) = hbt_tests::cafe_with_llm(llm);
    (r.expect("the café runs"), events)
}

#[test]
fn the_cafe_on_smollm2_keeps_every_rule_and_replays() {
    let Some(server) = LlamaServer::start() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let transcript = dir.path().join("smollm2.jsonl");
    let mut o = options(&server.url);
    o.record = Some(transcript.clone());
    let (live, events) = cafe(o);
    drop(server);

    assert!(live.success, "{}", live.reason);
    let stats = live.llm.clone().expect("the LLM's counters");
    eprintln!(
        "smollm2 café: {} questions, {} decided by the model, {} fallbacks, {} calls, {} invalid, {} errors, {:.0} ms per call",
        live.reasoner_calls,
        live.reasoner_calls.saturating_sub(stats.fallbacks),
        stats.fallbacks,
        stats.calls,
        stats.invalid_answers,
        stats.errors,
        stats.latency_ms / stats.calls.max(1) as f64,
    );

    // Every delegation is one of the helper's own actions that makes the
    // failed condition true, whoever decided it.
    let scenario = hbt_deploy::builtin::load("cafe").unwrap();
    let domain = &scenario.domain;
    let planner = Planner::with_statics(domain.clone(), &scenario.init).unwrap();
    let mut delegations = 0;
    for e in &events {
        match e {
            Event::Delegated {
                condition, action, ..
            } => {
                delegations += 1;
                let what = domain.fmt_action(action);
                domain
                    .check_action(action)
                    .unwrap_or_else(|e| panic!("{what}: {e}"));
                assert!(
                    planner.achievers(condition).iter().any(|op| op.action == *action),
                    "{what} does not achieve {}",
                    domain.fmt_lit(condition)
                );
            }
            Event::PatchRefused { error, .. } => panic!("a patch was refused: {error}"),
            _ => {}
        }
    }
    assert_eq!(delegations as u64, live.delegations);

    // The counters against the transcript: one line a request, each a reply
    // or an error; the model's answers that were used or sent back, and the
    // questions it left to the fallback, account for every question.
    let lines = std::fs::read_to_string(&transcript).unwrap();
    let exchanges: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(exchanges.len() as u64, stats.calls + stats.errors);
    let errors = exchanges.iter().filter(|x| !x["error"].is_null()).count() as u64;
    assert_eq!(errors, stats.errors);
    assert!(stats.fallbacks <= live.reasoner_calls);
    assert!(stats.prompt_tokens > 0 && stats.completion_tokens > 0);

    // Offline, from the transcript: the same run.
    let mut o = options("http://127.0.0.1:9/v1");
    o.replay = Some(transcript);
    let (again, again_events) = cafe(o);
    assert_eq!(events, again_events);
    assert_eq!(again.completed, live.completed);
    let again_stats = again.llm.unwrap();
    assert_eq!(
        (
            again_stats.calls,
            again_stats.invalid_answers,
            again_stats.fallbacks
        ),
        (stats.calls, stats.invalid_answers, stats.fallbacks)
    );
}
