//! Test hosts in network namespaces that a test creates (and removes) itself:
//! one "core" host and any number of others, each joined to the core by a
//! veth pair on its own /24 of 198.18.0.0/15 (the range set aside for network
//! benchmarks: no real host is ever there). Needs root and `ip`.

use std::process::Command;

/// Why namespaces cannot be made here, if they cannot; the caller skips.
/// Under `CI=true` a test that cannot run its check fails instead.
pub fn unavailable() -> Option<String> {
    let why = why_unavailable();
    if let Some(w) = &why {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "network namespaces are needed under CI=true: {w}"
        );
    }
    why
}

fn why_unavailable() -> Option<String> {
    let uid = std::fs::read_to_string("/proc/self/status").ok().and_then(|s| {
        s.lines()
            .find(|l| l.starts_with("Uid:"))
            .map(|l| l.split_whitespace().nth(1).unwrap_or("").to_string())
    });
    if uid.as_deref() != Some("0") {
        return Some("not root".into());
    }
    if Command::new("ip").arg("-V").output().is_err() {
        return Some("no `ip` command (iproute2)".into());
    }
    None
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().expect("run ip");
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A core host and its peers. Removed (with their links) on drop.
pub struct Hosts {
    pub core: String,
    pub peers: Vec<Peer>,
    names: Vec<String>,
}

/// A host joined to the core: its namespace, its address and the core's
/// address on their link.
pub struct Peer {
    pub ns: String,
    pub addr: String,
    pub core_addr: String,
    /// The peer's end of the link, to take down and up again.
    pub link: String,
}

impl Hosts {
    /// Makes `hbt<tag>c` and one namespace per peer name.
    pub fn new(tag: &str, peers: &[&str]) -> Hosts {
        let core = format!("hbt{tag}c");
        ip(&["netns", "add", &core]);
        ip(&["-n", &core, "link", "set", "lo", "up"]);
        let mut names = vec![core.clone()];
        let mut out = Vec::new();
        for (i, p) in peers.iter().enumerate() {
            let ns = format!("hbt{tag}{p}");
            ip(&["netns", "add", &ns]);
            names.push(ns.clone());
            ip(&["-n", &ns, "link", "set", "lo", "up"]);
            let (a, b) = (format!("h{tag}c{i}"), format!("h{tag}p{i}"));
            ip(&[
                "link", "add", &a, "netns", &core, "type", "veth", "peer", "name", &b, "netns", &ns,
            ]);
            let (ca, pa) = (format!("198.18.{}.1", i + 1), format!("198.18.{}.2", i + 1));
            ip(&["-n", &core, "addr", "add", &format!("{ca}/24"), "dev", &a]);
            ip(&["-n", &ns, "addr", "add", &format!("{pa}/24"), "dev", &b]);
            ip(&["-n", &core, "link", "set", &a, "up"]);
            ip(&["-n", &ns, "link", "set", &b, "up"]);
            out.push(Peer {
                ns,
                addr: pa,
                core_addr: ca,
                link: b,
            });
        }
        Hosts {
            core,
            peers: out,
            names,
        }
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).output();
        }
    }
}

/// The café across hosts: the sim (a router on every link) and Alex on the
/// core host, `arm` and `rover` on the first two peers. `sim_extra` goes to
/// the sim, `extra` to every role.
pub fn start_cafe(hosts: &Hosts, mission: &str, sim_extra: &[&str], extra: &[&str]) -> crate::Processes {
    let cafe = crate::scenarios_dir().join("cafe.toml");
    let cafe = cafe.to_str().unwrap();
    let mut p = crate::Processes::new();
    let common = [&["--mission", mission, "--timeout-ms", "20000"][..], extra].concat();
    p.spawn_in(
        &hosts.core,
        "sim",
        &[
            &["sim", cafe, "--mode", "router", "--listen", "tcp/0.0.0.0:7447"][..],
            sim_extra,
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
    p
}
