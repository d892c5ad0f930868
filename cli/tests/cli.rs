//! The `hbt` binary as a user runs it: exit codes, `--json`, and messages for
//! bad input that name the file, the line and the offending name.

use std::process::{Command, Output};

fn hbt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hbt"))
        .args(args)
        .output()
        .expect("run hbt")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn cafe_succeeds_and_prints_json_last() {
    let o = Command::new(env!("CARGO_BIN_EXE_hbt"))
        .args(["run", "cafe", "--in-process", "--seed", "1", "--json"])
        .env("HBT_LOG_FORMAT", "json")
        .output()
        .expect("run hbt");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    // The log's records (JSON lines with a kind), among the command's own output.
    let kinds: Vec<serde_json::Value> = out
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("kind").is_some())
        .collect();
    assert!(
        kinds.iter().any(|v| v["kind"] == "delegated"
            && v["role"] == "alex"
            && v["event"]["Delegated"]["requester"] == 0
            && v["event"]["Delegated"]["helper"] == 1),
        "{out}"
    );
    assert!(out.contains("== final trees =="), "{out}");
    let last = out.lines().last().unwrap();
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    for key in [
        "scenario",
        "seed",
        "success",
        "reason",
        "ticks",
        "actions",
        "local_extensions",
        "delegations",
        "reasoner_calls",
        "tree_nodes",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {last}");
    }
    assert_eq!(v["scenario"], "cafe");
    assert_eq!(v["seed"], 1);
    assert_eq!(v["success"], true);
    assert_eq!(v["delegations"], 1);
    assert!(v["tree_nodes"]["arm"].as_u64().unwrap() > 1);
    // What the seed changed: the rover's start, drawn from the scenario's choices.
    let drawn = v["drawn"].as_array().expect("drawn");
    assert_eq!(drawn.len(), 1, "{last}");
    assert!(
        ["at(rover, dock)", "at(rover, entrance)"].contains(&drawn[0].as_str().unwrap()),
        "{last}"
    );
}

#[test]
fn a_scenario_file_path_works_too() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/rooftop_parcel.toml"
    );
    let o = hbt(&["run", path, "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

/// docs/first-scenario.md: its scenario runs as the page says, and its
/// misspelling gives the error the page shows.
#[test]
fn the_first_scenario_guide_is_true() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/first-scenario/kitchen.toml");
    let o = hbt(&["run", path, "--in-process", "--json", "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).lines().last().unwrap()).unwrap();
    assert_eq!(
        (v["ticks"].as_u64(), v["delegations"].as_u64()),
        (Some(6), Some(1)),
        "{v}"
    );
    let guide =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/first-scenario.md")).unwrap();
    assert!(guide.contains("6 ticks, 6 actions (0 failed), 6 local extensions, 1 delegation"));
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("kitchen.toml");
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("\"on(cup, table)\"", "\"on(cupp, table)\"");
    std::fs::write(&bad, text).unwrap();
    let o = hbt(&["run", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    let shown = "kitchen.toml:17:3: unknown object `cupp`: did you mean `cup`? (objects: arm, dog, cup, table, counter, shelf, dock)";
    assert!(err.contains(shown), "{err}");
    assert!(guide.contains(shown), "the guide shows the error as it is");
}

/// `hbt run --state-dir DIR`: Alex, a child of the launcher, journals there.
#[test]
fn run_passes_the_state_dir_to_alex() {
    let dir = tempfile::tempdir().unwrap();
    let o = hbt(&["run", "cafe", "-q", "--state-dir", dir.path().to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let journals: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("alex-") && n.ends_with(".journal"))
        .collect();
    assert_eq!(journals.len(), 1, "{journals:?}");
    let len = std::fs::metadata(dir.path().join(&journals[0])).unwrap().len();
    assert!(len > 0, "the journal has the mission's entries");
}

#[test]
fn failed_mission_exits_1() {
    let o = hbt(&["run", "cafe", "--max-ticks", "2", "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).lines().last().unwrap()).unwrap();
    assert_eq!(v["success"], false);
    assert!(v["reason"].as_str().unwrap().contains("tick bound"));
}

#[test]
fn bad_input_exits_2_naming_file_line_and_name() {
    let dir = tempfile::tempdir().unwrap();
    let robots = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/robots");
    let cafe = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/cafe.toml"
    ))
    .unwrap();
    let file = dir.path().join("bad.toml");
    let bad = format!(
        "robot_dir = {robots:?}\n{}",
        cafe.replace("on(bottle, counter_spot)", "on(bottel, counter_spot)")
    );
    std::fs::write(&file, &bad).unwrap();
    let line = bad.lines().position(|l| l.contains("bottel")).unwrap() + 1;
    let o = hbt(&["run", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains(&format!("bad.toml:{line}:")), "{err}");
    assert!(
        err.contains("unknown object `bottel`") && err.contains("bottle"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    // Malformed TOML.
    std::fs::write(&file, "name = \"x\"\n[[robot]\n").unwrap();
    let o = hbt(&["run", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("bad.toml:2:"), "{}", stderr(&o));

    // An unknown scenario name lists the built-in ones.
    let o = hbt(&["run", "kafe"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("built-in: cafe, apple_handover, rooftop_parcel"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn export_writes_trees_that_tree_show_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trees");
    let o = hbt(&[
        "run",
        "cafe",
        "--in-process",
        "-q",
        "--export",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for f in [
        "trees.xml",
        "arm.dot",
        "arm.mmd",
        "arm.svg",
        "rover.dot",
        "rover.mmd",
        "rover.svg",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let xml = out.join("trees.xml");
    let o = hbt(&["tree", "show", xml.to_str().unwrap(), "--scenario", "cafe"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("arm (11 nodes):")
            && stdout(&o).contains("Action arm.PutOn(bottle, counter_spot)"),
        "{}",
        stdout(&o)
    );
    let o = hbt(&[
        "tree",
        "show",
        xml.to_str().unwrap(),
        "--scenario",
        "cafe",
        "--format",
        "xml",
    ]);
    assert_eq!(
        stdout(&o),
        std::fs::read_to_string(&xml).unwrap(),
        "xml -> tree -> xml is the same text"
    );
    // The wrong scenario: a clear error with the file and line.
    let o = hbt(&[
        "tree",
        "show",
        xml.to_str().unwrap(),
        "--scenario",
        "apple_handover",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("trees.xml:line ") && stderr(&o).contains("unknown object `bottle`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_recorded_run_replays_without_running() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let o = hbt(&["run", "cafe", "--in-process", "--record", rec.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let live = stdout(&o);
    let text = std::fs::read_to_string(rec.join("record.jsonl")).unwrap();
    assert!(text.lines().count() > 50);
    // Every tree version, each once: 1, 2, ... up to the final one.
    let mut versions: std::collections::BTreeMap<String, Vec<u64>> = Default::default();
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if let Some(t) = v.get("tree") {
            versions
                .entry(t["robot"].as_str().unwrap().to_string())
                .or_default()
                .push(t["version"].as_u64().unwrap());
        }
    }
    for (robot, vs) in &versions {
        assert_eq!(
            *vs,
            (1..=vs.len() as u64).collect::<Vec<_>>(),
            "{robot}'s versions"
        );
    }
    for r in ["arm", "rover"] {
        let svg = std::fs::read_to_string(rec.join(format!("{r}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains(&format!("{r}: final tree")));
    }
    for kind in [
        "\"message\"",
        "\"tree\"",
        "\"event\"",
        "\"Patch\"",
        "\"Report\"",
        "\"Tick\"",
        "\"Ack\"",
        "\"result\"",
    ] {
        assert!(text.contains(kind), "{kind} in the record");
    }
    let o = hbt(&["replay", rec.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let replay = stdout(&o);
    // The same event lines, and the same final trees, as the live run.
    let events = |s: &str| {
        s.lines()
            .filter(|l| l.starts_with("[t=") || l.starts_with("[init]"))
            .map(String::from)
            .collect::<Vec<_>>()
    };
    assert_eq!(events(&replay), events(&live));
    let trees =
        |s: &str| s[s.find("== final trees ==").unwrap()..s.find("== summary ==").unwrap()].to_string();
    assert_eq!(trees(&replay), trees(&live));
    // A broken record names the line.
    std::fs::write(
        rec.join("record.jsonl"),
        text.lines().take(3).collect::<Vec<_>>().join("\n") + "\n{oops\n",
    )
    .unwrap();
    let o = hbt(&["replay", rec.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("record.jsonl:4: not JSON"), "{}", stderr(&o));
}

#[test]
fn a_distributed_run_is_recorded_too() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let o = hbt(&["run", "cafe", "-q", "--record", rec.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = std::fs::read_to_string(rec.join("record.jsonl")).unwrap();
    for kind in [
        "\"Tick\"",
        "\"Report\"",
        "\"Patch\"",
        "\"Ack\"",
        "\"AlexDone\"",
        "\"tree\"",
        "\"result\"",
    ] {
        assert!(text.contains(kind), "{kind} in the record");
    }
    // The trees rebuilt from the messages end as the robots' own final trees.
    let live = stdout(&o);
    let o = hbt(&["replay", rec.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let trees = |s: &str| {
        s.split("== final trees ==")
            .nth(1)
            .and_then(|t| t.split("== summary ==").next())
            .unwrap_or("")
            .to_string()
    };
    assert_eq!(trees(&stdout(&o)), trees(&live));
}

#[test]
fn bench_out_writes_one_report_with_the_trees() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let o = hbt(&[
        "bench",
        "paper",
        "--methods",
        "hbt",
        "--trials",
        "1",
        "--tasks",
        "T1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for f in [
        "records.json",
        "summary.json",
        "records.csv",
        "chart.svg",
        "index.html",
        "trees/S3_T1_hbt_arm.svg",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(
        html.contains("<img src=\"chart.svg\"")
            && html.contains("Table III")
            && html.contains("trees/S1_T1_hbt_dog.svg")
    );
}

#[test]
fn the_shipped_secure_configs_are_what_hbt_secure_prints() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/config/secure");
    for (file, args) in [
        ("router.json5", &["secure", "router-config", "cafe"][..]),
        ("client.json5", &["secure", "client-config"][..]),
    ] {
        let o = hbt(args);
        assert!(o.status.success(), "{}", stderr(&o));
        let shipped = std::fs::read_to_string(dir.join(file)).unwrap();
        assert_eq!(
            stdout(&o),
            shipped,
            "deploy/config/secure/{file} is out of date: run hbt {}",
            args.join(" ")
        );
    }
    let o = hbt(&["secure", "router-config", "cafe"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["access_control"]["default_permission"], "deny");
    assert_eq!(v["transport"]["link"]["protocols"][0], "quic");
}

#[test]
fn with_json_logs_an_error_is_one_record_whatever_rust_log_hides() {
    let o = Command::new(env!("CARGO_BIN_EXE_hbt"))
        .args(["run", "nosuch"])
        .env("HBT_LOG_FORMAT", "json")
        .env("RUST_LOG", "hbt=off")
        .output()
        .expect("run hbt");
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    let v: serde_json::Value = serde_json::from_str(err.lines().last().unwrap()).unwrap();
    assert_eq!(v["kind"], "error", "{err}");
    assert!(v["error"].as_str().unwrap().contains("nosuch"), "{err}");
}

#[test]
fn run_json_prints_the_error_as_json_on_exit_2() {
    let o = hbt(&["run", "nosuch", "--json"]);
    assert_eq!(o.status.code(), Some(2));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    assert_eq!(v["success"], false);
    assert!(
        v["error"]
            .as_str()
            .unwrap()
            .contains("no built-in scenario of that name"),
        "{v}"
    );
}

/// docs/cli.md is `hbt reference`'s output: a flag added, renamed or
/// reworded without the page regenerated fails here.
#[test]
fn the_cli_reference_in_docs_matches_the_binary() {
    let o = hbt(&["reference"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let page = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/cli.md");
    let checked_in = std::fs::read_to_string(&page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    let generated = stdout(&o);
    if checked_in != generated {
        let line = checked_in
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| checked_in.lines().count().min(generated.lines().count()))
            + 1;
        panic!(
            "{} differs from `hbt reference` from line {line}: run `cargo run -p hbt -- reference > docs/cli.md`",
            page.display()
        );
    }
}

/// The docs as a reader follows them: every relative link in the README,
/// CONTRIBUTING.md, deploy/README.md and docs/ names a file that exists,
/// and no page points outside the repository.
#[test]
fn every_link_in_the_docs_resolves_inside_the_repository() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut pages = vec![
        root.join("README.md"),
        root.join("CONTRIBUTING.md"),
        root.join("deploy/README.md"),
    ];
    let mut dirs = vec![root.join("docs")];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap().path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                pages.push(p);
            }
        }
    }
    let repo = root.canonicalize().unwrap();
    let mut bad = Vec::new();
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
        for outside in ["../shared/", "DESIGN.md"] {
            if text.contains(outside) {
                bad.push(format!(
                    "{}: names `{outside}`, outside the repository",
                    page.display()
                ));
            }
        }
        // Markdown links `[text](target)`: the target up to `)`, `#` or a space.
        for (i, _) in text.match_indices("](") {
            let target: String = text[i + 2..]
                .chars()
                .take_while(|c| !matches!(c, ')' | '#' | ' '))
                .collect();
            if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let path = page.parent().unwrap().join(&target);
            match path.canonicalize() {
                Ok(p) if p.starts_with(&repo) => {}
                Ok(_) => bad.push(format!(
                    "{}: `{target}` is outside the repository",
                    page.display()
                )),
                Err(_) => bad.push(format!("{}: `{target}` does not exist", page.display())),
            }
        }
    }
    assert!(pages.len() > 10, "only {} pages found", pages.len());
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}
