//! A mission on a mesh of Zenoh routers (`hbt run --mesh N`): the sim and
//! Alex on one router, the robots spread over the others, the routers
//! dialling each other (a line, or each every one before it). Lock-step,
//! the mesh changes nothing: the same actions at the same ticks, the same
//! trees as in process.

use hbt_bench::warehouse::WarehouseSpec;
use hbt_deploy::mission::{MissionOptions, MissionResult, run_in_process};
use hbt_deploy::net::{LaunchOptions, Mesh, run_distributed};
use std::sync::Arc;
use std::time::Duration;

fn in_process(file: &str) -> MissionResult {
    let scn = Arc::new(hbt_deploy::builtin::load(file).unwrap());
    let opts = MissionOptions {
        seed: 0,
        max_ticks: None,
        record: false,
        llm: None,
    };
    run_in_process(scn, &opts, &mut |_| {}).unwrap()
}

fn on_mesh(file: &str, mesh: Mesh) -> MissionResult {
    on_mesh_with(file, mesh, None)
}

fn on_mesh_with(file: &str, mesh: Mesh, secure: Option<hbt_deploy::net::SecureLaunch>) -> MissionResult {
    let scn = Arc::new(hbt_deploy::builtin::load(file).unwrap());
    let opts = LaunchOptions {
        exe: Some(hbt_tests::hbt_binary()),
        mesh: Some(mesh),
        secure,
        ..LaunchOptions::new(file, Duration::from_secs(20))
    };
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(run_distributed(scn, &opts))
        .expect("a run on the mesh")
}

/// The same mission in process and on `mesh`: the same run.
fn same_on_mesh(what: &str, file: &str, mesh: Mesh) {
    hbt_tests::assert_same_run(what, &in_process(file), &on_mesh(file, mesh));
}

#[test]
fn the_cafe_on_a_line_of_three_routers_is_the_cafe() {
    let cafe = hbt_tests::scenarios_dir().join("cafe.toml");
    // The arm on the second router, the rover on the third: every message
    // between them and Alex crosses one or two router hops.
    let mesh = Mesh {
        routers: 3,
        line: true,
        kill_after: None,
    };
    assert_eq!((mesh.robot_routers(0)[0], mesh.robot_routers(1)[0]), (1, 2));
    same_on_mesh("café, a line of 3", cafe.to_str().unwrap(), mesh);
}

/// `hbt run --mesh 3 --mesh-line --secure`: the routers take QUIC only and
/// authenticate to each other, every role joins under the mission's user
/// for it, the rules are the mission's; still the same run.
#[test]
fn the_cafe_on_a_secure_line_of_three_routers_is_the_cafe() {
    let cafe = hbt_tests::scenarios_dir().join("cafe.toml");
    let file = cafe.to_str().unwrap();
    let mesh = Mesh {
        routers: 3,
        line: true,
        kill_after: None,
    };
    let secure = Some(hbt_deploy::net::SecureLaunch::default());
    hbt_tests::assert_same_run(
        "café, a secure line of 3",
        &in_process(file),
        &on_mesh_with(file, mesh, secure),
    );
}

#[test]
fn a_warehouse_on_a_triangle_of_routers_is_the_warehouse() {
    let w = WarehouseSpec {
        robots: 12,
        items: 24,
        arms: 2,
        seed: 5,
    }
    .generate();
    let (_dir, file) = hbt_tests::write_variant(&w.text);
    let mesh = Mesh {
        routers: 3,
        line: false,
        kill_after: None,
    };
    same_on_mesh("warehouse of 12, a triangle", file.to_str().unwrap(), mesh);
}

#[test]
fn each_robot_dials_its_own_router_first_then_the_others() {
    let m = Mesh {
        routers: 3,
        line: false,
        kill_after: None,
    };
    assert_eq!(m.robot_routers(0), vec![1, 2, 0]);
    assert_eq!(m.robot_routers(1), vec![2, 0, 1]);
    assert_eq!(m.robot_routers(2), vec![1, 2, 0]);
    assert_eq!((m.dials(0), m.dials(2)), (0..0, 0..2));
    let line = Mesh {
        routers: 3,
        line: true,
        kill_after: None,
    };
    assert_eq!(line.dials(2), 1..2);
    let one = Mesh {
        routers: 1,
        line: false,
        kill_after: None,
    };
    assert_eq!(one.robot_routers(4), vec![0]);
}

#[test]
fn a_router_lost_mid_mission_hands_its_robots_to_another() {
    use hbt_tests::log::Records;
    let cafe = hbt_tests::scenarios_dir().join("cafe.toml");
    let cafe = cafe.to_str().unwrap();
    let ep: Vec<String> = (0..3)
        .map(|_| format!("tcp/127.0.0.1:{}", hbt_tests::free_port()))
        .collect();
    // A triangle: B dials A, C dials A and B.
    let mut routers = hbt_tests::Processes::new();
    routers.spawn("a", &["router", "--listen", &ep[0]]);
    routers.spawn("b", &["router", "--listen", &ep[1], "--connect", &ep[0]]);
    routers.spawn(
        "c",
        &[
            "router",
            "--listen",
            &ep[2],
            "--connect",
            &ep[0],
            "--connect",
            &ep[1],
        ],
    );
    assert!(routers.wait_for("a", Duration::from_secs(10), |x| x.kind() == "router_up"));
    for r in ["b", "c"] {
        assert!(
            routers.wait_for(r, Duration::from_secs(10), |x| x.kind() == "router_linked"),
            "router {r} linked"
        );
    }
    let mut p = hbt_tests::Processes::new();
    let common = ["--mission", "failover", "--timeout-ms", "20000"];
    let role = |args: &[&str], to: &[&String]| -> Vec<String> {
        let mut v: Vec<String> = args
            .iter()
            .chain(&[cafe])
            .chain(&common)
            .map(|s| s.to_string())
            .collect();
        for e in to {
            v.extend(["--connect".to_string(), e.to_string()]);
        }
        v
    };
    let spawn = |p: &mut hbt_tests::Processes, label: &str, args: Vec<String>| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        p.spawn(label, &args);
    };
    // The clock paced, so that the router goes while the mission runs.
    spawn(&mut p, "sim", role(&["sim", "--pace-ms", "300"], &[&ep[0]]));
    spawn(&mut p, "alex", role(&["coordinator"], &[&ep[0]]));
    for robot in ["arm", "rover"] {
        spawn(
            &mut p,
            robot,
            role(&["agent", "--robot", robot], &[&ep[1], &ep[2]]),
        );
    }
    assert!(
        p.wait_for("sim", Duration::from_secs(30), |r| r.kind() == "action_finished"
            && r.tick() >= Some(1)),
        "the mission got going"
    );
    routers.kill("b");
    let killed_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_millis() as u64;
    let out = p.wait(Duration::from_secs(60));
    for f in &out {
        assert_eq!(f.code, Some(0), "{} exited {:?}: {}", f.label, f.code, f.stderr);
    }
    let sim = out[0].log();
    let d = hbt_tests::cafe_domain();
    assert!(
        sim.did(&d, "arm.PutOn(bottle, counter_spot)"),
        "{}",
        out[0].stdout
    );
    // The robots' links went with the router, and came back (through the
    // third router) within the grace: none was lost, and each went on as it
    // was (its process kept its tree: no join again).
    // (A robot whose new link is up before the sim sees the old one go
    // shows no gap at all: that is a failover too.)
    let about = |robot: &str, kind: &str| sim.iter().any(|r| r.kind() == kind && r.subject() == Some(robot));
    for robot in ["arm", "rover"] {
        assert!(
            !about(robot, "robot_gone") || about(robot, "resumed"),
            "{robot}: {}",
            out[0].stdout
        );
    }
    // The router went mid-mission: the robots dial B first (zenoh's client
    // takes its endpoints in order), and the arm's actions came after B was
    // killed. Whether the sim saw the robots' tokens go depends on which is
    // first, the new link or the old one's loss: not asserted.
    assert!(
        sim.iter().any(|r| r.u64("time_ms").is_some_and(|t| t > killed_ms)
            && r.completes(&d, "arm.PutOn(bottle, counter_spot)")),
        "the arm acted after the router went: {}",
        out[0].stdout
    );
    assert!(!sim.iter().any(|r| r.kind() == "robot_lost"), "no robot lost");
    drop(routers);
}

#[test]
fn bench_failover_kills_a_router_in_each_run_and_counts_the_outcomes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    hbt_tests::hbt_ok(&["bench", "failover", "--runs", "2", "--pace-ms", "200", "--out", d]);
    let report = hbt_tests::read_json(&dir.path().join("failover.json"));
    assert_eq!(report["reference_ticks"], 6, "the café in process");
    let runs = report["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    for r in runs {
        assert_eq!(r["success"], true, "{r}");
        assert!(r["kill_after_ms"].as_u64().unwrap() < 6 * 200, "{r}");
    }
}

/// `hbt run --mesh 3 --secure --kill-router-after-ms`: the second router of
/// a secure mesh (the arm's own) is closed mid-mission, once the clock has
/// started; the arm dials the next router of its list (over QUIC, where
/// nothing refuses a dead router's port: a short attempt per router), the
/// sim and Alex see it back, and the café succeeds with the arm's actions.
#[test]
fn a_router_closed_mid_mission_on_a_secure_mesh_hands_its_robots_to_another() {
    use hbt_tests::log::Records;
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args([
            "run",
            "cafe",
            "--mesh",
            "3",
            "--secure",
            "--kill-router-after-ms",
            "400",
            "--pace-ms",
            "300",
            "--json",
        ])
        .env("HBT_LOG_FORMAT", "json")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stdout}\n{stderr}");
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(summary["success"], true, "{summary}");
    let records = hbt_tests::log::records_among(&format!("{stdout}\n{stderr}"));
    assert!(
        records.iter().any(|r| r.kind() == "router_killed"),
        "the router was closed: {stdout}"
    );
    // The arm's link went with its router, and came back through another.
    assert!(
        records
            .iter()
            .any(|r| r.role() == "arm" && r.kind() == "sim_back"),
        "the arm lost the sim and found it again: {stdout}"
    );
    let d = hbt_tests::cafe_domain();
    assert!(records.did(&d, "arm.PutOn(bottle, counter_spot)"), "{stdout}");
}

/// Robots on their own executors on a secure mesh: each executor joins as
/// the mission's `exec.<robots>` user with its password in the
/// environment, over TLS to the first router, and the café succeeds, with
/// an executor per robot and with one serving both (the mission's rules
/// give each executor its robots' keys).
#[test]
fn executors_join_a_secure_mesh() {
    let Some(python) = hbt_tests::python_with_zenoh() else {
        return;
    };
    let minimal = hbt_tests::python_executor("minimal.py");
    let exec = |robots: &str| format!("{robots}={} {}", python.display(), minimal.display());
    let run = |execs: &[String]| {
        // Actions in real time, ticks as fast as they come: bound them high.
        let mut args: Vec<String> = [
            "run",
            "cafe",
            "--mesh",
            "3",
            "--secure",
            "--max-ticks",
            "4000",
            "--json",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for x in execs {
            args.extend(["--executor".to_string(), x.clone()]);
        }
        std::process::Command::new(hbt_tests::hbt_binary())
            .args(&args)
            .env("HBT_LOG_FORMAT", "json")
            .env("HBT_ACTION_SECONDS", "0.1")
            .output()
            .unwrap()
    };
    for execs in [vec![exec("arm"), exec("rover")], vec![exec("arm,rover")]] {
        let out = run(&execs);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{execs:?}: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
        assert_eq!(summary["success"], true, "{execs:?}: {summary}");
    }
}

/// `hbt run --mesh 3 --secure --certs DIR`: the mesh's routers take the
/// certificates given (these name `localhost` and 127.0.0.1), and know
/// each other by that name; given another (`--mesh-cert-name`), the routers
/// deny each other's links, and the error names the flag.
#[test]
fn a_secure_mesh_takes_the_certificates_given() {
    let dir = tempfile::tempdir().unwrap();
    hbt_tests::certs::make(dir.path());
    let run = |extra: &[&str]| {
        std::process::Command::new(hbt_tests::hbt_binary())
            .args(["run", "cafe", "--mesh", "3", "--secure", "--certs"])
            .arg(dir.path())
            .args(["--timeout-ms", "3000", "-q"])
            .args(extra)
            .output()
            .unwrap()
    };
    let ok = run(&[]);
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&ok.stdout),
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("SUCCESS"));
    let wrong = run(&["--mesh-cert-name", "not-the-routers"]);
    assert_ne!(wrong.status.code(), Some(0));
    let err = String::from_utf8_lossy(&wrong.stderr);
    assert!(
        err.contains("--mesh-cert-name") && err.contains("not-the-routers"),
        "{err}"
    );
}
