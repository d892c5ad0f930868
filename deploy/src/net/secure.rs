//! Zenoh's security for one team: TLS 1.3 on every link (QUIC), user/password
//! authentication, and access-control rules on the router (the sim) that
//! give each role only the keys its part of the protocol needs:
//!
//! | user | may publish | may subscribe to |
//! |---|---|---|
//! | `alex` | `robot/*/patch`, `alex/**`, tree answers | reports, acks, `sim/roster`, `sim/end` |
//! | a robot `<name>` | its own `cmd`, `report`, `ack`, `final`, tree query | its own `tick`, `patch`, `sim/end` |
//! | `sim` (or the router's own session) | ticks, `sim/**` | commands, `alex/done` |
//! | an executor `exec.<name>[.<name>...]` | its robots' `exec/report` | its robots' `exec/command` |
//!
//! Everyone may declare its own liveliness token (`alive/alex`,
//! `alive/robot/<name>`, `alive/robot/<name>/exec`) and watch the others'. Everything else is denied:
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

/// The link every secure session uses: QUIC, whose TLS 1.3 takes the
/// certificates of Zenoh's `transport/link/tls` section.
///
/// Decision: not Zenoh's `tls/` link. Zenoh 1.10's TLS link reads and
/// writes one rustls stream from two tasks at once (eclipse-zenoh/zenoh
/// #2557, open), and under load a link fails now and then ("TX task
/// failed: handshake not complete" on the router): every liveliness token
/// of the session goes and comes back, which in one of six secure runs with
/// executors cost the mission a robot. QUIC's send and receive streams are
/// separate, and the same runs did not flap in 60 tries.
pub const SECURE_PROTOCOL: &str = "quic";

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

/// A team the access rules cannot be written for.
#[derive(Debug, thiserror::Error)]
pub enum AclError {
    #[error("robot `{0}` has the name that {1} authenticates with; rename the robot")]
    NameClash(String, &'static str),
    #[error("an executor for `{0}`, which is no robot of the team")]
    NoSuchRobot(String),
    #[error("mission id `{0}`: on a router shared by missions an id is letters, digits, `_` and `-` only")]
    BadMission(String),
    #[error("mission `{0}` is given twice")]
    MissionTwice(String),
}

/// The user `role` (`alex`, `sim`, a robot, an executor) of mission
/// `mission` authenticates with on a router shared by missions
/// ([`access_control_for_missions`]): `<mission>.<role>`. Mission ids have
/// no dot, so the name is no other mission's.
pub fn mission_user(mission: &str, role: &str) -> String {
    format!("{mission}.{role}")
}

/// The user an executor of `robots` authenticates with: `exec.` and their
/// names joined by dots (robot names have no dot, so it is nobody else's).
pub fn executor_user<S: AsRef<str>>(robots: &[S]) -> String {
    let names: Vec<&str> = robots.iter().map(AsRef::as_ref).collect();
    format!("exec.{}", names.join("."))
}

/// One executor per robot: the executors `hbt secure router-config` gives
/// rules for.
pub fn one_executor_per_robot(d: &Domain) -> Vec<Vec<String>> {
    d.robots.iter().map(|r| vec![r.name.clone()]).collect()
}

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

/// The `access_control` section for the team of `d`, with the robots'
/// executors (`executors`: the robots each executor process serves). The
/// rules cover every mission on the router (`hbt/*/...`): one team's router.
pub fn access_control(d: &Domain, executors: &[Vec<String>]) -> Result<Value, AclError> {
    let mut acl = Acl::default();
    acl.add_team(d, executors, None)?;
    Ok(acl.into_value())
}

/// The `access_control` section for a router shared by several missions,
/// each with its own team: a mission's users are `<mission>.<role>`
/// ([`mission_user`]), and every rule of theirs names their mission's keys
/// alone (`hbt/<mission>/...`), so one mission's credentials can neither
/// read nor write another's. Each robot gets an executor of its own.
pub fn access_control_for_missions(missions: &[(String, &Domain)]) -> Result<Value, AclError> {
    access_control_for_missions_with(missions, None)
}

/// [`access_control_for_missions`] with the executors' robots given
/// (`executors`: the robots each executor process serves, for every
/// mission; none: one executor per robot).
pub fn access_control_for_missions_with(
    missions: &[(String, &Domain)],
    executors: Option<&[Vec<String>]>,
) -> Result<Value, AclError> {
    let mut acl = Acl::default();
    let mut seen = std::collections::BTreeSet::new();
    for (m, d) in missions {
        if m.is_empty()
            || !m
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(AclError::BadMission(m.clone()));
        }
        if !seen.insert(m.as_str()) {
            return Err(AclError::MissionTwice(m.clone()));
        }
        if let Some(r) = d.robots.iter().find(|r| r.name == LAUNCHER_USER) {
            return Err(AclError::NameClash(r.name.clone(), "the launcher"));
        }
        let groups = match executors {
            Some(x) => x.to_vec(),
            None => one_executor_per_robot(d),
        };
        acl.add_team(d, &groups, Some(m))?;
        // The mission's launcher (`hbt run` or `hbt bench soak` on the
        // shared router): its owner, it may do anything within the
        // mission's keys, nothing outside them.
        let id = format!("{m}_launcher");
        acl.rules
            .push(rule(&id, &ALL_MESSAGES, "ingress", &[format!("hbt/{m}/**")]));
        acl.subjects
            .push(json!({"id": id, "usernames": [mission_user(m, LAUNCHER_USER)]}));
        acl.policies
            .push(json!({"id": id, "rules": [format!("{m}_receive"), id], "subjects": [id]}));
    }
    Ok(acl.into_value())
}

/// The role name of a mission's launcher on a shared router
/// ([`access_control_for_missions`]).
pub const LAUNCHER_USER: &str = "launcher";

/// Adds to `acl` (an `access_control` section) the other routers of a
/// mesh, allowed to send and receive every message of every mission (what
/// a router routes is its own clients', each held to their rules by the
/// router they joined). A router knows another one of two ways: one that
/// dials it authenticates as `user` (user/password, `hbt router
/// --zenoh-user`); one it dials is the one whose TLS certificate, signed by
/// the mesh's authority, has a common name among `cert_names` (a client
/// presents no certificate, so no client is taken for a router). Without
/// the second, the dialling router's own rules deny the link, and the mesh
/// routes nothing (seen: roles on the dialling router stall).
pub fn allow_mesh_routers(acl: &mut Value, user: &str, cert_names: &[String]) {
    let everything = vec!["hbt/**".to_string()];
    let mut r = rule("mesh_routers", &ALL_MESSAGES, "ingress", &everything);
    r["flows"] = json!(["ingress", "egress"]);
    if let Some(rules) = acl["rules"].as_array_mut() {
        rules.push(r);
    }
    if let Some(s) = acl["subjects"].as_array_mut() {
        s.push(json!({"id": "mesh_router_dialling", "usernames": [user]}));
        if !cert_names.is_empty() {
            s.push(json!({"id": "mesh_router_dialled", "cert_common_names": cert_names}));
        }
    }
    if let Some(p) = acl["policies"].as_array_mut() {
        let mut subjects = vec!["mesh_router_dialling"];
        if !cert_names.is_empty() {
            subjects.push("mesh_router_dialled");
        }
        p.push(json!({"id": "mesh_routers", "rules": ["mesh_routers"], "subjects": subjects}));
    }
}

/// Rules, subjects and policies being gathered.
#[derive(Default)]
struct Acl {
    rules: Vec<Value>,
    subjects: Vec<Value>,
    policies: Vec<Value>,
}

impl Acl {
    fn into_value(self) -> Value {
        json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": self.rules,
            "subjects": self.subjects,
            "policies": self.policies,
        })
    }

    /// The team of `d`: for every mission (`hbt/*`, users by role) or for
    /// `mission` alone (`hbt/<mission>`, users `<mission>.<role>`, ids
    /// prefixed with the mission).
    fn add_team(
        &mut self,
        d: &Domain,
        executors: &[Vec<String>],
        mission: Option<&str>,
    ) -> Result<(), AclError> {
        for (user, role) in [(ALEX_USER, "Alex"), (SIM_USER, "the sim")] {
            if let Some(r) = d.robots.iter().find(|r| r.name == user) {
                return Err(AclError::NameClash(r.name.clone(), role));
            }
        }
        let scope = mission.unwrap_or("*");
        let k = |rest: &str| format!("hbt/{scope}/{rest}");
        let user = |role: &str| mission.map_or_else(|| role.to_string(), |m| mission_user(m, role));
        let pre = |id: &str| mission.map_or_else(|| id.to_string(), |m| format!("{m}_{id}"));
        let rule =
            |id: &str, messages: &[&str], flow: &str, keys: &[String]| rule(&pre(id), messages, flow, keys);
        let mut rules = vec![
            // What the router sends each session is bounded by what that session
            // was allowed to subscribe to or query.
            rule("receive", &ALL_MESSAGES, "egress", &[k("**")]),
            // A query nobody answers: a session's last act, so that what it
            // sent before has reached the router when it closes (`Bus::close`).
            rule("flush", &["query"], "ingress", &[k("flush")]),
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
        let ids = |list: &[&str]| list.iter().map(|x| pre(x)).collect::<Vec<String>>();
        let mut subjects = vec![
            json!({"id": pre("alex"), "usernames": [user(ALEX_USER)]}),
            json!({"id": pre("sim"), "usernames": [user(SIM_USER)]}),
        ];
        let mut policies = vec![
            json!({
                "id": pre("alex"),
                "rules": ids(&["receive", "flush", "watch_liveliness", "alex_publish", "alex_subscribe", "alex_trees", "alex_alive"]),
                "subjects": [pre("alex")],
            }),
            json!({
                "id": pre("sim"),
                "rules": ids(&["receive", "flush", "watch_liveliness", "sim_publish", "sim_subscribe", "sim_alive"]),
                "subjects": [pre("sim")],
            }),
        ];
        for r in &d.robots {
            let n = &r.name;
            let own = |leaf: &str| k(&format!("robot/{n}/{leaf}"));
            let id = |what: &str| format!("robot_{n}_{what}");
            let pid = |what: &str| pre(&id(what));
            rules.push(rule(
                &id("publish"),
                &["put"],
                "ingress",
                &[
                    own("cmd"),
                    own("report"),
                    own("ack"),
                    own("final"),
                    own("trace"),
                    own("exec/command"),
                ],
            ));
            rules.push(rule(
                &id("subscribe"),
                &["declare_subscriber"],
                "ingress",
                &[own("tick"), own("patch"), k("sim/end"), own("exec/report")],
            ));
            // What the robot's executor may do (see `executor_user`).
            rules.push(rule(
                &id("exec_publish"),
                &["put"],
                "ingress",
                &[own("exec/report")],
            ));
            rules.push(rule(
                &id("exec_subscribe"),
                &["declare_subscriber"],
                "ingress",
                &[own("exec/command")],
            ));
            rules.push(rule(
                &id("exec_alive"),
                &["liveliness_token"],
                "ingress",
                &[k(&format!("alive/robot/{n}/exec"))],
            ));
            rules.push(rule(&id("tree"), &["query"], "ingress", &[own("tree")]));
            rules.push(rule(
                &id("alive"),
                &["liveliness_token"],
                "ingress",
                &[k(&format!("alive/robot/{n}"))],
            ));
            let me = pre(&format!("robot_{n}"));
            subjects.push(json!({"id": me, "usernames": [user(n)]}));
            policies.push(json!({
            "id": me,
            "rules": [pre("receive"), pre("flush"), pre("watch_liveliness"), pid("publish"), pid("subscribe"), pid("tree"), pid("alive")],
            "subjects": [me],
        }));
        }
        for robots in executors {
            let exec = user(&executor_user(robots));
            let mut allowed = vec![pre("receive"), pre("flush"), pre("watch_liveliness")];
            for n in robots {
                if d.robot(n).is_none() {
                    return Err(AclError::NoSuchRobot(n.clone()));
                }
                for what in ["exec_publish", "exec_subscribe", "exec_alive"] {
                    allowed.push(pre(&format!("robot_{n}_{what}")));
                }
            }
            let id = exec.replace('.', "_");
            subjects.push(json!({"id": id, "usernames": [exec]}));
            policies.push(json!({"id": id, "rules": allowed, "subjects": [id]}));
        }
        self.rules.extend(rules);
        self.subjects.extend(subjects);
        self.policies.extend(policies);
        Ok(())
    }
}

/// The sim's Zenoh configuration: a router that listens on QUIC only (TLS
/// 1.3 inside; see [`SECURE_PROTOCOL`] for why not Zenoh's `tls/`) (with
/// client certificates not required: users authenticate with their
/// password), knows every role's password, and enforces [`access_control`].
pub fn router_config(
    d: &Domain,
    files: &RouterFiles,
    listen: &[String],
    executors: &[Vec<String>],
) -> Result<Value, AclError> {
    Ok(router_config_with(access_control(d, executors)?, files, listen))
}

/// [`router_config`] with the access rules given (as
/// [`access_control_for_missions`] makes them for a shared router).
pub fn router_config_with(acl: Value, files: &RouterFiles, listen: &[String]) -> Value {
    json!({
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": false}},
        "transport": {
            "link": {
                "protocols": [SECURE_PROTOCOL],
                "tls": {
                    "root_ca_certificate": files.ca,
                    "listen_certificate": files.certificate,
                    "listen_private_key": files.private_key,
                },
            },
            "auth": {"usrpwd": {"dictionary_file": files.dictionary}},
        },
        "access_control": acl,
    })
}

/// A role's Zenoh configuration: a client over QUIC (TLS 1.3) that trusts `ca`. The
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
        let acl = access_control(&scn.domain, &[]).unwrap();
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
            access_control(&d, &[])
                .unwrap_err()
                .to_string()
                .contains("robot `alex`")
        );
        d.robots[0].name = "sim".into();
        assert!(
            access_control(&d, &[])
                .unwrap_err()
                .to_string()
                .contains("the sim")
        );
    }

    #[test]
    fn an_executor_may_speak_only_for_its_robots_executor_keys() {
        let scn = crate::builtin::load("apple_handover").unwrap();
        let d = &scn.domain;
        let names: Vec<String> = d.robots.iter().map(|r| r.name.clone()).collect();
        let group = vec![names[0].clone(), names[1].clone()];
        let acl = access_control(d, std::slice::from_ref(&group)).unwrap();
        let user = executor_user(&group);
        assert_eq!(user, format!("exec.{}.{}", names[0], names[1]));
        let subject = acl["subjects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["usernames"][0] == user.as_str())
            .unwrap();
        let policy = acl["policies"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["subjects"][0] == subject["id"])
            .unwrap();
        let rules: Vec<&str> = policy["rules"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_str().unwrap())
            .collect();
        let rule_keys = |id: &str| -> Vec<String> {
            let r = acl["rules"]
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["id"] == id)
                .unwrap();
            r["key_exprs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|k| k.as_str().unwrap().to_string())
                .collect()
        };
        let keys: Vec<String> = rules
            .iter()
            .filter(|r| r.starts_with("robot_"))
            .flat_map(|r| rule_keys(r))
            .collect();
        assert!(keys.iter().all(|k| k.contains("/exec")), "{keys:?}");
        assert!(
            !keys.iter().any(|k| k.contains(&format!("robot/{}/", names[2]))),
            "nothing of the third robot: {keys:?}"
        );
        assert!(keys.contains(&format!("hbt/*/robot/{}/exec/report", names[1])));
        assert!(access_control(d, &[vec!["ghost".into()]]).is_err());
    }

    /// Two missions on one router: each one's users are prefixed with its
    /// id and every rule of theirs names its keys alone.
    #[test]
    fn a_shared_routers_rules_keep_each_mission_to_its_own_keys() {
        let scn = crate::builtin::load("cafe").unwrap();
        let teams = vec![("m1".to_string(), &*scn.domain), ("m2".to_string(), &*scn.domain)];
        let acl = access_control_for_missions(&teams).unwrap();
        let users: Vec<&str> = acl["subjects"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["usernames"][0].as_str().unwrap())
            .collect();
        for u in ["m1.alex", "m1.sim", "m1.arm", "m2.rover", "m2.exec.rover"] {
            assert!(users.contains(&u), "{u} in {users:?}");
        }
        assert!(!users.contains(&"alex"), "no user of every mission: {users:?}");
        for r in acl["rules"].as_array().unwrap() {
            let id = r["id"].as_str().unwrap();
            let m = &id[..2];
            assert!(m == "m1" || m == "m2", "{id}");
            for k in r["key_exprs"].as_array().unwrap() {
                assert!(k.as_str().unwrap().starts_with(&format!("hbt/{m}/")), "{id}: {k}");
            }
        }
        // Each policy's rules are its mission's.
        for p in acl["policies"].as_array().unwrap() {
            let m = &p["id"].as_str().unwrap()[..2];
            assert!(
                p["rules"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .all(|r| r.as_str().unwrap().starts_with(m)),
                "{p}"
            );
        }
        let bad = vec![("m.1".to_string(), &*scn.domain)];
        assert!(matches!(
            access_control_for_missions(&bad),
            Err(AclError::BadMission(_))
        ));
        let twice = vec![("m1".to_string(), &*scn.domain), ("m1".to_string(), &*scn.domain)];
        assert!(matches!(
            access_control_for_missions(&twice),
            Err(AclError::MissionTwice(_))
        ));
    }
}
