//! Flags several commands share: the roles' network, the LLM, the web view.

use anyhow::Context;
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::time::Duration;

/// What Alex does when the model gives no valid answer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum FallbackArg {
    /// The symbolic reasoner decides.
    #[default]
    Symbolic,
    /// The mission fails.
    Fail,
}

impl FallbackArg {
    pub fn name(self) -> &'static str {
        match self {
            FallbackArg::Symbolic => "symbolic",
            FallbackArg::Fail => "fail",
        }
    }
}

/// How a process joins the Zenoh network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ZenohMode {
    Client,
    Peer,
    Router,
}

impl ZenohMode {
    pub fn name(self) -> &'static str {
        match self {
            ZenohMode::Client => "client",
            ZenohMode::Peer => "peer",
            ZenohMode::Router => "router",
        }
    }
}

/// The web view.
#[derive(Args, Clone, Default)]
pub struct UiArgs {
    /// Serve a web page on 127.0.0.1 that shows the trees as they grow.
    #[arg(long)]
    pub ui: bool,
    /// The page's port (0: any free one; the URL is printed).
    #[arg(long, default_value_t = 8470)]
    pub ui_port: u16,
    /// Stop serving this long after the run (default: at Ctrl-C).
    #[arg(long)]
    pub ui_for_ms: Option<u64>,
}

impl UiArgs {
    /// Keeps the page up once the run is over: until Ctrl-C or `--ui-for-ms`.
    pub fn linger(&self, rt: &tokio::runtime::Runtime) {
        rt.block_on(async {
            match self.ui_for_ms {
                Some(ms) => tokio::time::sleep(Duration::from_millis(ms)).await,
                None => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        });
    }
}

/// The model's connection from the flags both `hbt run` and `hbt bench` take;
/// `None` when neither a server nor a transcript is given.
pub fn llm_config(
    url: &Option<String>,
    model: &Option<String>,
    replay: &Option<PathBuf>,
    key_env: &Option<String>,
    timeout_ms: u64,
    max_tokens: u32,
) -> Option<hbt_llm::LlmConfig> {
    use hbt_llm::LlmConfig;
    let mut config = match (url, replay) {
        (Some(url), _) => LlmConfig::new(url, model.as_deref().unwrap_or_default()),
        (None, Some(_)) => LlmConfig::new("replay", model.as_deref().unwrap_or("replay")),
        (None, None) => return None,
    };
    config.api_key_env = key_env.clone();
    config.timeout = Duration::from_millis(timeout_ms);
    config.max_tokens = max_tokens;
    Some(config)
}

/// Alex on an OpenAI-compatible LLM.
#[derive(Args, Clone, Default)]
pub struct LlmArgs {
    /// The server's base URL, e.g. http://127.0.0.1:11434/v1 (Ollama).
    #[arg(long, requires = "llm_model")]
    llm: Option<String>,
    /// The model to ask.
    #[arg(long)]
    llm_model: Option<String>,
    /// The environment variable holding the API key (never a flag or a file).
    #[arg(long)]
    llm_key_env: Option<String>,
    /// How long one request may take.
    #[arg(long, default_value_t = 60_000)]
    llm_timeout_ms: u64,
    /// The most tokens one answer may take (the request's `max_tokens`).
    #[arg(long, default_value_t = 256)]
    llm_max_tokens: u32,
    /// Write every exchange with the model here (JSONL; for `hbt bench`, a
    /// folder of one transcript per run).
    #[arg(long)]
    llm_record: Option<PathBuf>,
    /// Answer from a recorded transcript instead of a server (for `hbt
    /// bench`, a folder of them).
    #[arg(long, conflicts_with = "llm")]
    llm_replay: Option<PathBuf>,
    /// When the model gives no valid answer: `symbolic` decides, or the mission `fail`s.
    #[arg(long, value_enum, default_value_t = FallbackArg::Symbolic)]
    llm_fallback: FallbackArg,
    /// A prompt template instead of the built-in coordinator/prompts/assign.v1.md.
    #[arg(long)]
    llm_prompt: Option<PathBuf>,
    /// List the model's candidates in an order drawn from this seed instead
    /// of cheapest first, so that a model that copies a position is seen as
    /// such (the bench's `first listed` count).
    #[arg(long, value_name = "SEED")]
    llm_shuffle: Option<u64>,
}

impl LlmArgs {
    /// The benchmark's LLM methods: record and replay are folders.
    pub fn bench_options(&self) -> anyhow::Result<Option<hbt_deploy::mission::LlmOptions>> {
        if let Some(d) = &self.llm_record {
            std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
        }
        self.options(None)
    }

    /// The same flags for the coordinator process `hbt run` starts.
    pub fn child_args(&self) -> Vec<String> {
        let mut out = Vec::new();
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                out.push(k.to_string());
                out.push(v);
            }
        };
        put("--llm", self.llm.clone());
        put("--llm-model", self.llm_model.clone());
        put("--llm-key-env", self.llm_key_env.clone());
        put("--llm-timeout-ms", Some(self.llm_timeout_ms.to_string()));
        put("--llm-max-tokens", Some(self.llm_max_tokens.to_string()));
        put(
            "--llm-record",
            self.llm_record.as_ref().map(|p| p.display().to_string()),
        );
        put(
            "--llm-replay",
            self.llm_replay.as_ref().map(|p| p.display().to_string()),
        );
        put("--llm-fallback", Some(self.llm_fallback.name().to_string()));
        put(
            "--llm-prompt",
            self.llm_prompt.as_ref().map(|p| p.display().to_string()),
        );
        put("--llm-shuffle", self.llm_shuffle.map(|s| s.to_string()));
        out
    }

    pub fn options(
        &self,
        instruction: Option<&String>,
    ) -> anyhow::Result<Option<hbt_deploy::mission::LlmOptions>> {
        use hbt_coordinator::llm::Fallback;
        let fallback = match self.llm_fallback {
            FallbackArg::Symbolic => Fallback::Symbolic,
            FallbackArg::Fail => Fallback::Fail,
        };
        if self.llm.is_none() && self.llm_replay.is_none() && instruction.is_some() {
            anyhow::bail!("--instruction needs an LLM: give --llm URL --llm-model M (or --llm-replay FILE)")
        }
        let Some(config) = llm_config(
            &self.llm,
            &self.llm_model,
            &self.llm_replay,
            &self.llm_key_env,
            self.llm_timeout_ms,
            self.llm_max_tokens,
        ) else {
            return Ok(None);
        };
        Ok(Some(hbt_deploy::mission::LlmOptions {
            config,
            record: self.llm_record.clone(),
            replay: self.llm_replay.clone(),
            fallback,
            prompt: self.llm_prompt.clone(),
            instruction: instruction.cloned(),
            shuffle: self.llm_shuffle,
        }))
    }
}

/// What every role needs: the scenario, the mission, the network.
#[derive(Args, Clone)]
pub struct RoleArgs {
    /// A scenario file, or a built-in scenario (cafe, apple_handover, rooftop_parcel).
    pub scenario: String,
    /// Keeps missions on one network apart (a key-expression chunk).
    #[arg(long, default_value = "default")]
    pub mission: String,
    /// Seed of the randomized initial positions and failures (the sim's).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override the scenario's tick bound (the sim's).
    #[arg(long)]
    pub max_ticks: Option<u32>,
    /// The mission's goal instead of the scenario's: literals separated
    /// by `;` (what `hbt run --instruction` hands its children once the
    /// model has named the goal).
    #[arg(long, value_name = "LITERALS")]
    pub goal: Option<String>,
    /// A Zenoh JSON5 configuration file (see deploy/config/).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh endpoint to dial, e.g. tcp/10.0.0.5:7447 (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh mode (by default client when only connecting, else peer).
    #[arg(long, value_enum)]
    pub mode: Option<ZenohMode>,
    /// A Zenoh configuration override KEY:VALUE, the value in JSON5, e.g.
    /// 'transport/link/tls/root_ca_certificate:"certs/ca.pem"' (repeatable;
    /// applied after --zenoh-config).
    #[arg(long, value_name = "KEY:VALUE")]
    pub zenoh_cfg: Vec<String>,
    /// User name for Zenoh's user/password authentication; the password is
    /// read from the environment variable HBT_ZENOH_PASSWORD (never from the
    /// command line, which other users can see).
    #[arg(long)]
    pub zenoh_user: Option<String>,
    /// How long to wait for another process before that is an error.
    #[arg(long, default_value_t = 10_000)]
    pub timeout_ms: u64,
    /// How long a process whose liveliness token went may take to come back
    /// (restart, or its link back): after it a robot is lost (Alex hands its
    /// work on) and a missing sim ends the mission.
    #[arg(long, default_value_t = 3_000)]
    pub grace_ms: u64,
    /// Lock-step: each tick lasts at least this long (the sim's; to watch a
    /// run, or to have time to break things in it).
    #[arg(long, default_value_t = 0)]
    pub pace_ms: u64,
    /// Free-running clock for real robots: the sim ticks every `--tick-ms`
    /// and waits for nobody; Alex answers each report as it comes.
    #[arg(long)]
    pub realtime: bool,
    /// The tick period with `--realtime`.
    #[arg(long, default_value_t = 100)]
    pub tick_ms: u64,
    /// Exit when standard input closes (set by `hbt run` for its children, so
    /// none outlives it).
    #[arg(long, hide = true)]
    pub stdin_lifeline: bool,
}

/// `--zenoh-cfg KEY:VALUE` flags as (key, JSON5 value) pairs.
pub fn zenoh_overrides(flags: &[String]) -> anyhow::Result<Vec<(String, String)>> {
    flags
        .iter()
        .map(|kv| {
            kv.split_once(':')
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .ok_or_else(|| anyhow::anyhow!("--zenoh-cfg {kv}: expected KEY:VALUE"))
        })
        .collect()
}

/// `--zenoh-user NAME` with its password from `HBT_ZENOH_PASSWORD` (never
/// from the command line, which other users can see).
pub fn zenoh_credentials(user: Option<&str>) -> anyhow::Result<Option<(String, String)>> {
    match user {
        Some(u) => {
            let pw = std::env::var("HBT_ZENOH_PASSWORD").map_err(|_| {
                anyhow::anyhow!(
                    "--zenoh-user {u}: the password goes in the environment variable HBT_ZENOH_PASSWORD, which is not set"
                )
            })?;
            Ok(Some((u.to_string(), pw)))
        }
        None => Ok(None),
    }
}
