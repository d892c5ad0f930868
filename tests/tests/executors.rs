//! Robots on their own executors (issue 15), 46 seeded runs in all: the café with the Python
//! executor of `deploy/executors/python/cafe.py` (real durations, slips, a
//! human who takes the bottle back, partial perception), the rover on it
//! and the arm on the sim, and both on it with no sim (`hbt mission`).
//! Every process is real: `hbt run` starts the roles and the executor.

use hbt_protocol::Event;
use hbt_tests::log::{Record, Records, records_among};
use hbt_tests::{cafe_domain, hbt_binary, python_executor, python_with_zenoh};
use std::path::Path;

/// One run's summary (`--json`) and every record its processes logged.
fn run_cafe(python: &Path, seed: u64, robots: &str, clock: &[&str]) -> (serde_json::Value, Vec<Record>) {
    let executor = format!(
        "{robots}={} {}",
        python.display(),
        python_executor("cafe.py").display()
    );
    let seed_arg = seed.to_string();
    let mut args = vec![
        "run",
        "cafe",
        "--seed",
        &seed_arg,
        "--executor",
        &executor,
        "--max-ticks",
        "4000",
        "--timeout-ms",
        "10000",
        "--json",
    ];
    args.extend(clock);
    let out = std::process::Command::new(hbt_binary())
        .args(&args)
        .env("HBT_LOG_FORMAT", "json")
        // Actions of tens of milliseconds: the test waits for no robot.
        .env("HBT_TIME_SCALE", "0.03")
        .output()
        .expect("run hbt");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(0),
        "seed {seed}: {stderr}\n{}",
        stdout.lines().last().unwrap_or("no output")
    );
    let summary: serde_json::Value =
        serde_json::from_str(stdout.lines().last().expect("a last line")).expect("the JSON summary");
    let mut records = records_among(&stdout);
    records.extend(records_among(&stderr));
    (summary, records)
}

/// Seeded runs: each succeeds, the rover's actions ran on the
/// executor (its starts and ends are in the record, its perceptions in the
/// team's view), and over the runs the noise showed and was recovered from.
fn seeded_runs(runs: u64, robots: &str, clock: &[&str]) {
    let Some(python) = python_with_zenoh() else { return };
    let d = cafe_domain();
    let no_sim = clock.contains(&"--no-sim");
    let (mut failed, mut taken_back) = (0, 0);
    for seed in 0..runs {
        let (summary, records) = run_cafe(&python, seed, robots, clock);
        assert_eq!(summary["success"], true, "seed {seed}: {summary}");
        assert!(records.ended(true), "seed {seed}: no successful end in the log");
        assert!(records.did(&d, "rover.PutOn(bottle, counter)"), "seed {seed}");
        assert!(records.did(&d, "arm.PutOn(bottle, counter_spot)"), "seed {seed}");
        let events = records.events();
        let perceived = |robot: &str| {
            events
                .iter()
                .any(|e| matches!(e, Event::Perceived { robot: r, .. } if d.robots[r.index()].name == robot))
        };
        assert!(
            perceived("rover"),
            "seed {seed}: the rover's perceptions never reached the team's view"
        );
        assert_eq!(
            perceived("arm"),
            no_sim,
            "seed {seed}: only an arm on the executor perceives"
        );
        failed += summary["actions_failed"].as_u64().expect("actions_failed");
        // The human took the bottle back: the team's view has it in the
        // human's hand again after the rover held it, and the run went on.
        let back = events.iter().any(|e| match e {
            Event::Perceived { changed, .. } => changed
                .iter()
                .any(|l| l.positive && d.fmt_lit(l) == "on(bottle, human)"),
            _ => false,
        });
        taken_back += u32::from(back);
    }
    assert!(failed > 0, "{runs} noisy runs and no action failed");
    assert!(
        taken_back > 0,
        "{runs} runs and the human never took the bottle back"
    );
}

#[test]
fn the_cafe_with_a_python_rover_and_the_arm_on_the_sim() {
    seeded_runs(20, "rover", &["--pace-ms", "5"]);
}

#[test]
fn the_cafe_with_no_sim_both_robots_on_a_python_executor() {
    seeded_runs(20, "arm,rover", &["--pace-ms", "5", "--no-sim"]);
}

/// Free-running (`--realtime`): the clock waits for nobody.
#[test]
fn the_cafe_free_running_with_no_sim() {
    seeded_runs(6, "arm,rover", &["--realtime", "--tick-ms", "5", "--no-sim"]);
}

#[test]
fn a_missing_executor_is_named_and_no_sim_needs_every_robot_on_one() {
    let out = std::process::Command::new(hbt_binary())
        .args([
            "run",
            "cafe",
            "--executor",
            "rover=true",
            "--no-sim",
            "--timeout-ms",
            "2000",
        ])
        .output()
        .expect("run hbt");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("robot `arm` has no executor"), "{err}");
    let out = std::process::Command::new(hbt_binary())
        .args(["run", "cafe", "--executor", "robot=true"])
        .output()
        .expect("run hbt");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no robot `robot`") && err.contains("arm, rover"),
        "{err}"
    );
    // `true` exits at once and never declares its token: the agent says
    // whose executor is missing.
    let out = std::process::Command::new(hbt_binary())
        .args([
            "run",
            "cafe",
            "--executor",
            "rover=sleep 30",
            "--timeout-ms",
            "1500",
        ])
        .output()
        .expect("run hbt");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rover's executor is not there"), "{err}");
}

/// Checks, in Python with the `jsonschema` package, that the commands the
/// Rust agent sends and the reports `hbt_executor.py` sends follow the
/// shipped schema (and that it refuses what it must).
const SCHEMA_CHECK: &str = r##"
import json, sys
import jsonschema
sys.path.insert(0, sys.argv[2])
import hbt_executor

schema = json.load(open(sys.argv[1]))
jsonschema.Draft202012Validator.check_schema(schema)
def validator(part):
    return jsonschema.Draft202012Validator({"$defs": schema["$defs"], "$ref": f"#/$defs/{part}"})

class Fake:
    """Enough of a Zenoh session to capture what a Link publishes."""
    sent = []
    def declare_publisher(self, key): return self
    def declare_subscriber(self, key, cb): return self
    def liveliness(self): return self
    def declare_token(self, key): return self
    def put(self, payload): Fake.sent.append(json.loads(payload))

link = hbt_executor.Link(Fake(), "m", "rover")
link.status(7, "running")
link.status(7, "failure", "the gripper slipped")
link.perceive({"holding(rover, bottle)": True, "on(bottle, human)": False})
commands = [json.loads(line) for line in sys.stdin if line.strip()]
for part, msgs in (("command", commands), ("report", Fake.sent)):
    for m in msgs:
        validator(part).validate(m)
bad = [("command", {"v": 2, "type": "sync"}), ("report", {"v": 1, "type": "status", "handle": 1, "state": "done"}),
       ("report", {"v": 1, "type": "perception", "atoms": [{"atom": "holding(rover, bottle)"}]})]
for part, m in bad:
    if validator(part).is_valid(m):
        sys.exit(f"the schema takes {m}")
print(f"ok {len(commands)} {len(Fake.sent)}")
"##;

#[test]
fn both_sides_speak_the_shipped_schema() {
    use hbt_protocol::exec::ExecCommand;
    use hbt_protocol::message::ActionHandle;
    let Some(python) = python_with_zenoh() else { return };
    let has_jsonschema = std::process::Command::new(&python)
        .args(["-c", "import jsonschema"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_jsonschema {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "no jsonschema package beside eclipse-zenoh under CI=true (.ci/run installs it)"
        );
        eprintln!("SKIPPED: no jsonschema package in {}", python.display());
        return;
    }
    let d = cafe_domain();
    let rover = d.robot("rover").unwrap();
    let action = hbt_protocol::GroundAction {
        robot: rover,
        schema: d
            .robot_kind(rover)
            .actions
            .iter()
            .position(|a| a.name == "Grab")
            .unwrap() as u16,
        args: vec![
            d.robots[rover.index()].object,
            d.object("bottle").unwrap(),
            d.object("human").unwrap(),
        ],
    };
    let commands = [
        ExecCommand::start(ActionHandle(1 << 40), &action, &d),
        ExecCommand::halt(ActionHandle(3)),
        ExecCommand::sync(),
        ExecCommand::end(true),
    ];
    let lines: String = commands.iter().map(|c| c.to_json() + "\n").collect();
    assert!(
        lines.contains(r#""action":"Grab","args":["bottle","human"]"#),
        "{lines}"
    );
    let schema = python_executor("../exec.v1.schema.json");
    let dir = python_executor("hbt_executor.py").parent().unwrap().to_path_buf();
    let mut child = std::process::Command::new(&python)
        .args(["-c", SCHEMA_CHECK])
        .arg(&schema)
        .arg(&dir)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python");
    use std::io::Write;
    child.stdin.take().unwrap().write_all(lines.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(stdout.trim(), "ok 4 3");
}

/// The agent's side of the boundary, with a real process and a real Zenoh
/// session as the executor: the agent waits for the executor's token, and
/// a report that is no JSON, of another version or out of the domain is
/// refused with its key and reason, and counted, while the agent runs on.
#[test]
fn bad_reports_from_an_executor_are_refused_logged_and_counted() {
    let mut p = hbt_tests::Processes::new();
    let port = hbt_tests::free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let mission = format!("exec{port}");
    p.spawn(
        "rover",
        &[
            "agent",
            "--robot",
            "rover",
            "--adapter",
            "exec",
            "cafe",
            "--mission",
            &mission,
            "--listen",
            &ep,
            "--timeout-ms",
            "20000",
        ],
    );
    let keys = hbt_protocol::keys::Keys::new(&mission).unwrap();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let report_key = keys.robot("rover", "exec/report");
    rt.block_on(async {
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"client\"").unwrap();
        c.insert_json5("connect/endpoints", &format!("[{ep:?}]")).unwrap();
        c.insert_json5("scouting/multicast/enabled", "false").unwrap();
        // The agent listens: retry until it does (bounded).
        let mut session = None;
        for _ in 0..100 {
            if let Ok(s) = zenoh::open(c.clone()).await {
                session = Some(s);
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        }
        let s = session.expect("the agent's endpoint within 10 s");
        let _token = s
            .liveliness()
            .declare_token(keys.alive_executor("rover"))
            .await
            .unwrap();
        // The agent declares its own token once the executor's is up.
        let alive = s
            .liveliness()
            .declare_subscriber(keys.alive_robot("rover"))
            .history(true)
            .await
            .unwrap();
        tokio::time::timeout(std::time::Duration::from_secs(10), alive.recv_async())
            .await
            .expect("the agent is up once its executor is")
            .unwrap();
        for payload in [
            &b"not json"[..],
            br#"{"v":9,"type":"status","handle":1,"state":"running"}"#,
            br#"{"v":1,"type":"perception","atoms":[{"atom":"on(bottle, moon)","holds":true}]}"#,
        ] {
            s.put(&report_key, payload.to_vec()).await.unwrap();
        }
        let refused = |r: &hbt_tests::log::Record| {
            r.kind() == "message_refused" && r.str("key") == Some(report_key.as_str())
        };
        assert!(
            hbt_tests::wait_until(std::time::Duration::from_secs(10), || p
                .all_records("rover")
                .iter()
                .filter(|r| refused(r))
                .count()
                == 3),
            "three refusals on {report_key}: {:?}",
            p.all_records("rover")
                .iter()
                .map(|r| r.message().to_string())
                .collect::<Vec<_>>()
        );
        let reasons: Vec<String> = p
            .all_records("rover")
            .iter()
            .filter(|r| refused(r))
            .map(|r| r.str("reason").unwrap_or("").to_string())
            .collect();
        assert!(reasons[0].contains("not a JSON report"), "{reasons:?}");
        assert!(reasons[1].contains("version 9"), "{reasons:?}");
        assert!(
            reasons[2].contains("atoms[0].atom") && reasons[2].contains("moon"),
            "{reasons:?}"
        );
        let last = p
            .all_records("rover")
            .into_iter()
            .rev()
            .find(|r| refused(r))
            .unwrap();
        assert_eq!(last.u64("dropped"), Some(3), "counted per key");
        assert!(!p.exited("rover"), "bad input does not end the robot");
        s.close().await.unwrap();
    });
}

/// A robot on an executor is there for the team while its executor is: the
/// rover's Python executor is killed (SIGKILL) while the rover acts, the
/// clock sees the robot go (its agent withdraws its token), a new executor
/// comes up within the grace period, the robot goes on as it was (its
/// process kept its tree) and the mission completes. Every role is its own process, started by hand.
#[test]
fn a_dead_executor_takes_its_robot_out_until_a_new_one_is_up() {
    let Some(python) = python_with_zenoh() else { return };
    let port = hbt_tests::free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let mission = format!("dead{port}");
    let common = [
        "cafe",
        "--mission",
        &mission,
        "--timeout-ms",
        "10000",
        "--grace-ms",
        "8000",
        "--max-ticks",
        "4000",
    ];
    let with = |role: &[&'static str], extra: &[&str]| -> Vec<String> {
        role.iter()
            .chain(&common)
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    let mut p = hbt_tests::Processes::new();
    let spawn = |p: &mut hbt_tests::Processes, label: &str, args: Vec<String>| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        p.spawn(label, &args);
    };
    spawn(
        &mut p,
        "sim",
        with(
            &["sim"],
            &["--mode", "router", "--listen", &ep, "--pace-ms", "20"],
        ),
    );
    spawn(&mut p, "alex", with(&["coordinator"], &["--connect", &ep]));
    spawn(
        &mut p,
        "arm",
        with(&["agent", "--robot", "arm"], &["--connect", &ep]),
    );
    spawn(
        &mut p,
        "rover",
        with(
            &["agent", "--robot", "rover", "--adapter", "exec"],
            &["--connect", &ep],
        ),
    );
    let cafe = python_executor("cafe.py");
    let cafe = cafe.to_str().unwrap();
    // No slips or take-backs: the one fault here is the dead executor.
    let env = [
        ("HBT_CONNECT", ep.as_str()),
        ("HBT_MISSION", mission.as_str()),
        ("HBT_ROBOTS", "rover"),
        ("HBT_TIME_SCALE", "0.5"),
        ("HBT_SLIP_P", "0"),
        ("HBT_TAKE_BACK_P", "0"),
        ("HBT_LOG_FORMAT", "json"),
    ];
    p.spawn_program("executor", &python, &[cafe], &env);
    let d = cafe_domain();
    let rover_started = |r: &Record| matches!(r.event(), Some(Event::ActionStarted { action, .. }) if d.robots[action.robot.index()].name == "rover");
    assert!(
        p.wait_for("sim", std::time::Duration::from_secs(30), rover_started),
        "the rover never started an action"
    );
    p.kill("executor");
    assert!(
        p.wait_for("sim", std::time::Duration::from_secs(10), |r| r.kind()
            == "robot_gone"
            && r.subject() == Some("rover")),
        "the clock never saw the rover go"
    );
    p.spawn_program("executor again", &python, &[cafe], &env);
    let sim_done = hbt_tests::wait_until(std::time::Duration::from_secs(60), || p.exited("sim"));
    assert!(
        sim_done,
        "the mission did not end: {:?}",
        p.all_records("sim")
            .iter()
            .map(|r| r.message().to_string())
            .collect::<Vec<_>>()
    );
    let exec_done = hbt_tests::wait_until(std::time::Duration::from_secs(10), || p.exited("executor again"));
    assert!(
        exec_done,
        "the executor did not exit at the end: {}",
        p.stdout("executor again")
    );
    let out = p.wait(std::time::Duration::from_secs(20));
    let by = |label: &str| out.iter().find(|f| f.label == label).expect("a process");
    let sim = by("sim");
    let ended: Vec<String> = sim
        .log()
        .of_kind("mission_ended")
        .iter()
        .map(|r| r.message().to_string())
        .collect();
    assert_eq!(sim.code, Some(0), "{ended:?} {}", sim.stderr);
    let log = sim.log();
    assert!(log.ended(true));
    // The rover's process kept its tree: with a new executor up it goes
    // on as it was (its runs on the dead one failed), no join again.
    assert!(log.has("resumed", Some("rover")), "{}", sim.stdout);
    assert!(!log.has("robot_given_up", None), "back within the grace period");
    assert!(log.did(&d, "rover.PutOn(bottle, counter)"));
    assert!(by("rover").log().has("executor_silent", Some("rover")));
}

/// apple_handover with every robot on an executor and no sim: the
/// scenario leaves where the apple is to a draw, which nobody draws here.
/// With the dog's executor perceiving the apple on the table when it
/// joins, the first tick waits for that and the mission succeeds; with no
/// executor perceiving it, the mission fails at once with the fact named
/// (a `not_perceived` note), not as an impossible goal alone.
#[test]
fn apple_handover_with_no_sim_starts_from_what_the_robots_perceive() {
    let Some(python) = python_with_zenoh() else { return };
    let run = |perceive: &str| {
        let executor = format!(
            "arm,dog,drone={} {}",
            python.display(),
            python_executor("minimal.py").display()
        );
        let out = std::process::Command::new(hbt_binary())
            .args([
                "run",
                "apple_handover",
                "--executor",
                &executor,
                "--no-sim",
                "--pace-ms",
                "5",
                "--max-ticks",
                "2000",
                "--timeout-ms",
                "10000",
                "--json",
            ])
            .env("HBT_LOG_FORMAT", "json")
            .env("HBT_ACTION_SECONDS", "0.01")
            .env("HBT_PERCEIVE", perceive)
            .output()
            .expect("run hbt");
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or("{}"))
            .unwrap_or_else(|e| panic!("no JSON summary ({e}): {stderr}"));
        let mut records = records_among(&stdout);
        records.extend(records_among(&stderr));
        (out.status.code(), summary, records)
    };
    let (code, summary, records) = run("dog=on(apple, table)");
    assert_eq!(code, Some(0), "{summary}");
    assert_eq!(summary["success"], true, "{summary}");
    assert!(records.iter().all(|r| r.kind() != "not_perceived"));
    let d = hbt_deploy::builtin::load("apple_handover")
        .expect("built in")
        .domain;
    let saw_the_apple = records.events().iter().any(|e| match e {
        Event::Perceived { robot, changed, .. } => {
            d.robots[robot.index()].name == "dog"
                && changed
                    .iter()
                    .any(|l| l.positive && d.fmt_lit(l) == "on(apple, table)")
        }
        _ => false,
    });
    assert!(
        saw_the_apple,
        "the dog's perception is not in the team's view: {summary}"
    );
    let (code, summary, records) = run("");
    assert_eq!(code, Some(1), "{summary}");
    assert_eq!(summary["success"], false, "{summary}");
    let named: Vec<&Record> = records.iter().filter(|r| r.kind() == "not_perceived").collect();
    assert_eq!(
        named.len(),
        1,
        "one fact is left to a draw and nobody saw it: {summary}"
    );
    assert!(
        named[0].message().contains("on(apple, ?)"),
        "{}",
        named[0].message()
    );
}
