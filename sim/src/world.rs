//! The symbolic world: its state, the actions in progress, the clock, and the
//! scripted disturbances. The sim role (`Sim`) is a sans-IO state machine: the
//! driver feeds it commands and asks it for observations and statuses.

use crate::rng::SplitMix64;
use hbt_protocol::message::{
    ActionCommand, ActionHandle, ActionState, ActionStatus, Embodied, Join, Observation, TickMsg,
};
use hbt_protocol::scenario::{DisturbanceEffect, Trigger};
use hbt_protocol::{Atom, AtomSet, Domain, Event, GroundAction, ObjId, RobotIdx, Scenario, action::holds};
use std::sync::Arc;

#[derive(Clone, Debug)]
struct Running {
    handle: ActionHandle,
    action: GroundAction,
    remaining: u32,
    /// A scripted disturbance makes this run fail when it completes.
    doomed: bool,
}

/// The sim role.
#[derive(Clone, Debug)]
pub struct Sim {
    scenario: Arc<Scenario>,
    domain: Arc<Domain>,
    state: AtomSet,
    tick: u64,
    running: Vec<Option<Running>>,
    started: Vec<u32>,
    /// Per robot, how many times it joined before (see `Join::epoch`).
    epochs: Vec<u32>,
    statuses: Vec<Vec<ActionStatus>>,
    /// Per robot, what Alex last said the others rely on (sent with its ticks).
    protect: Vec<Vec<hbt_protocol::Literal>>,
    fired: Vec<bool>,
    rng: SplitMix64,
    actions_completed: u64,
    actions_failed: u64,
    completed: Vec<(u64, GroundAction)>,
    /// False for a mission with no sim (`hbt mission`): nothing is
    /// simulated, the world is the team's view, changed only by what the
    /// robots' executors perceive.
    simulated: bool,
    /// Per robot, the actions its own executor runs (`Embodied`), for the
    /// record of starts and ends.
    embodied: Vec<Vec<EmbodiedRun>>,
    /// The state's dynamic atoms, listed once for all the robots'
    /// observations of a tick (`None` after any change): read from the
    /// whole bitset per robot, a thousand robots' observations were a
    /// tenth of a warehouse's time.
    dynamic: Option<Vec<Atom>>,
}

/// An action a robot's own executor runs, as the record knows it.
#[derive(Clone, Debug)]
struct EmbodiedRun {
    handle: ActionHandle,
    action: GroundAction,
    halted: bool,
}

/// The most runs per robot whose end the record waits for.
const EMBODIED_KEPT: usize = 16;

impl Sim {
    /// The world of `scenario`, with initial positions drawn from `seed`.
    pub fn new(scenario: Arc<Scenario>, seed: u64) -> Sim {
        Sim::with_world(scenario, seed, true)
    }

    /// The team's view of a world that nobody simulates (a mission with no
    /// sim): it starts from the scenario's `init` (no draws: the robots
    /// perceive where things really are), and changes only with what the
    /// robots' executors perceive. Scripted disturbances and random
    /// failures do not apply; a start sent to it fails with the reason.
    pub fn perceived(scenario: Arc<Scenario>) -> Sim {
        Sim::with_world(scenario, 0, false)
    }

    fn with_world(scenario: Arc<Scenario>, seed: u64, simulated: bool) -> Sim {
        let domain = scenario.domain.clone();
        let mut state = domain.empty_set();
        for a in &scenario.init {
            state.insert(a);
        }
        let mut rng = SplitMix64::new(seed);
        let drawn = if simulated {
            draw(&scenario, &mut rng)
        } else {
            Vec::new()
        };
        for (r, a) in scenario.randomize.iter().zip(&drawn) {
            // Drop the atoms this draw replaces: same predicate, same other arguments.
            let same_shape = |x: &Atom| {
                x.pred == r.template.pred
                    && (0..x.args.len()).all(|i| i == r.slot || x.args[i] == r.template.args[i])
            };
            let old: Vec<Atom> = state.iter().filter(same_shape).collect();
            for x in &old {
                state.remove(x);
            }
            state.insert(a);
        }
        let n = domain.robots.len();
        Sim {
            fired: vec![false; scenario.disturbances.len()],
            scenario,
            domain,
            state,
            tick: 0,
            running: vec![None; n],
            started: vec![0; n],
            epochs: vec![0; n],
            statuses: vec![Vec::new(); n],
            protect: vec![Vec::new(); n],
            rng,
            actions_completed: 0,
            actions_failed: 0,
            completed: Vec::new(),
            simulated,
            embodied: vec![Vec::new(); n],
            dynamic: None,
        }
    }

    /// The actions robots' executors may still be running, whose end has
    /// not come: how many are running, and how many were halted (an
    /// executor may still say that one finished before the halt reached it).
    pub fn embodied_open(&self) -> (usize, usize) {
        let runs = self.embodied.iter().flatten();
        let halted = runs.clone().filter(|r| r.halted).count();
        (runs.count() - halted, halted)
    }

    /// Whether this world is simulated (`false`: the team's view only).
    pub fn simulated(&self) -> bool {
        self.simulated
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn state(&self) -> &AtomSet {
        &self.state
    }

    pub fn actions_completed(&self) -> u64 {
        self.actions_completed
    }

    /// Completed actions with the tick they completed at, in order.
    pub fn completed(&self) -> &[(u64, GroundAction)] {
        &self.completed
    }

    pub fn actions_failed(&self) -> u64 {
        self.actions_failed
    }

    pub fn goal_holds(&self) -> bool {
        self.scenario.goal.iter().all(|g| holds(&self.state, g))
    }

    /// Fires the disturbances due at the start of this tick.
    pub fn begin_tick(&mut self) -> Vec<Event> {
        let mut events = Vec::new();
        let scenario = self.scenario.clone();
        for (i, d) in scenario.disturbances.iter().enumerate() {
            if self.fired[i] || !self.simulated {
                continue;
            }
            let due = match &d.trigger {
                Trigger::AtTick(t) => *t as u64 == self.tick,
                Trigger::When(lits) => lits.iter().all(|l| holds(&self.state, l)),
            };
            if !due {
                continue;
            }
            self.fired[i] = true;
            let description = match &d.effect {
                DisturbanceEffect::Change { set, clear } => {
                    let state = self.state_mut();
                    for a in clear {
                        state.remove(a);
                    }
                    for a in set {
                        state.insert(a);
                    }
                    let f = |v: &[Atom]| {
                        v.iter()
                            .map(|a| self.domain.fmt_atom(a))
                            .collect::<Vec<_>>()
                            .join(", ")
                    };
                    format!("set [{}], cleared [{}]", f(set), f(clear))
                }
                DisturbanceEffect::FailAction { robot, nth } => {
                    format!(
                        "the {} action of {} will fail",
                        ordinal(*nth),
                        self.domain.robots[robot.index()].name
                    )
                }
            };
            events.push(Event::Disturbance {
                tick: self.tick,
                description,
            });
        }
        events
    }

    /// What `robot` sees now: the objects in its sight, and the dynamic atoms
    /// among them.
    pub fn observe(&self, robot: RobotIdx) -> Observation {
        match &self.dynamic {
            Some(listed) => self.observe_among(robot, listed),
            None => self.observe_among(robot, &self.dynamic_atoms()),
        }
    }

    /// [`Sim::observe`], the state's dynamic atoms listed once until it changes.
    fn observe_listed(&mut self, robot: RobotIdx) -> Observation {
        if self.dynamic.is_none() {
            self.dynamic = Some(self.dynamic_atoms());
        }
        self.observe(robot)
    }

    /// The state, to change it: every change goes through here, so the
    /// list of its dynamic atoms is made again after one.
    fn state_mut(&mut self) -> &mut AtomSet {
        self.dynamic = None;
        &mut self.state
    }

    fn dynamic_atoms(&self) -> Vec<Atom> {
        self.state
            .iter()
            .filter(|a| !self.domain.is_static(a.pred))
            .collect()
    }

    fn observe_among(&self, robot: RobotIdx, dynamic: &[Atom]) -> Observation {
        let seen =
            crate::observation::visible_objects(&self.domain, &self.scenario.visibility, &self.state, robot);
        let visible: Vec<ObjId> = (0..self.domain.objects.len() as u16)
            .map(ObjId)
            .filter(|o| seen[o.0 as usize])
            .collect();
        let atoms = dynamic
            .iter()
            .filter(|a| a.used_args().all(|o| seen[o.0 as usize]))
            .copied()
            .collect();
        Observation {
            robot,
            tick: self.tick,
            visible,
            atoms,
        }
    }

    /// The fixed facts of the world as drawn for this run.
    pub fn statics(&self) -> Vec<Atom> {
        self.state
            .iter()
            .filter(|a| self.domain.is_static(a.pred))
            .collect()
    }

    /// The first message for `robot`: what it sees and the fixed facts.
    pub fn join_msg(&self, robot: RobotIdx) -> Join {
        Join {
            robot,
            epoch: self.epochs.get(robot.index()).copied().unwrap_or(0),
            observation: self.observe(robot),
            statics: self.statics(),
            perceived: Vec::new(),
        }
    }

    /// The clock message for `robot`: its observation and its action statuses
    /// since the last one.
    pub fn tick_msg(&mut self, robot: RobotIdx) -> TickMsg {
        TickMsg {
            tick: self.tick,
            observation: self.observe_listed(robot),
            statuses: std::mem::take(&mut self.statuses[robot.index()]),
            protect: self.protect[robot.index()].clone(),
        }
    }

    /// The tick's message again, for a robot whose link went mid-tick (the
    /// first may have gone with it): the view of now, and the statuses the
    /// first one told (`told`; they were taken from the world then).
    pub fn tick_msg_again(&mut self, robot: RobotIdx, told: Vec<ActionStatus>) -> TickMsg {
        TickMsg {
            tick: self.tick,
            observation: self.observe_listed(robot),
            statuses: told,
            protect: self.protect[robot.index()].clone(),
        }
    }

    /// Alex's protections from its `AlexDone` (robots it does not name: none).
    pub fn set_protections(&mut self, protect: &[(RobotIdx, Vec<hbt_protocol::Literal>)]) {
        for p in &mut self.protect {
            p.clear();
        }
        for (r, lits) in protect {
            if let Some(p) = self.protect.get_mut(r.index()) {
                p.clone_from(lits);
            }
        }
    }

    fn status(&mut self, robot: RobotIdx, handle: ActionHandle, state: ActionState, reason: Option<String>) {
        self.statuses[robot.index()].push(ActionStatus {
            robot,
            handle,
            state,
            reason,
        });
    }

    /// A robot's process or link is gone: its running action stops where it
    /// is (no effects; the controller that drove it is dead) and its pending
    /// statuses are dropped. Returns the stopped action, if there was one.
    pub fn abandon(&mut self, robot: RobotIdx) -> Vec<Event> {
        let i = robot.index();
        if i >= self.running.len() {
            return Vec::new();
        }
        self.statuses[i].clear();
        let stopped: Vec<GroundAction> = self.running[i]
            .take()
            .map(|r| r.action)
            .into_iter()
            .chain(
                std::mem::take(&mut self.embodied[i])
                    .into_iter()
                    .filter(|r| !r.halted)
                    .map(|r| r.action),
            )
            .collect();
        self.actions_failed += stopped.len() as u64;
        stopped
            .into_iter()
            .map(|action| Event::ActionFinished {
                tick: self.tick,
                action,
                ok: false,
                reason: Some("the robot's process or link is gone".into()),
            })
            .collect()
    }

    /// What a robot whose own executor runs its actions passed on (see
    /// `Embodied`): its starts and ends go into the record as the sim's own
    /// do, a success's effects and what it perceived into the world (the
    /// team's view), in the order they came. Returns
    /// the events: actions started and finished, and a `Perceived` with
    /// what the perception changed, when it changed something.
    pub fn on_embodied(&mut self, robot: RobotIdx, items: &[Embodied]) -> Vec<Event> {
        let i = robot.index();
        let mut events = Vec::new();
        if i >= self.embodied.len() {
            return events;
        }
        for item in items {
            match item {
                Embodied::Started { handle, action } => {
                    // Runs whose end never came are dropped, oldest first.
                    if self.embodied[i].len() == EMBODIED_KEPT {
                        self.embodied[i].remove(0);
                    }
                    self.embodied[i].push(EmbodiedRun {
                        handle: *handle,
                        action: action.clone(),
                        halted: false,
                    });
                    events.push(Event::ActionStarted {
                        tick: self.tick,
                        action: action.clone(),
                    });
                }
                // A halted run stays until its executor says how it ended:
                // one that finished before the halt reached it did its work.
                Embodied::Halted { handle } => {
                    if let Some(run) = self.embodied[i].iter_mut().find(|r| r.handle == *handle) {
                        run.halted = true;
                    }
                }
                Embodied::Finished { handle, ok, reason } => {
                    let Some(at) = self.embodied[i].iter().position(|r| r.handle == *handle) else {
                        continue;
                    };
                    let EmbodiedRun { action, halted, .. } = self.embodied[i].remove(at);
                    if halted && !ok {
                        continue; // Stopped as asked: not a failure.
                    }
                    if *ok {
                        // A success means the action did what its schema
                        // says (the executor's contract); what the executor
                        // perceives comes on top, so one that perceives
                        // nothing still moves the team's view on.
                        let d = self.domain.clone();
                        action.apply(&d, self.state_mut());
                        self.actions_completed += 1;
                        self.completed.push((self.tick, action.clone()));
                    } else {
                        self.actions_failed += 1;
                    }
                    events.push(Event::ActionFinished {
                        tick: self.tick,
                        action,
                        ok: *ok,
                        reason: reason.clone(),
                    });
                }
                Embodied::Perceived(atoms) => {
                    let mut changed = Vec::new();
                    for &(a, holds) in atoms {
                        if self.domain.is_static(a.pred) || self.state.contains(&a) == holds {
                            continue;
                        }
                        if holds {
                            self.state_mut().insert(&a);
                            changed.push(hbt_protocol::Literal::pos(a));
                        } else {
                            self.state_mut().remove(&a);
                            changed.push(hbt_protocol::Literal::neg(a));
                        }
                    }
                    if !changed.is_empty() {
                        events.push(Event::Perceived {
                            tick: self.tick,
                            robot,
                            changed,
                        });
                    }
                }
            }
        }
        events
    }

    /// What the scenario leaves to a draw (`[[randomize]]`) and the view
    /// has nothing of: in a world nobody simulates, only a robot's
    /// perception says it. One line each, for a person.
    pub fn undrawn(&self) -> Vec<String> {
        let d = &self.domain;
        self.scenario
            .randomize
            .iter()
            .filter(|r| {
                !self.state.iter().any(|x| {
                    x.pred == r.template.pred
                        && (0..x.args.len()).all(|i| i == r.slot || x.args[i] == r.template.args[i])
                })
            })
            .map(|r| {
                let mut template = r.template;
                template.args[r.slot] = ObjId::NONE; // Shown as `?`.
                let named: Vec<&str> = r
                    .template
                    .args
                    .iter()
                    .enumerate()
                    .filter(|(i, o)| *i != r.slot && **o != ObjId::NONE)
                    .map(|(_, o)| d.obj_name(*o))
                    .collect();
                format!(
                    "nothing says where `{}` is: `{}` is drawn by the scenario, which a mission without the sim does not draw; an executor must perceive it",
                    named.join("`, `"),
                    d.fmt_atom(&template)
                )
            })
            .collect()
    }

    /// The join for a robot coming back after `abandon`: the next epoch.
    pub fn rejoin_msg(&mut self, robot: RobotIdx) -> Join {
        if let Some(e) = self.epochs.get_mut(robot.index()) {
            *e += 1;
        }
        self.join_msg(robot)
    }

    /// Takes a command. A start is checked against the preconditions now; a
    /// robot runs one action at a time.
    pub fn on_command(&mut self, cmd: ActionCommand) -> Vec<Event> {
        match cmd {
            ActionCommand::Halt { robot, .. } | ActionCommand::Start { robot, .. }
                if robot.index() >= self.running.len() =>
            {
                Vec::new() // No such robot: nothing to do (the network driver counts it).
            }
            ActionCommand::Halt { robot, handle } => {
                let slot = &mut self.running[robot.index()];
                if slot.as_ref().is_some_and(|r| r.handle == handle) {
                    *slot = None;
                }
                Vec::new()
            }
            ActionCommand::Start {
                robot,
                handle,
                action,
            } => {
                if action.robot != robot {
                    self.status(
                        robot,
                        handle,
                        ActionState::Failure,
                        Some("the action belongs to another robot".into()),
                    );
                    return Vec::new();
                }
                if let Err(e) = self.domain.check_action(&action) {
                    let reason = format!("not an action of this mission: {e}");
                    self.status(robot, handle, ActionState::Failure, Some(reason));
                    return Vec::new();
                }
                if !self.simulated {
                    let reason = format!(
                        "this mission has no sim: {} must run its actions on its executor (hbt agent --adapter exec)",
                        self.domain.robots[robot.index()].name
                    );
                    return self.refuse_start(robot, handle, action, reason);
                }
                if let Some(r) = &self.running[robot.index()] {
                    let busy = format!("busy with {}", self.domain.fmt_action(&r.action));
                    self.status(robot, handle, ActionState::Failure, Some(busy));
                    return Vec::new();
                }
                if let Some(l) = action.unmet_pre(&self.domain, &self.state) {
                    let reason = format!("precondition {} does not hold", self.domain.fmt_lit(&l));
                    return self.refuse_start(robot, handle, action, reason);
                }
                self.started[robot.index()] += 1;
                let n = self.started[robot.index()];
                // A fail_action disturbance dooms the robot's nth start once it has fired.
                let doomed = self.scenario.disturbances.iter().enumerate().any(|(i, d)| {
                    self.fired[i]
                        && matches!(d.effect, DisturbanceEffect::FailAction { robot: r, nth } if r == robot && nth == n)
                });
                let remaining = self.domain.schema(&action).duration;
                self.running[robot.index()] = Some(Running {
                    handle,
                    action: action.clone(),
                    remaining,
                    doomed,
                });
                vec![Event::ActionStarted {
                    tick: self.tick,
                    action,
                }]
            }
        }
    }

    /// A start that fails at once (counted as a failed action).
    fn refuse_start(
        &mut self,
        robot: RobotIdx,
        handle: ActionHandle,
        action: GroundAction,
        reason: String,
    ) -> Vec<Event> {
        self.actions_failed += 1;
        self.status(robot, handle, ActionState::Failure, Some(reason.clone()));
        vec![Event::ActionFinished {
            tick: self.tick,
            action,
            ok: false,
            reason: Some(reason),
        }]
    }

    /// Advances every running action by one tick; those that complete are
    /// checked again (another robot may have changed the world meanwhile) and
    /// apply their effects, in robot order. Then the clock moves on.
    pub fn end_tick(&mut self) -> Vec<Event> {
        let mut events = Vec::new();
        for i in 0..self.running.len() {
            let Some(r) = self.running[i].as_mut() else {
                continue;
            };
            r.remaining -= 1;
            if r.remaining > 0 {
                continue;
            }
            let r = self.running[i].take().expect("running");
            let robot = RobotIdx(i as u16);
            let p = self.scenario.action_failure_p;
            let failure = if r.doomed {
                Some("failed (scripted disturbance)".to_string())
            } else if let Some(l) = r.action.unmet_pre(&self.domain, &self.state) {
                Some(format!(
                    "precondition {} no longer holds",
                    self.domain.fmt_lit(&l)
                ))
            } else if p > 0.0 && self.rng.unit() < p {
                Some(format!("failed (random, p = {p})"))
            } else {
                None
            };
            match failure {
                None => {
                    let d = self.domain.clone();
                    r.action.apply(&d, self.state_mut());
                    self.actions_completed += 1;
                    self.completed.push((self.tick, r.action.clone()));
                    self.status(robot, r.handle, ActionState::Success, None);
                    events.push(Event::ActionFinished {
                        tick: self.tick,
                        action: r.action,
                        ok: true,
                        reason: None,
                    });
                }
                Some(reason) => {
                    self.actions_failed += 1;
                    self.status(robot, r.handle, ActionState::Failure, Some(reason.clone()));
                    events.push(Event::ActionFinished {
                        tick: self.tick,
                        action: r.action,
                        ok: false,
                        reason: Some(reason),
                    });
                }
            }
        }
        self.tick += 1;
        events
    }
}

/// The atoms `seed` draws for the scenario's `[[randomize]]` entries, in
/// order (one each): what `--seed` changes at the start. `Sim::new` draws
/// these from the same generator before the run's random failures.
pub fn drawn_start(scenario: &Scenario, seed: u64) -> Vec<Atom> {
    draw(scenario, &mut SplitMix64::new(seed))
}

fn draw(scenario: &Scenario, rng: &mut SplitMix64) -> Vec<Atom> {
    scenario
        .randomize
        .iter()
        .map(|r| {
            let mut a = r.template;
            a.args[r.slot] = r.choices[rng.below(r.choices.len() as u64) as usize];
            a
        })
        .collect()
}

fn ordinal(n: u32) -> String {
    match n {
        1 => "1st".into(),
        2 => "2nd".into(),
        3 => "3rd".into(),
        n => format!("{n}th"),
    }
}
