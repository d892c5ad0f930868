//! `hbt router`: a Zenoh router with hbt's settings, on its own or as one
//! of a mesh. Routers that dial each other (`connect`) route between them
//! (Zenoh's link-state routing among routers), so a robot on one router
//! reaches Alex on another; a client given several routers
//! (`--connect A --connect B`) dials the first it reaches and, when that
//! router goes, the others (Zenoh's client does this with a list).
//!
//! The zenoh crate in router mode, as the launcher embeds it: no relay of
//! our own. Multicast scouting, gossip and the admin space are off; TLS,
//! users and access rules come from a configuration file (`hbt secure
//! router-config`, `--zenoh-config`).

use super::bus::{NetOptions, zenoh_config};
use anyhow::anyhow;

/// Opens a router: `opts`'s configuration in router mode, listening on
/// `opts.listen` and dialling the routers of `opts.connect` (Zenoh retries
/// a router that is not up yet in the background, so routers start in any
/// order).
pub async fn open_router(opts: &NetOptions) -> anyhow::Result<zenoh::Session> {
    let opts = NetOptions {
        mode: Some("router".into()),
        ..opts.clone()
    };
    let mut config = zenoh_config(&opts)?;
    for (k, v) in [
        ("scouting/gossip/enabled", "false"),
        ("adminspace/enabled", "false"),
    ] {
        config
            .insert_json5(k, v)
            .map_err(|e| anyhow!("zenoh config {k} = {v}: {e}"))?;
    }
    zenoh::open(config).await.map_err(|e| {
        anyhow!(
            "cannot start the router (listen {:?}, connect {:?}): {e}",
            opts.listen,
            opts.connect
        )
    })
}

/// Routers in this process on loopback, each dialling every one before it
/// (a long-lived mesh for many missions: `hbt bench soak --mesh N`).
pub struct RouterMesh {
    /// `None`: taken out (see [`RouterMesh::take`]).
    sessions: Vec<Option<zenoh::Session>>,
    endpoints: Vec<String>,
}

impl RouterMesh {
    /// Opens `n` routers on free loopback ports and waits, at most
    /// `timeout`, until data put on each reaches the first.
    pub async fn open(n: usize, timeout: std::time::Duration) -> anyhow::Result<RouterMesh> {
        let mut mesh = RouterMesh {
            sessions: Vec::new(),
            endpoints: Vec::new(),
        };
        for _ in 0..n.max(1) {
            let ep = format!("tcp/127.0.0.1:{}", super::free_port()?);
            let net = NetOptions {
                listen: vec![ep.clone()],
                connect: mesh.endpoints.clone(),
                ..NetOptions::default()
            };
            mesh.sessions.push(Some(open_router(&net).await?));
            mesh.endpoints.push(ep);
        }
        mesh.wait_linked(timeout).await?;
        Ok(mesh)
    }

    /// Opens the routers of a secure mesh (each with its configuration
    /// file, dialling every one before it, or with `line` the one before
    /// it, as `user`, password given) and
    /// waits, at most `timeout`, until data put on each reaches the first.
    pub async fn open_secure(
        routers: &[(String, std::path::PathBuf)],
        user: &(String, String),
        line: bool,
        timeout: std::time::Duration,
    ) -> anyhow::Result<RouterMesh> {
        let mut mesh = RouterMesh {
            sessions: Vec::new(),
            endpoints: Vec::new(),
        };
        for (ep, config) in routers {
            let net = NetOptions {
                zenoh_config: Some(config.clone()),
                listen: vec![ep.clone()],
                // Every one before it, or (a line) the one before it.
                connect: match line {
                    true => mesh.endpoints.last().cloned().into_iter().collect(),
                    false => mesh.endpoints.clone(),
                },
                user: Some(user.clone()),
                ..NetOptions::default()
            };
            mesh.sessions.push(Some(open_router(&net).await?));
            mesh.endpoints.push(ep.clone());
        }
        mesh.wait_linked(timeout).await?;
        Ok(mesh)
    }

    /// Router `i`'s session, taken out of the mesh (to close it as a fault:
    /// `hbt run --mesh N --secure --kill-router-after-ms`), with its
    /// endpoint; `None` past the end or when taken already. The others
    /// close without it.
    pub fn take(&mut self, i: usize) -> Option<(String, zenoh::Session)> {
        let s = self.sessions.get_mut(i)?.take()?;
        Some((self.endpoints[i].clone(), s))
    }

    /// The routers' endpoints, the first first.
    pub fn endpoints(&self) -> &[String] {
        &self.endpoints
    }

    async fn wait_linked(&self, timeout: std::time::Duration) -> anyhow::Result<()> {
        let deadline = tokio::time::Instant::now() + timeout;
        let Some(Some(first)) = self.sessions.first() else {
            return Ok(());
        };
        for (i, s) in self.sessions.iter().enumerate().skip(1) {
            let Some(s) = s else { continue };
            // Under `hbt/`: a secure mesh's rules let its routers route that.
            let key = format!("hbt/_mesh/probe/{i}");
            if !routes_to(first, s, &key, deadline).await? {
                anyhow::bail!(
                    "router {} of the mesh does not route to {} after {timeout:?}",
                    self.endpoints[i],
                    self.endpoints[0]
                );
            }
        }
        Ok(())
    }

    /// Closes the routers, the last first: a router closed while routers
    /// that dial it are still up waited on their QUIC links (a secure mesh
    /// after 30 missions: Zenoh's close timed out at 10 s; the last first,
    /// each closes in milliseconds).
    pub async fn close(self) -> anyhow::Result<()> {
        for s in self.sessions.into_iter().rev().flatten() {
            s.close().await.map_err(|e| anyhow!("{e}"))?;
        }
        Ok(())
    }
}

/// Puts on `from` until a subscriber on `first` gets it, or `deadline`:
/// whether the routers between them route (they have dialled each other,
/// and what is declared through them from now on reaches the rest).
pub(super) async fn routes_to(
    first: &zenoh::Session,
    from: &zenoh::Session,
    key: &str,
    deadline: tokio::time::Instant,
) -> anyhow::Result<bool> {
    let zerr = |e: zenoh::Error| anyhow!("{e}");
    let sub = first.declare_subscriber(key).await.map_err(zerr)?;
    loop {
        from.put(key, "probe").await.map_err(zerr)?;
        let got = tokio::time::timeout(std::time::Duration::from_millis(50), sub.recv_async()).await;
        if matches!(got, Ok(Ok(_))) {
            return Ok(true);
        }
        if tokio::time::Instant::now() >= deadline {
            return Ok(false);
        }
    }
}
