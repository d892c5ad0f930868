//! The in-process driver: the sim's, Alex's and every robot's node in one
//! process, their messages passed in memory on the same keys as over Zenoh.
//! The nodes are the ones the Zenoh driver pumps (`hbt_sim::SimNode`,
//! `hbt_coordinator::node::AlexNode`, `hbt_agent::AgentNode`), so a mission
//! decides the same in one process as across many: what differs is only how
//! the messages travel.
//!
//! Delivery is first in, first out, which makes a run deterministic for a
//! seed. Time does not pass: nothing waits, since every message arrives at
//! once; if the exchange ever stops short of the end (a bug), the sim's
//! clock is moved to its next timeout, so the mission ends with the sim's
//! own error naming what it waited for, never hangs.

use crate::mission::{LlmOptions, MissionError, MissionOptions, MissionResult, planner_for};
use crate::record::{RecordEntry, TreeMirrors};
use hbt_agent::{AgentNode, AgentNodeConfig, AgentOutput, SimAdapter};
use hbt_coordinator::node::{AlexNode, AlexNodeConfig, AlexOutput, MakeReasoner};
use hbt_coordinator::{Reasoner, SymbolicReasoner};
use hbt_planning::Planner;
use hbt_protocol::keys::Keys;
use hbt_protocol::message::{AlexSummary, FinalTree as WireFinalTree, Message};
use hbt_protocol::{Event, RobotIdx, Scenario};
use hbt_sim::{Sim, SimNode, SimNodeConfig, SimOutput};
use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long the sim waits for a message that never comes before it ends
/// the mission (only a bug can make it wait: see the module's note).
const STALL: Duration = Duration::from_secs(10);

/// What a team in one process is made with.
pub struct Setup {
    /// The team's planner over the sim's facts.
    pub planner: Arc<Planner>,
    /// The reasoner Alex will use.
    pub reasoner: Box<dyn Reasoner>,
    /// The scenario, its goal from the instruction with `llm.instruction`.
    pub scenario: Arc<Scenario>,
}

/// The planner, the reasoner and the scenario for a run (see [`Setup`]).
pub fn reasoner_for(
    scenario: &Arc<Scenario>,
    seed: u64,
    llm: Option<&LlmOptions>,
) -> Result<Setup, MissionError> {
    let d = scenario.domain.clone();
    let sim = Sim::new(scenario.clone(), seed);
    let planner = Arc::new(planner_for(&d, &sim.statics())?);
    let Some(o) = llm else {
        let reasoner = Box::new(SymbolicReasoner::new(planner.clone()));
        return Ok(Setup {
            planner,
            reasoner,
            scenario: scenario.clone(),
        });
    };
    let mut r = o.reasoner(planner.clone())?;
    let scenario = match &o.instruction {
        Some(text) => {
            let goal = r
                .goals_from_instruction(sim.state(), text)
                .map_err(MissionError::Instruction)?;
            let mut s = (**scenario).clone();
            s.goal = goal;
            Arc::new(s)
        }
        None => scenario.clone(),
    };
    Ok(Setup {
        planner,
        reasoner: Box::new(r),
        scenario,
    })
}

/// Who a message on a key goes to.
#[derive(Clone, Copy)]
enum Route {
    Sim,
    Alex,
    Robot(usize),
    /// The sim's end: Alex and every robot.
    Everyone,
    /// A robot's final tree or Alex's summary: the driver keeps it.
    Driver,
}

/// The team's nodes and the messages between them.
struct Exchange {
    keys: Keys,
    /// Every key a role publishes on, and where its messages go.
    routes: HashMap<String, Route>,
    names: Vec<String>,
    domain: Arc<hbt_protocol::Domain>,
    sim: SimNode,
    alex: AlexNode,
    agents: Vec<AgentNode<SimAdapter>>,
    queue: VecDeque<(String, Message)>,
    finals: Vec<Option<WireFinalTree>>,
    summary: Option<AlexSummary>,
    end_sent: bool,
    /// With `record`: every message between roles, tree versions, traces.
    record: Option<Vec<RecordEntry>>,
    mirrors: TreeMirrors,
    recorded: usize,
}

impl Exchange {
    fn route(&self, key: &str) -> Option<Route> {
        self.routes.get(key).copied()
    }

    /// Records a message between roles as the earlier in-process record
    /// did: the sim's joins and ticks, commands, reports, acks and patches.
    fn note(&mut self, key: &str, msg: &Message) {
        let Some(rec) = &mut self.record else {
            return;
        };
        let robot = self.keys.robot_of(key).unwrap_or("").to_string();
        let (from, to) = match msg {
            Message::Join(_) | Message::Tick(_) if key.ends_with("/tick") => ("sim".to_string(), robot),
            Message::Commands(_) => (robot, "sim".to_string()),
            Message::Report(_) | Message::Ack(_) => (robot, "alex".to_string()),
            Message::Patch(_) => ("alex".to_string(), robot),
            _ => return,
        };
        let tick = self.sim.sim().tick();
        let versions = self.mirrors.versions(tick, msg);
        rec.push(RecordEntry::Message {
            tick,
            from,
            to,
            message: msg.clone(),
        });
        rec.extend(versions);
    }

    fn flush_record(&mut self, on_entry: &mut dyn FnMut(&RecordEntry)) {
        if let Some(rec) = &self.record {
            for e in &rec[self.recorded..] {
                on_entry(e);
            }
            self.recorded = rec.len();
        }
    }

    fn drain_sim(&mut self, on_event: &mut dyn FnMut(&Event)) {
        while let Some(out) = self.sim.poll_output() {
            match out {
                SimOutput::Send { key, msg } => self.queue.push_back((key, msg)),
                SimOutput::Event(e) => {
                    crate::log::event("sim", &e, &self.domain);
                    on_event(&e)
                }
                SimOutput::Note(n) => crate::log::note("sim", &n),
                // Not asked for (`journaled: false`).
                SimOutput::Journal(_) => {}
            }
        }
        if !self.end_sent
            && let Some(end) = self.sim.end_message()
        {
            self.end_sent = true;
            self.queue.push_back((self.keys.sim_end(), Message::End(end)));
        }
    }

    /// Carries out what Alex asked for. A question for a reasoner that
    /// takes its time (an LLM) is answered here at once, and the answer
    /// handed back as over Zenoh: in one process nothing else would run
    /// meanwhile, and the order stays deterministic.
    fn drain_alex(&mut self, now: Instant, on_event: &mut dyn FnMut(&Event)) -> Result<(), MissionError> {
        loop {
            let mut asked = Vec::new();
            while let Some(out) = self.alex.poll_output() {
                match out {
                    AlexOutput::Send { key, msg } => self.queue.push_back((key, msg)),
                    // No journal in one process: nothing outlives it.
                    AlexOutput::Journal(_) => {}
                    AlexOutput::Event(e) => {
                        crate::log::event("alex", &e, &self.domain);
                        on_event(&e)
                    }
                    AlexOutput::Note(n) => crate::log::note("alex", &n),
                    AlexOutput::Ask(job) => asked.push(job),
                    AlexOutput::Refused { key, reason } => crate::log::refused("alex", &key, reason),
                }
            }
            if asked.is_empty() {
                return Ok(());
            }
            for job in asked {
                let answer = job.run();
                self.alex
                    .handle_answer(answer, now)
                    .map_err(|e| MissionError::Driver(e.to_string()))?;
            }
        }
    }

    fn drain_agent(
        &mut self,
        r: usize,
        now: Instant,
        on_event: &mut dyn FnMut(&Event),
    ) -> Result<(), MissionError> {
        while let Some(out) = self.agents[r].poll_output() {
            match out {
                AgentOutput::Send { key, msg } => self.queue.push_back((key, msg)),
                AgentOutput::FetchTree { key } => {
                    let state = self.alex.handle_tree_query(&key, now).ok_or_else(|| {
                        MissionError::Driver(format!("Alex has no tree for the query on {key}"))
                    })?;
                    self.drain_alex(now, on_event)?;
                    self.agents[r]
                        .tree_fetched(&state)
                        .map_err(|e| MissionError::Driver(e.to_string()))?;
                }
                AgentOutput::Event(e) => {
                    crate::log::event(&self.names[r], &e, &self.domain);
                    on_event(&e)
                }
                AgentOutput::Note(n) => crate::log::note(&self.names[r], &n),
                // In one process every robot is on the sim adapter.
                AgentOutput::Presence { .. } => {}
                AgentOutput::ToExecutor { key, .. } => {
                    return Err(MissionError::Driver(format!(
                        "{key}: robots on executors need the distributed run (without --in-process)"
                    )));
                }
            }
        }
        Ok(())
    }

    /// Hands one message to where its key leads.
    fn deliver(
        &mut self,
        key: &str,
        msg: &Message,
        now: Instant,
        on_event: &mut dyn FnMut(&Event),
    ) -> Result<(), MissionError> {
        self.note(key, msg);
        let refused = |role: &str, why: &str| crate::log::refused(role, key, why);
        match self.route(key) {
            Some(Route::Sim) => {
                if let Err(why) = self.sim.handle_message(key, msg, now) {
                    refused("sim", &why);
                }
                self.drain_sim(on_event);
            }
            Some(Route::Alex) => {
                verdict("alex", key, self.alex.handle_message(key, msg, now))?;
                self.drain_alex(now, on_event)?;
            }
            Some(Route::Robot(r)) => {
                verdict(&self.names[r], key, self.agents[r].handle_message(key, msg, now))?;
                if let (Message::Tick(t), Some(rec), Some(a)) =
                    (msg, &mut self.record, self.agents[r].agent())
                {
                    rec.push(RecordEntry::Ticked {
                        tick: t.tick,
                        robot: self.names[r].clone(),
                        statuses: a.last_trace().to_vec(),
                    });
                }
                self.drain_agent(r, now, on_event)?;
            }
            Some(Route::Everyone) => {
                verdict("alex", key, self.alex.handle_message(key, msg, now))?;
                self.drain_alex(now, on_event)?;
                for r in 0..self.agents.len() {
                    verdict(&self.names[r], key, self.agents[r].handle_message(key, msg, now))?;
                    self.drain_agent(r, now, on_event)?;
                }
            }
            Some(Route::Driver) => match msg {
                Message::FinalTree(f) if f.robot.index() < self.finals.len() => {
                    self.finals[f.robot.index()] = Some(f.clone())
                }
                Message::AlexSummary(s) => self.summary = Some(s.clone()),
                _ => refused("driver", "not a final tree or a summary"),
            },
            None => refused("driver", "no role listens on this key"),
        }
        Ok(())
    }
}

/// What a node said of a message: taken, refused (logged and dropped, as
/// over Zenoh), or unable to go on (the run's error).
fn verdict(
    role: &str,
    key: &str,
    said: Result<Result<(), &'static str>, impl std::fmt::Display>,
) -> Result<(), MissionError> {
    match said {
        Ok(Ok(())) => Ok(()),
        Ok(Err(why)) => {
            crate::log::refused(role, key, why);
            Ok(())
        }
        Err(e) => Err(MissionError::Driver(e.to_string())),
    }
}

/// Runs a mission to its end in this process (see the module's note).
pub fn run(
    scenario: Arc<Scenario>,
    opts: &MissionOptions,
    on_event: &mut dyn FnMut(&Event),
    on_entry: &mut dyn FnMut(&RecordEntry),
) -> Result<MissionResult, MissionError> {
    let recording = opts.record;
    let mut events: Vec<Event> = Vec::new();
    let mut on_event = |e: &Event| {
        if recording {
            events.push(e.clone());
        }
        on_event(e)
    };
    let on_event: &mut dyn FnMut(&Event) = &mut on_event;
    let t_setup = Instant::now();
    let Setup {
        planner,
        reasoner,
        scenario,
    } = reasoner_for(&scenario, opts.seed, opts.llm.as_ref())?;
    let d = scenario.domain.clone();
    let keys = Keys::new("local").expect("a valid mission name");
    let now = Instant::now();
    let sim_cfg = SimNodeConfig {
        max_ticks: opts.max_ticks.unwrap_or(scenario.max_ticks) as u64,
        free_running: None,
        pace: Duration::ZERO,
        timeout: STALL,
        grace: STALL,
        simulated: true,
        // In one process the sim is not restarted.
        journaled: false,
    };
    let sim = SimNode::new(scenario.clone(), opts.seed, keys.clone(), sim_cfg, now);
    // The joins carry the sim's facts: the planner and the reasoner made
    // above over them are the ones the team uses (one planner, its caches
    // shared, as one process allows).
    let mut reasoner = Some(reasoner);
    let make: MakeReasoner = Box::new(move |_planner| {
        reasoner
            .take()
            .ok_or_else(|| "the reasoner was already taken".to_string())
    });
    let alex_cfg = AlexNodeConfig {
        free_running: false,
        timeout: STALL,
        grace: STALL,
    };
    let mut alex = AlexNode::new(scenario.clone(), keys.clone(), alex_cfg, make);
    alex.share_planner(planner.clone());
    alex.start(&[], "", now)
        .map_err(|e| MissionError::Driver(e.to_string()))?;
    let agent_cfg = AgentNodeConfig {
        timeout: STALL,
        grace: STALL,
        trace: opts.record,
        publish_trace: false,
    };
    let agents = d
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let mut n = AgentNode::new(
                d.clone(),
                &r.name,
                SimAdapter::new(RobotIdx(i as u16)),
                keys.clone(),
                agent_cfg,
                now,
            )
            .map_err(|e| MissionError::Driver(e.to_string()))?;
            n.share_planner(planner.clone());
            Ok(n)
        })
        .collect::<Result<Vec<_>, MissionError>>()?;
    let mut routes = HashMap::from([
        (keys.sim_end(), Route::Everyone),
        (keys.alex("done"), Route::Sim),
        (keys.sim_roster(), Route::Alex),
        (keys.alex("summary"), Route::Driver),
    ]);
    for (i, r) in d.robots.iter().enumerate() {
        for (leaf, to) in [
            ("tick", Route::Robot(i)),
            ("patch", Route::Robot(i)),
            ("cmd", Route::Sim),
            ("report", Route::Alex),
            ("ack", Route::Alex),
            ("final", Route::Driver),
        ] {
            routes.insert(keys.robot(&r.name, leaf), to);
        }
    }
    let mut x = Exchange {
        names: d.robots.iter().map(|r| r.name.clone()).collect(),
        domain: d.clone(),
        routes,
        keys,
        sim,
        alex,
        agents,
        queue: VecDeque::new(),
        finals: vec![None; d.robots.len()],
        summary: None,
        end_sent: false,
        record: opts.record.then(Vec::new),
        mirrors: TreeMirrors::new(&d),
        recorded: 0,
    };
    let setup_ms = t_setup.elapsed().as_secs_f64() * 1e3;
    let t_loop = Instant::now();
    // Virtual time: it moves only when the exchange stops short of the end.
    let mut clock = now;
    x.sim.start(clock);
    x.drain_sim(on_event);
    // Each stall moves the clock to the sim's next timeout, which ends the
    // mission within STALL / 1 s notes: a bound, not a wait.
    for _ in 0..1_000 {
        while let Some((key, msg)) = x.queue.pop_front() {
            x.deliver(&key, &msg, clock, on_event)?;
            if x.queue.is_empty() {
                x.flush_record(on_entry);
            }
        }
        if x.end_sent {
            break;
        }
        let Some(at) = x.sim.poll_timeout() else { break };
        clock = clock.max(at);
        x.sim.handle_timeout(clock);
        x.drain_sim(on_event);
    }
    x.flush_record(on_entry);
    let end = x.sim.end_message().ok_or_else(|| {
        MissionError::Driver("the in-process exchange stopped before the mission ended".into())
    })?;
    let loop_ms = t_loop.elapsed().as_secs_f64() * 1e3;
    let alex = x.alex.alex();
    // Alex's summary, or (a mission the sim stopped while Alex was mid-tick)
    // the same counters read from Alex.
    let summary = x.summary.take().unwrap_or_else(|| {
        let stats = alex.map(|a| a.stats().clone()).unwrap_or_default();
        AlexSummary {
            reasoner: alex.map(|a| a.reasoner_name().to_string()).unwrap_or_default(),
            reasoner_calls: stats.reasoner_calls,
            delegations: stats.delegations,
            local_extensions: stats.local_extensions,
            decisions_us: vec![],
            assignments_us: vec![],
            llm: None,
        }
    });
    let llm = alex.and_then(|a| a.llm_stats());
    let finals = x.finals.into_iter().flatten().collect();
    let mut result = crate::mission::result_from_end(
        &scenario,
        opts.seed,
        end,
        finals,
        summary,
        Some(setup_ms),
        loop_ms,
    );
    result.llm = llm;
    result.record = x
        .record
        .map(|mut e| {
            e.extend(events.into_iter().map(|event| RecordEntry::Event { event }));
            e
        })
        .unwrap_or_default();
    Ok(result)
}
