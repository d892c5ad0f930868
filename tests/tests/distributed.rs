//! The distributed runtime: every role its own process over Zenoh on loopback.
//! Lock-step runs match in-process runs exactly; missing processes, garbage on
//! the wire and a dying launcher end in clear errors or are survived.

use hbt_deploy::mission::{MissionOptions, MissionResult, run_in_process};
use hbt_deploy::net::{LaunchOptions, run_distributed};
use hbt_tests::log::Records;
use hbt_tests::{
    Processes, cafe_domain, free_port, hbt_binary, run_json, scenarios_dir, wait_until, write_variant,
};
use std::sync::Arc;
use std::time::Duration;

fn distributed(name: &str, seed: u64) -> MissionResult {
    let path = scenarios_dir().join(format!("{name}.toml"));
    let scn = Arc::new(hbt_deploy::builtin::load(path.to_str().unwrap()).unwrap());
    let opts = LaunchOptions {
        scenario_arg: path.to_str().unwrap().to_string(),
        seed,
        max_ticks: None,
        verbose: false,
        timeout: Duration::from_secs(10),
        exe: Some(hbt_binary()),
        realtime: None,
        coordinator_args: vec![],
        sim_args: vec![],
        record: false,
        view: None,
        ..LaunchOptions::new("", Duration::ZERO)
    };
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(run_distributed(scn, &opts)).expect("distributed run")
}

fn in_process(name: &str, seed: u64) -> MissionResult {
    let path = scenarios_dir().join(format!("{name}.toml"));
    let scn = Arc::new(hbt_deploy::builtin::load(path.to_str().unwrap()).unwrap());
    run_in_process(
        scn,
        &MissionOptions {
            seed,
            max_ticks: None,
            record: false,
            llm: None,
        },
        &mut |_| {},
    )
    .unwrap()
}

#[test]
fn lockstep_runs_match_in_process_runs() {
    for name in ["cafe", "apple_handover", "rooftop_parcel"] {
        for seed in 0..3 {
            let (a, b) = (in_process(name, seed), distributed(name, seed));
            hbt_tests::assert_same_run(&format!("{name} seed {seed}"), &a, &b);
        }
    }
}

fn cafe_path() -> String {
    scenarios_dir().join("cafe.toml").to_str().unwrap().to_string()
}

#[test]
fn a_missing_process_is_named_after_a_bounded_wait() {
    let port = free_port();
    let listen = format!("tcp/127.0.0.1:{port}");
    let cafe = cafe_path();
    let mut p = Processes::new();
    p.spawn(
        "sim",
        &[
            "sim",
            &cafe,
            "--mission",
            "lonely",
            "--mode",
            "router",
            "--listen",
            &listen,
            "--timeout-ms",
            "700",
        ],
    );
    let out = p.wait(Duration::from_secs(20));
    assert_eq!(out[0].code, Some(2), "{out:?}");
    let err = &out[0].error();
    assert!(err.contains("still missing"), "{err}");
    for key in [
        "hbt/lonely/alive/alex",
        "hbt/lonely/alive/robot/arm",
        "hbt/lonely/alive/robot/rover",
    ] {
        assert!(err.contains(key), "{key} in {err}");
    }
}

#[test]
fn an_agent_without_a_sim_says_so() {
    let listen = format!("tcp/127.0.0.1:{}", free_port());
    let cafe = cafe_path();
    let mut p = Processes::new();
    p.spawn(
        "arm",
        &[
            "agent",
            "--robot",
            "arm",
            &cafe,
            "--mission",
            "m",
            "--listen",
            &listen,
            "--timeout-ms",
            "200",
        ],
    );
    p.spawn(
        "ghost",
        &[
            "agent",
            "--robot",
            "ghost",
            &cafe,
            "--mission",
            "m",
            "--listen",
            &listen,
            "--timeout-ms",
            "200",
        ],
    );
    let out = p.wait(Duration::from_secs(20));
    assert_eq!(out[0].code, Some(2));
    assert!(
        out[0]
            .error()
            .contains("timed out waiting for the sim on hbt/m/robot/arm/tick"),
        "{}",
        out[0].stderr
    );
    assert_eq!(out[1].code, Some(2));
    let e = out[1].error();
    assert!(
        e.contains("no robot `ghost`") && e.contains("robots: arm, rover"),
        "{e}"
    );
}

/// Starts the café's processes by hand: the sim as the router, the rest as clients.
fn start_cafe(p: &mut Processes, mission: &str, port: u16) {
    let listen = format!("tcp/127.0.0.1:{port}");
    let cafe = cafe_path();
    let common = [
        "--mission",
        mission,
        "--connect",
        &listen,
        "--timeout-ms",
        "10000",
    ];
    p.spawn(
        "sim",
        &[
            &[
                "sim",
                &cafe,
                "--mode",
                "router",
                "--listen",
                &listen,
                "--mission",
                mission,
            ][..],
            &["--timeout-ms", "10000"],
        ]
        .concat(),
    );
    p.spawn("alex", &[&["coordinator", &cafe][..], &common].concat());
    p.spawn(
        "arm",
        &[&["agent", "--robot", "arm", &cafe][..], &common].concat(),
    );
    p.spawn(
        "rover",
        &[&["agent", "--robot", "rover", &cafe][..], &common].concat(),
    );
}

#[test]
fn processes_started_by_hand_complete_the_mission() {
    let mut p = Processes::new();
    start_cafe(&mut p, "byhand", free_port());
    let out = p.wait(Duration::from_secs(60));
    for f in &out {
        assert_eq!(f.code, Some(0), "{}: {}", f.label, f.stderr);
        // The sim leaves last: nobody sees it go after a successful end.
        assert!(!f.log().has("sim_gone", None), "{}: {}", f.label, f.stdout);
    }
    let d = cafe_domain();
    assert!(
        out[0].log().did(&d, "arm.PutOn(bottle, counter_spot)"),
        "{}",
        out[0].stdout
    );
    let to_rover = Some(("arm".into(), "rover".into(), "on(bottle, counter)".into()));
    assert!(
        out[1].log().iter().any(|r| r.delegation(&d) == to_rover),
        "{}",
        out[1].stdout
    );
}

#[test]
fn garbage_on_every_key_is_dropped_and_the_mission_succeeds() {
    let port = free_port();
    let mission = "noisy";
    let mut p = Processes::new();
    start_cafe(&mut p, mission, port);
    // A peer that publishes junk on every key of the mission, for a bounded
    // number of rounds, while the mission runs.
    let rt = tokio::runtime::Runtime::new().unwrap();
    let sent = rt.block_on(async {
        let session = hbt_tests::zenoh_client(&format!("tcp/127.0.0.1:{port}")).await;
        let mut keys = vec![
            format!("hbt/{mission}/alex/done"),
            format!("hbt/{mission}/sim/end"),
        ];
        for r in ["arm", "rover"] {
            for leaf in ["tick", "cmd", "report", "patch", "ack"] {
                keys.push(format!("hbt/{mission}/robot/{r}/{leaf}"));
            }
        }
        // Junk of every shape: random bytes, a wrong format version, an
        // oversized payload, a valid message on a key where it has no place.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let wrong_place = hbt_protocol::codec::encode(&hbt_protocol::message::Message::AlexDone(
            hbt_protocol::message::AlexDone {
                tick: Some(999),
                failure: None,
                halts: vec![],
                protect: vec![],
            },
        ))
        .unwrap();
        let mut sent = 0;
        for round in 0..150 {
            for k in &keys {
                let payload: Vec<u8> = match round % 4 {
                    0 => (0..(x % 64))
                        .map(|i| {
                            x ^= x << 13;
                            x ^= x >> 7;
                            x ^= x << 17;
                            (x >> (i % 8)) as u8
                        })
                        .collect(),
                    1 => vec![99, 1, 2, 3],
                    2 => vec![1; 70 * 1024],
                    _ => wrong_place.clone(),
                };
                if k.ends_with("alex/done") && round % 4 == 3 {
                    continue; // a well-formed AlexDone for a tick far ahead is ignored too, but keep the count simple
                }
                session.put(k.as_str(), payload).await.unwrap();
                sent += 1;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        session.close().await.unwrap();
        sent
    });
    assert!(sent > 1000);
    let out = p.wait(Duration::from_secs(60));
    for f in &out {
        assert_eq!(f.code, Some(0), "{}: {}", f.label, f.stderr);
    }
    let refused: Vec<hbt_tests::log::Record> = out
        .iter()
        .flat_map(|f| f.log())
        .filter(|r| r.kind() == "message_refused")
        .collect();
    assert!(!refused.is_empty(), "junk was logged as dropped");
    assert!(
        refused.iter().any(
            |r| r.str("key").is_some_and(|k| k.starts_with("hbt/noisy/robot/")) && r.u64("bytes").is_some()
        ),
        "logged with key and size"
    );
}

/// Processes whose command line mentions `needle` (from /proc).
fn processes_mentioning(needle: &str) -> Vec<u32> {
    let mut pids = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline"))
            && String::from_utf8_lossy(&cmd).contains(needle)
        {
            pids.push(pid);
        }
    }
    pids
}

/// A café whose rover moves for ever (each move takes 100000 ticks), in a
/// folder of its own so its processes can be found by path. Returns the
/// folder (kept alive by the caller) and the scenario path.
fn slow_cafe() -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let robots = dir.path().join("robots");
    let scenarios = dir.path().join("scenarios");
    std::fs::create_dir_all(&robots).unwrap();
    std::fs::create_dir_all(&scenarios).unwrap();
    let src = scenarios_dir().join("../robots");
    for k in ["arm", "quadruped"] {
        let mut text = std::fs::read_to_string(src.join(format!("{k}.toml"))).unwrap();
        if k == "quadruped" {
            text = text.replace(
                "add = [\"at(?self, ?to)\"]",
                "add = [\"at(?self, ?to)\"]\nduration = 100000",
            );
        }
        std::fs::write(robots.join(format!("{k}.toml")), text).unwrap();
    }
    let cafe = std::fs::read_to_string(scenarios_dir().join("cafe.toml"))
        .unwrap()
        .replace("max_ticks = 60", "max_ticks = 1000000");
    let file = scenarios.join("slow_cafe.toml");
    std::fs::write(&file, cafe).unwrap();
    let path = file.to_str().unwrap().to_string();
    (dir, path)
}

/// Starts `hbt run` on the slow café and waits until the rover is moving.
fn launch_slow(dir: &tempfile::TempDir, path: &str) -> std::process::Child {
    let log = dir.path().join("launcher.out");
    let launcher = std::process::Command::new(hbt_binary())
        .args(["run", path, "--timeout-ms", "5000"])
        .env("HBT_LOG_FORMAT", "json")
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let d = hbt_deploy::builtin::load(path).unwrap().domain;
    let started = wait_until(Duration::from_secs(30), || {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        hbt_tests::log::records_among(&text).events().iter().any(|e| {
            matches!(e, hbt_protocol::Event::ActionStarted { action, .. }
                if d.fmt_action(action).starts_with("rover.MoveToNoObject"))
        })
    });
    assert!(
        started,
        "the mission got going: {}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    assert!(
        processes_mentioning(path).len() >= 5,
        "launcher + sim + alex + 2 agents are running"
    );
    launcher
}

fn assert_all_gone(path: &str) {
    let gone = wait_until(Duration::from_secs(10), || processes_mentioning(path).is_empty());
    let left = processes_mentioning(path);
    for pid in &left {
        let _ = std::process::Command::new("kill")
            .args(["-9", &pid.to_string()])
            .status();
    }
    assert!(gone, "children outlived the launcher: {left:?}");
}

#[test]
fn no_child_outlives_the_launcher() {
    let (dir, path) = slow_cafe();
    let mut launcher = launch_slow(&dir, &path);
    launcher.kill().unwrap(); // SIGKILL: no chance to clean up.
    launcher.wait().unwrap();
    assert_all_gone(&path);
}

#[test]
fn ctrl_c_ends_every_process() {
    let (dir, path) = slow_cafe();
    let mut launcher = launch_slow(&dir, &path);
    let pid = launcher.id().to_string();
    assert!(
        std::process::Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success()
    );
    let status = launcher.wait().unwrap();
    assert_eq!(status.code(), Some(2), "interrupted is an error exit");
    assert_all_gone(&path);
}

#[test]
fn a_finished_run_leaves_no_process_behind() {
    let (_dir, file) = write_variant(&std::fs::read_to_string(scenarios_dir().join("cafe.toml")).unwrap());
    let path = file.to_str().unwrap().to_string();
    let v = run_json(&["run", &path, "-q", "--json"]);
    assert_eq!(v["success"], true);
    assert_eq!(v["delegations"], 1);
    assert!(processes_mentioning(&path).is_empty());
}

#[test]
fn free_running_clock_completes_the_mission() {
    // A free-running clock depends on the machine's speed: a loaded machine
    // takes more ticks, so the bound is generous; the test checks the outcome.
    for (name, tick_ms) in [("cafe", 20), ("apple_handover", 5)] {
        let path = scenarios_dir().join(format!("{name}.toml"));
        let t = tick_ms.to_string();
        let v = run_json(&[
            "run",
            path.to_str().unwrap(),
            "--realtime",
            "--tick-ms",
            &t,
            "--max-ticks",
            "5000",
            "-q",
            "--json",
        ]);
        assert_eq!(v["success"], true, "{name}");
    }
}

#[test]
fn two_missions_on_one_router_stay_apart() {
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cafe = cafe_path();
    let apple = scenarios_dir()
        .join("apple_handover.toml")
        .to_str()
        .unwrap()
        .to_string();
    let mut p = Processes::new();
    // Mission "one" (the café) owns the router; mission "two" (scenario 3) uses it too.
    p.spawn(
        "sim1",
        &[
            "sim",
            &cafe,
            "--mission",
            "one",
            "--mode",
            "router",
            "--listen",
            &ep,
        ],
    );
    p.spawn("sim2", &["sim", &apple, "--mission", "two", "--connect", &ep]);
    for (m, scn, robots) in [
        ("one", &cafe, &["arm", "rover"][..]),
        ("two", &apple, &["arm", "dog", "drone"][..]),
    ] {
        p.spawn(
            &format!("alex-{m}"),
            &["coordinator", scn, "--mission", m, "--connect", &ep],
        );
        for r in robots {
            p.spawn(
                &format!("{r}-{m}"),
                &["agent", "--robot", r, scn, "--mission", m, "--connect", &ep],
            );
        }
    }
    let out = p.wait(Duration::from_secs(60));
    for f in &out {
        assert_eq!(f.code, Some(0), "{}: {}", f.label, f.stderr);
        let log = f.log();
        let traffic = log.of_kind("traffic");
        assert!(
            traffic.len() == 1 && traffic[0].u64("dropped") == Some(0),
            "{}: nothing crossed between missions: {}",
            f.label,
            f.stdout
        );
    }
    let apple_domain = hbt_deploy::builtin::load(&apple).unwrap().domain;
    assert!(
        out[0]
            .log()
            .did(&cafe_domain(), "arm.PutOn(bottle, counter_spot)")
    );
    assert!(out[1].log().did(&apple_domain, "arm.Grab(apple, counter)"));
}

/// `hbt run`'s one stream of every process's lines is in tick order (each
/// process's pipe is read on its own, so it was not), and the end lines
/// come last.
#[test]
fn the_launchers_stream_is_in_tick_order() {
    for seed in ["0", "1"] {
        let out = hbt_tests::hbt_ok(&["run", "cafe", "--seed", seed]);
        let text = String::from_utf8_lossy(&out.stdout);
        let ticks: Vec<u64> = text
            .lines()
            .filter_map(hbt_deploy::net::stream::tick_of)
            .collect();
        assert!(ticks.len() > 10, "{text}");
        assert!(
            ticks.windows(2).all(|w| w[0] <= w[1]),
            "out of tick order: {ticks:?}\n{text}"
        );
        let succeeded = text.find("the mission succeeded").expect("the end is shown");
        assert!(
            text[succeeded..].lines().all(|l| !l.contains("[t=")),
            "nothing of a tick after the end: {text}"
        );
    }
}

#[test]
fn a_flood_of_large_messages_is_held_to_the_queues_byte_bound() {
    use hbt_deploy::net::{Bus, NetOptions, QUEUE_BYTES};
    use hbt_protocol::message::{Message, Observation, TickMsg};
    use hbt_protocol::{Atom, ObjId, PredId};
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let ep = format!("tcp/127.0.0.1:{}", free_port());
        let net = |listen: bool| NetOptions {
            mission: "flood".into(),
            listen: if listen { vec![ep.clone()] } else { vec![] },
            connect: if listen { vec![] } else { vec![ep.clone()] },
            timeout: Duration::from_secs(10),
            ..NetOptions::default()
        };
        let mut receiver = Bus::open(&net(true), "receiver").await.unwrap();
        let sender = Bus::open(&net(false), "sender").await.unwrap();
        let key = receiver.keys.robot("arm", "tick");
        let rx = receiver.subscribe(std::slice::from_ref(&key)).await.unwrap();
        // About 0.9 MB each on the wire: 100 of them are past the bound.
        let big = Message::Tick(TickMsg {
            tick: 1,
            observation: Observation {
                robot: hbt_protocol::RobotIdx(0),
                tick: 1,
                visible: vec![],
                atoms: (0..120_000u32)
                    .map(|i| Atom::new(PredId(1), &[ObjId((i % 60_000) as u16), ObjId(2)]))
                    .collect(),
            },
            statuses: vec![],
            protect: vec![],
        });
        let size = hbt_protocol::codec::encode(&big).unwrap().len();
        let n = QUEUE_BYTES / size + 20;
        // The receiver takes nothing while they come.
        for _ in 0..n {
            sender.put(&key, &big).await.unwrap();
        }
        // Every one came: held in the queue or dropped.
        assert!(
            hbt_tests::wait_until(Duration::from_secs(30), || receiver.dropped() as usize + rx.len()
                == n),
            "{n} messages of {size} bytes: {} dropped, {} held",
            receiver.dropped(),
            rx.len()
        );
        let held = rx.len();
        assert!(held * size <= QUEUE_BYTES, "{held} held of {size} bytes");
        assert!(
            held > 0 && receiver.dropped() > 0,
            "the first ones kept, the rest dropped"
        );
        sender.close().await;
        receiver.close().await;
    });
}
