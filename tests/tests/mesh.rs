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
    let scn = Arc::new(hbt_deploy::builtin::load(file).unwrap());
    let opts = LaunchOptions {
        exe: Some(hbt_tests::hbt_binary()),
        mesh: Some(mesh),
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
    };
    assert_eq!((mesh.robot_routers(0)[0], mesh.robot_routers(1)[0]), (1, 2));
    same_on_mesh("café, a line of 3", cafe.to_str().unwrap(), mesh);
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
    };
    same_on_mesh("warehouse of 12, a triangle", file.to_str().unwrap(), mesh);
}

#[test]
fn each_robot_dials_its_own_router_first_then_the_others() {
    let m = Mesh {
        routers: 3,
        line: false,
    };
    assert_eq!(m.robot_routers(0), vec![1, 2, 0]);
    assert_eq!(m.robot_routers(1), vec![2, 0, 1]);
    assert_eq!(m.robot_routers(2), vec![1, 2, 0]);
    assert_eq!((m.dials(0), m.dials(2)), (0..0, 0..2));
    let line = Mesh {
        routers: 3,
        line: true,
    };
    assert_eq!(line.dials(2), 1..2);
    let one = Mesh {
        routers: 1,
        line: false,
    };
    assert_eq!(one.robot_routers(4), vec![0]);
}
