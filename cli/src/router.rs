//! `hbt router`: a Zenoh router for hbt's missions, alone or one of a mesh
//! (see `hbt_deploy::net::open_router` and docs/running.md).

use clap::Args;
use hbt_deploy::net::{NetOptions, open_router};
use std::path::PathBuf;

/// `hbt router`'s options.
#[derive(Args)]
pub struct RouterArgs {
    /// Endpoint to listen on (repeatable): the robots, the roles and the
    /// other routers dial it. Without it and without --zenoh-config:
    /// tcp/0.0.0.0:7447.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Another router of the mesh to dial (repeatable); retried until it
    /// is up, and again whenever its link goes.
    #[arg(long)]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file (`hbt secure router-config` writes
    /// one with TLS, users and access rules); the flags apply on top.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// A Zenoh configuration override KEY:VALUE, the value in JSON5
    /// (repeatable; applied after --zenoh-config).
    #[arg(long, value_name = "KEY:VALUE")]
    pub zenoh_cfg: Vec<String>,
    /// The user this router authenticates with where it dials another
    /// router of a secure mesh (`hbt secure router-config --mesh-user`);
    /// the password is read from HBT_ZENOH_PASSWORD.
    #[arg(long)]
    pub zenoh_user: Option<String>,
    /// Exit when standard input closes (for a parent that starts routers).
    #[arg(long)]
    pub stdin_lifeline: bool,
}

/// Runs the router until SIGINT or SIGTERM (or standard input closing, with
/// `--stdin-lifeline`).
pub fn router(rt: &tokio::runtime::Runtime, a: RouterArgs) -> anyhow::Result<bool> {
    let cfg = crate::args::zenoh_overrides(&a.zenoh_cfg)?;
    let listen = match (a.listen.is_empty(), &a.zenoh_config) {
        (true, None) => vec!["tcp/0.0.0.0:7447".to_string()],
        _ => a.listen.clone(),
    };
    let net = NetOptions {
        zenoh_config: a.zenoh_config.clone(),
        listen: listen.clone(),
        connect: a.connect.clone(),
        cfg,
        user: crate::args::zenoh_credentials(a.zenoh_user.as_deref())?,
        ..NetOptions::default()
    };
    if a.stdin_lifeline {
        std::thread::spawn(|| {
            let _ = std::io::copy(&mut std::io::stdin(), &mut std::io::sink());
            std::process::exit(0);
        });
    }
    rt.block_on(async {
        let session = open_router(&net).await?;
        let file = a
            .zenoh_config
            .as_ref()
            .map(|f| format!(" (and what {} says)", f.display()));
        tracing::info!(
            kind = "router_up",
            zid = %session.zid(),
            listen = ?listen,
            connect = ?a.connect,
            "router {} is up: listens on {:?}, dials {:?}{}",
            session.zid(),
            listen,
            a.connect,
            file.unwrap_or_default()
        );
        // Once linked to as many routers as it dials: from then on, what a
        // role declares through it reaches the rest of the mesh (what was
        // declared before may not: start the roles after this).
        let dials = a.connect.len();
        let linked = async {
            if dials == 0 {
                return std::future::pending().await;
            }
            loop {
                let n = session.info().routers_zid().await.count();
                if n >= dials {
                    tracing::info!(
                        kind = "router_linked",
                        routers = n,
                        "router {} is linked to {n} router(s)",
                        session.zid()
                    );
                    return std::future::pending::<()>().await;
                }
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            }
        };
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
            _ = linked => {}
        }
        tracing::info!(kind = "router_down", zid = %session.zid(), "router {} stops", session.zid());
        session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(true)
    })
}
