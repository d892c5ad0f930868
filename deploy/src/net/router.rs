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
