//! Zenoh's security for one team: TLS on every link, user/password
//! authentication, and access-control rules on the router (the sim) that
//! give each role only the keys its part of the protocol needs:
//!
//! | user | may publish | may subscribe to |
//! |---|---|---|
//! | `alex` | `robot/*/patch`, `alex/**`, tree answers | reports, acks, `sim/roster`, `sim/end` |
//! | a robot `<name>` | its own `cmd`, `report`, `ack`, `final`, tree query | its own `tick`, `patch`, `sim/end` |
//! | `sim` (or the router's own session) | ticks, `sim/**` | commands, `alex/done` |
//!
//! Everyone may declare its own liveliness token (`alive/alex`,
//! `alive/robot/<name>`) and watch the others'. Everything else is denied:
//! robot A's credentials cannot patch robot B, answer for Alex or speak for
//! the sim. The rules cover every mission on the router (`hbt/*/...`).
//!
//! In the recipe of `deploy/config/secure/` the sim is the router; under
//! `hbt run --secure` the launcher is, and the sim joins as user `sim`.
//!
//! Decision: the ACL is generated from the scenario's team (`hbt secure
//! router-config`), since Zenoh's rules name users and keys literally and a
//! robot's keys carry its name; `deploy/config/secure/router.json5` is that
//! output for the café.

use hbt_protocol::Domain;
use serde_json::{Value, json};

/// The user name Alex authenticates with.
pub const ALEX_USER: &str = "alex";

/// The user name the sim authenticates with where it is not the router.
pub const SIM_USER: &str = "sim";

/// Where the router's files are (as Zenoh will open them: absolute, or
/// relative to the sim's working directory).
#[derive(Clone, Debug)]
pub struct RouterFiles {
    pub ca: String,
    pub certificate: String,
    pub private_key: String,
    /// `user:password` lines, one per role.
    pub dictionary: String,
}

#[derive(Debug, thiserror::Error)]
#[error("robot `{0}` has the name that {1} authenticates with; rename the robot")]
pub struct NameClash(String, &'static str);

const ALL_MESSAGES: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
];

fn rule(id: &str, messages: &[&str], flow: &str, keys: &[String]) -> Value {
    json!({
        "id": id,
        "messages": messages,
        "flows": [flow],
        "permission": "allow",
        "key_exprs": keys,
    })
}

/// The `access_control` section for the team of `d`.
pub fn access_control(d: &Domain) -> Result<Value, NameClash> {
    for (user, role) in [(ALEX_USER, "Alex"), (SIM_USER, "the sim")] {
        if let Some(r) = d.robots.iter().find(|r| r.name == user) {
            return Err(NameClash(r.name.clone(), role));
        }
    }
    let k = |rest: &str| format!("hbt/*/{rest}");
    let mut rules = vec![
        // What the router sends each session is bounded by what that session
        // was allowed to subscribe to or query.
        rule("receive", &ALL_MESSAGES, "egress", &[k("**")]),
        rule(
            "watch_liveliness",
            &["declare_liveliness_subscriber", "liveliness_query"],
            "ingress",
            &[k("alive/**")],
        ),
        rule(
            "alex_publish",
            &["put"],
            "ingress",
            &[k("robot/*/patch"), k("alex/**")],
        ),
        rule(
            "alex_subscribe",
            &["declare_subscriber"],
            "ingress",
            &[
                k("robot/*/report"),
                k("robot/*/ack"),
                k("sim/roster"),
                k("sim/end"),
            ],
        ),
        rule(
            "alex_trees",
            &["declare_queryable", "reply"],
            "ingress",
            &[k("robot/*/tree")],
        ),
        rule("alex_alive", &["liveliness_token"], "ingress", &[k("alive/alex")]),
        rule(
            "sim_publish",
            &["put"],
            "ingress",
            &[k("robot/*/tick"), k("sim/**")],
        ),
        rule(
            "sim_subscribe",
            &["declare_subscriber"],
            "ingress",
            &[k("robot/*/cmd"), k("alex/done")],
        ),
        rule("sim_alive", &["liveliness_token"], "ingress", &[k("alive/sim")]),
    ];
    let mut subjects = vec![
        json!({"id": "alex", "usernames": [ALEX_USER]}),
        json!({"id": "sim", "usernames": [SIM_USER]}),
    ];
    let mut policies = vec![
        json!({
            "id": "alex",
            "rules": ["receive", "watch_liveliness", "alex_publish", "alex_subscribe", "alex_trees", "alex_alive"],
            "subjects": ["alex"],
        }),
        json!({
            "id": "sim",
            "rules": ["receive", "watch_liveliness", "sim_publish", "sim_subscribe", "sim_alive"],
            "subjects": ["sim"],
        }),
    ];
    for r in &d.robots {
        let n = &r.name;
        let own = |leaf: &str| k(&format!("robot/{n}/{leaf}"));
        let id = |what: &str| format!("robot_{n}_{what}");
        rules.push(rule(
            &id("publish"),
            &["put"],
            "ingress",
            &[own("cmd"), own("report"), own("ack"), own("final")],
        ));
        rules.push(rule(
            &id("subscribe"),
            &["declare_subscriber"],
            "ingress",
            &[own("tick"), own("patch"), k("sim/end")],
        ));
        rules.push(rule(&id("tree"), &["query"], "ingress", &[own("tree")]));
        rules.push(rule(
            &id("alive"),
            &["liveliness_token"],
            "ingress",
            &[k(&format!("alive/robot/{n}"))],
        ));
        subjects.push(json!({"id": format!("robot_{n}"), "usernames": [n]}));
        policies.push(json!({
            "id": format!("robot_{n}"),
            "rules": ["receive", "watch_liveliness", id("publish"), id("subscribe"), id("tree"), id("alive")],
            "subjects": [format!("robot_{n}")],
        }));
    }
    Ok(json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }))
}

/// The sim's Zenoh configuration: a router that listens on TLS only (with
/// client certificates not required: users authenticate with their
/// password), knows every role's password, and enforces [`access_control`].
pub fn router_config(d: &Domain, files: &RouterFiles, listen: &[String]) -> Result<Value, NameClash> {
    Ok(json!({
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": false}},
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": files.ca,
                    "listen_certificate": files.certificate,
                    "listen_private_key": files.private_key,
                },
            },
            "auth": {"usrpwd": {"dictionary_file": files.dictionary}},
        },
        "access_control": access_control(d)?,
    }))
}

/// A role's Zenoh configuration: a client over TLS that trusts `ca`. The
/// user and password come with `--zenoh-user` and `HBT_ZENOH_PASSWORD`.
pub fn client_config(ca: &str, connect: &[String]) -> Value {
    json!({
        "mode": "client",
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": false}},
        "transport": {"link": {"tls": {"root_ca_certificate": ca}}},
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_robot_gets_its_own_rules_and_a_robot_named_alex_is_refused() {
        let scn = crate::builtin::load("apple_handover").unwrap();
        let acl = access_control(&scn.domain).unwrap();
        let policies = acl["policies"].as_array().unwrap();
        assert_eq!(policies.len(), 2 + scn.domain.robots.len());
        let dog_publish = acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == "robot_dog_publish")
            .unwrap();
        assert_eq!(dog_publish["key_exprs"][0], "hbt/*/robot/dog/cmd");
        let mut d = (*scn.domain).clone();
        d.robots[0].name = "alex".into();
        assert!(
            access_control(&d)
                .unwrap_err()
                .to_string()
                .contains("robot `alex`")
        );
        d.robots[0].name = "sim".into();
        assert!(access_control(&d).unwrap_err().to_string().contains("the sim"));
    }
}
