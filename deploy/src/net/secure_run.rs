//! `hbt run --secure`: the files of one secure mission, made for the run.
//!
//! The launcher's router listens on TLS only, knows one password per role
//! (made here, at random, for this run) and enforces the team's access rules
//! ([`super::secure::router_config`]); every child joins as a TLS client under
//! its own user, its password in `HBT_ZENOH_PASSWORD` (never on a command
//! line). The certificates are the user's (`--certs DIR` with `ca.pem`,
//! `router.pem` and `router.key`, as deploy/config/secure/README.md makes
//! them) or a certificate authority and router certificate for 127.0.0.1
//! made for this run alone.
//!
//! Decision: the files live in a folder of their own under the system's
//! temporary directory, readable by this user only, and are removed when the
//! run ends: nothing secret is left in the work tree or outlives the run.

use super::secure::{ALEX_USER, RouterFiles, SIM_USER, client_config, executor_user, router_config};
use anyhow::Context;
use hbt_protocol::Domain;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The certificate files a router needs, as [`make_certificates`] writes them.
#[derive(Clone, Debug)]
pub struct Certificates {
    pub ca: PathBuf,
    pub certificate: PathBuf,
    pub private_key: PathBuf,
}

impl Certificates {
    /// The files `ca.pem`, `router.pem` and `router.key` in `dir`, each
    /// checked to be there.
    pub fn in_dir(dir: &Path) -> anyhow::Result<Certificates> {
        let c = Certificates {
            ca: dir.join("ca.pem"),
            certificate: dir.join("router.pem"),
            private_key: dir.join("router.key"),
        };
        for f in [&c.ca, &c.certificate, &c.private_key] {
            if !f.is_file() {
                anyhow::bail!(
                    "{}: not found (--certs needs ca.pem, router.pem and router.key; \
                     deploy/config/secure/README.md shows how to make them)",
                    f.display()
                );
            }
        }
        Ok(c)
    }
}

/// Writes a new certificate authority (`ca.pem`) and a router certificate
/// for `localhost` and 127.0.0.1 signed by it (`router.pem`, `router.key`)
/// into `dir`.
pub fn make_certificates(dir: &Path) -> anyhow::Result<Certificates> {
    use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, KeyPair};
    let ca_key = KeyPair::generate().context("cannot make the CA's key")?;
    let mut ca_params = CertificateParams::new(Vec::<String>::new())?;
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params
        .distinguished_name
        .push(DnType::CommonName, "hbt run CA");
    let ca = ca_params.self_signed(&ca_key)?;
    let key = KeyPair::generate().context("cannot make the router's key")?;
    let mut params = CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()])?;
    params.distinguished_name.push(DnType::CommonName, "localhost");
    let cert = params.signed_by(&key, &ca, &ca_key)?;
    let c = Certificates {
        ca: dir.join("ca.pem"),
        certificate: dir.join("router.pem"),
        private_key: dir.join("router.key"),
    };
    write_private(&c.ca, &ca.pem())?;
    write_private(&c.certificate, &cert.pem())?;
    write_private(&c.private_key, &key.serialize_pem())?;
    Ok(c)
}

/// One secure mission's configuration files and passwords; the folder is
/// removed when this is dropped.
pub struct SecureRun {
    dir: PathBuf,
    /// The launcher's (the router's) Zenoh configuration.
    pub router_config: PathBuf,
    /// Every child's Zenoh configuration.
    pub client_config: PathBuf,
    /// Where the router listens and the children connect.
    pub endpoint: String,
    passwords: BTreeMap<String, String>,
}

impl SecureRun {
    /// The files for the team of `d`, the router on 127.0.0.1:`port`.
    /// `executors`: the robots of each executor process (each joins as
    /// [`super::secure::executor_user`] of them).
    pub fn create(
        d: &Domain,
        certs: Option<&Path>,
        port: u16,
        executors: &[Vec<String>],
    ) -> anyhow::Result<SecureRun> {
        let dir = std::env::temp_dir().join(format!("hbt-secure-{}", uuid::Uuid::new_v4().simple()));
        make_private_dir(&dir)?;
        // From here on the folder is removed on any error.
        let mut run = SecureRun {
            router_config: dir.join("router.json5"),
            client_config: dir.join("client.json5"),
            dir,
            endpoint: format!("{}/127.0.0.1:{port}", super::secure::SECURE_PROTOCOL),
            passwords: BTreeMap::new(),
        };
        let certs = match certs {
            Some(c) => {
                let c = Certificates::in_dir(c)?;
                Certificates {
                    ca: absolute(&c.ca)?,
                    certificate: absolute(&c.certificate)?,
                    private_key: absolute(&c.private_key)?,
                }
            }
            None => make_certificates(&run.dir)?,
        };
        let users = std::iter::once(ALEX_USER.to_string())
            .chain(std::iter::once(SIM_USER.to_string()))
            .chain(d.robots.iter().map(|r| r.name.clone()))
            .chain(executors.iter().map(|x| executor_user(x)));
        for u in users {
            // 122 random bits from the OS (uuid v4 reads getrandom).
            run.passwords.insert(u, uuid::Uuid::new_v4().simple().to_string());
        }
        let dictionary = run.dir.join("users.txt");
        let lines: String = run.passwords.iter().map(|(u, p)| format!("{u}:{p}\n")).collect();
        write_private(&dictionary, &lines)?;
        let files = router_files(&certs, &dictionary);
        let endpoints = [run.endpoint.clone()];
        let router = router_config(d, &files, &endpoints, executors)?;
        write_private(&run.router_config, &serde_json::to_string_pretty(&router)?)?;
        let client = client_config(&files.ca, &endpoints);
        write_private(&run.client_config, &serde_json::to_string_pretty(&client)?)?;
        Ok(run)
    }

    /// The folder of the run's files (removed with this).
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The password made for `user` (Alex, the sim or a robot).
    pub fn password(&self, user: &str) -> Option<&str> {
        self.passwords.get(user).map(String::as_str)
    }
}

impl Drop for SecureRun {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The files of a secure mesh of routers shared by missions (`hbt bench
/// soak --mesh N --secure`): certificates made for it, one users file for
/// every router (a router user for the mesh's links, and each mission's
/// roles as `<mission>.<role>`), a configuration per router with the
/// missions' rules ([`super::secure::access_control_for_missions`]) and
/// the mesh's ([`super::secure::allow_mesh_routers`]), and a client
/// configuration. Removed when dropped.
pub struct SharedSecure {
    dir: PathBuf,
    /// Per router, where it listens and its configuration.
    pub routers: Vec<(String, PathBuf)>,
    pub client_config: PathBuf,
    /// The user the routers dial each other as, and its password.
    pub mesh_user: (String, String),
    /// Per mission, per role (`alex`, `sim`, a robot, `launcher`), the password.
    passwords: BTreeMap<String, BTreeMap<String, String>>,
}

/// What a mission's launcher needs to run it on a [`SharedSecure`] mesh.
#[derive(Clone, Debug)]
pub struct MissionCredentials {
    pub mission: String,
    pub client_config: PathBuf,
    /// Per role (`alex`, `sim`, a robot, `launcher`), the password of the
    /// role's user (`<mission>.<role>`).
    pub passwords: BTreeMap<String, String>,
}

impl MissionCredentials {
    /// The user of `role` (`alex`, `sim`, a robot, an executor, `launcher`)
    /// and its password.
    pub fn user(&self, role: &str) -> (String, String) {
        (
            super::secure::mission_user(&self.mission, role),
            self.passwords.get(role).cloned().unwrap_or_default(),
        )
    }
}

impl SharedSecure {
    /// The files for `missions` (id and team) on `routers` routers on
    /// loopback, each on a free port. `certs`: a folder with the routers'
    /// certificates ([`Certificates::in_dir`]) and the common name their
    /// certificate bears, or none (made here, for `localhost`).
    /// `executors`: the robots each executor process serves, for every
    /// mission (`hbt run` has one); none: an executor per robot.
    pub fn create(
        missions: &[(String, &Domain)],
        routers: usize,
        certs: Option<(&Path, &str)>,
        executors: Option<&[Vec<String>]>,
    ) -> anyhow::Result<SharedSecure> {
        use super::secure::{
            LAUNCHER_USER, access_control_for_missions_with, allow_mesh_routers, mission_user,
            one_executor_per_robot,
        };
        let dir = std::env::temp_dir().join(format!("hbt-mesh-{}", uuid::Uuid::new_v4().simple()));
        make_private_dir(&dir)?;
        let mut out = SharedSecure {
            client_config: dir.join("client.json5"),
            dir,
            routers: Vec::new(),
            mesh_user: ("mesh.router".into(), uuid::Uuid::new_v4().simple().to_string()),
            passwords: BTreeMap::new(),
        };
        let (certs, cert_name) = match certs {
            Some((dir, name)) => (Certificates::in_dir(dir)?, name.to_string()),
            None => (make_certificates(&out.dir)?, "localhost".to_string()),
        };
        let mut lines = format!("{}:{}\n", out.mesh_user.0, out.mesh_user.1);
        for (m, d) in missions {
            let groups = executors
                .map(<[Vec<String>]>::to_vec)
                .unwrap_or_else(|| one_executor_per_robot(d));
            let roles = [
                ALEX_USER.to_string(),
                SIM_USER.to_string(),
                LAUNCHER_USER.to_string(),
            ]
            .into_iter()
            .chain(d.robots.iter().map(|r| r.name.clone()))
            .chain(groups.iter().map(|x| executor_user(x)));
            let mine = out.passwords.entry(m.clone()).or_default();
            for role in roles {
                let pw = uuid::Uuid::new_v4().simple().to_string();
                lines.push_str(&format!("{}:{pw}\n", mission_user(m, &role)));
                mine.insert(role, pw);
            }
        }
        let dictionary = out.dir.join("users.txt");
        write_private(&dictionary, &lines)?;
        let files = router_files(&certs, &dictionary);
        let mut acl = access_control_for_missions_with(missions, executors)?;
        // The routers know each other by their certificate's common name.
        allow_mesh_routers(&mut acl, &out.mesh_user.0, &[cert_name]);
        for i in 0..routers.max(1) {
            let ep = format!(
                "{}/127.0.0.1:{}",
                super::secure::SECURE_PROTOCOL,
                super::free_port()?
            );
            let config = super::secure::router_config_with(acl.clone(), &files, std::slice::from_ref(&ep));
            let path = out.dir.join(format!("router{i}.json5"));
            write_private(&path, &serde_json::to_string_pretty(&config)?)?;
            out.routers.push((ep, path));
        }
        let endpoints: Vec<String> = out.routers.iter().map(|(e, _)| e.clone()).collect();
        let client = client_config(&files.ca, &endpoints[..1]);
        write_private(&out.client_config, &serde_json::to_string_pretty(&client)?)?;
        Ok(out)
    }

    /// The credentials of mission `mission` (one of those given to `create`).
    pub fn credentials(&self, mission: &str) -> Option<MissionCredentials> {
        Some(MissionCredentials {
            mission: mission.to_string(),
            client_config: self.client_config.clone(),
            passwords: self.passwords.get(mission)?.clone(),
        })
    }
}

impl Drop for SharedSecure {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A session with the first mission's launcher credentials on a
/// [`SharedSecure`] mesh, watching its own robots' reports and every key of
/// the other missions (subscriptions the rules refuse: nothing may come).
pub struct IsolationWatch {
    session: zenoh::Session,
    own: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    others: Vec<zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>>,
}

impl IsolationWatch {
    pub async fn open(
        s: &SharedSecure,
        slots: &[String],
        router: &str,
        timeout: std::time::Duration,
    ) -> anyhow::Result<IsolationWatch> {
        use super::secure::{LAUNCHER_USER, mission_user};
        let zerr = |e: zenoh::Error| anyhow::anyhow!("{e}");
        let first = &slots[0];
        let creds = s.credentials(first).expect("a slot's credentials");
        let net = super::NetOptions {
            mission: first.clone(),
            zenoh_config: Some(creds.client_config.clone()),
            connect: vec![router.to_string()],
            mode: Some("client".into()),
            user: Some((
                mission_user(first, LAUNCHER_USER),
                creds.passwords.get(LAUNCHER_USER).cloned().unwrap_or_default(),
            )),
            timeout,
            ..Default::default()
        };
        let session = zenoh::open(super::zenoh_config(&net)?).await.map_err(zerr)?;
        let own = session
            .declare_subscriber(format!("hbt/{first}/robot/*/report"))
            .await
            .map_err(zerr)?;
        let mut others = Vec::new();
        for m in &slots[1..] {
            others.push(
                session
                    .declare_subscriber(format!("hbt/{m}/**"))
                    .await
                    .map_err(zerr)?,
            );
        }
        Ok(IsolationWatch { session, own, others })
    }

    /// Its own robots' reports (> 0: the watch works) and the messages of
    /// the other missions that reached it (0).
    pub async fn close(self) -> anyhow::Result<(u64, u64)> {
        let count =
            |s: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>| {
                let mut n = 0u64;
                while let Ok(Some(_)) = s.try_recv() {
                    n += 1;
                }
                n
            };
        let counts = (count(&self.own), self.others.iter().map(count).sum());
        self.session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(counts)
    }
}

/// The files a router's configuration names, as Zenoh will open them.
fn router_files(certs: &Certificates, dictionary: &Path) -> RouterFiles {
    let s = |p: &Path| p.display().to_string();
    RouterFiles {
        ca: s(&certs.ca),
        certificate: s(&certs.certificate),
        private_key: s(&certs.private_key),
        dictionary: s(dictionary),
    }
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::fs::canonicalize(p).with_context(|| format!("{}: cannot resolve", p.display()))
}

fn make_private_dir(dir: &Path) -> anyhow::Result<()> {
    let mut b = std::fs::DirBuilder::new();
    #[cfg(unix)]
    std::os::unix::fs::DirBuilderExt::mode(&mut b, 0o700);
    b.create(dir)
        .with_context(|| format!("{}: cannot create", dir.display()))
}

/// Writes a file only this user may read.
fn write_private(path: &Path, text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create_new(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut o, 0o600);
    let mut f = o
        .open(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("{}: cannot write", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_files_are_private_name_every_role_and_go_with_the_run() {
        let scn = crate::builtin::load("cafe").unwrap();
        let run = SecureRun::create(&scn.domain, None, 7447, &[vec!["rover".into()]]).unwrap();
        let dir = run.dir.clone();
        for u in ["alex", "sim", "arm", "rover", "exec.rover"] {
            assert_eq!(run.password(u).map(str::len), Some(32), "{u}");
        }
        assert_ne!(run.password("arm"), run.password("rover"));
        let router: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&run.router_config).unwrap()).unwrap();
        assert_eq!(router["listen"]["endpoints"][0], "quic/127.0.0.1:7447");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode(&dir), 0o700);
            assert_eq!(mode(&dir.join("users.txt")), 0o600);
            assert_eq!(mode(&dir.join("router.key")), 0o600);
        }
        drop(run);
        assert!(!dir.exists());
        let missing = SecureRun::create(&scn.domain, Some(Path::new("/nonexistent")), 1, &[])
            .err()
            .unwrap();
        assert!(
            missing.to_string().contains("/nonexistent/ca.pem: not found"),
            "{missing}"
        );
    }
}
