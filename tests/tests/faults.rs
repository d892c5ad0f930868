//! Faults survived end to end: every role its own `hbt` process over Zenoh
//! on loopback, processes killed with SIGKILL mid-mission. The lock-step
//! clock is paced (`--pace-ms`) so that there is a mission left to break,
//! and every wait is bounded.

use hbt_protocol::{Domain, Event};
use hbt_tests::log::{Record, Records};
use hbt_tests::{Finished, Processes, free_port, scenarios_dir, write_variant};
use std::sync::Arc;
use std::time::Duration;

/// The arguments of one role of a mission started by hand: the sim is the
/// router, the rest dial it.
struct Mission {
    scenario: String,
    domain: Arc<Domain>,
    name: String,
    endpoint: String,
    grace_ms: u64,
    /// Given to every role (e.g. `--realtime`).
    extra: Vec<String>,
}

impl Mission {
    fn new(scenario: &str, name: &str, grace_ms: u64) -> Mission {
        Mission {
            scenario: scenario.to_string(),
            domain: hbt_deploy::builtin::load(scenario)
                .expect("the scenario loads")
                .domain,
            name: name.to_string(),
            endpoint: format!("tcp/127.0.0.1:{}", free_port()),
            grace_ms,
            extra: Vec::new(),
        }
    }

    fn common(&self) -> Vec<String> {
        [
            self.scenario.as_str(),
            "--mission",
            &self.name,
            "--timeout-ms",
            "10000",
            "--grace-ms",
            &self.grace_ms.to_string(),
        ]
        .iter()
        .map(|s| s.to_string())
        .chain(self.extra.iter().cloned())
        .collect()
    }

    fn sim(&self, p: &mut Processes, pace_ms: u64) {
        let mut args: Vec<String> = vec!["sim".into()];
        args.extend(self.common());
        args.extend(
            [
                "--mode",
                "router",
                "--listen",
                &self.endpoint,
                "--pace-ms",
                &pace_ms.to_string(),
            ]
            .map(String::from),
        );
        spawn(p, "sim", &args);
    }

    fn role(&self, p: &mut Processes, label: &str, role: &[&str]) {
        let mut args: Vec<String> = role.iter().map(|s| s.to_string()).collect();
        args.extend(self.common());
        args.extend(["--connect".to_string(), self.endpoint.clone()]);
        spawn(p, label, &args);
    }

    fn agent(&self, p: &mut Processes, label: &str, robot: &str) {
        self.role(p, label, &["agent", "--robot", robot]);
    }

    /// The sim (a tick every `pace_ms` at least), Alex, and one agent per
    /// robot, each labelled with its robot's name.
    fn start(&self, pace_ms: u64, robots: &[&str]) -> Processes {
        let mut p = Processes::new();
        self.sim(&mut p, pace_ms);
        self.role(&mut p, "alex", &["coordinator"]);
        for r in robots {
            self.agent(&mut p, r, r);
        }
        p
    }
}

fn spawn(p: &mut Processes, label: &str, args: &[String]) {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    p.spawn(label, &args);
}

fn cafe() -> String {
    scenarios_dir().join("cafe.toml").display().to_string()
}

/// The helper of a delegation of `condition` from `requester` that this
/// record carries, by name.
fn helper_of(d: &Domain, r: &Record, requester: &str, condition: &str) -> Option<String> {
    let (q, helper, c) = r.delegation(d)?;
    (q == requester && c == condition).then_some(helper)
}

/// The helpers of every delegation of `condition` from `requester`, in order.
fn helpers(d: &Domain, log: &[Record], requester: &str, condition: &str) -> Vec<String> {
    log.iter()
        .filter_map(|r| helper_of(d, r, requester, condition))
        .collect()
}

/// Waits for Alex's delegation of the bottle and returns the helper's name.
fn delegated_helper(m: &Mission, p: &Processes) -> String {
    let d = &m.domain;
    let found = |r: &Record| helper_of(d, r, "arm", "on(bottle, counter)").is_some();
    assert!(
        p.wait_for("alex", Duration::from_secs(30), found),
        "no delegation: {}",
        p.stdout("alex")
    );
    helpers(d, &p.records("alex"), "arm", "on(bottle, counter)").remove(0)
}

/// Whether a mission event in `log` completed `action` (`robot.Action(args)`).
fn did(m: &Mission, f: &Finished, action: &str) -> bool {
    f.log().did(&m.domain, action)
}

/// The sim's output, once it says the mission succeeded.
fn succeeded(out: &[hbt_tests::Finished]) -> &hbt_tests::Finished {
    let sim = by_label(out, "sim");
    assert_eq!(
        sim.code,
        Some(0),
        "the mission succeeds: {}\n{}",
        sim.stdout,
        sim.stderr
    );
    sim
}

fn by_label<'a>(out: &'a [hbt_tests::Finished], label: &str) -> &'a hbt_tests::Finished {
    out.iter().find(|f| f.label == label).unwrap()
}

/// Runs the café with two rovers, kills the one Alex gave the bottle to,
/// and checks that the sim called it lost, the work went to the other rover
/// after that, and the mission succeeded. Returns the dead helper's name and
/// every process's output.
fn the_other_rover_takes_over(m: &Mission, pace_ms: u64) -> (String, Vec<hbt_tests::Finished>) {
    let mut p = m.start(pace_ms, &["arm", "rover", "rover2"]);
    let helper = delegated_helper(m, &p);
    p.kill(&helper);
    let other = if helper == "rover" { "rover2" } else { "rover" };
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert!(sim.log().has("robot_given_up", Some(&helper)), "{}", sim.stdout);
    assert!(did(m, sim, "arm.PutOn(bottle, counter_spot)"), "{}", sim.stdout);
    let d = &m.domain;
    let alex = by_label(&out, "alex").log();
    let lost = alex
        .iter()
        .position(|r| match r.event() {
            Some(Event::RobotLost {
                robot, redelegated, ..
            }) => {
                d.robots[robot.index()].name == helper
                    && redelegated.iter().any(|c| d.fmt_lit(c) == "on(bottle, counter)")
            }
            _ => false,
        })
        .unwrap_or_else(|| panic!("{helper} is lost and its work back in the queue: {alex:?}"));
    assert_eq!(
        helpers(d, &alex[lost..], "arm", "on(bottle, counter)"),
        vec![other.to_string()],
        "the work went to {other} after the loss"
    );
    for f in out.iter().filter(|f| f.label != helper) {
        assert_eq!(f.code, Some(0), "{}: {}", f.label, f.stderr);
    }
    (helper, out)
}

#[test]
fn a_dead_helper_is_lost_and_another_robot_takes_over() {
    let (_dir, file) = write_variant(hbt_tests::TWO_ROVERS);
    let m = Mission::new(file.to_str().unwrap(), "helperdies", 1000);
    let (helper, out) = the_other_rover_takes_over(&m, 300);
    let sim = by_label(&out, "sim");
    assert!(sim.log().has("robot_gone", Some(&helper)), "{}", sim.stdout);
}

#[test]
fn a_dead_helper_nobody_can_replace_ends_the_mission_with_the_reason() {
    let m = Mission::new(&cafe(), "onlyhelper", 1000);
    let mut p = m.start(300, &["arm", "rover"]);
    assert_eq!(delegated_helper(&m, &p), "rover");
    p.kill("rover");
    let out = p.wait(Duration::from_secs(60));
    let sim = by_label(&out, "sim");
    assert_eq!(
        sim.code,
        Some(1),
        "the mission fails: {}\n{}",
        sim.stdout,
        sim.stderr
    );
    let log = sim.log();
    let end = log.of_kind("mission_ended");
    let reason = end.first().and_then(|r| r.str("reason")).unwrap_or("");
    assert!(
        reason.starts_with("this task cannot be completed: arm needs on(bottle, counter)")
            && reason.contains("(lost: rover)"),
        "the reason names the need and the lost robot: {}",
        sim.stdout
    );
    let alex = by_label(&out, "alex");
    assert!(
        alex.log()
            .events()
            .iter()
            .any(|e| matches!(e, Event::RobotLost { robot, .. } if robot.0 == 1)),
        "{}",
        alex.stdout
    );
    assert_eq!(alex.code, Some(0), "{}", alex.stderr);
    assert_eq!(by_label(&out, "arm").code, Some(0));
}

#[test]
fn a_restarted_robot_fetches_its_tree_and_the_mission_completes() {
    let m = Mission::new(&cafe(), "restart", 5000);
    let mut p = m.start(300, &["arm", "rover"]);
    assert_eq!(delegated_helper(&m, &p), "rover");
    p.kill("rover");
    m.agent(&mut p, "rover again", "rover");
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    let log = sim.log();
    assert!(log.has("robot_gone", Some("rover")), "{}", sim.stdout);
    let rejoined = log.of_kind("rejoined");
    assert!(
        rejoined
            .iter()
            .any(|r| r.subject() == Some("rover") && r.message().contains("(epoch 1)")),
        "{}",
        sim.stdout
    );
    assert!(
        !log.has("robot_given_up", None),
        "back within the grace period: {}",
        sim.stdout
    );
    let again = by_label(&out, "rover again");
    assert_eq!(again.code, Some(0), "{}", again.stderr);
    assert!(again.log().has("rejoined", Some("rover")), "{}", again.stdout);
    // The delegated subtree came back with the tree: the restarted rover did
    // the work, no patch was refused (none lost, none applied twice).
    assert!(did(&m, sim, "rover.PutOn(bottle, counter)"), "{}", sim.stdout);
    assert_no_patch_refused(&out);
}

#[test]
fn a_dead_sim_is_noticed_within_the_grace_period() {
    let m = Mission::new(&cafe(), "simdies", 1000);
    let mut p = m.start(500, &["arm", "rover"]);
    assert!(
        p.wait_for("sim", Duration::from_secs(30), |r| r
            .event()
            .is_some_and(|e| e.tick() >= 1)),
        "{}",
        p.stdout("sim")
    );
    p.kill("sim");
    // Everyone else says so and stops (bounded: grace 1 s; the wait fails
    // the test if anyone hangs).
    let out = p.wait(Duration::from_secs(20));
    for f in out.iter().filter(|f| f.label != "sim") {
        assert_eq!(f.code, Some(2), "{}: {}", f.label, f.stderr);
        assert!(f.log().has("sim_gone", None), "{}: {}", f.label, f.stdout);
        assert!(
            f.error().contains("the sim has been gone for 1s"),
            "{}: {}",
            f.label,
            f.stderr
        );
    }
}

/// Runs the café with the sim journaling to a folder (Alex is the router,
/// so that the sim can die), kills the sim once tick `kill_at` has begun,
/// starts it again on the same folder, and checks that it recovered and the
/// mission did the same actions at the same ticks as a run without a fault.
fn sim_restarts(m: &Mission, kill_at: u64) {
    let reference = reference_actions();
    let state = tempfile::tempdir().unwrap();
    let state_dir = state.path().to_str().unwrap().to_string();
    let mut p = Processes::new();
    let mut alex: Vec<String> = vec!["coordinator".into()];
    alex.extend(m.common());
    alex.extend(["--mode", "router", "--listen", &m.endpoint].map(String::from));
    spawn(&mut p, "alex", &alex);
    let sim = |p: &mut Processes, label: &str| {
        let mut args: Vec<String> = vec!["sim".into()];
        args.extend(m.common());
        args.extend(
            [
                "--connect",
                &m.endpoint,
                "--pace-ms",
                "300",
                "--state-dir",
                &state_dir,
            ]
            .map(String::from),
        );
        spawn(p, label, &args);
    };
    sim(&mut p, "sim before");
    m.agent(&mut p, "arm", "arm");
    m.agent(&mut p, "rover", "rover");
    assert!(
        p.wait_for("sim before", Duration::from_secs(30), |r| r
            .event()
            .is_some_and(|e| e.tick() >= kill_at)),
        "{}",
        p.stdout("sim before")
    );
    p.kill("sim before");
    let journal = state.path().join(format!("sim-{}.journal", m.name));
    assert!(journal.metadata().unwrap().len() > 0, "the journal is on disk");
    sim(&mut p, "sim");
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert!(sim.log().has("recovered", None), "{}", sim.stdout);
    for f in out.iter().filter(|f| f.label != "sim before") {
        assert_eq!(f.code, Some(0), "{}: {}\n{}", f.label, f.stdout, f.stderr);
    }
    for robot in ["arm", "rover"] {
        let log = by_label(&out, robot).log();
        assert!(
            log.has("sim_gone", None) && log.has("sim_back", None),
            "{robot}: {log:?}"
        );
    }
    // The two lives of the sim together: every action once, at its tick.
    let mut actions = action_events(&by_label(&out, "sim before").log());
    actions.extend(action_events(&sim.log()));
    assert_eq!(actions, reference, "the same actions at the same ticks");
    assert_no_patch_refused(&out);
}

#[test]
fn a_restarted_sim_continues_the_mission_from_its_journal() {
    // Once while the delegation is made, once while the arm finishes.
    for kill_at in [1, 4] {
        sim_restarts(
            &Mission::new(&cafe(), &format!("simrestarts{kill_at}"), 5000),
            kill_at,
        );
    }
}

/// The café's actions, run in process without faults: what a faulted run
/// must do too, at the same ticks.
fn reference_actions() -> Vec<Event> {
    in_process_actions("cafe")
}

/// The sim's action starts and ends of `scenario` run in process without
/// faults.
fn in_process_actions(scenario: &str) -> Vec<Event> {
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["run", scenario, "--in-process"])
        .env("HBT_LOG_FORMAT", "json")
        .output()
        .unwrap();
    assert!(out.status.success());
    let log = hbt_tests::log::records_among(&String::from_utf8_lossy(&out.stdout));
    let actions = action_events(&log);
    assert!(actions.len() >= 8, "{actions:?}");
    actions
}

/// No patch was refused anywhere: none lost (stale), none applied twice.
fn assert_no_patch_refused(out: &[hbt_tests::Finished]) {
    for f in out {
        assert!(!f.log().has("patch_refused", None), "{}: {}", f.label, f.stdout);
    }
}

/// The actions' starts and ends, with their ticks.
fn action_events(log: &[Record]) -> Vec<Event> {
    log.events()
        .into_iter()
        .filter(|e| matches!(e, Event::ActionStarted { .. } | Event::ActionFinished { .. }))
        .collect()
}

/// Runs the café with Alex journaling to a folder, kills Alex once it has
/// delegated the bottle, starts it again on the same folder, and checks that
/// it recovered, did not delegate twice, and the mission succeeded.
fn alex_restarts(m: &Mission, pace_ms: u64, compact_every: Option<&str>) -> Vec<hbt_tests::Finished> {
    let state = tempfile::tempdir().unwrap();
    let state_dir = state.path().to_str().unwrap();
    let mut p = Processes::new();
    m.sim(&mut p, pace_ms);
    let mut alex = vec!["coordinator", "--state-dir", state_dir];
    if let Some(n) = compact_every {
        alex.extend(["--compact-every", n]);
    }
    m.role(&mut p, "alex", &alex);
    m.agent(&mut p, "arm", "arm");
    m.agent(&mut p, "rover", "rover");
    assert_eq!(delegated_helper(m, &p), "rover");
    p.kill("alex");
    let journal = state.path().join(format!("alex-{}.journal", m.name));
    assert!(journal.metadata().unwrap().len() > 0, "the journal is on disk");
    m.role(&mut p, "alex again", &alex);
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert!(did(m, sim, "arm.PutOn(bottle, counter_spot)"), "{}", sim.stdout);
    if compact_every.is_some() {
        let first = by_label(&out, "alex");
        assert!(first.log().has("journal_compacted", None), "{}", first.stdout);
    }
    let log = sim.log();
    assert!(log.has("alex_gone", None), "{}", sim.stdout);
    assert!(log.has("alex_back", None), "{}", sim.stdout);
    let again = by_label(&out, "alex again");
    assert_eq!(again.code, Some(0), "{}", again.stderr);
    let log = again.log();
    assert!(log.has("recovered", None), "{}", again.stdout);
    assert!(
        helpers(&m.domain, &log, "arm", "on(bottle, counter)").is_empty(),
        "the delegation is not made twice: {}",
        again.stdout
    );
    out
}

/// [`alex_restarts`] on the café, paced, and the same actions at the same
/// ticks as a run without a fault.
fn alex_restarts_as_if_nothing_happened(name: &str, compact_every: Option<&str>) {
    let reference = reference_actions();
    let out = alex_restarts(&Mission::new(&cafe(), name, 5000), 300, compact_every);
    let sim = by_label(&out, "sim");
    assert_eq!(
        action_events(&sim.log()),
        reference,
        "the same actions at the same ticks"
    );
    assert_no_patch_refused(&out);
}

#[test]
fn a_restarted_alex_recovers_from_its_journal_and_the_mission_ends_as_it_would_have() {
    alex_restarts_as_if_nothing_happened("alexdies", None);
}

#[test]
fn a_restarted_alex_recovers_from_its_compacted_journal_and_the_mission_ends_as_it_would_have() {
    // Compacted at every answered tick once it holds 5 records.
    alex_restarts_as_if_nothing_happened("alexcompacts", Some("5"));
}

#[test]
fn a_restarted_alex_replays_the_rounds_of_a_tick_and_the_chain_of_helpers_goes_on() {
    // S3 T13: in the first tick the arm asks the dog for the parcel and the
    // letter, and the dog (acting on that at once) asks the drone for each:
    // further rounds of answers within the tick, journaled. Alex dies once
    // the last of them is out and recovers from the journal: the same
    // actions at the same ticks as in-process, no delegation made twice.
    let reference = in_process_actions("s3#T13");
    let m = Mission::new("s3#T13", "alexrounds", 5000);
    let state = tempfile::tempdir().unwrap();
    let state_dir = state.path().to_str().unwrap();
    let mut p = Processes::new();
    m.sim(&mut p, 300);
    m.role(&mut p, "alex", &["coordinator", "--state-dir", state_dir]);
    for r in ["dog", "drone", "arm"] {
        m.agent(&mut p, r, r);
    }
    let d = m.domain.clone();
    let last = |r: &Record| helper_of(&d, r, "dog", "on(letter, porch)").as_deref() == Some("drone");
    assert!(
        p.wait_for("alex", Duration::from_secs(30), last),
        "{}",
        p.stdout("alex")
    );
    assert!(
        p.records("alex")
            .iter()
            .filter(|r| last(r))
            .all(|r| r.tick() == Some(0)),
        "a further round of tick 0"
    );
    p.kill("alex");
    m.role(&mut p, "alex again", &["coordinator", "--state-dir", state_dir]);
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    let again = by_label(&out, "alex again");
    let log = again.log();
    assert!(log.has("recovered", None), "{}", again.stdout);
    assert!(!log.iter().any(last), "not delegated twice: {}", again.stdout);
    assert_eq!(
        action_events(&sim.log()),
        reference,
        "the same actions at the same ticks"
    );
    assert_no_patch_refused(&out);
}

/// Subscribes to every key of `mission` and publishes each message seen a
/// second time at once (a duplicate) and, every fifth one, a message seen
/// twenty before (stale), until the sim announces the end or `limit`
/// copies went out. Returns the number of copies sent.
async fn replay_everything(endpoint: &str, mission: &str, limit: usize) -> usize {
    let session = hbt_tests::zenoh_client(endpoint).await;
    let sub = session
        .declare_subscriber(format!("hbt/{mission}/**"))
        .await
        .unwrap();
    let end = format!("hbt/{mission}/sim/end");
    // Our own copies come back too: each (key, payload) is copied once.
    let mut seen = std::collections::HashSet::new();
    let mut history: Vec<(String, Vec<u8>)> = Vec::new();
    let mut sent = 0;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    while sent < limit {
        let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, sub.recv_async()).await else {
            break;
        };
        let key = sample.key_expr().as_str().to_string();
        if key == end {
            break;
        }
        let bytes = sample.payload().to_bytes().to_vec();
        if !seen.insert((key.clone(), bytes.clone())) {
            continue;
        }
        session.put(key.as_str(), bytes.clone()).await.unwrap();
        sent += 1;
        history.push((key, bytes));
        if history.len().is_multiple_of(5) && history.len() > 20 {
            let (k, b) = &history[history.len() - 21];
            session.put(k.as_str(), b.clone()).await.unwrap();
            sent += 1;
        }
    }
    session.close().await.unwrap();
    sent
}

#[test]
fn replayed_and_duplicate_messages_on_every_key_are_counted_and_dropped() {
    let reference = reference_actions();
    let m = Mission::new(&cafe(), "replayed", 1000);
    let p = m.start(100, &["arm", "rover"]);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let sent = rt.block_on(replay_everything(&m.endpoint, "replayed", 5000));
    assert!(sent > 50, "copies sent: {sent}");
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert_eq!(
        action_events(&sim.log()),
        reference,
        "the same actions at the same ticks"
    );
    // Each role counts what it dropped, per key.
    let dropped_on = |label: &str| -> Vec<String> {
        let f = by_label(&out, label);
        assert_eq!(f.code, Some(0), "{label}: {}", f.stderr);
        let log = f.log();
        let t = log.of_kind("traffic");
        let by_key = t
            .first()
            .and_then(|r| r.0.get("dropped_by_key"))
            .and_then(|v| v.as_object())
            .unwrap_or_else(|| panic!("{label} logged its traffic: {}", f.stdout));
        by_key.keys().cloned().collect()
    };
    let sim_t = dropped_on("sim");
    assert!(
        sim_t.contains(&"robot/arm/cmd".to_string()) && sim_t.contains(&"alex/done".to_string()),
        "{sim_t:?}"
    );
    let alex_t = dropped_on("alex");
    println!("copies sent: {sent}\n{sim_t:?}\n{alex_t:?}");
    assert!(
        alex_t.contains(&"robot/arm/report".to_string())
            && alex_t.contains(&"robot/rover/report".to_string()),
        "{alex_t:?}"
    );
    for r in ["arm", "rover"] {
        let t = dropped_on(r);
        assert!(t.contains(&format!("robot/{r}/tick")), "{t:?}");
    }
    // A patch that came twice was acknowledged twice and applied once.
    assert!(
        ["arm", "rover"]
            .iter()
            .any(|r| by_label(&out, r).log().has("patch_again", None)),
        "a patch came again"
    );
    assert_no_patch_refused(&out);
}

#[test]
fn late_acks_are_sent_again_and_the_copies_acknowledged_not_applied_twice() {
    let reference = reference_actions();
    let m = Mission::new(&cafe(), "lateacks", 1000);
    let mut p = Processes::new();
    m.sim(&mut p, 0);
    m.role(&mut p, "alex", &["coordinator"]);
    // The arm's first two acks are lost on the way.
    m.role(&mut p, "arm", &["agent", "--robot", "arm", "--drop-acks", "2"]);
    m.agent(&mut p, "rover", "rover");
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    let arm = by_label(&out, "arm").log();
    assert_eq!(arm.of_kind("ack_withheld").len(), 2, "{arm:?}");
    assert!(arm.has("patch_again", None), "{arm:?}");
    let alex = by_label(&out, "alex");
    assert!(alex.log().has("acks_late", None), "{}", alex.stdout);
    assert_eq!(
        action_events(&sim.log()),
        reference,
        "the same actions at the same ticks"
    );
    assert_no_patch_refused(&out);
}

#[test]
fn free_running_a_dead_helper_is_lost_and_another_robot_takes_over() {
    let (_dir, file) = write_variant(hbt_tests::TWO_ROVERS);
    let mut m = Mission::new(file.to_str().unwrap(), "freerunning", 1000);
    m.extra = ["--realtime", "--tick-ms", "150"].map(String::from).to_vec();
    let (_, out) = the_other_rover_takes_over(&m, 0);
    let sim = by_label(&out, "sim");
    assert!(
        !sim.log().has("clock_waits_for_return", None),
        "a free-running clock does not wait: {}",
        sim.stdout
    );
}

#[test]
fn a_robot_that_dies_while_the_task_is_initialized_is_left_out() {
    let (_dir, file) = write_variant(hbt_tests::TWO_ROVERS);
    let m = Mission::new(file.to_str().unwrap(), "diesatjoin", 1000);
    let mut p = Processes::new();
    m.sim(&mut p, 0);
    m.role(&mut p, "alex", &["coordinator"]);
    m.agent(&mut p, "arm", "arm");
    m.agent(&mut p, "rover", "rover");
    m.role(
        &mut p,
        "rover2",
        &["agent", "--robot", "rover2", "--crash-on-join"],
    );
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert!(sim.log().has("robot_given_up", Some("rover2")), "{}", sim.stdout);
    let alex = by_label(&out, "alex").log();
    assert!(alex.has("went_before_join", Some("rover2")), "{alex:?}");
    assert_eq!(
        helpers(&m.domain, &alex, "arm", "on(bottle, counter)"),
        vec!["rover".to_string()]
    );
    assert_eq!(by_label(&out, "rover2").code, Some(9));
}

#[test]
fn free_running_a_restarted_alex_recovers_and_the_mission_completes() {
    let mut m = Mission::new(&cafe(), "freealex", 5000);
    m.extra = ["--realtime", "--tick-ms", "150"].map(String::from).to_vec();
    // The clock ran on while Alex was down: what the robots reported then
    // is lost; Alex probes their trees and resyncs its copies.
    alex_restarts(&m, 0, None);
}

/// Publishes, on every robot's report, patch, tick and cmd key, messages
/// that decode but name a predicate the mission does not have (and a robot
/// index past the team), from the moment the arm's first report is seen
/// until the mission ends. Returns how many it sent.
async fn forge_out_of_domain(endpoint: &str, mission: &str) -> usize {
    use hbt_protocol::codec::encode;
    use hbt_protocol::message::{ActionCommand, ActionHandle, Commands, Message, PatchMsg};
    use hbt_protocol::{
        Atom, Literal, NodeId, NodeKind, ObjId, Patch, PatchId, PatchOp, PredId, RobotIdx, Subtree,
    };
    let session = hbt_tests::zenoh_client(endpoint).await;
    let sub = session
        .declare_subscriber(format!("hbt/{mission}/**"))
        .await
        .unwrap();
    let bad = Literal::pos(Atom::new(PredId(999), &[ObjId(0)]));
    let end = format!("hbt/{mission}/sim/end");
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    let mut sent = 0;
    while let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, sub.recv_async()).await {
        let key = sample.key_expr().as_str().to_string();
        if key == end {
            break;
        }
        if !key.ends_with("robot/arm/report") || sent >= 40 {
            continue;
        }
        let Ok(Message::Report(mut rep)) = hbt_protocol::codec::decode(&sample.payload().to_bytes()) else {
            continue;
        };
        rep.call_help.push(hbt_protocol::message::CallHelp {
            node: NodeId(1),
            condition: bad,
            ancestors: vec![],
        });
        let patch = Message::Patch(PatchMsg {
            robot: RobotIdx(1),
            patch: Patch {
                id: PatchId(0xbad),
                base_version: 0,
                ops: vec![PatchOp::Insert {
                    parent: NodeId::ROOT,
                    index: 0,
                    subtree: Subtree::leaf(NodeId(0xbad), NodeKind::Condition(bad)),
                }],
            },
            act_now: None,
        });
        let cmds = Message::Commands(Commands {
            robot: RobotIdx(7),
            tick: rep.tick,
            after_patch: false,
            batch: 0,
            cmds: vec![ActionCommand::Halt {
                robot: RobotIdx(7),
                handle: ActionHandle(1),
            }],
            embodied: vec![],
        });
        for (k, m) in [
            (
                format!("hbt/{mission}/robot/arm/report"),
                Message::Report(rep.clone()),
            ),
            (format!("hbt/{mission}/robot/rover/patch"), patch),
            (format!("hbt/{mission}/robot/arm/cmd"), cmds),
        ] {
            session.put(k.as_str(), encode(&m).unwrap()).await.unwrap();
            sent += 1;
        }
    }
    session.close().await.unwrap();
    sent
}

#[test]
fn messages_naming_what_the_mission_lacks_are_dropped_and_the_mission_goes_on() {
    let reference = reference_actions();
    let m = Mission::new(&cafe(), "forged", 1000);
    let p = m.start(100, &["arm", "rover"]);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let sent = rt.block_on(forge_out_of_domain(&m.endpoint, "forged"));
    assert!(sent >= 3, "forged messages sent: {sent}");
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert_eq!(
        action_events(&sim.log()),
        reference,
        "the same actions at the same ticks"
    );
    for (label, key) in [
        ("alex", "robot/arm/report"),
        ("rover", "robot/rover/patch"),
        ("sim", "robot/arm/cmd"),
    ] {
        let f = by_label(&out, label);
        assert_eq!(f.code, Some(0), "{label} ends well: {}", f.stderr);
        let key = format!("hbt/forged/{key}");
        assert!(
            f.log()
                .of_kind("message_refused")
                .iter()
                .any(|r| r.str("key") == Some(&key)
                    && r.str("reason")
                        .is_some_and(|w| w.starts_with("not valid for this mission"))),
            "{label} names the key and why: {}",
            f.stderr
        );
    }
}
