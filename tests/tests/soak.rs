//! `hbt bench soak`: missions one after another against one router, every
//! role its own process; the samples say how the long-lived process fares.

#[test]
fn missions_in_a_row_share_one_router_and_are_sampled() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    hbt_tests::hbt_ok(&[
        "bench",
        "soak",
        "cafe",
        "--missions",
        "4",
        "--every",
        "2",
        "--out",
        d,
    ]);
    let report = hbt_tests::read_json(&dir.path().join("soak.json"));
    assert!(report["router"].as_str().unwrap().starts_with("tcp/127.0.0.1:"));
    let samples = report["samples"].as_array().unwrap();
    let at: Vec<u64> = samples.iter().map(|s| s["missions"].as_u64().unwrap()).collect();
    assert_eq!(at, [1, 2, 4], "after the first, then every 2nd");
    for s in samples {
        assert_eq!(s["succeeded"], s["missions"], "{s}");
        assert!(s["rss_mb"].as_f64().unwrap() > 0.0 && s["open_fds"].as_u64().unwrap() > 0);
    }
    assert!(report["failures"].as_array().unwrap().is_empty());
    let csv = std::fs::read_to_string(dir.path().join("soak.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "a header and three samples: {csv}");
}

#[test]
fn missions_at_once_on_a_mesh_all_succeed() {
    // Three missions at a time, each with its own id, on three routers
    // (the sim and Alex on the first, the robots on the others).
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    hbt_tests::hbt_ok(&[
        "bench",
        "soak",
        "cafe",
        "--missions",
        "6",
        "--concurrent",
        "3",
        "--mesh",
        "3",
        "--every",
        "3",
        "--out",
        d,
    ]);
    let report = hbt_tests::read_json(&dir.path().join("soak.json"));
    assert_eq!(report["routers"].as_array().unwrap().len(), 3);
    let samples = report["samples"].as_array().unwrap();
    let at: Vec<u64> = samples.iter().map(|s| s["missions"].as_u64().unwrap()).collect();
    assert_eq!(at, [3, 6], "after each batch of three");
    for s in samples {
        assert_eq!(s["succeeded"], s["missions"], "{s}");
    }
    assert!(report["failures"].as_array().unwrap().is_empty(), "{report}");
}

#[test]
fn an_unknown_scenario_is_named() {
    let out = std::process::Command::new(hbt_tests::hbt_binary())
        .args(["bench", "soak", "no_such_scenario", "--missions", "1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no_such_scenario"));
}

#[test]
fn secure_missions_at_once_on_a_mesh_each_with_its_own_users_stay_apart() {
    // Two missions at a time on a secure mesh of two routers (QUIC, a
    // password per role, rules per mission): both succeed, and the first
    // one's credentials read its own robots' reports and nothing of the
    // other's keys.
    let (_dir, report) = soak(&[
        "--missions",
        "4",
        "--concurrent",
        "2",
        "--mesh",
        "2",
        "--secure",
        "--every",
        "2",
    ]);
    for s in report["samples"].as_array().unwrap() {
        assert_eq!(s["succeeded"], s["missions"], "{s}");
    }
    let isolation = &report["isolation"];
    assert!(isolation["own_reports"].as_u64().unwrap() > 0, "{isolation}");
    assert_eq!(isolation["others_messages"], 0, "{isolation}");
    assert_eq!(isolation["others"], serde_json::json!(["s1"]));
}

/// `hbt bench soak cafe ARGS --out DIR`, and its soak.json.
fn soak(args: &[&str]) -> (tempfile::TempDir, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap().to_string();
    let mut all = vec!["bench", "soak", "cafe"];
    all.extend(args);
    all.extend(["--out", &d]);
    hbt_tests::hbt_ok(&all);
    let report = hbt_tests::read_json(&dir.path().join("soak.json"));
    (dir, report)
}
