//! A Zenoh session with the mission's keys: open it from the command line's
//! options, publish messages, and receive them decoded on one channel.

use anyhow::{Context, anyhow};
use hbt_protocol::codec::{decode, encode};
use hbt_protocol::keys::Keys;
use hbt_protocol::message::Message;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::mpsc;

/// How a process joins the network.
#[derive(Clone, Debug, Default)]
pub struct NetOptions {
    pub mission: String,
    /// A Zenoh JSON5 config file; `connect`/`listen`/`mode` override it.
    pub zenoh_config: Option<PathBuf>,
    pub connect: Vec<String>,
    pub listen: Vec<String>,
    /// `client`, `peer` or `router`; by default `client` when only
    /// connecting, else `peer`.
    pub mode: Option<String>,
    /// Zenoh configuration overrides, `(key, JSON5 value)`, e.g.
    /// `("transport/link/tls/root_ca_certificate", "\"ca.pem\"")`.
    pub cfg: Vec<(String, String)>,
    /// User and password for Zenoh's user/password authentication.
    pub user: Option<(String, String)>,
    /// The longest wait for another process before it is an error.
    pub timeout: Duration,
    /// How long a process whose liveliness token went may take to come back:
    /// a robot is lost after it, the sim's absence ends the mission.
    pub grace: Duration,
}

/// A liveliness token that appeared (`up`) or went.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Presence {
    pub key: String,
    pub up: bool,
}

/// A decoded message and the key it came on.
#[derive(Debug)]
pub struct Incoming {
    pub key: String,
    pub msg: Message,
    /// Its share of the subscription's [`QUEUE_BYTES`], given back when it
    /// is dropped (handled).
    _held: Held,
}

/// Wire bytes a subscription's queued messages hold, counted while they
/// wait.
#[derive(Debug)]
struct Held {
    bytes: usize,
    total: Arc<std::sync::atomic::AtomicUsize>,
}

impl Drop for Held {
    fn drop(&mut self) {
        self.total.fetch_sub(self.bytes, Ordering::Relaxed);
    }
}

/// A payload as it came, for a receiver that decodes it itself.
#[derive(Debug)]
pub struct Raw {
    pub key: String,
    pub payload: Vec<u8>,
}

/// Payloads dropped, in all and per key.
#[derive(Default)]
struct Dropped {
    total: AtomicU64,
    by_key: std::sync::Mutex<std::collections::BTreeMap<String, u64>>,
}

impl Dropped {
    /// Counts one drop on `key`; returns the total so far.
    fn count(&self, key: &str) -> u64 {
        *self
            .by_key
            .lock()
            .expect("drop counts")
            .entry(key.to_string())
            .or_insert(0) += 1;
        self.total.fetch_add(1, Ordering::Relaxed) + 1
    }
}

/// Messages a subscription holds before it drops what comes (per
/// [`Bus::subscribe`] call): a tick of a 100-robot team is a few hundred.
pub const QUEUE: usize = 16_384;

/// Wire bytes a subscription holds before it drops what comes: messages
/// may be up to 1 MiB ([`hbt_protocol::codec::MAX_MESSAGE_BYTES`]), so the
/// count alone ([`QUEUE`]) would let a flood make a role hold 16 GiB; a
/// 100-robot tick is under 1 MB.
pub const QUEUE_BYTES: usize = 64 << 20;

/// The session, the mission's keys, and the count of dropped payloads.
pub struct Bus {
    pub session: zenoh::Session,
    pub keys: Keys,
    pub timeout: Duration,
    pub grace: Duration,
    role: String,
    /// Payloads are checked against this domain before they are passed on
    /// (see [`Bus::validate_against`]).
    domain: Option<Arc<hbt_protocol::Domain>>,
    dropped: Arc<Dropped>,
    sent_messages: AtomicU64,
    sent_bytes: AtomicU64,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    liveliness: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// The Zenoh configuration `opts` asks for: the file, then the mode,
/// endpoints, overrides and user on top. Multicast scouting is always off:
/// endpoints are dialled explicitly (dora-rs found gossip racy in tests).
/// How long one attempt to open a link to a router may take when the role
/// has others to fail over to (`transport/unicast/open_timeout`): well
/// under the grace (3 s), well over a TLS handshake on loopback.
pub const FAILOVER_OPEN_TIMEOUT_MS: u64 = 1000;

pub fn zenoh_config(opts: &NetOptions) -> anyhow::Result<zenoh::Config> {
    let mut config = match &opts.zenoh_config {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| anyhow!("{}: {e}", p.display()))?,
        None => zenoh::Config::default(),
    };
    let mode = opts.mode.clone().unwrap_or_else(|| {
        if opts.listen.is_empty() && !opts.connect.is_empty() {
            "client".into()
        } else {
            "peer".into()
        }
    });
    let set = |c: &mut zenoh::Config, k: &str, v: String| {
        c.insert_json5(k, &v)
            .map_err(|e| anyhow!("zenoh config {k} = {v}: {e}"))
    };
    if opts.zenoh_config.is_none() || opts.mode.is_some() {
        set(&mut config, "mode", format!("{mode:?}"))?;
    }
    if !opts.connect.is_empty() {
        set(
            &mut config,
            "connect/endpoints",
            serde_json::to_string(&opts.connect)?,
        )?;
    }
    if !opts.listen.is_empty() {
        set(
            &mut config,
            "listen/endpoints",
            serde_json::to_string(&opts.listen)?,
        )?;
    }
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    // With routers to fail over to, a dead one is given up on quickly: over
    // QUIC (UDP) nothing refuses the dial, and Zenoh's default 10 s per
    // attempt outlasts the grace before a robot counts as lost.
    // And the next router is dialled at once, not after Zenoh's 1 s pause
    // (doubling to 4 s).
    if opts.connect.len() > 1 {
        set(
            &mut config,
            "transport/unicast/open_timeout",
            FAILOVER_OPEN_TIMEOUT_MS.to_string(),
        )?;
        set(
            &mut config,
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2 }".into(),
        )?;
    }
    for (k, v) in &opts.cfg {
        set(&mut config, k, v.clone())?;
    }
    if let Some((user, password)) = &opts.user {
        set(
            &mut config,
            "transport/auth/usrpwd/user",
            serde_json::to_string(user)?,
        )?;
        set(
            &mut config,
            "transport/auth/usrpwd/password",
            serde_json::to_string(password)?,
        )?;
    }
    Ok(config)
}

impl Bus {
    /// Opens the session. Multicast scouting is always off: endpoints are
    /// dialled explicitly (dora-rs found gossip racy in tests).
    pub async fn open(opts: &NetOptions, role: &str) -> anyhow::Result<Bus> {
        let keys = Keys::new(&opts.mission).map_err(|e| anyhow!(e))?;
        let config = zenoh_config(opts)?;
        // Processes start in any order: a client whose router is not up yet
        // tries again until the timeout, then says what it could not reach.
        let deadline = tokio::time::Instant::now() + opts.timeout;
        let session = loop {
            match zenoh::open(config.clone()).await {
                Ok(s) => break s,
                Err(e) if tokio::time::Instant::now() >= deadline => {
                    return Err(zerr(e)).with_context(|| {
                        format!(
                            "cannot open a Zenoh session within {:?} (connect {:?}, listen {:?})",
                            opts.timeout, opts.connect, opts.listen
                        )
                    });
                }
                Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
            }
        };
        Ok(Bus {
            session,
            keys,
            timeout: opts.timeout,
            grace: opts.grace,
            role: role.to_string(),
            domain: None,
            dropped: Arc::new(Dropped::default()),
            sent_messages: AtomicU64::new(0),
            sent_bytes: AtomicU64::new(0),
            subscribers: Vec::new(),
            liveliness: Vec::new(),
        })
    }

    /// Publishes one message.
    pub async fn put(&self, key: &str, msg: &Message) -> anyhow::Result<()> {
        let bytes = encode(msg).with_context(|| format!("encoding for {key}"))?;
        self.sent_messages.fetch_add(1, Ordering::Relaxed);
        self.sent_bytes.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        // Block, never drop, when the link is congested (Zenoh's default drops):
        // the lock-step protocol cannot lose a message, and a flood of junk
        // from another peer must not push ours out.
        self.session
            .put(key, bytes)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .await
            .map_err(zerr)
            .with_context(|| format!("publishing on {key}"))
    }

    /// From now on, every payload that decodes is also checked against `d`
    /// (`hbt_protocol::validate`) before it is passed on: one that names
    /// what the mission does not have is logged with its key and the field
    /// at fault, counted and dropped, as garbage is.
    pub fn validate_against(&mut self, d: Arc<hbt_protocol::Domain>) {
        self.domain = Some(d);
    }

    /// Subscribes to `keys`; every payload that decodes (and is valid, see
    /// [`Bus::validate_against`]) arrives on the returned channel. One that
    /// does not is logged with its key and size, counted and dropped. The
    /// channel holds at most [`QUEUE`] messages: a peer that floods a key
    /// loses what does not fit (counted per key), it does not grow the
    /// process without limit.
    pub async fn subscribe(&mut self, keys: &[String]) -> anyhow::Result<mpsc::Receiver<Incoming>> {
        let (tx, rx) = mpsc::channel(QUEUE);
        let queued = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        for key in keys {
            let tx = tx.clone();
            let queued = queued.clone();
            let dropped = self.dropped.clone();
            let role = self.role.clone();
            let domain = self.domain.clone();
            let sub = self
                .session
                .declare_subscriber(key.as_str())
                .callback(move |sample| {
                    let key = sample.key_expr().as_str().to_string();
                    let bytes = sample.payload().to_bytes();
                    let msg = decode(&bytes).map_err(|e| e.to_string()).and_then(|m| {
                        match domain.as_deref().map(|d| hbt_protocol::validate::validate(&m, d)) {
                            Some(Err(e)) => Err(format!("not valid for this mission: {e}")),
                            _ => Ok(m),
                        }
                    });
                    let held = Held {
                        bytes: bytes.len(),
                        total: queued.clone(),
                    };
                    let over = queued.fetch_add(held.bytes, Ordering::Relaxed) + held.bytes > QUEUE_BYTES;
                    let full = |key: &str, what: String| {
                        let n = dropped.count(key);
                        // A flood is reported as it grows, not line by line.
                        if n.is_power_of_two() {
                            crate::log::refused(&role, key, &format!("{what} ({n} dropped so far)"));
                        }
                    };
                    match msg {
                        Ok(_) if over => {
                            full(&key, format!("the queue holds {QUEUE_BYTES} bytes already"));
                            drop(held);
                        }
                        Ok(msg) => match tx.try_send(Incoming {
                            key,
                            msg,
                            _held: held,
                        }) {
                            Ok(()) => {}
                            Err(mpsc::error::TrySendError::Full(inc)) => {
                                full(&inc.key, format!("the queue of {QUEUE} is full"));
                            }
                            // The receiver is gone: the role is ending.
                            Err(mpsc::error::TrySendError::Closed(_)) => {}
                        },
                        Err(e) => {
                            let n = dropped.count(&key);
                            tracing::warn!(
                                target: "hbt::note",
                                role,
                                kind = "message_refused",
                                key,
                                bytes = bytes.len(),
                                reason = e.as_str(),
                                "{role}: dropped {} bytes on {key}: {e} ({n} dropped so far)",
                                bytes.len()
                            );
                        }
                    }
                })
                .await
                .map_err(zerr)
                .with_context(|| format!("subscribing to {key}"))?;
            self.subscribers.push(sub);
        }
        Ok(rx)
    }

    /// Publishes a payload that is not one of hbt's messages (the executor
    /// protocol's JSON).
    pub async fn put_raw(&self, key: &str, payload: Vec<u8>) -> anyhow::Result<()> {
        self.sent_messages.fetch_add(1, Ordering::Relaxed);
        self.sent_bytes.fetch_add(payload.len() as u64, Ordering::Relaxed);
        self.session
            .put(key, payload)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .await
            .map_err(zerr)
            .with_context(|| format!("publishing on {key}"))
    }

    /// Subscribes to `key` for payloads that are not hbt's messages (the
    /// executor protocol's JSON): they arrive undecoded, the receiver checks
    /// them. Bounded as [`Bus::subscribe`]; a payload over `max_bytes` is
    /// refused here, unread.
    pub async fn subscribe_raw(
        &mut self,
        key: &str,
        max_bytes: usize,
    ) -> anyhow::Result<mpsc::Receiver<Raw>> {
        let (tx, rx) = mpsc::channel(QUEUE);
        let dropped = self.dropped.clone();
        let role = self.role.clone();
        let sub = self
            .session
            .declare_subscriber(key)
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_string();
                let len = sample.payload().len();
                let why = if len > max_bytes {
                    format!("{len} bytes: larger than the limit of {max_bytes}")
                } else {
                    match tx.try_send(Raw {
                        key: key.clone(),
                        payload: sample.payload().to_bytes().into_owned(),
                    }) {
                        Ok(()) | Err(mpsc::error::TrySendError::Closed(_)) => return,
                        Err(mpsc::error::TrySendError::Full(_)) => format!("the queue of {QUEUE} is full"),
                    }
                };
                let n = dropped.count(&key);
                if n.is_power_of_two() {
                    crate::log::refused(&role, &key, &format!("{why} ({n} dropped so far)"));
                }
            })
            .await
            .map_err(zerr)
            .with_context(|| format!("subscribing to {key}"))?;
        self.subscribers.push(sub);
        Ok(rx)
    }

    /// A raw payload refused by its receiver: logged, counted, dropped.
    pub fn reject_raw(&self, raw: &Raw, why: &str) {
        let n = self.dropped.count(&raw.key);
        tracing::warn!(
            target: "hbt::note",
            role = self.role.as_str(),
            kind = "message_refused",
            key = raw.key.as_str(),
            bytes = raw.payload.len(),
            reason = why,
            dropped = n,
            "{}: dropped {} bytes on {}: {why} ({n} dropped so far)",
            self.role,
            raw.payload.len(),
            raw.key
        );
    }

    /// Counts every sample published on `key` (messages, payload bytes) as
    /// it arrives, without decoding it.
    pub async fn count_traffic(&mut self, key: &str) -> anyhow::Result<Arc<(AtomicU64, AtomicU64)>> {
        let counters = Arc::new((AtomicU64::new(0), AtomicU64::new(0)));
        let c = counters.clone();
        let sub = self
            .session
            .declare_subscriber(key)
            .callback(move |sample| {
                c.0.fetch_add(1, Ordering::Relaxed);
                c.1.fetch_add(sample.payload().len() as u64, Ordering::Relaxed);
            })
            .await
            .map_err(zerr)
            .with_context(|| format!("subscribing to {key}"))?;
        self.subscribers.push(sub);
        Ok(counters)
    }

    /// When each of the sim's rosters arrived, with its tick (one opens
    /// every lock-step tick): for the launcher's tick times.
    pub async fn tick_starts(
        &mut self,
    ) -> anyhow::Result<Arc<std::sync::Mutex<Vec<(u64, std::time::Instant)>>>> {
        let starts = Arc::new(std::sync::Mutex::new(Vec::new()));
        let s = starts.clone();
        let key = self.keys.sim_roster();
        let sub = self
            .session
            .declare_subscriber(key.as_str())
            .callback(move |sample| {
                if let Ok(Message::Roster(r)) = decode(&sample.payload().to_bytes()) {
                    s.lock()
                        .expect("tick starts")
                        .push((r.tick, std::time::Instant::now()));
                }
            })
            .await
            .map_err(zerr)
            .with_context(|| format!("subscribing to {key}"))?;
        self.subscribers.push(sub);
        Ok(starts)
    }

    /// A message that decoded but has no place where it came (wrong key, wrong
    /// robot, wrong tick): logged, counted, dropped.
    pub fn reject(&self, inc: &Incoming, why: &str) {
        let n = self.dropped.count(&inc.key);
        crate::log::refused(&self.role, &inc.key, &format!("{why} ({n} dropped so far)"));
    }

    pub fn dropped(&self) -> u64 {
        self.dropped.total.load(Ordering::Relaxed)
    }

    /// Per key, the payloads dropped there.
    pub fn dropped_by_key(&self) -> Vec<(String, u64)> {
        let m = self.dropped.by_key.lock().expect("drop counts");
        m.iter().map(|(k, n)| (k.clone(), *n)).collect()
    }

    /// One line for the end of a run: what this process sent and dropped
    /// (per key, the mission's prefix left out).
    /// Logs what this role sent and dropped (kind `traffic`).
    pub fn log_traffic(&self) {
        tracing::info!(
            target: "hbt::note",
            role = self.role.as_str(),
            kind = "traffic",
            sent = self.sent_messages.load(Ordering::Relaxed),
            bytes = self.sent_bytes.load(Ordering::Relaxed),
            dropped = self.dropped(),
            dropped_by_key = serde_json::to_string(&self.dropped_by_key_short()).unwrap_or_default(),
            "{}",
            self.traffic()
        );
    }

    /// Per key below the mission's prefix (`robot/arm/cmd`), the payloads
    /// dropped there.
    pub fn dropped_by_key_short(&self) -> std::collections::BTreeMap<String, u64> {
        self.dropped_by_key()
            .into_iter()
            .map(|(k, n)| {
                let k = k
                    .strip_prefix(self.keys.prefix())
                    .and_then(|k| k.strip_prefix('/'))
                    .unwrap_or(&k)
                    .to_string();
                (k, n)
            })
            .collect()
    }

    pub fn traffic(&self) -> String {
        let by_key: Vec<String> = self
            .dropped_by_key_short()
            .into_iter()
            .map(|(k, n)| format!("{k}: {n}"))
            .collect();
        format!(
            "{}: sent {} messages ({} bytes), dropped {}{}",
            self.role,
            self.sent_messages.load(Ordering::Relaxed),
            self.sent_bytes.load(Ordering::Relaxed),
            self.dropped(),
            if by_key.is_empty() {
                String::new()
            } else {
                format!(" ({})", by_key.join(", "))
            }
        )
    }

    /// Declares this process's liveliness token.
    pub async fn alive(&self, key: &str) -> anyhow::Result<zenoh::liveliness::LivelinessToken> {
        self.session.liveliness().declare_token(key).await.map_err(zerr)
    }

    /// Every liveliness token of the mission that appears or goes, from now
    /// on (the ones already there arrive first, as `up`).
    pub async fn watch_alive(&mut self) -> anyhow::Result<mpsc::Receiver<Presence>> {
        let (tx, rx) = mpsc::channel(QUEUE);
        let dropped = self.dropped.clone();
        let role = self.role.clone();
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(self.keys.all_alive())
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_string();
                let p = Presence {
                    key,
                    up: sample.kind() == zenoh::sample::SampleKind::Put,
                };
                if let Err(mpsc::error::TrySendError::Full(p)) = tx.try_send(p) {
                    let n = dropped.count(&p.key);
                    if n.is_power_of_two() {
                        let why =
                            format!("a liveliness change: the queue of {QUEUE} is full ({n} dropped so far)");
                        crate::log::refused(&role, &p.key, &why);
                    }
                }
            })
            .await
            .map_err(zerr)?;
        self.liveliness.push(sub);
        Ok(rx)
    }

    /// The keys of every live token now (a liveliness query: it ends once
    /// the router has answered, at most after the timeout).
    pub async fn alive_now(&self) -> anyhow::Result<std::collections::BTreeSet<String>> {
        let replies = self
            .session
            .liveliness()
            .get(self.keys.all_alive())
            .timeout(self.timeout)
            .await
            .map_err(zerr)?;
        let mut alive = std::collections::BTreeSet::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                alive.insert(sample.key_expr().as_str().to_string());
            }
        }
        Ok(alive)
    }

    /// Waits until every key in `expected` has a live token, or says which
    /// are missing after the timeout.
    pub async fn wait_alive(&self, expected: &[String]) -> anyhow::Result<()> {
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(self.keys.all_alive())
            .history(true)
            .await
            .map_err(zerr)?;
        let mut seen: Vec<bool> = vec![false; expected.len()];
        let deadline = tokio::time::Instant::now() + self.timeout;
        while !seen.iter().all(|s| *s) {
            match tokio::time::timeout_at(deadline, sub.recv_async()).await {
                Ok(Ok(sample)) => {
                    let k = sample.key_expr().as_str();
                    let put = sample.kind() == zenoh::sample::SampleKind::Put;
                    for (i, e) in expected.iter().enumerate() {
                        if e == k {
                            seen[i] = put;
                        }
                    }
                }
                Ok(Err(e)) => return Err(anyhow!("liveliness subscriber closed: {e}")),
                Err(_) => {
                    let missing: Vec<&str> = expected
                        .iter()
                        .zip(&seen)
                        .filter(|(_, s)| !**s)
                        .map(|(e, _)| e.as_str())
                        .collect();
                    return Err(anyhow!(
                        "{}: after {:?} these processes are still missing (no liveliness token): {}",
                        self.role,
                        self.timeout,
                        missing.join(", ")
                    ));
                }
            }
        }
        Ok(())
    }

    /// Closes the session once what it sent has reached the router: a
    /// query on [`Keys::flush`] travels behind the last messages on the same
    /// link and is answered (with nothing) when it arrives. Without it a
    /// QUIC link, which drops what is not acknowledged yet when it closes,
    /// lost a role's last words (a final tree, Alex's summary) one run in
    /// five. Bounded by the timeout.
    pub async fn close(self) {
        drop(self.subscribers);
        drop(self.liveliness);
        if let Ok(replies) = self
            .session
            .get(self.keys.flush())
            .timeout(self.timeout.min(Duration::from_secs(2)))
            .await
        {
            while replies.recv_async().await.is_ok() {}
        }
        let _ = self.session.close().await;
    }
}
