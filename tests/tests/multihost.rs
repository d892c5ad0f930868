//! Agents on their own test hosts (network namespaces with veth links made
//! by the test), Alex and the sim on another, over TCP. Runs where the test
//! can make namespaces (root and `ip`, as in CI); elsewhere it says why and
//! passes without running.

use hbt_tests::netns::{Hosts, unavailable};
use hbt_tests::{Processes, scenarios_dir};
use std::time::Duration;

#[test]
fn agents_on_other_hosts_complete_the_cafe() {
    if let Some(why) = unavailable() {
        eprintln!("SKIPPED agents_on_other_hosts_complete_the_cafe: {why}");
        return;
    }
    let tag = format!("{}", std::process::id() % 100_000);
    let hosts = Hosts::new(&tag, &["arm", "rover"]);
    let cafe = scenarios_dir().join("cafe.toml");
    let cafe = cafe.to_str().unwrap();
    let mut p = Processes::new();
    let common = ["--mission", "multihost", "--timeout-ms", "10000"];
    // The sim is the router on the core host, reachable on both links.
    p.spawn_in(
        &hosts.core,
        "sim",
        &[
            &["sim", cafe, "--mode", "router", "--listen", "tcp/0.0.0.0:7447"][..],
            &common,
        ]
        .concat(),
    );
    p.spawn_in(
        &hosts.core,
        "alex",
        &[
            &["coordinator", cafe, "--connect", "tcp/127.0.0.1:7447"][..],
            &common,
        ]
        .concat(),
    );
    for (name, peer) in ["arm", "rover"].iter().zip(&hosts.peers) {
        let ep = format!("tcp/{}:7447", peer.core_addr);
        p.spawn_in(
            &peer.ns,
            name,
            &[&["agent", "--robot", name, cafe, "--connect", &ep][..], &common].concat(),
        );
    }
    let out = p.wait(Duration::from_secs(60));
    for f in &out {
        assert_eq!(f.code, Some(0), "{} exited {:?}: {}", f.label, f.code, f.stderr);
    }
    assert!(
        out[0]
            .stdout
            .contains("sim: done arm.PutOn(bottle, counter_spot)"),
        "{}",
        out[0].stdout
    );
    drop(hosts);
}
