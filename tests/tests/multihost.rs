//! Agents on their own test hosts (network namespaces with veth links made
//! by the test), Alex and the sim on another, over TCP. Runs where the test
//! can make namespaces (root and `ip`, as in CI); elsewhere it says why and
//! passes without running.

use hbt_tests::log::Records;
use hbt_tests::netns::{Hosts, start_cafe, unavailable};
use std::time::Duration;

#[test]
fn agents_on_other_hosts_complete_the_cafe() {
    if let Some(why) = unavailable() {
        eprintln!("SKIPPED agents_on_other_hosts_complete_the_cafe: {why}");
        return;
    }
    let tag = format!("{}", std::process::id() % 100_000);
    let hosts = Hosts::new(&tag, &["arm", "rover"]);
    let p = start_cafe(&hosts, "multihost", &[], &[]);
    let out = p.wait(Duration::from_secs(60));
    for f in &out {
        assert_eq!(f.code, Some(0), "{} exited {:?}: {}", f.label, f.code, f.stderr);
    }
    assert!(
        out[0]
            .log()
            .did(&hbt_tests::cafe_domain(), "arm.PutOn(bottle, counter_spot)"),
        "{}",
        out[0].stdout
    );
    drop(hosts);
}
