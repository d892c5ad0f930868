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

/// `hbt bench instructions` on the real model, S1's first three tasks: every
/// answer scored or counted invalid, nothing lost, and the transcript gives
/// the same figures offline. What the model gets right is printed, not
/// asserted (docs/llm.md has the whole bench).
#[test]
fn instructions_on_smollm2_are_scored_and_replay_to_the_same_figures() {
    let Some(server) = LlamaServer::start() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (rec, live, replay) = (
        dir.path().join("rec"),
        dir.path().join("live"),
        dir.path().join("replay"),
    );
    let bench = |extra: &[&str], out: &std::path::Path| {
        let mut args = vec![
            "bench",
            "instructions",
            "s1",
            "--limit",
            "3",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        hbt_tests::hbt_ok(&args)
    };
    let url = server.url.clone();
    bench(
        &[
            "--llm",
            &url,
            "--llm-model",
            "smollm2",
            "--llm-timeout-ms",
            "120000",
            "--llm-record",
            rec.to_str().unwrap(),
        ],
        &live,
    );
    drop(server);
    let runs = hbt_tests::read_json(&live.join("records.json"));
    let runs = runs.as_array().unwrap();
    assert_eq!(runs.len(), 3);
    for r in runs {
        let f1 = r["f1"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f1), "{r}");
        // A valid goal was run; none was dropped without a reason.
        assert_eq!(
            r["invalid"].is_null(),
            !r["answer"].as_array().unwrap().is_empty(),
            "{r}"
        );
        assert_eq!(r["invalid"].is_null(), !r["mission_meets_truth"].is_null(), "{r}");
    }
    let summary = hbt_tests::read_json(&live.join("summary.json"));
    eprintln!("smollm2 instructions, S1 T1-T3: {summary}");
    bench(&["--llm-replay", rec.to_str().unwrap()], &replay);
    // The same figures; latencies are the recorded ones, summed again
    // (floating point: compared to the microsecond).
    let rounded = |mut v: serde_json::Value| {
        fn walk(v: &mut serde_json::Value) {
            match v {
                serde_json::Value::Object(m) => {
                    for (k, x) in m.iter_mut() {
                        if k.contains("latency") {
                            *x = serde_json::json!((x.as_f64().unwrap_or(0.0) * 1000.0).round() as i64);
                        } else {
                            walk(x);
                        }
                    }
                }
                serde_json::Value::Array(a) => a.iter_mut().for_each(walk),
                _ => {}
            }
        }
        walk(&mut v);
        v
    };
    for f in ["summary.json", "records.json"] {
        assert_eq!(
            rounded(hbt_tests::read_json(&replay.join(f))),
            rounded(hbt_tests::read_json(&live.join(f))),
            "{f}"
        );
    }
}
