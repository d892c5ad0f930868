//! Faults survived end to end: every role its own `hbt` process over Zenoh
//! on loopback, processes killed with SIGKILL mid-mission. The lock-step
//! clock is paced (`--pace-ms`) so that there is a mission left to break,
//! and every wait is bounded.

use hbt_tests::{Processes, free_port, scenarios_dir, write_variant};

use std::time::Duration;

/// The arguments of one role of a mission started by hand: the sim is the
/// router, the rest dial it.
struct Mission {
    scenario: String,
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

/// Waits for Alex's delegation of the bottle and returns the helper's name.
fn delegated_helper(p: &Processes) -> String {
    assert!(
        p.wait_for(
            "alex",
            "delegated on(bottle, counter) from arm to ",
            Duration::from_secs(30)
        ),
        "no delegation: {}",
        p.stdout("alex")
    );
    let out = p.stdout("alex");
    let line = out
        .lines()
        .find(|l| l.contains("delegated on(bottle, counter) from arm to "))
        .unwrap();
    let rest = line.split(" from arm to ").nth(1).unwrap();
    rest.split(':').next().unwrap().to_string()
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
    let helper = delegated_helper(&p);
    p.kill(&helper);
    let other = if helper == "rover" { "rover2" } else { "rover" };
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert!(
        sim.stdout
            .contains(&format!("{helper} has been gone for 1s: lost")),
        "{}",
        sim.stdout
    );
    assert!(
        sim.stdout.contains("sim: done arm.PutOn(bottle, counter_spot)"),
        "{}",
        sim.stdout
    );
    let alex = by_label(&out, "alex");
    let after_loss = alex
        .stdout
        .split(&format!(
            "alex: {helper} is lost; on(bottle, counter) back to the failure queue"
        ))
        .nth(1)
        .unwrap_or_else(|| panic!("{}", alex.stdout));
    assert!(
        after_loss.contains(&format!("delegated on(bottle, counter) from arm to {other}")),
        "the work went to {other} after the loss: {}",
        alex.stdout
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
    assert!(
        sim.stdout
            .contains(&format!("{helper}'s liveliness token is gone")),
        "{}",
        sim.stdout
    );
}

#[test]
fn a_dead_helper_nobody_can_replace_ends_the_mission_with_the_reason() {
    let m = Mission::new(&cafe(), "onlyhelper", 1000);
    let mut p = m.start(300, &["arm", "rover"]);
    assert_eq!(delegated_helper(&p), "rover");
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
    assert!(
        sim.stdout.contains(
            "sim: the mission failed: this task cannot be completed: arm needs on(bottle, counter)"
        ) && sim.stdout.contains("(lost: rover)"),
        "the reason names the need and the lost robot: {}",
        sim.stdout
    );
    let alex = by_label(&out, "alex");
    assert!(alex.stdout.contains("alex: rover is lost"), "{}", alex.stdout);
    assert_eq!(alex.code, Some(0), "{}", alex.stderr);
    assert_eq!(by_label(&out, "arm").code, Some(0));
}

#[test]
fn a_restarted_robot_fetches_its_tree_and_the_mission_completes() {
    let m = Mission::new(&cafe(), "restart", 5000);
    let mut p = m.start(300, &["arm", "rover"]);
    assert_eq!(delegated_helper(&p), "rover");
    p.kill("rover");
    m.agent(&mut p, "rover again", "rover");
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert!(sim.stdout.contains("sim: tick"), "{}", sim.stdout);
    assert!(
        sim.stdout.contains("rover is back: joined again (epoch 1)"),
        "{}",
        sim.stdout
    );
    assert!(
        !sim.stdout.contains("lost (Alex"),
        "back within the grace period: {}",
        sim.stdout
    );
    let again = by_label(&out, "rover again");
    assert_eq!(again.code, Some(0), "{}", again.stderr);
    assert!(
        again
            .stdout
            .contains("rover: joined again (epoch 1), tree version"),
        "{}",
        again.stdout
    );
    // The delegated subtree came back with the tree: the restarted rover did
    // the work, no patch was refused (none lost, none applied twice).
    assert!(
        sim.stdout.contains("sim: done rover.PutOn(bottle, counter)"),
        "{}",
        sim.stdout
    );
    assert_no_patch_refused(&out);
}

#[test]
fn a_dead_sim_is_noticed_within_the_grace_period() {
    let m = Mission::new(&cafe(), "simdies", 1000);
    let mut p = m.start(500, &["arm", "rover"]);
    assert!(
        p.wait_for("sim", "[t=1]", Duration::from_secs(30)),
        "{}",
        p.stdout("sim")
    );
    p.kill("sim");
    // Everyone else says so and stops (bounded: grace 1 s; the wait fails
    // the test if anyone hangs).
    let out = p.wait(Duration::from_secs(20));
    for f in out.iter().filter(|f| f.label != "sim") {
        assert_eq!(f.code, Some(2), "{}: {}", f.label, f.stderr);
        assert!(
            f.stderr.contains("the sim has been gone for 1s"),
            "{}: {}",
            f.label,
            f.stderr
        );
    }
}

/// The café's actions, run in process without faults: what a faulted run
/// must do too, at the same ticks.
fn reference_actions() -> Vec<String> {
    in_process_actions("cafe")
}

/// The sim's action lines of `scenario` run in process without faults.
fn in_process_actions(scenario: &str) -> Vec<String> {
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["run", scenario, "--in-process"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let lines = action_lines(&String::from_utf8_lossy(&out.stdout));
    assert!(lines.len() >= 8, "{lines:?}");
    lines
}

/// No patch was refused anywhere: none lost (stale), none applied twice.
fn assert_no_patch_refused(out: &[hbt_tests::Finished]) {
    for f in out {
        assert!(!f.stdout.contains("patch refused"), "{}: {}", f.label, f.stdout);
    }
}

/// The sim's start and done lines, without the tick numbers' context.
fn action_lines(out: &str) -> Vec<String> {
    out.lines()
        .filter(|l| l.contains("] sim: start ") || l.contains("] sim: done "))
        .map(String::from)
        .collect()
}

/// Runs the café with Alex journaling to a folder, kills Alex once it has
/// delegated the bottle, starts it again on the same folder, and checks that
/// it recovered, did not delegate twice, and the mission succeeded.
fn alex_restarts(m: &Mission, pace_ms: u64) -> Vec<hbt_tests::Finished> {
    let state = tempfile::tempdir().unwrap();
    let state_dir = state.path().to_str().unwrap();
    let mut p = Processes::new();
    m.sim(&mut p, pace_ms);
    m.role(&mut p, "alex", &["coordinator", "--state-dir", state_dir]);
    m.agent(&mut p, "arm", "arm");
    m.agent(&mut p, "rover", "rover");
    assert_eq!(delegated_helper(&p), "rover");
    p.kill("alex");
    let journal = state.path().join(format!("alex-{}.journal", m.name));
    assert!(journal.metadata().unwrap().len() > 0, "the journal is on disk");
    m.role(&mut p, "alex again", &["coordinator", "--state-dir", state_dir]);
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    assert!(
        sim.stdout.contains("sim: done arm.PutOn(bottle, counter_spot)"),
        "{}",
        sim.stdout
    );
    assert!(
        sim.stdout.contains("Alex's liveliness token is gone"),
        "{}",
        sim.stdout
    );
    assert!(sim.stdout.contains("Alex is back"), "{}", sim.stdout);
    let again = by_label(&out, "alex again");
    assert_eq!(again.code, Some(0), "{}", again.stderr);
    assert!(again.stdout.contains("alex: recovered from "), "{}", again.stdout);
    assert!(
        !again.stdout.contains("delegated on(bottle, counter)"),
        "the delegation is not made twice: {}",
        again.stdout
    );
    out
}

#[test]
fn a_restarted_alex_recovers_from_its_journal_and_the_mission_ends_as_it_would_have() {
    let reference = reference_actions();
    let out = alex_restarts(&Mission::new(&cafe(), "alexdies", 5000), 300);
    let sim = by_label(&out, "sim");
    assert_eq!(
        action_lines(&sim.stdout),
        reference,
        "the same actions at the same ticks"
    );
    assert_no_patch_refused(&out);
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
    let last = "delegated on(letter, porch) from dog to drone";
    assert!(
        p.wait_for("alex", last, Duration::from_secs(30)),
        "{}",
        p.stdout("alex")
    );
    assert!(
        p.stdout("alex")
            .contains("[t=0] alex: delegated on(letter, porch)")
    );
    p.kill("alex");
    m.role(&mut p, "alex again", &["coordinator", "--state-dir", state_dir]);
    let out = p.wait(Duration::from_secs(60));
    let sim = succeeded(&out);
    let again = by_label(&out, "alex again");
    assert!(again.stdout.contains("alex: recovered from "), "{}", again.stdout);
    assert!(
        !again.stdout.contains(last),
        "not delegated twice: {}",
        again.stdout
    );
    assert_eq!(
        action_lines(&sim.stdout),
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
        action_lines(&sim.stdout),
        reference,
        "the same actions at the same ticks"
    );
    // Each role counts what it dropped, per key.
    let traffic = |label: &str| {
        let f = by_label(&out, label);
        assert_eq!(f.code, Some(0), "{label}: {}", f.stderr);
        f.stdout
            .lines()
            .find(|l| l.starts_with(&format!("{label}: sent ")))
            .unwrap_or_else(|| panic!("{label} printed its traffic: {}", f.stdout))
            .to_string()
    };
    let sim_t = traffic("sim");
    assert!(
        sim_t.contains("robot/arm/cmd: ") && sim_t.contains("alex/done: "),
        "{sim_t}"
    );
    let alex_t = traffic("alex");
    println!("copies sent: {sent}\n{sim_t}\n{alex_t}");
    assert!(
        alex_t.contains("robot/arm/report: ") && alex_t.contains("robot/rover/report: "),
        "{alex_t}"
    );
    for r in ["arm", "rover"] {
        let t = traffic(r);
        assert!(t.contains(&format!("robot/{r}/tick: ")), "{t}");
    }
    // A patch that came twice was acknowledged twice and applied once.
    let agents: String = ["arm", "rover"]
        .iter()
        .map(|r| by_label(&out, r).stdout.clone())
        .collect();
    assert!(
        agents.contains("came again: acknowledged, not applied twice"),
        "{agents}"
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
    let arm = by_label(&out, "arm");
    assert_eq!(arm.stdout.matches("(--drop-acks)").count(), 2, "{}", arm.stdout);
    assert!(
        arm.stdout.contains("came again: acknowledged, not applied twice"),
        "{}",
        arm.stdout
    );
    let alex = by_label(&out, "alex");
    assert!(
        alex.stdout.contains("acks are late: sending those patches again"),
        "{}",
        alex.stdout
    );
    assert_eq!(
        action_lines(&sim.stdout),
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
        !sim.stdout.contains("the clock waits for"),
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
    assert!(
        sim.stdout.contains("rover2 has been gone for 1s: lost"),
        "{}",
        sim.stdout
    );
    let alex = by_label(&out, "alex");
    assert!(
        alex.stdout
            .contains("alex: rover2 went before it joined: initializing without it"),
        "{}",
        alex.stdout
    );
    assert!(
        alex.stdout
            .contains("delegated on(bottle, counter) from arm to rover:"),
        "{}",
        alex.stdout
    );
    assert_eq!(by_label(&out, "rover2").code, Some(9));
}

#[test]
fn free_running_a_restarted_alex_recovers_and_the_mission_completes() {
    let mut m = Mission::new(&cafe(), "freealex", 5000);
    m.extra = ["--realtime", "--tick-ms", "150"].map(String::from).to_vec();
    // The clock ran on while Alex was down: what the robots reported then
    // is lost; Alex probes their trees and resyncs its copies.
    alex_restarts(&m, 0);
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
            cmds: vec![ActionCommand::Halt {
                robot: RobotIdx(7),
                handle: ActionHandle(1),
            }],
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
        action_lines(&sim.stdout),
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
        assert!(
            f.stderr
                .contains(&format!("on hbt/forged/{key}: not valid for this mission")),
            "{label} names the key and why: {}",
            f.stderr
        );
    }
}
