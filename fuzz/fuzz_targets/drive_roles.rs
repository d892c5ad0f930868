//! Any bytes as a message to the café's roles: what decodes and passes
//! `hbt_protocol::validate` is fed to the sim, an agent or Alex (by kind),
//! which must take it without panicking; what does not pass never reaches
//! them. The roles start joined and initialized, as a mission does.
#![no_main]

use hbt_agent::{Agent, SimAdapter};
use hbt_coordinator::{Alex, SymbolicReasoner};
use hbt_protocol::RobotIdx;
use hbt_protocol::codec::decode;
use hbt_protocol::load::{LoadOptions, load_scenario_text};
use hbt_protocol::message::Message;
use hbt_planning::Planner;
use hbt_protocol::validate::validate;
use hbt_sim::Sim;
use libfuzzer_sys::fuzz_target;
use std::sync::Arc;

const KINDS: &[(&str, &str)] = &[
    ("arm", include_str!("../../deploy/robots/arm.toml")),
    ("quadruped", include_str!("../../deploy/robots/quadruped.toml")),
    ("drone", include_str!("../../deploy/robots/drone.toml")),
];

struct Roles {
    domain: Arc<hbt_protocol::Domain>,
    sim: Sim,
    agents: Vec<Agent<SimAdapter>>,
    alex: Alex,
}

fn roles() -> Roles {
    let text = include_str!("../../deploy/scenarios/cafe.toml").to_string();
    let s = Arc::new(
        load_scenario_text(
            "cafe.toml".into(),
            text,
            LoadOptions {
                builtin_kinds: KINDS,
                ..Default::default()
            },
        )
        .expect("the café loads"),
    );
    let d = s.domain.clone();
    let sim = Sim::new(s.clone(), 0);
    let planner = Arc::new(Planner::with_statics(d.clone(), &sim.statics()).expect("plannable"));
    let mut agents: Vec<Agent<SimAdapter>> = (0..d.robots.len() as u16)
        .map(|r| Agent::new(RobotIdx(r), planner.clone(), SimAdapter::new(RobotIdx(r))))
        .collect();
    let mut alex = Alex::new(
        planner.clone(),
        Box::new(SymbolicReasoner::new(planner)),
        s.goal.clone(),
    );
    for (r, a) in agents.iter_mut().enumerate() {
        alex.on_join(&a.join(&sim.join_msg(RobotIdx(r as u16))));
    }
    for p in alex.initialize().expect("the café initializes") {
        let ack = agents[p.robot.index()].on_patch(&p);
        alex.on_ack(&ack);
    }
    Roles {
        domain: d,
        sim,
        agents,
        alex,
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(m) = decode(data) else {
        return;
    };
    let mut r = roles();
    if validate(&m, &r.domain).is_err() {
        return;
    }
    match &m {
        Message::Tick(t) => {
            r.agents[t.observation.robot.index()].on_tick(t);
        }
        Message::Patch(p) => {
            r.agents[p.robot.index()].on_patch(p);
        }
        Message::Report(rep) => {
            r.alex.on_report(rep);
            let _ = r.alex.end_tick();
        }
        Message::Ack(a) => r.alex.on_ack(a),
        Message::Join(j) => r.alex.on_join(j),
        Message::Commands(c) => {
            for cmd in &c.cmds {
                r.sim.on_command(cmd.clone());
            }
            r.sim.end_tick();
        }
        Message::Command(c) => {
            r.sim.on_command(c.clone());
        }
        _ => {}
    }
});
