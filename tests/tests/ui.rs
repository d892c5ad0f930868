//! The web view in a real browser: headless Chromium (`/usr/bin/chromium`,
//! installed by `.ci/run`) loads the page of a recorded run and of a live
//! one; the page shows every robot's tree, the node count grows over the
//! run, the delegated subtree is marked as such, and the nodes ticked show
//! their status. A screenshot is saved
//! in the test's temp folder. Where Chromium is missing the test says
//! SKIPPED with the reason.

use hbt_tests::{free_port, hbt_binary};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Debian's chromium; without it the test is skipped, except under
/// `CI=true`, where a check that cannot run is a failure.
fn chromium() -> Option<PathBuf> {
    let found = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists());
    if found.is_none() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "no chromium at /usr/bin/chromium under CI=true (.ci/run installs Debian's)"
        );
        eprintln!("SKIPPED: no chromium at /usr/bin/chromium (.ci/run installs Debian's)");
    }
    found
}

/// GET `path` from 127.0.0.1:`port`, the body; `None` until it answers.
fn get(port: u16, path: &str) -> Option<String> {
    let mut c = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    c.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(c, "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").ok()?;
    let mut s = String::new();
    c.read_to_string(&mut s).ok()?;
    s.split_once("\r\n\r\n").map(|(_, b)| b.to_string())
}

fn wait_for(port: u16, what: impl Fn(&str) -> bool) -> String {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) {
        if let Some(b) = get(port, "/view.json")
            && what(&b)
        {
            return b;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("the view on port {port} did not come up as expected within 20 s");
}

/// The page's DOM after its script ran, as Chromium prints it.
fn dom(browser: &Path, url: &str, screenshot: Option<&Path>) -> String {
    let profile = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(browser);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--no-first-run",
    ])
    .arg(format!("--user-data-dir={}", profile.path().display()))
    .arg("--virtual-time-budget=3000");
    match screenshot {
        Some(p) => cmd
            .arg(format!("--screenshot={}", p.display()))
            .arg("--window-size=1400,1000"),
        None => cmd.arg("--dump-dom"),
    };
    let child = cmd
        .arg(url)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = Killed(child);
    // Read as it comes: a DOM larger than the pipe's buffer would block
    // Chromium's write, and it would never exit.
    let mut stdout = child.0.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut out = String::new();
        stdout.read_to_string(&mut out).map(|_| out)
    });
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            assert!(status.success(), "chromium failed on {url}");
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "chromium did not finish on {url}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    reader.join().unwrap().unwrap()
}

/// `hbt replay REC --ui` on a free port, once its view is done: the port,
/// the server (ended when dropped) and the view's JSON.
fn replay_server(rec: &Path) -> (u16, Killed, String) {
    let port = free_port();
    let server = Killed(
        Command::new(hbt_binary())
            .arg("replay")
            .arg(rec)
            .args(["--ui", "--ui-port", &port.to_string(), "--ui-for-ms", "120000"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let json = wait_for(port, |b| b.contains("\"done\":true"));
    (port, server, json)
}

/// What a page's `?selftest=...` wrote into its `#selftest`.
fn selftest(page: &str) -> serde_json::Value {
    let at = page.find("<pre id=\"selftest\">").expect("the self-test ran") + "<pre id=\"selftest\">".len();
    serde_json::from_str(&page[at..at + page[at..].find("</pre>").unwrap()]).unwrap()
}

/// The nodes drawn in the graph (the page's default drawing).
fn node_count(dom: &str) -> usize {
    dom.matches("<g class=\"gnode").count()
}

/// The rows of the outline (`?mode=outline`).
fn outline_count(dom: &str) -> usize {
    dom.matches("<div class=\"node").count()
}

/// The nodes the page shows at `tick` (each robot's last version by then),
/// from the view's JSON.
fn nodes_at(view: &str, tick: u64) -> usize {
    let v: serde_json::Value = serde_json::from_str(view).unwrap();
    let mut last: std::collections::BTreeMap<String, usize> = Default::default();
    for f in v["trees"].as_array().unwrap() {
        if f["tick"].as_u64().unwrap() <= tick {
            last.insert(
                f["robot"].as_str().unwrap().to_string(),
                f["nodes"].as_array().unwrap().len(),
            );
        }
    }
    last.values().sum()
}

/// The first tick where the page shows the most nodes (the delegated
/// subtree is retired at the end, so the last tick is smaller again).
fn peak_tick(view: &str) -> u64 {
    let last = serde_json::from_str::<serde_json::Value>(view).unwrap()["last_tick"]
        .as_u64()
        .unwrap();
    (0..=last)
        .max_by_key(|t| (nodes_at(view, *t), u64::MAX - t))
        .unwrap()
}

#[test]
fn a_recorded_run_in_the_browser() {
    let Some(browser) = chromium() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let st = Command::new(hbt_binary())
        .args(["run", "cafe", "--in-process", "-q", "--record"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(st.status.success());
    let (port, _server, json) = replay_server(&rec);
    let peak = peak_tick(&json);
    let start = dom(&browser, &format!("http://127.0.0.1:{port}/?tick=0"), None);
    let grown = dom(&browser, &format!("http://127.0.0.1:{port}/?tick={peak}"), None);
    let end = dom(&browser, &format!("http://127.0.0.1:{port}/?tick=end"), None);
    for r in ["arm", "rover"] {
        assert!(
            grown.contains(&format!("data-robot=\"{r}\"")),
            "{r} is shown: {grown}"
        );
    }
    assert_eq!(
        node_count(&start),
        nodes_at(&json, 0),
        "the page shows tick 0's trees"
    );
    assert_eq!(node_count(&grown), nodes_at(&json, peak));
    // The trees grow (all within tick 0 in the café: decisions cost no
    // tick) and shrink again once the rover's subtree is retired: the page
    // shows each tick's.
    let last = serde_json::from_str::<serde_json::Value>(&json).unwrap()["last_tick"]
        .as_u64()
        .unwrap();
    assert_eq!(node_count(&end), nodes_at(&json, last));
    assert!(
        node_count(&end) < node_count(&grown),
        "the delegated subtree is retired: {} -> {}",
        node_count(&grown),
        node_count(&end)
    );
    // Drawn as a graph: boxes shaped by kind, the delegated subtree and
    // the local extensions marked, what each node returned at that tick.
    assert!(
        grown.contains("gnode fallback delegated"),
        "the rover's delegated subtree is marked: {grown}"
    );
    assert!(grown.contains("<ellipse class=\"shape\"") && grown.contains("class=\"edge"));
    assert!(grown.contains(" local"), "local extensions are marked");
    assert!(
        grown.contains("st-success") && grown.contains("st-running"),
        "statuses shown: {grown}"
    );
    assert!(end.contains("every goal condition holds"), "the result is shown");
    // The outline, the second drawing, shows the same nodes.
    let outline = dom(
        &browser,
        &format!("http://127.0.0.1:{port}/?tick={peak}&mode=outline"),
        None,
    );
    assert_eq!(outline_count(&outline), nodes_at(&json, peak));
    assert!(outline.contains("node delegated") && outline.contains("[delegated by arm]"));
    // Alex's panels: the call for help answered, the delegation with its reason.
    assert!(
        grown.contains("id=\"decisions\"")
            && grown.contains("alex: delegated on(bottle, counter) from arm to rover"),
        "{grown}"
    );
    // A screenshot per drawing, each well above a blank page's.
    let blank = dir.path().join("blank.png");
    dom(&browser, "about:blank", Some(&blank));
    let blank = std::fs::metadata(&blank).unwrap().len();
    for m in ["graph", "outline"] {
        let shot = dir.path().join(format!("view-{m}.png"));
        dom(
            &browser,
            &format!("http://127.0.0.1:{port}/?tick={peak}&mode={m}"),
            Some(&shot),
        );
        let len = std::fs::metadata(&shot).unwrap().len();
        assert!(
            len > 5 * blank && len > 10_000,
            "{m}: {len} bytes (blank: {blank})"
        );
        eprintln!("screenshot: {}", shot.display());
    }
    // By keyboard alone: the timeline, the drawings, a node's provenance.
    let walk = dom(
        &browser,
        &format!("http://127.0.0.1:{port}/?tick=0&selftest=keys"),
        None,
    );
    let steps = selftest(&walk);
    let step = |i: usize| &steps[i];
    assert_eq!(step(0)["tick"], 0);
    assert_eq!(step(1)["tick"], 1.min(last));
    assert_eq!(step(2)["tick"], last);
    assert_eq!(
        (step(3)["mode"].as_str(), step(3)["drawn"].as_u64()),
        (Some("outline"), Some(nodes_at(&json, last) as u64))
    );
    assert_eq!(
        (step(4)["mode"].as_str(), step(4)["drawn"].as_u64()),
        (Some("graph"), Some(nodes_at(&json, last) as u64))
    );
    assert_eq!(step(5)["tick"], last - 1);
    assert!(
        step(6)["details"]
            .as_str()
            .is_some_and(|d| d.starts_with("Sequence")),
        "Enter on the root shows its provenance: {steps}"
    );
}

#[test]
fn a_live_run_grows_in_the_browser() {
    let Some(browser) = chromium() else {
        return;
    };
    let port = free_port();
    let _run = Killed(
        Command::new(hbt_binary())
            .args(["run", "cafe", "--in-process", "-q", "--ui", "--tick-ms", "1500"])
            .args(["--ui-port", &port.to_string(), "--ui-for-ms", "120000"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // Early: the first trees are there, the run is not over.
    let early_json = wait_for(port, |b| b.contains("\"trees\":[{"));
    let early = dom(&browser, &format!("http://127.0.0.1:{port}/"), None);
    assert!(early_json.contains("\"done\":false"), "{early_json}");
    // Later, while the run goes on: the trees as they are then (the rover's
    // subtree retired), not as the page showed them early.
    let shown = node_count(&early);
    wait_for(port, |b| {
        let t = serde_json::from_str::<serde_json::Value>(b).unwrap()["last_tick"]
            .as_u64()
            .unwrap();
        nodes_at(b, t) != shown
    });
    let late = dom(&browser, &format!("http://127.0.0.1:{port}/"), None);
    assert_ne!(node_count(&late), shown, "the page follows the run");
}

#[test]
fn a_distributed_run_in_the_browser() {
    let Some(browser) = chromium() else {
        return;
    };
    let port = free_port();
    // `hbt run` without --in-process: every role its own process, the
    // launcher feeds the view from the network.
    let _run = Killed(
        Command::new(hbt_binary())
            .args([
                "run",
                "cafe",
                "-q",
                "--ui",
                "--ui-port",
                &port.to_string(),
                "--ui-for-ms",
                "120000",
            ])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let json = wait_for(port, |b| b.contains("\"done\":true"));
    let peak = peak_tick(&json);
    let page = dom(&browser, &format!("http://127.0.0.1:{port}/?tick={peak}"), None);
    for r in ["arm", "rover"] {
        assert!(page.contains(&format!("data-robot=\"{r}\"")), "{r} is shown");
    }
    assert_eq!(
        node_count(&page),
        nodes_at(&json, peak),
        "the page shows the trees of that tick"
    );
    assert!(page.contains(" delegated"), "{page}");
    // The agents publish what their nodes returned: statuses, as in process.
    assert!(
        page.contains("st-success") || page.contains("st-running") || page.contains("st-failure"),
        "node statuses in a distributed run: {page}"
    );
    assert!(json.contains("\"ticked\":[{"), "the view has the robots' traces");
    // Alex publishes its decisions: the panel shows them with their reasons.
    assert!(
        page.contains("alex: delegated on(bottle, counter) from arm to rover"),
        "Alex's decisions in a distributed run: {page}"
    );
    assert!(
        page.contains("arm: failure node on(bottle, counter_spot)"),
        "the reports' events are shown"
    );
}

/// A tree of more than 500 nodes (one quadruped with 25 warehouse items):
/// it does not fit its box as drawn, "f" fits the whole of it, "c" on a
/// node folds its subtree away (the nodes below are no longer drawn, the
/// node says how many it hides), "+" zooms.
#[test]
fn a_500_node_tree_is_fitted_and_folded_in_the_browser() {
    let Some(browser) = chromium() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let spec = hbt_bench::warehouse::WarehouseSpec {
        robots: 1,
        items: 25,
        arms: 0,
        seed: 0,
    };
    let scenario = dir.path().join("warehouse.toml");
    std::fs::write(&scenario, spec.generate().text).unwrap();
    let rec = dir.path().join("rec");
    let st = Command::new(hbt_binary())
        .arg("run")
        .arg(&scenario)
        .args(["--in-process", "-q", "--record"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let (port, _server, json) = replay_server(&rec);
    let last = serde_json::from_str::<serde_json::Value>(&json).unwrap()["last_tick"]
        .as_u64()
        .unwrap();
    let nodes = nodes_at(&json, last);
    assert!(nodes > 500, "a big tree: {nodes} nodes");
    let page = dom(
        &browser,
        &format!("http://127.0.0.1:{port}/?tick=end&selftest=big"),
        None,
    );
    let t = selftest(&page);
    let r = t["biggest"].as_str().unwrap();
    assert_eq!(
        t["before"][r].as_u64(),
        Some(nodes as u64),
        "every node drawn: {t}"
    );
    assert_eq!(
        t["fitBefore"][r], false,
        "drawn at full size it overflows its box: {t}"
    );
    assert_eq!(
        t["fitAfter"][r], true,
        "after \"f\" the whole tree is in its box: {t}"
    );
    let hidden = t["hidden"].as_u64().unwrap();
    assert!(hidden > 0, "{t}");
    assert_eq!(
        t["after"][r].as_u64(),
        Some(nodes as u64 - hidden),
        "the folded subtree's nodes are not drawn: {t}"
    );
    assert_eq!(t["zoomed"], true, "{t}");
}
