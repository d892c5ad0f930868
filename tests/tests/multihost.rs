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

/// A router in each of three hosts (network namespaces), peered in a line
/// through the core (B - A - C): the sim and Alex behind A, the robots
/// behind B and C, each dialling its own host's router first and the
/// core's as its fallback.
fn mesh_across_hosts(scenario: &str, robots: &[String], tag: &str) -> Vec<hbt_tests::Finished> {
    let hosts = Hosts::new(tag, &["x", "y"]);
    let mut routers = hbt_tests::Processes::new();
    routers.spawn_in(
        &hosts.core,
        "router_a",
        &["router", "--listen", "tcp/0.0.0.0:7447"],
    );
    for (i, peer) in hosts.peers.iter().enumerate() {
        let core = format!("tcp/{}:7447", peer.core_addr);
        routers.spawn_in(
            &peer.ns,
            &format!("router_{}", ["b", "c"][i]),
            &["router", "--listen", "tcp/0.0.0.0:7447", "--connect", &core],
        );
    }
    assert!(routers.wait_for("router_a", Duration::from_secs(10), |x| x.kind() == "router_up"));
    // The roles start once the outer routers have joined the core's: a
    // token declared through a router not yet linked may never reach the rest.
    for r in ["router_b", "router_c"] {
        assert!(
            routers.wait_for(r, Duration::from_secs(10), |x| x.kind() == "router_linked"),
            "{r} linked"
        );
    }
    let mut p = hbt_tests::Processes::new();
    let common = ["--mission", "mesh", "--timeout-ms", "30000"];
    let local = "tcp/127.0.0.1:7447";
    for role in ["sim", "coordinator"] {
        p.spawn_in(
            &hosts.core,
            role,
            &[&[role, scenario, "--connect", local][..], &common].concat(),
        );
    }
    for (k, robot) in robots.iter().enumerate() {
        let peer = &hosts.peers[k % 2];
        let core = format!("tcp/{}:7447", peer.core_addr);
        p.spawn_in(
            &peer.ns,
            robot,
            &[
                &[
                    "agent",
                    "--robot",
                    robot,
                    scenario,
                    "--connect",
                    local,
                    "--connect",
                    &core,
                ][..],
                &common,
            ]
            .concat(),
        );
    }
    let out = p.wait(Duration::from_secs(120));
    drop(routers);
    drop(hosts);
    out
}

#[test]
fn a_mesh_of_routers_on_three_hosts_completes_the_cafe_and_a_warehouse() {
    if let Some(why) = unavailable() {
        eprintln!("SKIPPED a_mesh_of_routers_on_three_hosts_completes_the_cafe_and_a_warehouse: {why}");
        return;
    }
    let tag = format!("{}", std::process::id() % 100_000 + 1);
    let cafe = hbt_tests::scenarios_dir().join("cafe.toml");
    let robots = ["arm".to_string(), "rover".to_string()];
    let out = mesh_across_hosts(cafe.to_str().unwrap(), &robots, &format!("{tag}m"));
    for f in &out {
        assert_eq!(f.code, Some(0), "{} exited {:?}: {}", f.label, f.code, f.stderr);
    }
    let d = hbt_tests::cafe_domain();
    assert!(
        out[0].log().did(&d, "arm.PutOn(bottle, counter_spot)"),
        "{}",
        out[0].stdout
    );

    // 30 robots, half behind each outer router: the same ticks as in process.
    let w = hbt_bench::warehouse::WarehouseSpec {
        robots: 30,
        items: 30,
        arms: 0,
        seed: 2,
    }
    .generate();
    let (_dir, file) = hbt_tests::write_variant(&w.text);
    let file = file.to_str().unwrap();
    let scn = std::sync::Arc::new(hbt_deploy::builtin::load(file).unwrap());
    let opts = hbt_deploy::mission::MissionOptions {
        seed: 0,
        max_ticks: None,
        record: false,
        llm: None,
    };
    let inproc = hbt_deploy::mission::run_in_process(scn.clone(), &opts, &mut |_| {}).unwrap();
    let robots: Vec<String> = scn.domain.robots.iter().map(|r| r.name.clone()).collect();
    let out = mesh_across_hosts(file, &robots, &format!("{tag}w"));
    for f in &out {
        assert_eq!(f.code, Some(0), "{} exited {:?}: {}", f.label, f.code, f.stderr);
    }
    let ended = out[0]
        .log()
        .into_iter()
        .find(|r| r.kind() == "mission_ended")
        .expect("the sim's end");
    assert!(inproc.success);
    assert_eq!(
        ended.0.get("success"),
        Some(&serde_json::json!(true)),
        "{}",
        out[0].stdout
    );
    let ticks = out[0].log().iter().filter_map(|r| r.tick()).max().unwrap_or(0) + 1;
    assert_eq!(ticks, inproc.ticks, "the same ticks as in process");
}
