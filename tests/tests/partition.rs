//! Network partitions: each robot on a test host of its own (a network
//! namespace with a veth link to the core host, made by the test), the sim
//! and Alex on the core host. The test takes a robot's link down for a few
//! seconds (`ip link set down`) mid-mission and brings it back. Runs where
//! the test can make namespaces (root and `ip`, as in CI); elsewhere it says
//! why and passes without running.

use hbt_tests::log::Records;
use hbt_tests::netns::{Hosts, start_cafe, unavailable};
use hbt_tests::{Finished, Processes, cafe_domain};
use std::process::Command;
use std::time::Duration;

/// A tick every 400 ms at least: a mission long enough to cut.
const PACED: [&str; 2] = ["--pace-ms", "400"];

fn link(ns: &str, dev: &str, state: &str) {
    let out = Command::new("ip")
        .args(["-n", ns, "link", "set", "dev", dev, state])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// Waits for the delegation to the rover, cuts the rover's link for
/// `down`, and brings it back.
fn cut_the_rover(p: &Processes, hosts: &Hosts, down: Duration) {
    let d = cafe_domain();
    let to_rover = Some(("arm".into(), "rover".into(), "on(bottle, counter)".into()));
    assert!(
        p.wait_for("alex", Duration::from_secs(30), |r| r.delegation(&d) == to_rover),
        "{}",
        p.stdout("alex")
    );
    let rover = &hosts.peers[1];
    link(&rover.ns, &rover.link, "down");
    std::thread::sleep(down);
    link(&rover.ns, &rover.link, "up");
}

fn assert_succeeded(out: &[Finished]) -> &Finished {
    for f in out {
        assert_eq!(
            f.code,
            Some(0),
            "{} exited {:?}: {}\n{}",
            f.label,
            f.code,
            f.stdout,
            f.stderr
        );
    }
    let sim = &out[0];
    let log = sim.log();
    assert!(
        log.ended(true) && log.did(&cafe_domain(), "arm.PutOn(bottle, counter_spot)"),
        "{}",
        sim.stdout
    );
    sim
}

#[test]
fn a_short_partition_stops_the_clock_and_the_mission_completes() {
    if let Some(why) = unavailable() {
        eprintln!("SKIPPED a_short_partition_stops_the_clock_and_the_mission_completes: {why}");
        return;
    }
    let tag = format!("s{}", std::process::id() % 10_000);
    let hosts = Hosts::new(&tag, &["arm", "rover"]);
    let p = start_cafe(&hosts, "shortcut", &PACED, &["--grace-ms", "10000"]);
    cut_the_rover(&p, &hosts, Duration::from_secs(3));
    let out = p.wait(Duration::from_secs(90));
    let sim = assert_succeeded(&out);
    // The link was gone for less than Zenoh's lease: nobody was lost, the
    // clock waited, and said so each second.
    let log = sim.log();
    assert!(log.has("clock_waiting", None), "{}", sim.stdout);
    assert!(!log.has("robot_given_up", None), "{}", sim.stdout);
    drop(hosts);
}

/// The rover's lease ends while the clock waits for its commands (its
/// tick cannot reach it): the tick is held for it, and once its link is
/// back the same process answers the tick again and goes on, nothing lost
/// (no join again, nobody given up).
#[test]
fn a_partition_longer_than_the_lease_holds_the_tick_and_the_same_robot_process_goes_on() {
    if let Some(why) = unavailable() {
        eprintln!(
            "SKIPPED a_partition_longer_than_the_lease_holds_the_tick_and_the_same_robot_process_goes_on: {why}"
        );
        return;
    }
    let tag = format!("l{}", std::process::id() % 10_000);
    let hosts = Hosts::new(&tag, &["arm", "rover"]);
    // A one-second lease: Zenoh closes the rover's session during the cut,
    // its liveliness token goes, and the client dials again after it.
    let extra = [
        "--grace-ms",
        "15000",
        "--zenoh-cfg",
        "transport/link/tx/lease:1000",
    ];
    let p = start_cafe(&hosts, "longcut", &PACED, &extra);
    cut_the_rover(&p, &hosts, Duration::from_secs(4));
    let out = p.wait(Duration::from_secs(90));
    let sim = assert_succeeded(&out);
    let log = sim.log();
    assert!(log.has("tick_held", Some("rover")), "{}", sim.stdout);
    assert!(log.has("resumed", Some("rover")), "{}", sim.stdout);
    assert!(!log.has("robot_given_up", None), "{}", sim.stdout);
    assert!(!log.has("rejoined", Some("rover")), "{}", sim.stdout);
    assert!(
        log.did(&cafe_domain(), "rover.PutOn(bottle, counter)"),
        "{}",
        sim.stdout
    );
    drop(hosts);
}
