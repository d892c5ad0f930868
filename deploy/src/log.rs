//! hbt's log. Everything a process says about a mission is a `tracing`
//! event with a `kind` and fields (the mission's [`Event`]s, the nodes'
//! [`Note`]s, refused messages, traffic), shown in one of two formats:
//!
//! - `human` (the default): the event's line alone, as a person reads it;
//! - `json` (`--log-format json` or `HBT_LOG_FORMAT=json`): one object per
//!   line with `level`, `target`, `role`, `kind`, the fields and `message`;
//!   a mission event's `event` field is the event itself (serde's JSON of
//!   [`Event`]), so a reader gets it back typed.
//!
//! Either way INFO and below go to stdout, WARN and ERROR to stderr. What
//! is shown is hbt's INFO and up; `RUST_LOG` adds to it (e.g.
//! `RUST_LOG=zenoh=debug` for Zenoh's own log, `RUST_LOG=hbt=warn` for
//! warnings only). Written here rather than with tracing-subscriber's `fmt`
//! layer because the human format must stay the bare line the tests and
//! users have always read, and the JSON one must carry the event typed.

use hbt_protocol::note::Note;
use hbt_protocol::{Domain, Event};
use std::io::Write;
use tracing::field::{Field, Visit};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

/// How log lines look.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// The line alone.
    #[default]
    Human,
    /// One JSON object per line.
    Json,
}

/// hbt's own crates, shown at INFO unless `RUST_LOG` says otherwise.
const OURS: &str = "hbt=info,hbt_protocol=info,hbt_agent=info,hbt_coordinator=info,hbt_sim=info,hbt_llm=info";

/// Installs the log for this process, whose lines are `role`'s unless an
/// event names its own (the in-process driver's events name theirs).
/// `quiet` hides the mission's events and notes (warnings still show).
/// A second call changes nothing.
pub fn init(format: LogFormat, role: &str, quiet: bool) {
    let _ = FORMAT.set(format);
    let _ = ROLE.set(role.to_string());
    let mut directives = OURS.to_string();
    if quiet {
        directives.push_str(",hbt::event=warn,hbt::note=warn");
    }
    if let Ok(extra) = std::env::var("RUST_LOG")
        && !extra.trim().is_empty()
    {
        directives.push(',');
        directives.push_str(&extra);
    }
    let filter = EnvFilter::try_new(&directives).unwrap_or_else(|e| {
        eprintln!(
            "hbt: RUST_LOG={:?} is no filter ({e}); using the default",
            std::env::var("RUST_LOG")
        );
        EnvFilter::new(OURS)
    });
    let lines = Lines {
        format,
        role: role.to_string(),
    };
    let _ = tracing_subscriber::registry()
        .with(lines.with_filter(filter))
        .try_init();
}

static FORMAT: std::sync::OnceLock<LogFormat> = std::sync::OnceLock::new();
static ROLE: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// The format [`init`] installed (human if none was): the launcher gives it
/// to the processes it starts.
pub fn format() -> LogFormat {
    FORMAT.get().copied().unwrap_or_default()
}

impl LogFormat {
    pub fn name(self) -> &'static str {
        match self {
            LogFormat::Human => "human",
            LogFormat::Json => "json",
        }
    }
}

/// Logs a mission event that `role` emitted. Only the JSON format shows
/// the event itself: the human one is not made to encode it.
pub fn event(role: &str, e: &Event, d: &Domain) {
    tracing::info!(
        target: "hbt::event",
        role,
        kind = e.kind(),
        tick = e.tick(),
        event = (format() == LogFormat::Json).then(|| serde_json::to_string(e).unwrap_or_default()),
        "{}",
        e.describe(d)
    );
}

/// Why a command failed, on stderr: `hbt: error: ...`, or with the JSON
/// format a record of kind `error`. Written directly, not through the
/// filters: a `RUST_LOG` that hides hbt's log must not hide the error.
pub fn error(message: &str) {
    let line = match format() {
        LogFormat::Human => format!("hbt: error: {message}"),
        LogFormat::Json => serde_json::json!({
            "level": "ERROR",
            "target": "hbt",
            "role": ROLE.get().map_or("hbt", String::as_str),
            "kind": "error",
            "error": message,
            "message": format!("hbt: error: {message}"),
        })
        .to_string(),
    };
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// Logs a node's note.
pub fn note(role: &str, n: &Note) {
    tracing::info!(
        target: "hbt::note",
        role,
        kind = n.kind.name(),
        tick = n.tick,
        subject = n.subject.as_deref(),
        "{}",
        n.text
    );
}

/// Logs a message that a role refused (it is dropped and counted).
pub fn refused(role: &str, key: &str, why: &str) {
    tracing::warn!(
        target: "hbt::note",
        role,
        kind = "message_refused",
        key,
        reason = why,
        "{role}: dropped a message on {key}: {why}"
    );
}

/// The layer that writes each event as one line.
struct Lines {
    format: LogFormat,
    role: String,
}

impl<S: tracing::Subscriber> Layer<S> for Lines {
    fn on_event(&self, event: &tracing::Event<'_>, _: Context<'_, S>) {
        let meta = event.metadata();
        // hbt's own lines in the human format are their message alone.
        let mut fields = Fields {
            keep: self.format == LogFormat::Json || !is_ours(meta.target()),
            ..Fields::default()
        };
        event.record(&mut fields);
        let message = fields.message.take().unwrap_or_default();
        let line = match self.format {
            LogFormat::Human if is_ours(meta.target()) => message,
            LogFormat::Human => {
                let rest: Vec<String> = fields.map.iter().map(|(k, v)| format!(" {k}={v}")).collect();
                format!("{} {}: {message}{}", meta.level(), meta.target(), rest.concat())
            }
            LogFormat::Json => {
                let mut o = serde_json::Map::new();
                let ms = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_millis() as u64);
                o.insert("time_ms".into(), ms.into());
                o.insert("level".into(), meta.level().as_str().into());
                o.insert("target".into(), meta.target().into());
                o.insert("role".into(), self.role.clone().into());
                for (k, v) in std::mem::take(&mut fields.map) {
                    // Typed fields (recorded as their JSON text) as JSON.
                    let v = match &v {
                        serde_json::Value::String(s) if TYPED.contains(&k.as_str()) => {
                            serde_json::from_str(s).unwrap_or(v)
                        }
                        _ => v,
                    };
                    o.insert(k, v);
                }
                o.insert("message".into(), message.into());
                serde_json::Value::Object(o).to_string()
            }
        };
        // A closed stream (`hbt ... | head`) loses the line, nothing more.
        if *meta.level() <= tracing::Level::WARN {
            let _ = writeln!(std::io::stderr().lock(), "{line}");
        } else {
            let _ = writeln!(std::io::stdout().lock(), "{line}");
        }
    }
}

/// Fields given as JSON text that the JSON format embeds as JSON: a
/// mission event, a role's dropped messages per key.
const TYPED: &[&str] = &["event", "dropped_by_key"];

fn is_ours(target: &str) -> bool {
    target == "hbt" || target.starts_with("hbt::") || target.starts_with("hbt_")
}

/// An event's fields, in the order they were given.
#[derive(Default)]
struct Fields {
    /// Keep the fields besides the message.
    keep: bool,
    message: Option<String>,
    map: serde_json::Map<String, serde_json::Value>,
}

impl Visit for Fields {
    fn record_str(&mut self, f: &Field, v: &str) {
        self.put(f, v.into());
    }

    fn record_u64(&mut self, f: &Field, v: u64) {
        self.put(f, v.into());
    }

    fn record_i64(&mut self, f: &Field, v: i64) {
        self.put(f, v.into());
    }

    fn record_f64(&mut self, f: &Field, v: f64) {
        self.put(f, v.into());
    }

    fn record_bool(&mut self, f: &Field, v: bool) {
        self.put(f, v.into());
    }

    fn record_debug(&mut self, f: &Field, v: &dyn std::fmt::Debug) {
        self.put(f, format!("{v:?}").into());
    }
}

impl Fields {
    fn put(&mut self, f: &Field, v: serde_json::Value) {
        if f.name() == "message" {
            self.message = Some(match v {
                serde_json::Value::String(s) => s,
                other => other.to_string(),
            });
        } else if self.keep {
            self.map.insert(f.name().to_string(), v);
        }
    }
}
