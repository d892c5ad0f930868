//! Security end to end: the café over TLS with user/password authentication
//! and the access-control rules of `hbt secure router-config` on the sim's
//! router. Certificates and passwords are made by the test.

use hbt_protocol::codec::encode;
use hbt_protocol::message::{AlexDone, Message, MissionEnd, PatchMsg, Roster};
use hbt_protocol::{NodeId, NodeKind, Patch, PatchId, PatchOp, RobotIdx, Subtree};
use hbt_tests::log::Records;
use hbt_tests::{Finished, Processes, cafe_domain, free_port, scenarios_dir};
use std::path::PathBuf;
use std::time::Duration;

/// The files of one secure mission, in a folder of its own.
struct Secure {
    dir: tempfile::TempDir,
    ca: PathBuf,
    router: PathBuf,
    client: PathBuf,
    endpoint: String,
}

const USERS: [(&str, &str); 3] = [
    ("alex", "pw-alex-1"),
    ("arm", "pw-arm-2"),
    ("rover", "pw-rover-3"),
];

fn password(user: &str) -> &'static str {
    USERS.iter().find(|(u, _)| *u == user).unwrap().1
}

impl Secure {
    fn new() -> Secure {
        let dir = tempfile::tempdir().unwrap();
        let certs = hbt_tests::certs::make(dir.path());
        let dictionary = dir.path().join("users.txt");
        let lines: Vec<String> = USERS.iter().map(|(u, p)| format!("{u}:{p}")).collect();
        std::fs::write(&dictionary, lines.join("\n") + "\n").unwrap();
        let port = free_port();
        let endpoint = format!("quic/127.0.0.1:{port}");
        let router = router_config(dir.path(), &certs, &dictionary, &endpoint, &["cafe"]);
        let client = client_config(dir.path(), &certs.ca, &endpoint);
        Secure {
            ca: certs.ca,
            router,
            client,
            endpoint,
            dir,
        }
    }

    /// The sim as the secure router, paced so that intruders have time.
    fn sim(&self, p: &mut Processes, mission: &str) {
        let cafe = scenarios_dir().join("cafe.toml");
        p.spawn(
            "sim",
            &[
                "sim",
                cafe.to_str().unwrap(),
                "--mission",
                mission,
                "--zenoh-config",
                self.router.to_str().unwrap(),
                "--pace-ms",
                "300",
                "--timeout-ms",
                "20000",
            ],
        );
    }

    /// A role as a TLS client, authenticated as `user` (or not at all).
    fn role(&self, p: &mut Processes, label: &str, role: &[&str], mission: &str, user: Option<(&str, &str)>) {
        spawn_role(p, label, role, mission, user, &self.client, "20000");
    }

    /// The café's roles, each with its own credentials.
    fn start(&self, mission: &str) -> Processes {
        let mut p = Processes::new();
        self.sim(&mut p, mission);
        self.role(
            &mut p,
            "alex",
            &["coordinator"],
            mission,
            Some(("alex", password("alex"))),
        );
        for r in ["arm", "rover"] {
            self.role(
                &mut p,
                r,
                &["agent", "--robot", r],
                mission,
                Some((r, password(r))),
            );
        }
        p
    }

    /// A Zenoh session of the test's own, over TLS as `user`.
    async fn session(&self, user: &str, pw: &str) -> zenoh::Result<zenoh::Session> {
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"client\"").unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"{}\"]", self.endpoint))
            .unwrap();
        c.insert_json5("scouting/multicast/enabled", "false").unwrap();
        c.insert_json5(
            "transport/link/tls/root_ca_certificate",
            &format!("{:?}", self.ca.to_str().unwrap()),
        )
        .unwrap();
        c.insert_json5("transport/auth/usrpwd/user", &format!("{user:?}"))
            .unwrap();
        c.insert_json5("transport/auth/usrpwd/password", &format!("{pw:?}"))
            .unwrap();
        zenoh::open(c).await
    }
}

/// `hbt secure client-config` for `endpoint`, written into `dir`.
fn client_config(dir: &std::path::Path, ca: &std::path::Path, endpoint: &str) -> PathBuf {
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args([
            "secure",
            "client-config",
            "--ca",
            ca.to_str().unwrap(),
            "--connect",
            endpoint,
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let path = dir.join("client.json5");
    std::fs::write(&path, out.stdout).unwrap();
    path
}

/// `hbt secure router-config TEAM... --listen endpoint` with the test's
/// certificates and users, written into `dir`.
fn router_config(
    dir: &std::path::Path,
    certs: &hbt_deploy::net::secure_run::Certificates,
    dictionary: &std::path::Path,
    endpoint: &str,
    team: &[&str],
) -> PathBuf {
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let mut args = vec!["secure".to_string(), "router-config".to_string()];
    args.extend(team.iter().map(|t| t.to_string()));
    for (flag, file) in [
        ("--ca", &certs.ca),
        ("--cert", &certs.certificate),
        ("--key", &certs.private_key),
    ] {
        args.extend([flag.to_string(), s(file)]);
    }
    args.extend([
        "--dictionary".into(),
        s(dictionary),
        "--listen".into(),
        endpoint.into(),
    ]);
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args(&args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let path = dir.join("router.json5");
    std::fs::write(&path, out.stdout).unwrap();
    path
}

/// A client configuration that dials the secure (QUIC) endpoint's port on plain TCP.
fn plain_tcp_config(dir: &std::path::Path, endpoint: &str) -> PathBuf {
    let port = endpoint.rsplit(':').next().unwrap();
    let path = dir.join("plain.json5");
    std::fs::write(
        &path,
        format!("{{ mode: \"client\", connect: {{ endpoints: [\"tcp/127.0.0.1:{port}\"] }} }}"),
    )
    .unwrap();
    path
}

/// Starts `hbt <role> cafe` with a Zenoh config file and, with `user`, its
/// credentials (the password in the environment).
fn spawn_role(
    p: &mut Processes,
    label: &str,
    role: &[&str],
    mission: &str,
    user: Option<(&str, &str)>,
    config: &std::path::Path,
    timeout_ms: &str,
) {
    let cafe = scenarios_dir().join("cafe.toml");
    let mut args: Vec<&str> = role.to_vec();
    args.extend([
        cafe.to_str().unwrap(),
        "--mission",
        mission,
        "--zenoh-config",
        config.to_str().unwrap(),
        "--timeout-ms",
        timeout_ms,
    ]);
    let env: Vec<(&str, &str)> = match user {
        Some((u, pw)) => {
            args.extend(["--zenoh-user", u]);
            vec![("HBT_ZENOH_PASSWORD", pw)]
        }
        None => vec![],
    };
    p.spawn_env(label, &args, &env);
}

fn by_label<'a>(out: &'a [Finished], label: &str) -> &'a Finished {
    out.iter().find(|f| f.label == label).unwrap()
}

fn assert_succeeded(out: &[Finished]) {
    if out.iter().any(|f| f.code != Some(0)) {
        for f in out {
            eprintln!("=== {} {:?}\n{}\n{}", f.label, f.code, f.stdout, f.stderr);
        }
    }
    for f in out {
        assert_eq!(f.code, Some(0), "{}: {}\n{}", f.label, f.stdout, f.stderr);
    }
    let sim = by_label(out, "sim");
    let log = sim.log();
    assert!(
        log.ended(true) && log.did(&cafe_domain(), "arm.PutOn(bottle, counter_spot)"),
        "{}",
        sim.stdout
    );
}

#[test]
fn the_cafe_runs_over_quic_with_passwords_and_access_rules() {
    let s = Secure::new();
    let p = s.start("secure");
    let out = p.wait(Duration::from_secs(60));
    assert_succeeded(&out);
    let alex = by_label(&out, "alex");
    let d = cafe_domain();
    let to_rover = Some(("arm".into(), "rover".into(), "on(bottle, counter)".into()));
    assert!(
        alex.log().iter().any(|r| r.delegation(&d) == to_rover),
        "{}",
        alex.stdout
    );
    drop(s.dir);
}

#[test]
fn a_session_without_the_right_credentials_cannot_join() {
    let s = Secure::new();
    let mission = "closed";
    let mut p = Processes::new();
    s.sim(&mut p, mission);
    // Each tries for 1.5 s, then gives up.
    let short = |label: &str, p: &mut Processes, user: Option<(&str, &str)>, config: &PathBuf| {
        spawn_role(
            p,
            label,
            &["agent", "--robot", "arm"],
            mission,
            user,
            config,
            "1500",
        );
    };
    short("no user", &mut p, None, &s.client);
    short("wrong password", &mut p, Some(("arm", "guess")), &s.client);
    short("unknown user", &mut p, Some(("mallory", "pw-arm-2")), &s.client);
    // Plain TCP to the secure (QUIC) port, with the right password.
    let plain = plain_tcp_config(s.dir.path(), &s.endpoint);
    short("plain tcp", &mut p, Some(("arm", password("arm"))), &plain);
    // The intruders give up; then the sim (which waits for the team) is stopped.
    let intruders = ["no user", "wrong password", "unknown user", "plain tcp"];
    assert!(
        hbt_tests::wait_until(Duration::from_secs(20), || {
            intruders.iter().all(|l| p.exited(l))
        }),
        "the intruders end"
    );
    p.kill("sim");
    let out = p.wait(Duration::from_secs(20));
    assert_refused(&out, &intruders);
}

/// Each of `labels` gave up: no session could be opened.
fn assert_refused(out: &[Finished], labels: &[&str]) {
    for l in labels {
        let f = by_label(out, l);
        assert_eq!(f.code, Some(2), "{l}: {}", f.stderr);
        assert!(
            f.error().contains("cannot open a Zenoh session"),
            "{l}: {}",
            f.stderr
        );
    }
}

/// A well-formed patch for the rover that inserts one of the arm's actions
/// at the root of its tree: the rover refuses it (not its own action) if it
/// ever gets it.
fn foreign_patch() -> Message {
    let scn = hbt_deploy::builtin::load("cafe").unwrap();
    let d = &scn.domain;
    let arm = d.robot("arm").unwrap();
    let kind = d.robot_kind(arm);
    let schema = kind.actions.iter().position(|a| a.name == "Grab").unwrap();
    let bottle = d.object("bottle").unwrap();
    let counter = d.object("counter").unwrap();
    let action = hbt_protocol::GroundAction {
        robot: arm,
        schema: schema as u16,
        args: vec![d.robots[arm.index()].object, bottle, counter],
    };
    Message::Patch(PatchMsg {
        robot: d.robot("rover").unwrap(),
        act_now: None,
        patch: Patch {
            id: PatchId(0xdead_0001),
            base_version: 1,
            ops: vec![PatchOp::Insert {
                parent: NodeId::ROOT,
                index: 0,
                subtree: Subtree::leaf(NodeId(0xdead_0002), NodeKind::Action(action)),
            }],
        },
    })
}

#[test]
fn one_robots_credentials_cannot_patch_another_or_speak_for_alex_or_the_sim() {
    let s = Secure::new();
    let mission = "guarded";
    let p = s.start(mission);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (peeked, alex_saw) = rt.block_on(async {
        let mallory = {
            let mut session = None;
            for _ in 0..100 {
                if let Ok(x) = s.session("arm", password("arm")).await {
                    session = Some(x);
                    break;
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            session.expect("arm's credentials open a session")
        };
        let k = |rest: &str| format!("hbt/{mission}/{rest}");
        // Reading another robot's keys (those it does not write itself:
        // a session gets its own puts): the subscription is refused.
        let peek = mallory
            .declare_subscriber(k("robot/rover/{tick,report,cmd}"))
            .await
            .unwrap();
        // For comparison, Alex's credentials may read the reports.
        let alex = s.session("alex", password("alex")).await.unwrap();
        let reports = alex.declare_subscriber(k("robot/*/report")).await.unwrap();
        let patch = encode(&foreign_patch()).unwrap();
        let end = encode(&Message::End(MissionEnd {
            success: false,
            reason: "forged by arm".into(),
            ticks: 0,
            actions: 0,
            actions_failed: 0,
            completed: vec![],
        }))
        .unwrap();
        let roster = |tick| {
            encode(&Message::Roster(Roster {
                tick,
                absent: vec![RobotIdx(1)],
                lost: vec![RobotIdx(1)],
            }))
            .unwrap()
        };
        let done = |tick| {
            encode(&Message::AlexDone(AlexDone {
                tick: Some(tick),
                failure: Some("forged by arm".into()),
                halts: vec![],
                protect: vec![],
            }))
            .unwrap()
        };
        // A tick far ahead: delivered, the rover would take every real tick
        // after it for an old one.
        let scn = hbt_deploy::builtin::load("cafe").unwrap();
        let rover = scn.domain.robot("rover").unwrap();
        let far_tick = encode(&Message::Tick(hbt_protocol::message::TickMsg {
            tick: 1000,
            observation: hbt_protocol::message::Observation {
                robot: rover,
                tick: 1000,
                visible: vec![],
                atoms: vec![],
            },
            statuses: vec![],
            protect: vec![],
        }))
        .unwrap();
        // Every forgery, many times over while the mission runs.
        for round in 0..20u64 {
            mallory
                .put(k("robot/rover/tick"), far_tick.clone())
                .await
                .unwrap();
            for tick in 0..10 {
                mallory.put(k("robot/rover/patch"), patch.clone()).await.unwrap();
                mallory.put(k("alex/done"), done(tick)).await.unwrap();
                mallory.put(k("sim/roster"), roster(tick)).await.unwrap();
            }
            if round == 19 {
                mallory.put(k("sim/end"), end.clone()).await.unwrap();
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        // Asking for the rover's tree: the query goes nowhere (no answer).
        let answers = mallory
            .get(k("robot/rover/tree"))
            .timeout(Duration::from_secs(1))
            .await
            .unwrap();
        let mut answered = 0;
        while let Ok(reply) = answers.recv_async().await {
            if reply.result().is_ok() {
                answered += 1;
            }
        }
        assert_eq!(
            answered, 0,
            "arm's credentials get no answer for the rover's tree"
        );
        // Alex's credentials may patch the rover: the rover itself refuses
        // an action that is not its own (defence in depth).
        alex.put(k("robot/rover/patch"), patch.clone()).await.unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut peeked = 0;
        while let Ok(Some(_)) = peek.try_recv() {
            peeked += 1;
        }
        let mut alex_saw = 0;
        while let Ok(Some(_)) = reports.try_recv() {
            alex_saw += 1;
        }
        mallory.close().await.unwrap();
        alex.close().await.unwrap();
        (peeked, alex_saw)
    });
    let out = p.wait(Duration::from_secs(60));
    assert_succeeded(&out);
    assert_eq!(peeked, 0, "arm's credentials read nothing of the rover's keys");
    assert!(alex_saw > 0, "Alex's credentials do read the reports");
    let rover = by_label(&out, "rover");
    let refusals: Vec<String> = rover
        .log()
        .events()
        .into_iter()
        .filter_map(|e| match e {
            hbt_protocol::Event::PatchRefused { error, .. } => Some(error),
            _ => None,
        })
        .collect();
    assert_eq!(
        refusals.len(),
        1,
        "only Alex's copy reached the rover, and it refused it: {}",
        rover.stdout
    );
    assert!(
        refusals[0].contains("is not in this robot's library"),
        "{refusals:?}"
    );
    let alex = by_label(&out, "alex");
    assert!(
        !alex
            .log()
            .events()
            .iter()
            .any(|e| matches!(e, hbt_protocol::Event::RobotLost { .. })),
        "no forged roster reached Alex: {}",
        alex.stdout
    );
}

/// `hbt run --secure` is the whole recipe in one command: a journaled
/// mission whose router takes TLS only, a password per role made for the
/// run, and the team's access rules; a stranger cannot open a session on it
/// while it runs.
#[test]
fn hbt_run_secure_starts_a_journaled_mission_that_strangers_cannot_join() {
    let dir = tempfile::tempdir().unwrap();
    let certs = hbt_tests::certs::make(dir.path());
    let state = dir.path().join("state");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let mut p = Processes::new();
    p.spawn(
        "run",
        &[
            "run",
            "cafe",
            "--secure",
            "--certs",
            &s(dir.path()),
            "--state-dir",
            &s(&state),
            "--pace-ms",
            "1000",
            "--timeout-ms",
            "20000",
            "--json",
        ],
    );
    let router_record = |p: &Processes| router_of(&p.stdout("run"));
    assert!(
        hbt_tests::wait_until(Duration::from_secs(20), || router_record(&p).is_some()),
        "{}",
        p.stdout("run")
    );
    let r = router_record(&p).unwrap();
    let endpoint = r.str("endpoint").unwrap().to_string();
    assert!(endpoint.starts_with("quic/127.0.0.1:"), "{endpoint}");
    assert_eq!(r.0["secure"], true);
    // Strangers: a client that trusts the CA but has no password or a
    // wrong one, and one on plain TCP with a robot's name.
    let client = client_config(dir.path(), &certs.ca, &endpoint);
    let plain = plain_tcp_config(dir.path(), &endpoint);
    let intruders = [
        ("no user", None, &client),
        ("wrong password", Some(("arm", "guess")), &client),
        ("plain tcp", Some(("arm", "guess")), &plain),
    ];
    for (label, user, config) in intruders {
        spawn_role(
            &mut p,
            label,
            &["agent", "--robot", "arm"],
            "any",
            user,
            config,
            "1500",
        );
    }
    assert!(
        hbt_tests::wait_until(Duration::from_secs(20), || {
            intruders.iter().all(|(l, _, _)| p.exited(l))
        }),
        "the intruders end"
    );
    assert!(
        !p.exited("run"),
        "the mission still runs while the strangers are refused"
    );
    let out = p.wait(Duration::from_secs(60));
    assert_refused(&out, &intruders.map(|(l, _, _)| l));
    let run = by_label(&out, "run");
    assert_eq!(run.code, Some(0), "{}\n{}", run.stdout, run.stderr);
    let summary: serde_json::Value = serde_json::from_str(run.stdout.lines().last().unwrap()).unwrap();
    assert_eq!(summary["success"], true, "{summary}");
    let mut journals: Vec<_> = std::fs::read_dir(&state)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    journals.sort();
    assert!(
        journals.len() == 2
            && journals[0].starts_with("alex-")
            && journals[1].starts_with("sim-")
            && journals.iter().all(|j| j.ends_with(".journal")),
        "Alex and the sim journal the mission: {journals:?}"
    );
}

/// Without --certs the run makes its own certificate authority, and leaves
/// none of its files behind.
#[test]
fn hbt_run_secure_makes_its_own_certificates_and_removes_them() {
    let mut p = Processes::new();
    p.spawn("run", &["run", "cafe", "--secure", "--json"]);
    let out = p.wait(Duration::from_secs(60));
    let run = by_label(&out, "run");
    assert_eq!(run.code, Some(0), "{}\n{}", run.stdout, run.stderr);
    let router = router_of(&run.stdout).expect("the router's record");
    let files = router
        .str("files")
        .expect("the router's record names the run's files");
    assert!(files.contains("hbt-secure-"), "{files}");
    assert!(!std::path::Path::new(files).exists(), "{files} is removed");
    let summary: serde_json::Value = serde_json::from_str(run.stdout.lines().last().unwrap()).unwrap();
    assert_eq!(summary["success"], true, "{summary}");
}

/// The launcher's `router` record among `hbt run`'s output (its report lines
/// are text, its log lines JSON records).
fn router_of(stdout: &str) -> Option<hbt_tests::log::Record> {
    let json: Vec<&str> = stdout.lines().filter(|l| l.starts_with("{\"")).collect();
    hbt_tests::log::records(&json.join("\n"))
        .into_iter()
        .find(|r| r.kind() == "router")
}

/// Robots on their own executors under --secure: the Python executor joins
/// over TLS as `exec.arm.rover`, with its password in the environment, and
/// the mission with no sim succeeds.
#[test]
fn hbt_run_secure_covers_robots_on_their_own_executors() {
    let Some(python) = hbt_tests::python_with_zenoh() else {
        return;
    };
    let executor = format!(
        "arm,rover={} {}",
        python.display(),
        hbt_tests::python_executor("cafe.py").display()
    );
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args([
            "run",
            "cafe",
            "--secure",
            "--executor",
            &executor,
            "--no-sim",
            "--max-ticks",
            "4000",
            "--timeout-ms",
            "10000",
            "--json",
        ])
        .env("HBT_LOG_FORMAT", "json")
        .env("HBT_TIME_SCALE", "0.03")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let router = router_of(&stdout).expect("the router's record");
    assert_eq!(router.0["secure"], true);
    assert!(router.str("endpoint").unwrap().starts_with("quic/"));
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(summary["success"], true, "{summary}");
    let records = hbt_tests::log::records_among(&stdout);
    let d = hbt_tests::cafe_domain();
    use hbt_tests::log::Records;
    assert!(records.did(&d, "rover.PutOn(bottle, counter)"));
    assert!(records.did(&d, "arm.PutOn(bottle, counter_spot)"));
}

/// A router shared by two missions (`hbt secure router-config --mission
/// m1=cafe --mission m2=cafe`), each team with its own users: both cafés
/// run at once through it, and one mission's credentials read nothing of
/// the other's keys, while they do read their own.
#[test]
fn two_missions_on_one_router_each_with_its_own_users_cannot_read_each_other() {
    two_missions_apart(1);
}

/// The same on a secure mesh of two routers that authenticate to each
/// other (`--mesh-user`, `hbt router --zenoh-user`): each mission's sim and
/// Alex on one router, its robots on the other, so every message crosses
/// the link; still none of m2's reaches m1's credentials.
#[test]
fn two_missions_on_a_secure_mesh_of_two_routers_cannot_read_each_other() {
    two_missions_apart(2);
}

fn two_missions_apart(routers: usize) {
    let dir = tempfile::tempdir().unwrap();
    let certs = hbt_tests::certs::make(dir.path());
    let missions = ["m1", "m2"];
    let roles = ["alex", "sim", "arm", "rover"];
    let pw = |m: &str, role: &str| format!("pw-{m}-{role}");
    let mut lines = String::from("mesh:pw-mesh\n");
    for m in missions {
        for r in roles {
            lines.push_str(&format!("{m}.{r}:{}\n", pw(m, r)));
        }
    }
    let dictionary = dir.path().join("users.txt");
    std::fs::write(&dictionary, lines).unwrap();
    let endpoints: Vec<String> = (0..routers)
        .map(|_| format!("quic/127.0.0.1:{}", free_port()))
        .collect();
    // The routers alone, ended with the test; each dials those before it.
    let mut mesh = Processes::new();
    for (i, ep) in endpoints.iter().enumerate() {
        let sub = dir.path().join(format!("router{i}"));
        std::fs::create_dir(&sub).unwrap();
        let config = router_config(
            &sub,
            &certs,
            &dictionary,
            ep,
            &[
                "--mission",
                "m1=cafe",
                "--mission",
                "m2=cafe",
                "--mesh-user",
                "mesh",
                "--mesh-cert-name",
                "localhost",
            ],
        );
        let mut args = vec![
            "router".to_string(),
            "--zenoh-config".into(),
            config.to_str().unwrap().into(),
        ];
        for before in &endpoints[..i] {
            args.extend(["--connect".into(), before.clone()]);
        }
        args.extend(["--zenoh-user".into(), "mesh".into()]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        mesh.spawn_env(&format!("router{i}"), &args, &[("HBT_ZENOH_PASSWORD", "pw-mesh")]);
    }
    for i in 1..routers {
        assert!(
            mesh.wait_for(&format!("router{i}"), Duration::from_secs(10), |x| x.kind()
                == "router_linked"),
            "router{i} linked: {:?}",
            mesh.all_records(&format!("router{i}"))
        );
    }
    // Mission k's sim and Alex on router k, its robots on the next. Each
    // router's client file is written once, before any role starts: with
    // one router both missions share it, and rewriting it while a role
    // reads it gave that role an empty file.
    let clients: Vec<PathBuf> = (0..routers)
        .map(|i| client_config(&dir.path().join(format!("router{i}")), &certs.ca, &endpoints[i]))
        .collect();
    let client = |i: usize| clients[i % routers].clone();
    let secure = Secure {
        ca: certs.ca.clone(),
        router: PathBuf::new(),
        client: PathBuf::new(),
        endpoint: endpoints[1 % routers].clone(),
        // (the files are `dir`'s, kept to the end)
        dir: tempfile::tempdir().unwrap(),
    };
    let rt = tokio::runtime::Runtime::new().unwrap();
    // m1's Alex, where m1's robots are, watches the reports of m1 and of
    // m2 (that subscription is refused) before either mission starts.
    let (watcher, own, foreign, everything) = rt.block_on(async {
        let mut session = None;
        for _ in 0..100 {
            if let Ok(x) = secure.session("m1.alex", &pw("m1", "alex")).await {
                session = Some(x);
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let watcher = session.expect("m1.alex's credentials open a session");
        let own = watcher.declare_subscriber("hbt/m1/robot/*/report").await.unwrap();
        let foreign = watcher.declare_subscriber("hbt/m2/robot/*/report").await.unwrap();
        let everything = watcher.declare_subscriber("hbt/m2/**").await.unwrap();
        (watcher, own, foreign, everything)
    });
    let mut teams = Vec::new();
    for (k, m) in missions.iter().enumerate() {
        let (home, away) = (client(k), client(k + 1));
        let mut p = Processes::new();
        let user = |r: &str| (format!("{m}.{r}"), pw(m, r));
        let (u, w) = user("sim");
        spawn_role(
            &mut p,
            "sim",
            &["sim", "--pace-ms", "100"],
            m,
            Some((&u, &w)),
            &home,
            "20000",
        );
        let (u, w) = user("alex");
        spawn_role(
            &mut p,
            "alex",
            &["coordinator"],
            m,
            Some((&u, &w)),
            &home,
            "20000",
        );
        for r in ["arm", "rover"] {
            let (u, w) = user(r);
            spawn_role(
                &mut p,
                r,
                &["agent", "--robot", r],
                m,
                Some((&u, &w)),
                &away,
                "20000",
            );
        }
        teams.push(p);
    }
    let finished: Vec<Vec<Finished>> = teams
        .into_iter()
        .map(|p| p.wait(Duration::from_secs(60)))
        .collect();
    for out in &finished {
        assert_succeeded(out);
    }
    let (own, foreign, everything) = rt.block_on(async {
        let count =
            |s: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>| {
                let mut n = 0;
                while let Ok(Some(_)) = s.try_recv() {
                    n += 1;
                }
                n
            };
        let counts = (count(&own), count(&foreign), count(&everything));
        watcher.close().await.unwrap();
        counts
    });
    assert!(own > 0, "m1's credentials read m1's reports");
    assert_eq!(foreign, 0, "m1's credentials read none of m2's reports");
    assert_eq!(everything, 0, "nor anything else of m2's");
    drop(mesh);
}
