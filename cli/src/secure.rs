//! `hbt secure`: Zenoh configurations for TLS, user/password and access control.

use anyhow::Context;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum SecureCommand {
    /// Print the sim's Zenoh configuration for a scenario's team: a router
    /// on TLS only, user/password authentication, and access-control rules
    /// that give each role only its own keys (see deploy/config/secure/).
    RouterConfig {
        /// A scenario file, or a built-in scenario: its team's rules, for
        /// every mission on the router.
        #[arg(required_unless_present = "missions", conflicts_with = "missions")]
        scenario: Option<String>,
        /// A router shared by missions: `ID=SCENARIO`, once per mission.
        /// Each mission's users are `ID.alex`, `ID.sim`, `ID.<robot>` (and
        /// `ID.exec.<robot>`), and their rules name `hbt/ID/...` alone, so
        /// one mission's credentials cannot read or write another's.
        #[arg(long = "mission", value_name = "ID=SCENARIO")]
        missions: Vec<String>,
        /// A router of a mesh: the user the other routers authenticate with
        /// where they dial this one (`hbt router --zenoh-user`), allowed to
        /// route every mission's messages. Give every router of the mesh
        /// the same rules and users.
        #[arg(long, requires = "mesh_cert_name")]
        mesh_user: Option<String>,
        /// With --mesh-user: the common name of the certificate of a router
        /// this one dials (repeatable): how it knows the router at the other
        /// end of the link.
        #[arg(long, requires = "mesh_user")]
        mesh_cert_name: Vec<String>,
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
            missions,
            mesh_user,
            mesh_cert_name,
            ca,
            cert,
            key,
            dictionary,
            listen,
        } => {
            let files = RouterFiles {
                ca,
                certificate: cert,
                private_key: key,
                dictionary,
            };
            let mut config = match scenario {
                Some(scenario) => {
                    let scn = hbt_deploy::builtin::load(&scenario)?;
                    // One executor per robot (`exec.<robot>`), for robots on
                    // `hbt agent --adapter exec`.
                    router_config(&scn.domain, &files, &listen, &one_executor_per_robot(&scn.domain))?
                }
                None => {
                    let mut teams = Vec::new();
                    for m in &missions {
                        let Some((id, scenario)) = m.split_once('=') else {
                            anyhow::bail!("--mission {m}: give it as ID=SCENARIO (e.g. m1=cafe)");
                        };
                        let scn =
                            hbt_deploy::builtin::load(scenario).with_context(|| format!("--mission {m}"))?;
                        teams.push((id.to_string(), scn.domain.clone()));
                    }
                    let teams: Vec<(String, &hbt_protocol::Domain)> =
                        teams.iter().map(|(id, d)| (id.clone(), &**d)).collect();
                    let acl = hbt_deploy::net::secure::access_control_for_missions(&teams)?;
                    hbt_deploy::net::secure::router_config_with(acl, &files, &listen)
                }
            };
            if let Some(user) = mesh_user {
                hbt_deploy::net::secure::allow_mesh_routers(
                    &mut config["access_control"],
                    &user,
                    &mesh_cert_name,
                );
            }
            config
        }
        SecureCommand::ClientConfig { ca, connect } => client_config(&ca, &connect),
    };
    println!("{}", serde_json::to_string_pretty(&config)?);
    Ok(true)
}
