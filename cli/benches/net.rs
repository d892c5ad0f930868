//! Network benchmarks (`cargo bench -p hbt --bench net`).
//!
//! 1. Failure report -> patch applied, over Zenoh on loopback: an "agent"
//!    session publishes the café arm's real tick-0 report (a call for help);
//!    an "Alex" session, a client of the same router, decodes it, runs Alex
//!    (report, reasoner, patches) and publishes the patches; the agent session
//!    receives the arm's patch and applies it to its tree. p50 and p99 over
//!    2000 rounds, and the bytes of each patch. Anchor: Zenoh's own loopback
//!    latency is tens of microseconds. Goal: p99 under 1 ms.
//! 2. Lock-step ticks per second of a full 3-robot mission, every role its own
//!    process: the paper's scenario 3 with moves that take 3000 ticks, so the
//!    mission runs ~6000 ticks; the sim reports the rate. Goal: at least 1000.
//!    Also the messages and bytes each process sent.
//! 3. The floor both are measured against, in the same run: a raw Zenoh
//!    round trip (a payload the size of the report, there and back through
//!    the same router), between the same two sessions as (1), and between
//!    this process and a child process (`net --echo ENDPOINT`) as the roles
//!    of (2) are. Reported as ratios: report -> patch over the in-process
//!    round trip (goal: p99 <= 3x), a lock-step tick over the cross-process
//!    round trip (goal: <= 3x; a tick needs about two).
//! 4. Executor round trip: the agent's `ExecAdapter` starts an action (its
//!    JSON start published on `robot/rover/exec/command`), an executor in
//!    another process answers `success` on `robot/rover/exec/report`, and
//!    the adapter takes the checked status in. Two executors: a Rust one
//!    (`net --exec-echo ENDPOINT`, the floor) and the shipped Python one
//!    (`deploy/executors/python/minimal.py` with actions of 0 s, on the
//!    eclipse-zenoh package; `.venv/bin/python` or `$HBT_PYTHON`, skipped
//!    when neither has it). p50 and p99 over 2000 rounds. Goal: p99 <= 2 ms.

use hbt_coordinator::Alex;
use hbt_deploy::mission::Team;
use hbt_protocol::codec::{decode, encode};
use hbt_protocol::message::{Message, TickReport};
use hbt_protocol::{RobotIdx, Scenario, Tree};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn config(mode: &str, ep: &str) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", &format!("{mode:?}")).unwrap();
    let key = if mode == "router" {
        "listen/endpoints"
    } else {
        "connect/endpoints"
    };
    c.insert_json5(key, &format!("[{ep:?}]")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    c
}

/// The café after initialization: a fresh Alex, the arm's tree, and the arm's
/// first report (which calls for help with on(bottle, counter)).
fn cafe_state(scn: &Arc<Scenario>) -> (Alex, Tree, TickReport) {
    let Team {
        mut sim,
        mut agents,
        mut alex,
        ..
    } = Team::assemble(scn, 0).unwrap();
    for p in alex.initialize().unwrap() {
        agents[p.robot.index()].on_patch(&p);
    }
    let report = agents[0].on_tick(&sim.tick_msg(RobotIdx(0)));
    assert_eq!(report.call_help.len(), 1, "the arm asks for help");
    (alex, agents[0].tree().clone(), report)
}

/// A Zenoh router on a free loopback port, and its endpoint.
async fn router() -> (String, zenoh::Session) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let session = zenoh::open(config("router", &ep)).await.unwrap();
    (ep, session)
}

/// Percentiles of microsecond samples.
fn quantiles(mut v: Vec<f64>) -> impl Fn(f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    move |p: f64| v[((v.len() as f64 - 1.0) * p) as usize]
}

/// `rounds` raw round trips of `payload` bytes: `ping` published here, the
/// echo's copy received on `pong` (after 100 dropped for warm-up).
async fn round_trips(
    ping: &zenoh::pubsub::Publisher<'_>,
    pong: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    echo: Option<(
        &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
        &zenoh::pubsub::Publisher<'_>,
    )>,
    payload: usize,
    rounds: usize,
) -> Vec<f64> {
    let bytes = vec![7u8; payload];
    let mut lat = Vec::with_capacity(rounds);
    for i in 0..rounds + 100 {
        let t0 = Instant::now();
        ping.put(bytes.clone()).await.unwrap();
        if let Some((sub, publ)) = echo {
            let s = sub.recv_async().await.unwrap();
            publ.put(s.payload().to_bytes().to_vec()).await.unwrap();
        }
        let _ = pong.recv_async().await.unwrap();
        if i >= 100 {
            lat.push(t0.elapsed().as_nanos() as f64 / 1000.0);
        }
    }
    lat
}

/// The child's side of the cross-process round trip: every ping back as a
/// pong, until standard input closes.
async fn echo(ep: &str) {
    let s = zenoh::open(config("client", ep)).await.unwrap();
    let sub = s.declare_subscriber("hbt/bench/xping").await.unwrap();
    let publ = s.declare_publisher("hbt/bench/xpong").await.unwrap();
    std::thread::spawn(|| {
        let _ = std::io::copy(&mut std::io::stdin(), &mut std::io::sink());
        std::process::exit(0);
    });
    while let Ok(sample) = sub.recv_async().await {
        publ.put(sample.payload().to_bytes().to_vec()).await.unwrap();
    }
}

/// The Rust executor of bench 4: every start answered `success` at once.
async fn exec_echo(ep: &str) {
    let s = zenoh::open(config("client", ep)).await.unwrap();
    let keys = hbt_protocol::keys::Keys::new("bench").unwrap();
    let sub = s
        .declare_subscriber(keys.robot("rover", "exec/command"))
        .await
        .unwrap();
    let publ = s
        .declare_publisher(keys.robot("rover", "exec/report"))
        .await
        .unwrap();
    let _token = s
        .liveliness()
        .declare_token(keys.alive_executor("rover"))
        .await
        .unwrap();
    std::thread::spawn(|| {
        let _ = std::io::copy(&mut std::io::stdin(), &mut std::io::sink());
        std::process::exit(0);
    });
    while let Ok(sample) = sub.recv_async().await {
        let cmd: serde_json::Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
        if cmd["type"] == "start" {
            let status =
                serde_json::json!({"v": 1, "type": "status", "handle": cmd["handle"], "state": "success"});
            publ.put(status.to_string()).await.unwrap();
        }
    }
}

/// Bench 4: start -> status through a real `ExecAdapter`, against the
/// executor that `executor` starts (with the router's endpoint).
async fn exec_round_trip(
    scn: &Arc<Scenario>,
    name: &str,
    executor: impl FnOnce(&str) -> std::process::Command,
) {
    use hbt_agent::{ExecAdapter, RobotAdapter};
    use hbt_protocol::message::{ActionHandle, ActionState};
    let (ep, _router) = router().await;
    let agent = zenoh::open(config("client", &ep)).await.unwrap();
    let keys = hbt_protocol::keys::Keys::new("bench").unwrap();
    let commands = agent
        .declare_publisher(keys.robot("rover", "exec/command"))
        .await
        .unwrap();
    let reports = agent
        .declare_subscriber(keys.robot("rover", "exec/report"))
        .await
        .unwrap();
    let alive = agent
        .liveliness()
        .declare_subscriber(keys.alive_executor("rover"))
        .history(true)
        .await
        .unwrap();
    let mut child = executor(&ep).stdin(std::process::Stdio::piped()).spawn().unwrap();
    tokio::time::timeout(Duration::from_secs(20), alive.recv_async())
        .await
        .expect("the executor's liveliness token within 20 s")
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await; // its subscriber propagates
    let d = scn.domain.clone();
    let rover = d.robot("rover").unwrap();
    let action = hbt_protocol::GroundAction {
        robot: rover,
        schema: d
            .robot_kind(rover)
            .actions
            .iter()
            .position(|a| a.name == "MoveToNoObject")
            .unwrap() as u16,
        args: vec![d.robots[rover.index()].object, d.object("human").unwrap()],
    };
    let mut x = ExecAdapter::new(d.clone(), Duration::from_secs(5), Instant::now());
    let rounds = 2000;
    let mut lat = Vec::with_capacity(rounds);
    for i in 0..rounds + 100 {
        let t0 = Instant::now();
        let handle = ActionHandle(i as u64 + 1);
        x.set_now(t0);
        x.start(handle, &action);
        for c in x.take_outgoing() {
            commands.put(c.to_json()).await.unwrap();
        }
        let sample = reports.recv_async().await.unwrap();
        x.on_report(&sample.payload().to_bytes(), Instant::now()).unwrap();
        assert_eq!(x.poll(handle), ActionState::Success);
        let dt = t0.elapsed();
        x.take_embodied(true);
        if i >= 100 {
            lat.push(dt.as_nanos() as f64 / 1000.0);
        }
    }
    drop(child.stdin.take());
    let _ = child.kill();
    let _ = child.wait();
    let q = quantiles(lat);
    println!(
        "executor round trip (start -> status, JSON over Zenoh via a router) with the {name} executor, {rounds} rounds: p50 {:.0} us, p99 {:.0} us, max {:.0} us (goal: p99 <= 2000 us)",
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

/// A Python with eclipse-zenoh for bench 4, if there is one.
fn python() -> Option<std::path::PathBuf> {
    let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    std::env::var_os("HBT_PYTHON")
        .map(std::path::PathBuf::from)
        .into_iter()
        .chain([venv])
        .find(|p| {
            std::process::Command::new(p)
                .args(["-c", "import zenoh"])
                .output()
                .is_ok_and(|o| o.status.success())
        })
}

/// The cross-process round trip, for the tick's ratio.
struct Floor {
    cross_process_p50: f64,
}

async fn report_to_patch(scn: Arc<Scenario>) -> Floor {
    let (ep, _router) = router().await;
    let agent = zenoh::open(config("client", &ep)).await.unwrap();
    let alex_s = zenoh::open(config("client", &ep)).await.unwrap();
    let report_key = "hbt/bench/robot/arm/report";
    let alex_sub = alex_s.declare_subscriber(report_key).await.unwrap();
    let patch_sub = agent
        .declare_subscriber("hbt/bench/robot/arm/patch")
        .await
        .unwrap();
    let rover_sub = agent
        .declare_subscriber("hbt/bench/robot/rover/patch")
        .await
        .unwrap();
    let report_pub = agent.declare_publisher(report_key).await.unwrap();
    let arm_pub = alex_s
        .declare_publisher("hbt/bench/robot/arm/patch")
        .await
        .unwrap();
    let rover_pub = alex_s
        .declare_publisher("hbt/bench/robot/rover/patch")
        .await
        .unwrap();
    let ping_pub = agent.declare_publisher("hbt/bench/ping").await.unwrap();
    let ping_sub = alex_s.declare_subscriber("hbt/bench/ping").await.unwrap();
    let pong_pub = alex_s.declare_publisher("hbt/bench/pong").await.unwrap();
    let pong_sub = agent.declare_subscriber("hbt/bench/pong").await.unwrap();
    let xping = agent.declare_publisher("hbt/bench/xping").await.unwrap();
    let xpong = agent.declare_subscriber("hbt/bench/xpong").await.unwrap();
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--echo", &ep])
        .stdin(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await; // declarations propagate

    let rounds = 2000;
    let report_bytes = {
        let (_, _, report) = cafe_state(&scn);
        encode(&Message::Report(report)).unwrap().len()
    };
    let raw = quantiles(
        round_trips(
            &ping_pub,
            &pong_sub,
            Some((&ping_sub, &pong_pub)),
            report_bytes,
            rounds,
        )
        .await,
    );
    let cross = quantiles(round_trips(&xping, &xpong, None, report_bytes, rounds).await);
    drop(child.stdin.take());
    let _ = child.wait();
    println!(
        "raw Zenoh round trip of {report_bytes} bytes via the router, {rounds} rounds: between two sessions of this process p50 {:.0} us, p99 {:.0} us; between two processes p50 {:.0} us, p99 {:.0} us",
        raw(0.5),
        raw(0.99),
        cross(0.5),
        cross(0.99)
    );
    let mut lat = Vec::with_capacity(rounds);
    let mut patch_bytes = Vec::new();
    for i in 0..rounds + 100 {
        let (mut alex, mut tree, report) = cafe_state(&scn);
        let bytes = encode(&Message::Report(report)).unwrap();
        let t0 = Instant::now();
        report_pub.put(bytes).await.unwrap();
        let sample = alex_sub.recv_async().await.unwrap();
        let Message::Report(rep) = decode(&sample.payload().to_bytes()).unwrap() else {
            panic!("a report")
        };
        alex.on_report(&rep);
        let patches = alex.end_tick().unwrap();
        for p in &patches {
            let b = encode(&Message::Patch(p.clone())).unwrap();
            if i == 0 {
                patch_bytes.push(b.len());
            }
            if p.robot.0 == 0 {
                arm_pub.put(b).await.unwrap()
            } else {
                rover_pub.put(b).await.unwrap()
            }
        }
        let sample = patch_sub.recv_async().await.unwrap();
        let Message::Patch(p) = decode(&sample.payload().to_bytes()).unwrap() else {
            panic!("a patch")
        };
        tree.apply(&p.patch).unwrap();
        let dt = t0.elapsed();
        let _ = rover_sub.recv_async().await.unwrap();
        if i >= 100 {
            lat.push(dt.as_nanos() as f64 / 1000.0); // warm-up rounds dropped
        }
    }
    let q = quantiles(lat);
    println!(
        "failure report -> patch applied over Zenoh (loopback, via a router), {rounds} rounds: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
        q(0.5),
        q(0.99),
        q(1.0)
    );
    println!(
        "  = {:.2}x the raw round trip at p50, {:.2}x at p99 (goal: p99 <= 3x)",
        q(0.5) / raw(0.5),
        q(0.99) / raw(0.99)
    );
    println!("patch sizes on the wire (helper, requester): {patch_bytes:?} bytes");
    Floor {
        cross_process_p50: cross(0.5),
    }
}

fn ticks_per_second(floor: &Floor) {
    let dir = tempfile::tempdir().unwrap();
    let robots = dir.path().join("robots");
    let scenarios = dir.path().join("scenarios");
    std::fs::create_dir_all(&robots).unwrap();
    std::fs::create_dir_all(&scenarios).unwrap();
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/robots");
    for k in ["arm", "quadruped", "drone"] {
        let mut t = std::fs::read_to_string(format!("{src}/{k}.toml")).unwrap();
        if k == "quadruped" {
            t = t.replace(
                "add = [\"at(?self, ?to)\"]",
                "add = [\"at(?self, ?to)\"]\nduration = 3000",
            );
        }
        std::fs::write(robots.join(format!("{k}.toml")), t).unwrap();
    }
    let s = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/apple_handover.toml"
    ))
    .unwrap()
    .replace("max_ticks = 80", "max_ticks = 20000");
    let file = scenarios.join("slow_apple.toml");
    std::fs::write(&file, s).unwrap();
    for round in 0..3 {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_hbt"))
            .args(["run", file.to_str().unwrap(), "--seed", &round.to_string()])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8_lossy(&out.stdout);
        for line in text
            .lines()
            .filter(|l| l.contains("ticks in") || l.contains(": sent "))
        {
            println!("round {round}: {}", line.trim());
            // "sim: N ticks in X ms (R ticks/s)": a tick against the floor.
            if let Some(rate) = line
                .split('(')
                .nth(1)
                .and_then(|r| r.strip_suffix(" ticks/s)"))
                .and_then(|r| r.parse::<f64>().ok())
            {
                let tick_us = 1e6 / rate;
                println!(
                    "  a lock-step tick takes {tick_us:.0} us = {:.2}x the cross-process round trip at p50 (goal: <= 3x)",
                    tick_us / floor.cross_process_p50
                );
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--list") {
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--exec-echo") {
        let rt = tokio::runtime::Runtime::new().unwrap();
        rt.block_on(exec_echo(&args[i + 1]));
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--echo") {
        let rt = tokio::runtime::Runtime::new().unwrap();
        rt.block_on(echo(&args[i + 1]));
        return;
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/scenarios/cafe.toml");
    let scn = Arc::new(
        hbt_protocol::load::load_scenario(std::path::Path::new(path), hbt_deploy::builtin::options())
            .unwrap(),
    );
    let rt = tokio::runtime::Runtime::new().unwrap();
    let floor = rt.block_on(report_to_patch(scn.clone()));
    ticks_per_second(&floor);
    rt.block_on(exec_round_trip(&scn, "Rust", |ep| {
        let mut c = std::process::Command::new(std::env::current_exe().unwrap());
        c.args(["--exec-echo", ep]);
        c
    }));
    match python() {
        Some(py) => rt.block_on(exec_round_trip(&scn, "Python (minimal.py)", |ep| {
            let mut c = std::process::Command::new(py);
            c.arg(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../deploy/executors/python/minimal.py"
            ))
            .env("HBT_CONNECT", ep)
            .env("HBT_MISSION", "bench")
            .env("HBT_ROBOTS", "rover")
            .env("HBT_ACTION_SECONDS", "0")
            .stdout(std::process::Stdio::null());
            c
        })),
        None => println!(
            "executor round trip with the Python executor: skipped (no Python with eclipse-zenoh: make .venv as .ci/run does)"
        ),
    }
}
