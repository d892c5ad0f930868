//! `hbt secure`: Zenoh configurations for TLS, user/password and access control.

use clap::Subcommand;

#[derive(Subcommand)]
pub enum SecureCommand {
    /// Print the sim's Zenoh configuration for a scenario's team: a router
    /// on TLS only, user/password authentication, and access-control rules
    /// that give each role only its own keys (see deploy/config/secure/).
    RouterConfig {
        /// A scenario file, or a built-in scenario.
        scenario: String,
        /// The certificate authority's certificate (PEM).
        #[arg(long, default_value = "certs/ca.pem")]
        ca: String,
        /// The router's certificate (PEM), for the name clients dial.
        #[arg(long, default_value = "certs/router.pem")]
        cert: String,
        /// The router's private key (PEM).
        #[arg(long, default_value = "certs/router.key")]
        key: String,
        /// The `user:password` file, one line per role (alex and each robot).
        #[arg(long, default_value = "users.txt")]
        dictionary: String,
        /// Endpoints to listen on.
        #[arg(long, default_value = "quic/0.0.0.0:7447")]
        listen: Vec<String>,
    },
    /// Print a role's Zenoh configuration: a client over TLS.
    ClientConfig {
        /// The certificate authority's certificate (PEM).
        #[arg(long, default_value = "certs/ca.pem")]
        ca: String,
        /// The router's endpoint.
        #[arg(long, default_value = "quic/localhost:7447")]
        connect: Vec<String>,
    },
}

pub fn secure(what: SecureCommand) -> anyhow::Result<bool> {
    use hbt_deploy::net::secure::{RouterFiles, client_config, one_executor_per_robot, router_config};
    let config = match what {
        SecureCommand::RouterConfig {
            scenario,
            ca,
            cert,
            key,
            dictionary,
            listen,
        } => {
            let scn = hbt_deploy::builtin::load(&scenario)?;
            let files = RouterFiles {
                ca,
                certificate: cert,
                private_key: key,
                dictionary,
            };
            // One executor per robot (`exec.<robot>`), for robots on
            // `hbt agent --adapter exec`.
            router_config(&scn.domain, &files, &listen, &one_executor_per_robot(&scn.domain))?
        }
        SecureCommand::ClientConfig { ca, connect } => client_config(&ca, &connect),
    };
    println!("{}", serde_json::to_string_pretty(&config)?);
    Ok(true)
}
