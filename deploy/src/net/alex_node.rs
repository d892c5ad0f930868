//! `hbt coordinator`: Alex as its own process, a pump over
//! [`hbt_coordinator::node::AlexNode`] (the step machine, ack waits and
//! resends, dedup, the journal's entries and their replay are there). This
//! file carries messages, tree queries, liveliness changes and the time
//! between the node and Zenoh, and writes the journal.

use super::bus::Bus;
use super::journal::{Entry, Journal};
use anyhow::{Context, anyhow, bail};
use hbt_coordinator::node::{AlexNode, AlexNodeConfig, AlexOutput, MakeReasoner};
use hbt_coordinator::{Reasoner, SymbolicReasoner};
use hbt_protocol::Event;
use hbt_protocol::Scenario;
use hbt_protocol::message::Message;
use std::path::PathBuf;
use std::sync::Arc;

/// How Alex runs.
#[derive(Clone, Debug, Default)]
pub struct AlexOptions {
    /// Free-running: answer each report as it comes, wait for no ack.
    pub realtime: bool,
    pub llm: Option<crate::mission::LlmOptions>,
    /// Journal the mission here (`alex-<mission>.journal`) and recover from
    /// it after a restart.
    pub state_dir: Option<PathBuf>,
    /// Compact the journal once it holds this many records (at the next
    /// answered tick); `None`: never.
    pub compact_every: Option<u64>,
    /// Publish every decision on `alex/events` as it is made (for the
    /// view or record of a distributed run).
    pub publish_events: bool,
}

/// Replaces the journal's records by a snapshot of the state they rebuild
/// (see `hbt_coordinator::journal::compact`), if they can be now.
fn compact(node: &mut AlexNode, j: &mut Journal) -> anyhow::Result<()> {
    let entries = j.read()?;
    let before = entries.len();
    let Some(compacted) = node.compact(&entries)? else {
        return Ok(());
    };
    j.rewrite(&compacted)?;
    tracing::info!(
        target: "hbt::note",
        role = "alex",
        kind = "journal_compacted",
        before,
        after = compacted.len(),
        "alex: {}: compacted {before} records into {} (a snapshot of Alex's state)",
        j.path().display(),
        compacted.len()
    );
    Ok(())
}

/// Runs Alex until the sim announces the end; then publishes a summary.
///
/// With a state directory every change is journaled first (see
/// [`super::journal`]); a restarted Alex replays the journal, sends again
/// what may not have arrived, and goes on where it was.
pub async fn run_alex(
    bus: &mut Bus,
    scn: Arc<Scenario>,
    opts: &AlexOptions,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    let (mut journal, old) = match &opts.state_dir {
        Some(dir) => {
            let header = Entry::Header {
                mission: bus.keys.mission().to_string(),
                scenario: scn.name.clone(),
            };
            let (j, old) = Journal::open(dir, bus.keys.mission(), header)?;
            (Some(j), old)
        }
        None => (None, Vec::new()),
    };
    let mut rx = bus
        .subscribe(&[
            bus.keys.all_robots("report"),
            bus.keys.all_robots("ack"),
            bus.keys.sim_end(),
            bus.keys.sim_roster(),
        ])
        .await?;
    // Bounded as the bus's subscriptions are: a flood of queries loses
    // what does not fit (the robot asks again when it times out).
    let (tx, mut queries) = tokio::sync::mpsc::channel(super::bus::QUEUE);
    let key = bus.keys.all_robots("tree");
    let _queryable = bus
        .session
        .declare_queryable(key.as_str())
        .callback(move |q| {
            let _ = tx.try_send(q);
        })
        .await
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("declaring the tree queryable on {key}"))?;
    let mut presence = bus.watch_alive().await?;
    let _token = bus.alive(&bus.keys.alive("alex")).await?;

    let llm = opts.llm.clone();
    let make_reasoner: MakeReasoner = Box::new(move |planner| -> Result<Box<dyn Reasoner>, String> {
        match &llm {
            Some(o) => Ok(Box::new(o.reasoner(planner).map_err(|e| e.to_string())?)),
            None => Ok(Box::new(SymbolicReasoner::new(planner))),
        }
    });
    let cfg = AlexNodeConfig {
        free_running: opts.realtime,
        timeout: bus.timeout,
        grace: bus.grace,
    };
    let mut node = AlexNode::new(scn.clone(), bus.keys.clone(), cfg, make_reasoner);
    let path = journal
        .as_ref()
        .map(|j| j.path().display().to_string())
        .unwrap_or_default();
    let now = std::time::Instant::now;
    node.start(&old, &path, now())?;
    // The reasoner's answers, from the blocking threads that ask it.
    let (answer_tx, mut answers) = tokio::sync::mpsc::channel(4);
    loop {
        carry_out(
            bus,
            &mut node,
            &mut journal,
            opts.compact_every,
            opts.publish_events,
            &answer_tx,
            print,
        )
        .await?;
        if node.finished() {
            return Ok(());
        }
        tokio::select! {
            a = answers.recv() => {
                let a = a.ok_or_else(|| anyhow!("the reasoner's thread is gone"))?;
                node.handle_answer(a, now())?;
            }
            inc = rx.recv() => {
                let inc = inc.ok_or_else(|| anyhow!("the Zenoh session closed while waiting for {}", node.awaited()))?;
                if let Err(why) = node.handle_message(&inc.key, &inc.msg, now())? {
                    bus.reject(&inc, why);
                }
            }
            q = queries.recv() => {
                let Some(q) = q else { bail!("the tree queryable closed") };
                let key = q.key_expr().as_str().to_string();
                let state = node.handle_tree_query(&key, now());
                // The query is journaled (served) before it is answered.
                carry_out(bus, &mut node, &mut journal, opts.compact_every, opts.publish_events, &answer_tx, print).await?;
                let Some(state) = state else {
                    crate::log::refused("alex", &key, "a tree query that names no robot of this mission: not answered");
                    continue;
                };
                match hbt_protocol::codec::encode(&Message::TreeState(state)) {
                    Ok(bytes) => {
                        if let Err(e) = q.reply(key.as_str(), bytes).await {
                            tracing::warn!(target: "hbt::note", role = "alex", kind = "query_unanswered", key, "alex: cannot answer the tree query on {key}: {e}");
                        }
                    }
                    Err(e) => tracing::warn!(target: "hbt::note", role = "alex", kind = "query_unanswered", key, "alex: the tree for {key} does not fit a message: {e}"),
                }
            }
            p = presence.recv() => {
                let Some(p) = p else { bail!("the liveliness subscriber closed") };
                node.handle_presence(&p.key, p.up, now());
            }
            _ = super::sleep_until_or_never(node.poll_timeout()) => node.handle_timeout(now())?,
        }
    }
}

/// Does what the node asked, in order: a journal entry is synced before
/// anything after it goes out.
async fn carry_out(
    bus: &Bus,
    node: &mut AlexNode,
    journal: &mut Option<Journal>,
    compact_every: Option<u64>,
    publish_events: bool,
    answers: &tokio::sync::mpsc::Sender<hbt_coordinator::Answer>,
    print: &mut dyn FnMut(&Event),
) -> anyhow::Result<()> {
    while let Some(out) = node.poll_output() {
        match out {
            AlexOutput::Send { key, msg } => bus.put(&key, &msg).await?,
            AlexOutput::Journal(e) => {
                if let Some(j) = journal.as_mut() {
                    j.append(&e)?;
                    if matches!(e, Entry::Done(_)) && compact_every.is_some_and(|n| j.records() >= n) {
                        compact(node, j)?;
                    }
                }
            }
            AlexOutput::Event(e) => {
                print(&e);
                if publish_events {
                    bus.put(&bus.keys.alex("events"), &Message::Event(e)).await?;
                }
            }
            AlexOutput::Note(n) => crate::log::note("alex", &n),
            // The reasoner takes its time (an LLM): asked on a blocking
            // thread, while this loop goes on with presence, tree queries
            // and the sim's clock.
            AlexOutput::Ask(job) => {
                let tx = answers.clone();
                tokio::task::spawn_blocking(move || {
                    let _ = tx.blocking_send(job.run());
                });
            }
            AlexOutput::Refused { key, reason } => crate::log::refused("alex", &key, reason),
        }
    }
    Ok(())
}
