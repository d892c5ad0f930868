//! Alex, the coordinator, as a sans-IO state machine: task initialization, the
//! failure queue, delegated extension and its retirement, a mirror of every
//! robot's tree, and the mission-level failure checks (no achiever, livelock).

use crate::reasoner::{Answer, AssignRequest, NoAchiever, Question, Reasoner, SharedReasoner};
use hbt_planning::Planner;
use hbt_protocol::action::holds;
use hbt_protocol::belief::Belief;
use hbt_protocol::message::{CallHelp, Join, PatchAck, PatchMsg, TickReport, TreeState};
use hbt_protocol::tree::{DelegationId, ExpandedBy, IdAllocator, NodeTag, expansion_subtree};
use hbt_protocol::{
    Event, GroundAction, Literal, NodeId, NodeKind, Patch, PatchId, PatchOp, RobotIdx, Subtree, Tree,
};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::sync::Arc;

/// How often one condition may be delegated before Alex calls it a livelock.
pub const MAX_DELEGATIONS_PER_CONDITION: u32 = 8;

/// How often one goal may move from robot to robot (a bound, so that goals
/// cannot travel back and forth).
pub const MAX_MOVES_PER_GOAL: u32 = 3;

/// Rounds of answers within one tick (see [`Alex::answer_calls`]): each
/// round is one more link of a chain of helpers that starts in the tick.
pub const MAX_ROUNDS_PER_TICK: usize = 4;

/// How often the world may come back to a state it has left before Alex calls
/// it a livelock (expansions undoing each other).
pub const MAX_STATE_RETURNS: u32 = 3;

/// Asks the reasoner, or takes the next answer given (a function of the
/// fields it needs, so that a request may borrow Alex's view meanwhile).
fn ask(
    reasoner: &SharedReasoner,
    given: &mut Option<Given>,
    stats: &mut AlexStats,
    req: &AssignRequest<'_>,
) -> Answer {
    stats.reasoner_calls += 1;
    match given {
        None => reasoner.assign(req),
        Some(g) => g.answers.pop_front().unwrap_or_else(|| {
            g.pending.get_or_insert_with(|| Question::of(req));
            Err(NoAchiever {
                why: "(waiting for the reasoner's answer)".into(),
                gave_up: false,
            })
        }),
    }
}

/// Answers from outside, and the question that waits for one.
#[derive(Clone, Debug, Default)]
struct Given {
    answers: VecDeque<Answer>,
    pending: Option<Question>,
}

/// Why the mission cannot be completed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{reason}")]
pub struct MissionFailure {
    pub reason: String,
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
struct Delegation {
    condition: Literal,
    requester: RobotIdx,
    /// The Wait node in the requester's tree.
    wait: NodeId,
    helper: RobotIdx,
    /// The delegated subtree's root in the helper's tree.
    subtree: NodeId,
    /// The helper's estimated cost of achieving the condition.
    cost: u32,
}

/// Counters for the run's summary.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AlexStats {
    pub reasoner_calls: u64,
    pub delegations: u64,
    pub retired: u64,
    pub local_extensions: u64,
    pub patches_sent: u64,
    pub patches_refused: u64,
}

/// Alex is a value: its node copies it before a step whose reasoner's
/// answers come from outside, to take the step again from the same state
/// once the answer is in (see [`Alex::answer_from_outside`]).
#[derive(Clone)]
pub struct Alex {
    planner: Arc<Planner>,
    reasoner: SharedReasoner,
    /// With answers from outside: those given, and the question that waits.
    given: Option<Given>,
    goals: Vec<Literal>,
    mirrors: Vec<Tree>,
    view: Belief,
    joined: Vec<bool>,
    /// Robots the sim called lost and that have not joined again.
    lost: Vec<bool>,
    /// Per robot, the goal conditions it was given (at initialization, or
    /// when a lost robot's goals were handed on), each with the robot's
    /// estimated cost of it then.
    assigned: Vec<Vec<(Literal, u32)>>,
    /// Goals held back until the goals listed with them hold (stacked
    /// goals, see [`crate::stacking`]); given out by `end_tick`.
    deferred: Vec<(Literal, Vec<Literal>)>,
    queue: VecDeque<(RobotIdx, CallHelp)>,
    /// Why the mission cannot be completed, found by `answer_calls`, for
    /// the next `end_tick` to report.
    failure: Option<MissionFailure>,
    active: BTreeMap<DelegationId, Delegation>,
    to_retire: Vec<DelegationId>,
    next_delegation: u64,
    ids: IdAllocator,
    per_condition: HashMap<Literal, u32>,
    moves_per_goal: HashMap<Literal, u32>,
    seen_states: HashMap<u64, u32>,
    last_state: Option<u64>,
    outbox: Vec<PatchMsg>,
    /// Every patch sent and not yet acknowledged, by id: sent again after a
    /// timeout, a restart or a resync.
    unacked: BTreeMap<PatchId, PatchMsg>,
    /// What Alex decided since the last `take_events`, its tick not stamped yet.
    events: Vec<Event>,
    stats: AlexStats,
    /// Per robot, what the others' trees rely on (after the last `end_tick`).
    protect: Vec<(RobotIdx, Vec<Literal>)>,
    /// What the relaxed plans said about the view, kept while the view
    /// stays the same (see [`ForesightCache`]).
    foresight: std::cell::RefCell<ForesightCache>,
    /// Each delegation's time (see [`Alex::take_assignment_times`]).
    assignment_us: Vec<u32>,
    /// Per robot, the last action it started and the tick it started at
    /// (its reports'): a branch whose action runs from an earlier tick is
    /// not offered help for (see [`crate::offering`]).
    started: Vec<Option<(GroundAction, u64)>>,
    /// The latest tick reported.
    now: u64,
}

impl Alex {
    pub fn new(planner: Arc<Planner>, reasoner: Box<dyn Reasoner>, goals: Vec<Literal>) -> Alex {
        let n = planner.domain().robots.len();
        Alex {
            view: Belief::new(planner.statics().clone()),
            planner,
            reasoner: SharedReasoner::new(reasoner),
            given: None,
            goals,
            mirrors: vec![Tree::new(); n],
            joined: vec![false; n],
            lost: vec![false; n],
            assigned: vec![Vec::new(); n],
            deferred: Vec::new(),
            queue: VecDeque::new(),
            failure: None,
            active: BTreeMap::new(),
            to_retire: Vec::new(),
            next_delegation: 1,
            ids: IdAllocator::alex(),
            per_condition: HashMap::new(),
            moves_per_goal: HashMap::new(),
            seen_states: HashMap::new(),
            last_state: None,
            outbox: Vec::new(),
            unacked: BTreeMap::new(),
            events: Vec::new(),
            stats: AlexStats::default(),
            protect: Vec::new(),
            foresight: Default::default(),
            assignment_us: Vec::new(),
            started: vec![None; n],
            now: 0,
        }
    }

    pub fn stats(&self) -> &AlexStats {
        &self.stats
    }

    /// The number of robots in the team.
    pub fn robots(&self) -> usize {
        self.mirrors.len()
    }

    pub fn planner(&self) -> &Arc<Planner> {
        &self.planner
    }

    /// The reasoner Alex asks (a driver runs [`SharedReasoner::job`]s on it).
    pub fn reasoner(&self) -> &SharedReasoner {
        &self.reasoner
    }

    /// From now on the reasoner is not asked in Alex's calls: a question
    /// takes the next answer given ([`Alex::give_answer`]), in order; with
    /// none left, the call stops where it is and the question waits
    /// ([`Alex::waiting_question`]). Such a call's outcome means nothing:
    /// the caller (Alex's node) made it on a copy of Alex, keeps the one
    /// from before, and makes the call again once the answer is in. Alex
    /// is deterministic given its inputs and the answers, so the same
    /// questions come in the same order; each is asked once.
    pub fn answer_from_outside(&mut self) {
        self.given.get_or_insert_with(Given::default);
    }

    /// Whether questions are answered from outside.
    pub fn answers_from_outside(&self) -> bool {
        self.given.is_some()
    }

    /// The answer to the next question not answered yet.
    pub fn give_answer(&mut self, a: Answer) {
        if let Some(g) = &mut self.given {
            g.answers.push_back(a);
        }
    }

    /// The question the last call stopped at, if it stopped for one.
    pub fn waiting_question(&self) -> Option<&Question> {
        self.given.as_ref().and_then(|g| g.pending.as_ref())
    }

    /// The robots' names, by index.
    pub fn robot_names(&self) -> Vec<String> {
        self.planner
            .domain()
            .robots
            .iter()
            .map(|r| r.name.clone())
            .collect()
    }

    /// The reasoner's LLM counters, when it uses an LLM.
    pub fn llm_stats(&self) -> Option<crate::llm::LlmStats> {
        self.reasoner.llm_stats()
    }

    pub fn reasoner_name(&self) -> &str {
        self.reasoner.name()
    }

    /// Alex's copy of a robot's tree.
    pub fn mirror(&self, r: RobotIdx) -> &Tree {
        &self.mirrors[r.index()]
    }

    /// The calls for help not yet answered (the failure queue).
    pub fn queue_len(&self) -> usize {
        self.queue.len()
    }

    /// A robot joined, or joined again after its process restarted or its
    /// link came back (then it is no longer lost).
    pub fn on_join(&mut self, j: &Join) {
        if let Some(x) = self.joined.get_mut(j.robot.index()) {
            *x = true;
            self.lost[j.robot.index()] = false;
            self.view.update(self.planner.domain(), &j.observation);
            self.view.perceive(self.planner.domain(), &j.perceived);
        }
    }

    /// What the robots' executors perceived, laid over the view again once
    /// every join is in: a later join's observation (the clock's view) must
    /// not undo what an earlier robot saw.
    pub fn perceived_at_joins(&mut self, joins: &[Join]) {
        for j in joins {
            self.view.perceive(self.planner.domain(), &j.perceived);
        }
    }

    pub fn all_joined(&self) -> bool {
        self.joined.iter().all(|j| *j)
    }

    /// Per robot, whether it is there to help: joined and not lost.
    fn alive(&self) -> Vec<bool> {
        self.joined
            .iter()
            .zip(&self.lost)
            .map(|(j, l)| *j && !*l)
            .collect()
    }

    /// The answer to a robot's tree query: Alex's copy of its tree, and the
    /// patches not acknowledged yet that the copy includes (the robot takes
    /// them as applied; Alex stops waiting for their acks).
    pub fn tree_state(&mut self, robot: RobotIdx) -> Option<TreeState> {
        let mirror = self.mirrors.get(robot.index())?;
        let includes: Vec<PatchId> = self
            .unacked
            .iter()
            .filter(|(_, p)| p.robot == robot)
            .map(|(id, _)| *id)
            .collect();
        for id in &includes {
            self.unacked.remove(id);
        }
        Some(TreeState {
            robot,
            version: mirror.version(),
            tree: mirror.snapshot(),
            includes,
        })
    }

    /// One empty patch per robot that is there, for Alex's version of its
    /// tree: applied where the robot's tree is what Alex thinks it is (both
    /// move one version on), refused as stale with the robot's tree where it
    /// is not, so that `resync` takes the robot's tree. Free-running, after a
    /// restart: reports that went out while Alex was down are lost, and with
    /// them the robots' own extensions.
    pub fn probe_trees(&mut self) -> Vec<PatchMsg> {
        for (r, there) in self.alive().into_iter().enumerate() {
            if there {
                self.send(RobotIdx(r as u16), Vec::new());
            }
        }
        self.take_outbox()
    }

    /// Every patch sent and not acknowledged, oldest first (to send again
    /// after a timeout or a restart; a robot acknowledges a copy of a patch it
    /// applied without applying it twice).
    pub fn unacked(&self) -> Vec<PatchMsg> {
        self.unacked.values().cloned().collect()
    }

    /// The sim called a robot lost: nobody can count on it any more. Each
    /// condition it was achieving for another robot goes back to the failure
    /// queue (answered at the next `end_tick` by a robot that is there), the
    /// delegations it asked for are retired, and its goals go to the robots
    /// left. Its own tree is emptied in Alex's copy (the patches wait for it
    /// in case it comes back). Fails when nobody left can achieve one of its
    /// goals.
    pub fn on_robot_lost(&mut self, robot: RobotIdx) -> Result<(), MissionFailure> {
        let d = self.planner.domain().clone();
        let r = robot.index();
        if r >= self.mirrors.len() || self.lost[r] {
            return Ok(());
        }
        self.lost[r] = true;
        let mut redelegated = Vec::new();
        let ids: Vec<DelegationId> = self.active.keys().copied().collect();
        for id in ids {
            let del = self.active[&id].clone();
            // A condition the lost robot has served, or that holds now, is
            // no work to hand on: the requester checks it itself again.
            let served = self.to_retire.contains(&id) || holds(self.view.state(), &del.condition);
            if del.helper == robot && del.requester != robot && served {
                self.to_retire.retain(|x| *x != id);
                self.retire(id);
            } else if del.helper == robot && del.requester != robot {
                self.active.remove(&id);
                self.to_retire.retain(|x| *x != id);
                let req = &self.mirrors[del.requester.index()];
                if let Some(s) = req.find(del.wait) {
                    let help = CallHelp {
                        node: del.wait,
                        condition: del.condition,
                        ancestors: req.ancestor_conditions(s),
                    };
                    self.queue.push_back((del.requester, help));
                    redelegated.push(del.condition);
                }
            } else if del.requester == robot {
                self.retire(id);
            }
        }
        // Its whole tree goes: its goals are handed on below.
        let mirror = &self.mirrors[r];
        let gone: Vec<PatchOp> = mirror
            .slot(Tree::ROOT_SLOT)
            .children
            .iter()
            .map(|c| PatchOp::Remove {
                target: mirror.slot(*c).id,
            })
            .collect();
        if !gone.is_empty() {
            self.send(robot, gone);
        }
        let mut goals_to = Vec::new();
        for (g, _) in std::mem::take(&mut self.assigned[r]) {
            let load = self.loads();
            let a = self.assign_goal(g, &load).map_err(|e| MissionFailure {
                reason: format!(
                    "robot {} was lost, and no robot left can take over its goal {}: {}",
                    d.robots[r].name,
                    d.fmt_lit(&g),
                    e.why
                ),
            })?;
            self.append_goal(a.robot, g, a.cost);
            goals_to.push((g, a.robot));
        }
        self.events.push(Event::RobotLost {
            tick: 0,
            robot,
            goals_to,
            redelegated,
        });
        self.update_protections();
        Ok(())
    }

    /// Gives `robot` goal `g` (estimated at `cost`) at the end of its root
    /// Sequence.
    fn append_goal(&mut self, robot: RobotIdx, g: Literal, cost: u32) {
        self.give_goal_after(robot, g, cost, &[]);
    }

    /// Gives `robot` goal `g` (estimated at `cost`) in its root Sequence
    /// right after the last of its goals among `after`, or at the end. A
    /// goal held back for others comes next once they hold: the jar is
    /// closed as soon as the sausages are in, while the dog is at it, not
    /// after its other goals, walking back.
    fn give_goal_after(&mut self, robot: RobotIdx, g: Literal, cost: u32, after: &[Literal]) {
        let mirror = &self.mirrors[robot.index()];
        let root = &mirror.slot(Tree::ROOT_SLOT).children;
        let index = root
            .iter()
            .rposition(|&c| mirror.checked_condition(c).is_some_and(|l| after.contains(&l)))
            .map_or(root.len(), |k| k + 1) as u32;
        let subtree = Subtree {
            id: self.ids.node(),
            kind: NodeKind::Condition(g),
            tag: NodeTag::Goal,
            children: Vec::new(),
        };
        self.send(
            robot,
            vec![PatchOp::Insert {
                parent: NodeId::ROOT,
                index,
                subtree,
            }],
        );
        self.assigned[robot.index()].push((g, cost));
    }

    /// Per robot, the estimated ticks of work it has queued: its goals that
    /// do not hold yet and the delegated conditions it is achieving, at the
    /// costs estimated when they were given to it.
    fn loads(&self) -> Vec<u32> {
        let state = self.view.state();
        let mut load = vec![0u32; self.mirrors.len()];
        for (r, goals) in self.assigned.iter().enumerate() {
            for (g, c) in goals {
                if !holds(state, g) {
                    load[r] = load[r].saturating_add(*c);
                }
            }
        }
        for d in self.active.values() {
            if !holds(state, &d.condition) {
                load[d.helper.index()] = load[d.helper.index()].saturating_add(d.cost);
            }
        }
        load
    }

    /// The patches to send now, each robot's last one with what the others
    /// rely on now (see `PatchMsg::act_now`).
    fn take_outbox(&mut self) -> Vec<PatchMsg> {
        let mut out = std::mem::take(&mut self.outbox);
        let mut seen = HashSet::new();
        for m in out.iter_mut().rev() {
            if seen.insert(m.robot) {
                let protect = self
                    .protect
                    .iter()
                    .find(|(r, _)| *r == m.robot)
                    .map(|(_, l)| l.clone())
                    .unwrap_or_default();
                m.act_now = Some(protect);
                if let Some(u) = self.unacked.get_mut(&m.patch.id) {
                    u.act_now = m.act_now.clone();
                }
            }
        }
        out
    }

    fn send(&mut self, robot: RobotIdx, ops: Vec<PatchOp>) {
        let mirror = &mut self.mirrors[robot.index()];
        let patch = Patch {
            id: self.ids.patch(),
            base_version: mirror.version(),
            ops,
        };
        // Alex's patches are built against his mirror; one that does not
        // apply there (a bug, or ops kept across a resync) is not sent.
        if let Err(error) = mirror.apply(&patch) {
            self.stats.patches_refused += 1;
            self.events.push(Event::PatchRefused {
                tick: 0,
                robot,
                error: error.to_string(),
            });
            return;
        }
        self.stats.patches_sent += 1;
        let msg = PatchMsg {
            robot,
            patch,
            act_now: None,
        };
        self.unacked.insert(msg.patch.id, msg.clone());
        self.outbox.push(msg);
    }

    /// A robot refused a patch as stale and sent its tree: take the tree as
    /// the mirror and send the refused ops again, those whose nodes still
    /// exist, against the robot's version. (In lock-step this never happens;
    /// free-running, a robot may extend its tree while a patch is on its way.)
    pub fn resync(
        &mut self,
        robot: RobotIdx,
        version: u64,
        snapshot: &Subtree,
        refused: PatchId,
    ) -> Vec<PatchMsg> {
        let Some(mirror) = self.mirrors.get_mut(robot.index()) else {
            return Vec::new();
        };
        let Ok(tree) = Tree::from_snapshot(version, snapshot) else {
            return Vec::new();
        };
        *mirror = tree;
        self.foresight.borrow_mut().uses.clear();
        let Some(refused) = self.unacked.remove(&refused) else {
            return Vec::new();
        };
        // Each op is tried on a copy of the robot's tree as it is, in
        // order: one whose nodes are gone, or whose index no longer fits,
        // is dropped (the failure node that asked will ask again).
        let mut scratch = self.mirrors[robot.index()].clone();
        let mut still: Vec<PatchOp> = Vec::new();
        for op in refused.patch.ops {
            let trial = Patch {
                id: refused.patch.id,
                base_version: scratch.version(),
                ops: vec![op.clone()],
            };
            if scratch.apply(&trial).is_ok() {
                still.push(op);
            }
        }
        if !still.is_empty() {
            self.send(robot, still);
        }
        self.take_outbox()
    }

    /// Asks the reasoner which robot that is there takes goal `g`.
    fn assign_goal(
        &mut self,
        g: Literal,
        load: &[u32],
    ) -> Result<crate::reasoner::Assignment, crate::reasoner::NoAchiever> {
        let alive = self.alive();
        let req = AssignRequest {
            condition: g,
            requester: None,
            ancestors: &[],
            view: self.view.state(),
            load,
            alive: &alive,
            protected: &[],
        };
        ask(&self.reasoner, &mut self.given, &mut self.stats, &req)
    }

    /// Task initialization: the goals are spread over the robots that can
    /// achieve them for the earliest estimated finish of the whole team (a
    /// sequential single-item auction, see [`crate::allocation`]); each
    /// robot gets its goals as a Sequence at the root of its tree. The
    /// reasoner is asked for every goal in the auction's order with the
    /// robots' loads so far (the symbolic one picks the auction's winner).
    /// Goals that do not hold yet enter the failure queue in the form of
    /// those robots' first failure nodes.
    pub fn initialize(&mut self) -> Result<Vec<PatchMsg>, MissionFailure> {
        let d = self.planner.domain().clone();
        let n = self.mirrors.len();
        let alive = self.alive();
        let costs = self.planner.h_add(self.view.state());
        let kept = crate::allocation::KeptGoals::new(&self.planner, self.view.state(), &costs, &self.goals);
        // A robot interchangeable with an earlier one for every goal (see
        // `crate::symmetry`) has that one's estimates.
        let rep = hbt_planning::symmetry::representatives(
            &d,
            self.planner.static_signatures(),
            self.view.state(),
            &[],
            &[],
            &alive,
            &hbt_planning::symmetry::named_robots(&d, &self.goals),
            &hbt_planning::symmetry::named_objects(&self.goals),
        );
        let rep = rep.first();
        let estimates: Vec<Vec<u32>> = self
            .goals
            .iter()
            .map(|g| {
                let mut row: Vec<u32> = Vec::with_capacity(n);
                for r in 0..n {
                    let e = if rep[r] != r {
                        row[rep[r]]
                    } else if alive[r] {
                        crate::allocation::estimate_keeping(
                            &self.planner,
                            &costs,
                            self.view.state(),
                            RobotIdx(r as u16),
                            g,
                            &[*g],
                            Some(&kept),
                        )
                    } else {
                        hbt_planning::INF
                    };
                    row.push(e);
                }
                row
            })
            .collect();
        // Stacked goals: one that moves what others put something on or in
        // waits for them (those nobody can achieve are reported below).
        // And a goal that achieving another would undo waits for that one
        // (see `crate::ordering`). Waits that form a cycle are dropped.
        let mut waits = crate::stacking::waits(&self.planner, &self.goals, self.view.state(), &costs);
        let reasonable = crate::ordering::waits(&self.planner, &self.goals, self.view.state(), &costs);
        for (w, r) in waits.iter_mut().zip(reasonable) {
            for g in r {
                if !w.contains(&g) {
                    w.push(g);
                }
            }
        }
        crate::stacking::drop_cycles(&mut waits);
        let deferred: Vec<bool> = (0..self.goals.len())
            .map(|g| !waits[g].is_empty() && estimates[g].iter().any(|&c| c < hbt_planning::INF))
            .collect();
        for (g, w) in waits.iter().enumerate().filter(|(g, _)| deferred[*g]) {
            let after: Vec<Literal> = w.iter().map(|&p| self.goals[p]).collect();
            self.events.push(Event::GoalDeferred {
                tick: 0,
                goal: self.goals[g],
                after: after.clone(),
            });
            self.deferred.push((self.goals[g], after));
        }
        let open: Vec<Vec<u32>> = estimates
            .iter()
            .enumerate()
            .map(|(g, e)| {
                if deferred[g] {
                    vec![hbt_planning::INF; n]
                } else {
                    e.clone()
                }
            })
            .collect();
        let awards = crate::allocation::auction(&open, &mut vec![0; n]);
        // The auction's order, then the goals nobody can achieve (the
        // reasoner says why).
        let mut order: Vec<usize> = awards.iter().map(|a| a.goal).collect();
        let mut awarded = vec![false; self.goals.len()];
        for &g in &order {
            awarded[g] = true;
        }
        order.extend((0..self.goals.len()).filter(|g| !awarded[*g] && !deferred[*g]));
        let mut per_robot: Vec<Vec<(Literal, u32)>> = vec![Vec::new(); n];
        let mut load = vec![0u32; n];
        for gi in order {
            let g = self.goals[gi];
            let req = AssignRequest {
                condition: g,
                requester: None,
                ancestors: &[],
                view: self.view.state(),
                load: &load,
                alive: &alive,
                protected: &[],
            };
            let choice = if self.given.is_some() {
                ask(&self.reasoner, &mut self.given, &mut self.stats, &req).map(|a| (a.robot, a.cost))
            } else {
                self.stats.reasoner_calls += 1;
                self.reasoner.choose_for_goal(&req, &estimates[gi])
            };
            let (robot, cost) = choice.map_err(|e| MissionFailure {
                reason: if e.gave_up {
                    format!(
                        "the mission stopped: no robot was chosen for goal {}: {}",
                        d.fmt_lit(&g),
                        e.why
                    )
                } else {
                    format!(
                        "this task cannot be completed: goal {} cannot be achieved: {}",
                        d.fmt_lit(&g),
                        e.why
                    )
                },
            })?;
            let r = robot.index();
            let cost = match estimates[gi].get(r) {
                Some(&c) if c < hbt_planning::INF => c,
                _ => cost,
            };
            load[r] = load[r].saturating_add(cost);
            per_robot[r].push((g, cost));
        }
        for (r, goals) in per_robot.into_iter().enumerate() {
            if goals.is_empty() {
                continue;
            }
            // A robot's goals in an order where achieving one does not spoil
            // the next (the plate goes into the sink after the fruit is out).
            let lits: Vec<Literal> = goals.iter().map(|(g, _)| *g).collect();
            let robot = RobotIdx(r as u16);
            let lits = crate::sequencing::best_order(&self.planner, robot, lits, self.view.state(), &costs);
            let ops = lits
                .iter()
                .enumerate()
                .map(|(i, g)| PatchOp::Insert {
                    parent: NodeId::ROOT,
                    index: i as u32,
                    subtree: Subtree {
                        id: self.ids.node(),
                        kind: NodeKind::Condition(*g),
                        tag: NodeTag::Goal,
                        children: Vec::new(),
                    },
                })
                .collect();
            self.send(robot, ops);
            self.assigned[r] = lits
                .iter()
                .map(|l| *goals.iter().find(|(g, _)| g == l).expect("a goal of this robot"))
                .collect();
            self.events.push(Event::Initialized {
                robot,
                goals: lits,
                load: load[r],
            });
        }
        self.update_protections();
        Ok(self.take_outbox())
    }

    /// Takes a robot's tick report: its observation, its local extensions (applied
    /// to the mirror), served delegations and calls for help.
    pub fn on_report(&mut self, rep: &TickReport) {
        let r = rep.robot.index();
        if r >= self.mirrors.len() {
            return;
        }
        self.view.update(self.planner.domain(), &rep.observation);
        self.now = self.now.max(rep.tick);
        if let Some(a) = rep.started.last() {
            self.started[r] = Some((a.clone(), rep.tick));
        }
        for ext in &rep.local {
            self.stats.local_extensions += 1;
            for patch in &ext.patches {
                if let Err(error) = self.mirrors[r].apply(patch) {
                    self.stats.patches_refused += 1;
                    self.events.push(Event::PatchRefused {
                        tick: 0,
                        robot: rep.robot,
                        error: error.to_string(),
                    });
                }
            }
        }
        for d in &rep.served {
            if self.active.get(d).is_some_and(|x| x.helper == rep.robot) && !self.to_retire.contains(d) {
                self.to_retire.push(*d);
            }
        }
        for h in &rep.call_help {
            self.queue.push_back((rep.robot, h.clone()));
        }
    }

    /// A patch applied or refused; an ack's `pass` (what the robot did at
    /// once with the patch, within the tick) is taken as a report.
    pub fn on_ack(&mut self, ack: &PatchAck) {
        if let Some(pass) = &ack.pass
            && pass.robot == ack.robot
        {
            self.on_report(pass);
        }
        if ack.result.is_ok() {
            self.unacked.remove(&ack.patch);
        }
        if let Err(error) = &ack.result {
            self.stats.patches_refused += 1;
            self.events.push(Event::PatchRefused {
                tick: 0,
                robot: ack.robot,
                error: error.to_string(),
            });
        }
    }

    /// Ends Alex's part of a tick: retires served delegations, answers every
    /// call for help in the queue, and checks for livelock. Returns the patches
    /// to send, or why the mission cannot be completed.
    pub fn end_tick(&mut self) -> Result<Vec<PatchMsg>, MissionFailure> {
        if let Some(f) = self.failure.take() {
            return Err(f);
        }
        let d = self.planner.domain().clone();
        // A served delegation stays until the requester no longer needs its
        // condition (the helper keeps it true meanwhile, see the agent's
        // protected conditions).
        // One that was served and no longer holds is retired too: the
        // helper does not achieve it again by itself (see the agent's
        // engine), so a requester that still needs it asks again.
        for id in std::mem::take(&mut self.to_retire) {
            let undone = self
                .active
                .get(&id)
                .is_some_and(|d| !holds(self.view.state(), &d.condition));
            if self.still_needed(id) && !undone {
                self.to_retire.push(id);
            } else {
                self.retire(id);
            }
        }
        while let Some((requester, help)) = self.queue.pop_front() {
            self.delegate(requester, help)?;
        }
        self.release_deferred()?;
        self.rebalance();
        self.offer_help();
        // Livelock: the world keeps coming back to a state it left.
        let fp = self.view.state().fingerprint();
        if self.last_state != Some(fp) {
            let n = self.seen_states.entry(fp).or_insert(0);
            *n += 1;
            if *n > MAX_STATE_RETURNS {
                let unmet: Vec<String> = self
                    .goals
                    .iter()
                    .filter(|g| !holds(self.view.state(), g))
                    .map(|g| d.fmt_lit(g))
                    .collect();
                return Err(MissionFailure {
                    reason: format!(
                        "livelock: the world came back to the same state {} times without the goal holding (unmet now: {}); the robots' extensions keep undoing each other",
                        *n,
                        unmet.join(", ")
                    ),
                });
            }
            self.last_state = Some(fp);
        }
        self.update_protections();
        Ok(self.take_outbox())
    }

    /// Answers the calls for help that came within the tick, after
    /// `end_tick` (the passes of robots acting on his patches: the dog, asked
    /// for the parcel, asks for it on the porch), so that a chain of helpers
    /// starts in one tick too; the drivers call it for up to
    /// [`MAX_ROUNDS_PER_TICK`] rounds while [`Alex::queue_len`] is not zero.
    /// When a call shows that the mission cannot be completed, the next
    /// `end_tick` says so (the tick's answer is out by then: the drivers
    /// end a mission on `end_tick`'s error, one tick later).
    pub fn answer_calls(&mut self) -> Vec<PatchMsg> {
        // The passes' calls arrive in any order over the network: answer
        // them in robot order (each robot's in its own order), so that both
        // drivers decide the same (a job's place in a helper's tree depends
        // on what was decided before it).
        self.queue.make_contiguous().sort_by_key(|(r, _)| r.index());
        while let Some((requester, help)) = self.queue.pop_front() {
            if let Err(f) = self.delegate(requester, help) {
                self.failure.get_or_insert(f);
                break;
            }
        }
        self.update_protections();
        self.take_outbox()
    }

    /// Gives out each held-back goal whose goals it waits for hold, to the
    /// robot the reasoner picks with the loads of now (the symbolic one: the
    /// earliest estimated finish), at the end of its root Sequence.
    fn release_deferred(&mut self) -> Result<(), MissionFailure> {
        let mut k = 0;
        while k < self.deferred.len() {
            let (g, after) = self.deferred[k].clone();
            if !after.iter().all(|p| holds(self.view.state(), p)) {
                k += 1;
                continue;
            }
            // The world has moved since the goal was held back: it waits
            // too for an open goal that would now undo it (the pie to go
            // into the tupperware that is in the freezer by now, for the
            // freezer to be closed), unless that one waits for it.
            let more = self.undone_after_release(&g, k);
            if !more.is_empty() {
                self.deferred[k].1.extend(more.iter().copied());
                self.events.push(Event::GoalDeferred {
                    tick: 0,
                    goal: g,
                    after: self.deferred[k].1.clone(),
                });
                k += 1;
                continue;
            }
            let load = self.loads();
            match self.assign_goal(g, &load) {
                Ok(a) => {
                    self.deferred.remove(k);
                    self.give_goal_after(a.robot, g, a.cost, &after);
                    self.events.push(Event::GoalReleased {
                        tick: 0,
                        goal: g,
                        robot: a.robot,
                        cost: a.cost,
                    });
                }
                // The answer comes from outside: this step is taken again with it.
                Err(_) if self.given.as_ref().is_some_and(|x| x.pending.is_some()) => return Ok(()),
                // Achieved on the way to what it waited for, by the only
                // way there is (the half lemon that the slicing made): it
                // is kept, by the least loaded robot, at no cost.
                Err(_) if holds(self.view.state(), &g) => {
                    let alive = self.alive();
                    let Some(r) = (0..load.len())
                        .filter(|&r| alive[r])
                        .min_by_key(|&r| (load[r], r))
                    else {
                        k += 1;
                        continue;
                    };
                    let robot = RobotIdx(r as u16);
                    self.deferred.remove(k);
                    self.give_goal_after(robot, g, 0, &after);
                    self.events.push(Event::GoalReleased {
                        tick: 0,
                        goal: g,
                        robot,
                        cost: 0,
                    });
                }
                Err(e) => {
                    return Err(MissionFailure {
                        reason: format!(
                            "this task cannot be completed: goal {} cannot be achieved once {} hold: {}",
                            self.planner.domain().fmt_lit(&g),
                            after
                                .iter()
                                .map(|l| self.planner.domain().fmt_lit(l))
                                .collect::<Vec<_>>()
                                .join(", "),
                            e.why
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// The open goals, other than the held-back `g` (the `k`th deferred),
    /// that would undo `g` if achieved after it from the state of now (see
    /// [`crate::ordering::undone_after`]); a goal that itself waits for `g`,
    /// directly or through others held back, is not one, so that none waits
    /// for itself.
    fn undone_after_release(&self, g: &Literal, k: usize) -> Vec<Literal> {
        let state = self.view.state();
        // The held-back goals that wait for `g`, through any chain of waits
        // (bounded by the number held back).
        let mut behind: Vec<Literal> = vec![*g];
        loop {
            let before = behind.len();
            for (j, (x, after)) in self.deferred.iter().enumerate() {
                if j != k && !behind.contains(x) && after.iter().any(|a| behind.contains(a)) {
                    behind.push(*x);
                }
            }
            if behind.len() == before {
                break;
            }
        }
        let others: Vec<Literal> = self
            .goals
            .iter()
            .filter(|h| !behind.contains(h) && !holds(state, h))
            .copied()
            .collect();
        crate::ordering::undone_after(&self.planner, g, &others, state)
    }

    /// Work moves while the mission runs: a robot with nothing left to do
    /// (no goal that does not hold, no condition to achieve for others)
    /// takes a goal that a busy robot has not started yet (one after the
    /// goal it is on, with no help asked for it), when it would finish that goal sooner than
    /// the busy robot would get it done after the work it has before it. The
    /// goal leaves one tree and joins the end of the other's root Sequence;
    /// nothing is delegated, so nothing needs protecting or retiring. The
    /// largest gain goes first; each idle robot takes at most one goal per
    /// tick, and a goal moves at most `MAX_MOVES_PER_GOAL` times. The whole
    /// subtree goes (the robot may have planned it ahead; nothing of it
    /// runs), and the other robot gets the bare goal.
    fn rebalance(&mut self) {
        let n = self.mirrors.len();
        let alive = self.alive();
        let load = self.loads();
        let idle: Vec<usize> = (0..n).filter(|&r| alive[r] && load[r] == 0).collect();
        if idle.is_empty() {
            return;
        }
        let state = self.view.state().clone();
        // Unstarted goals of busy robots, with when their robot would be done.
        let mut waiting: Vec<(usize, Literal, NodeId, u32, u32)> = Vec::new();
        for b in (0..n).filter(|&b| load[b] > 0) {
            let mirror = &self.mirrors[b];
            let mut before = 0u32;
            let mut current = true;
            for &c in &mirror.slot(Tree::ROOT_SLOT).children {
                let Some(g) = mirror.checked_condition(c) else {
                    continue;
                };
                if holds(&state, &g) {
                    continue;
                }
                let Some(&(_, cost)) = self.assigned[b].iter().find(|(x, _)| *x == g) else {
                    continue; // another robot's delegated work
                };
                // Not started: a later goal than the one the robot is on
                // (it may have planned it ahead, but nothing of it runs),
                // with no help asked for it.
                let asked = Self::has_wait(mirror, c);
                if !current
                    && !asked
                    && self.moves_per_goal.get(&g).copied().unwrap_or(0) < MAX_MOVES_PER_GOAL
                {
                    waiting.push((b, g, mirror.slot(c).id, before.saturating_add(cost), cost));
                }
                current = false;
                before = before.saturating_add(cost);
            }
        }
        if waiting.is_empty() {
            return;
        }
        let costs = self.planner.h_add(&state);
        for i in idle {
            let robot = RobotIdx(i as u16);
            let mut best: Option<(u32, usize, u32)> = None; // (gain, index in waiting, cost)
            for (k, (_, g, _, stay, _)) in waiting.iter().enumerate() {
                let c = crate::allocation::estimate(&self.planner, &costs, &state, robot, g, &[*g]);
                if c < *stay && best.is_none_or(|(gain, _, _)| stay - c > gain) {
                    best = Some((stay - c, k, c));
                }
            }
            let Some((_, k, cost)) = best else { continue };
            let (b, g, node, stay, own) = waiting.remove(k);
            let from = RobotIdx(b as u16);
            self.send(from, vec![PatchOp::Remove { target: node }]);
            self.assigned[b].retain(|(x, _)| *x != g);
            self.append_goal(robot, g, cost);
            *self.moves_per_goal.entry(g).or_insert(0) += 1;
            let d = self.planner.domain();
            self.events.push(Event::GoalMoved {
                tick: 0,
                goal: g,
                from,
                to: robot,
                reason: format!(
                    "{} has nothing left to do and would achieve it at estimated cost {cost}; {} would be done with it by about {stay}",
                    d.robots[i].name, d.robots[b].name
                ),
            });
            // Later goals of the same robot now come sooner.
            for w in waiting.iter_mut().filter(|w| w.0 == b && w.3 > stay) {
                w.3 = w.3.saturating_sub(own);
            }
            if waiting.is_empty() {
                break;
            }
        }
    }

    /// Less busy robots take preconditions that busy robots extended their
    /// own trees for and have not started, where the busy robot is done
    /// sooner for it (see [`crate::offering`], decision 31): the
    /// manipulator's branch for opening the oven becomes a `Wait`, and the
    /// idle dog opens it while the manipulator fetches the pie. Each
    /// candidate goes to the robot the symbolic reasoner would pick among
    /// those less busy than the requester and doing no job for another
    /// (the earliest finish, what the requester has left to do from there
    /// counted), the largest estimated gain first, one job per helper and
    /// tick. Alex decides this himself, as he moves goals: it asks no model.
    fn offer_help(&mut self) {
        use crate::offering::{Busy, Candidate, MAX_CANDIDATES_PER_TICK, candidates, within};
        let n = self.mirrors.len();
        let alive = self.alive();
        let mut load = self.loads();
        // Who may help: a robot less busy than the one it helps (so less
        // than the busiest) that is doing no job for another now (whose
        // action may be the very one asked for), one job a tick.
        let busiest = (0..n).filter(|&r| alive[r]).map(|r| load[r]).max().unwrap_or(0);
        let mut free: Vec<bool> = (0..n).map(|r| alive[r] && load[r] < busiest).collect();
        for d in self.active.values() {
            if !holds(self.view.state(), &d.condition) {
                free[d.helper.index()] = false;
            }
        }
        if n < 2 || !free.contains(&true) {
            return;
        }
        let state = self.view.state().clone();
        let costs = self.planner.h_add(&state);
        let mut found: Vec<Candidate> = Vec::new();
        for b in (0..n).filter(|&b| alive[b] && load[b] > 0) {
            let running = self.started[b].as_ref().and_then(|(a, t)| {
                let duration = self.planner.domain().schema(a).duration as u64;
                (*t < self.now && t + duration > self.now).then_some(a)
            });
            let busy = Busy {
                robot: RobotIdx(b as u16),
                tree: &self.mirrors[b],
                goals: &self.assigned[b],
                mission: &self.goals,
                running,
            };
            let can_help = |r: usize| r != b && free[r] && load[r] < load[b];
            candidates(
                &self.planner,
                &costs,
                &state,
                &busy,
                &can_help,
                MAX_CANDIDATES_PER_TICK,
                &mut found,
            );
            if found.len() >= MAX_CANDIDATES_PER_TICK {
                break;
            }
        }
        // A condition handed on twice already is not offered again: offers
        // never make a livelock of their own.
        found.retain(|c| self.per_condition.get(&c.condition).copied().unwrap_or(0) < 2);
        if found.is_empty() {
            return;
        }
        let protected: Vec<Literal> = self.in_use().into_iter().flatten().map(|(l, _)| l).collect();
        let planner = self.planner.clone();
        let mut symbolic = crate::symbolic::SymbolicReasoner::new(planner.clone());
        // The helper the symbolic reasoner picks among those less busy than
        // the requester, with the requester's estimated saving, where there
        // is one and the helper, its queue done first, is not done later
        // than the requester will be.
        let mut choose = |c: &Candidate, free: &[bool], load: &[u32]| {
            let b = c.robot.index();
            let mask: Vec<bool> = (0..n).map(|r| r != b && free[r] && load[r] < load[b]).collect();
            let req = AssignRequest {
                condition: c.condition,
                requester: Some(c.robot),
                ancestors: &c.ancestors,
                view: &state,
                load,
                alive: &mask,
                protected: &protected,
            };
            let a = symbolic.assign(&req).ok()?;
            if !mask.get(a.robot.index()).copied().unwrap_or(false) {
                return None;
            }
            // The job the helper can do alone: one that needs the requester's
            // (or a third robot's) work first is no offer.
            let alone = a.pre.iter().filter(|l| !holds(&state, l)).all(|l| {
                planner
                    .relaxed_plan_actions(l, &state, &costs)
                    .iter()
                    .all(|x| x.robot == a.robot)
            });
            let finish = load[a.robot.index()].saturating_add(a.cost);
            let gain = c.gain(finish);
            (alone && gain > 0 && finish <= load[b].saturating_sub(gain)).then_some((gain, a))
        };
        let mut weighed: Vec<(u32, usize, crate::reasoner::Assignment)> = found
            .iter()
            .enumerate()
            .filter_map(|(k, c)| choose(c, &free, &load).map(|(gain, a)| (gain, k, a)))
            .collect();
        // The largest gain first; ties to the soonest needed, then the tree's order.
        weighed.sort_by_key(|(gain, k, _)| (std::cmp::Reverse(*gain), found[*k].before, *k));
        let mut taken: Vec<usize> = Vec::new();
        for (gain, k, a) in weighed {
            let c = &found[k];
            let mirror = &self.mirrors[c.robot.index()];
            // Not inside (or around) a branch already handed over.
            let overlaps = taken.iter().any(|&t| {
                let o = &found[t];
                o.robot == c.robot && (within(mirror, o.node, c.node) || within(mirror, c.node, o.node))
            });
            if overlaps || !mirror.contains(c.node) || !free.contains(&true) {
                continue;
            }
            let chosen = if free[a.robot.index()] {
                Some((gain, a))
            } else {
                choose(c, &free, &load) // its best helper took another job: the next best
            };
            let Some((gain, a)) = chosen else { continue };
            let h = a.robot.index();
            free[h] = false;
            load[h] = load[h].saturating_add(a.cost);
            load[c.robot.index()] = load[c.robot.index()].saturating_sub(gain);
            taken.push(k);
            let d = self.planner.domain();
            let reason = format!(
                "{} {}: {} at estimated cost {}; {} would do it itself at about {} and has about {} to do meanwhile",
                d.robots[h].name,
                if load[h] == a.cost {
                    "has nothing left to do".to_string()
                } else {
                    format!("would be done with it by about {}", load[h])
                },
                d.fmt_action(&a.action),
                a.cost,
                d.robots[c.robot.index()].name,
                c.own,
                c.before.saturating_add(c.after),
            );
            *self.per_condition.entry(c.condition).or_insert(0) += 1;
            self.hand_over(c.robot, c.node, c.condition, &a);
            self.stats.delegations += 1;
            self.events.push(Event::HelpOffered {
                tick: 0,
                requester: c.robot,
                helper: a.robot,
                condition: c.condition,
                action: a.action,
                reason,
            });
        }
    }

    /// Whether the subtree at slot `s` waits for another robot somewhere.
    fn has_wait(tree: &Tree, s: u32) -> bool {
        matches!(tree.slot(s).kind, NodeKind::Wait { .. })
            || tree.slot(s).children.iter().any(|&c| Self::has_wait(tree, c))
    }

    /// Per robot, the conditions the other robots' trees will rely on at the
    /// next tick (see [`crate::protection`]); the sim sends each robot its
    /// list with that tick. Robots that do not move for each other would
    /// wait forever: an agent ignores these after `MAX_HOLD_TICKS` ticks of
    /// waiting.
    ///
    /// Asked once Alex has answered the tick: they are what the trees rely
    /// on in the world as the tick leaves it, the view with the effects of
    /// the actions that end in this tick (a one-tick action started in it,
    /// a longer one in its last tick; `Alex::started`). From the view
    /// itself, the bowl the manipulator fills in this tick was still kept
    /// on the table for it in the next, and the dog waiting to carry it
    /// waited a tick more. An action that does not end as planned (refused,
    /// failed) leaves one tick's list short; the next tick's view puts it
    /// right. The patches within a tick carry the lists of now
    /// (`PatchMsg::act_now`): what runs in the tick needs them.
    pub fn protections(&self) -> Vec<(RobotIdx, Vec<Literal>)> {
        let Some((state, ending)) = self.after_tick() else {
            return self.protect.clone();
        };
        // A condition in a robot's list is kept for it while another tree
        // relies on it (not only for that robot's own step, see
        // `protection`) once the tick is over. Only the trees whose robot's
        // action ends move on; they are walked again over the world after
        // the tick, without the relaxed plans of their next failed
        // conditions (the next tick's to ask: asking them here for every
        // robot of a thousand doubled the time of a tick); the others rely
        // on what they rely on now. So only what the ending trees relied on
        // can be released, and only that is looked up.
        let now = self.in_use();
        let mut things: Option<GoalThings> = None;
        let mut after: HashMap<Literal, Vec<(usize, Option<RobotIdx>)>> = HashMap::new();
        let mut changed: HashSet<Literal> = HashSet::new();
        for (r, uses) in now.iter().enumerate() {
            if ending[r] {
                changed.extend(uses.iter().map(|(l, _)| *l));
            }
        }
        for (r, uses) in now.iter().enumerate() {
            let walked;
            let uses = if ending[r] {
                walked = with_next_goal(
                    things.get_or_insert_with(|| goal_things(&self.assigned, &state)),
                    r,
                    &self.mirrors[r],
                    &state,
                    crate::protection::in_use(&self.mirrors[r], &state, &mut crate::protection::Unforeseen),
                );
                &walked
            } else {
                uses
            };
            for (l, whose) in uses {
                if changed.contains(l) {
                    after.entry(*l).or_default().push((r, *whose));
                }
            }
        }
        let still = |l: &Literal, x: usize| {
            after
                .get(l)
                .is_some_and(|e| e.iter().any(|(s, w)| *s != x && w.is_none_or(|w| w.index() != x)))
        };
        self.protect
            .iter()
            .filter_map(|(r, list)| {
                let x = r.index();
                let kept: Vec<Literal> = list
                    .iter()
                    .filter(|l| !changed.contains(l) || still(l, x))
                    .copied()
                    .collect();
                (!kept.is_empty()).then_some((*r, kept))
            })
            .collect()
    }

    /// The view with the effects of the actions that end in this tick, and
    /// per robot whether its action ends, if any does.
    fn after_tick(&self) -> Option<(hbt_protocol::AtomSet, Vec<bool>)> {
        let d = self.planner.domain();
        let mut state: Option<hbt_protocol::AtomSet> = None;
        let mut ending = vec![false; self.mirrors.len()];
        for (r, (a, t)) in self
            .started
            .iter()
            .enumerate()
            .filter_map(|(r, x)| Some((r, x.as_ref()?)))
        {
            let duration = u64::from(d.schema(a).duration.max(1));
            if *t <= self.now && t + duration - 1 == self.now {
                a.apply(d, state.get_or_insert_with(|| self.view.state().clone()));
                ending[r] = true;
            }
        }
        state.map(|s| (s, ending))
    }

    /// Per robot, what its tree relies on now (see [`crate::protection`]).
    fn in_use(&self) -> Vec<Vec<crate::protection::Use>> {
        let state = self.view.state();
        let mut cache = self.foresight.borrow_mut();
        if cache.state.as_ref() != Some(state) {
            *cache = ForesightCache {
                state: Some(state.clone()),
                ..ForesightCache::default()
            };
        }
        // A tree unchanged since it was last walked in this view relies on
        // the same: one delegation patches two trees, not the team's.
        let mut uses = std::mem::take(&mut cache.uses);
        uses.resize(self.mirrors.len(), None);
        let mut things: Option<GoalThings> = None;
        let mut foresight = RelaxedForesight {
            planner: &self.planner,
            state,
            cache: &mut cache,
        };
        let out = self
            .mirrors
            .iter()
            .zip(uses.iter_mut())
            .enumerate()
            .map(|(r, (t, u))| match u {
                Some((v, x)) if *v == t.version() => x.clone(),
                _ => {
                    let x = crate::protection::in_use(t, state, &mut foresight);
                    let things = things.get_or_insert_with(|| goal_things(&self.assigned, state));
                    let x = with_next_goal(things, r, t, state, x);
                    *u = Some((t.version(), x.clone()));
                    x
                }
            })
            .collect();
        cache.uses = uses;
        out
    }

    /// Per robot, what the others' trees rely on and it could undo, in the
    /// order the others list it (robot by robot), once each.
    ///
    /// Linear in the team's uses per robot: each distinct condition gets a
    /// number, a robot marks the numbers it has taken, and whether a robot
    /// could undo a condition that does not name it is the same for every
    /// robot of its kind (its actions bind `?self` to itself), so that is
    /// asked once per kind. A thousand robots relying on five thousand
    /// conditions took over a minute a tick with a list search per robot.
    fn update_protections(&mut self) {
        let uses = self.in_use();
        let d = self.planner.domain().clone();
        let mut ids: HashMap<Literal, u32> = HashMap::new();
        let mut lits: Vec<Literal> = Vec::new();
        let numbered: Vec<Vec<(u32, Option<RobotIdx>)>> = uses
            .iter()
            .map(|u| {
                u.iter()
                    .map(|(l, whose)| {
                        let id = *ids.entry(*l).or_insert_with(|| {
                            lits.push(*l);
                            (lits.len() - 1) as u32
                        });
                        (id, *whose)
                    })
                    .collect()
            })
            .collect();
        // Per kind and condition: may a robot of the kind that the
        // condition does not name undo it (0 unknown, 1 no, 2 yes).
        let mut by_kind: Vec<Vec<u8>> = vec![vec![0; lits.len()]; d.kinds.len()];
        let mut seen: Vec<u32> = vec![0; lits.len()];
        self.protect = (0..uses.len())
            .map(|r| {
                let robot = RobotIdx(r as u16);
                let me = d.robots[r].object;
                let kind = d.robots[r].kind;
                let stamp = r as u32 + 1;
                let mut mine: Vec<Literal> = Vec::new();
                for (s, u) in numbered.iter().enumerate() {
                    if s == r {
                        continue;
                    }
                    // Not what only `r`'s own step needs (see
                    // protection.rs), nor what no action of `r` could
                    // undo: the lists stay as long as what each robot
                    // could disturb, not the whole team's.
                    for &(id, whose) in u {
                        if whose == Some(robot) || seen[id as usize] == stamp {
                            continue;
                        }
                        seen[id as usize] = stamp;
                        let l = &lits[id as usize];
                        let may = if l.atom.used_args().any(|o| o == me) {
                            d.may_ever_undo(robot, l)
                        } else {
                            let known = &mut by_kind[kind][id as usize];
                            if *known == 0 {
                                *known = if d.may_ever_undo(robot, l) { 2 } else { 1 };
                            }
                            *known == 2
                        };
                        if may {
                            mine.push(*l);
                        }
                    }
                }
                (robot, mine)
            })
            .filter(|(_, l)| !l.is_empty())
            .collect();
    }

    /// Whether the requester of a delegation still needs its condition: its
    /// Wait node is in its tree and no extension above it is achieved yet
    /// (the step that needed the condition, and every step that one leads
    /// to: once any of them holds, the tick no longer reaches the Wait; the
    /// arm that has put the book on the tray needs the tray in the basket no
    /// more, whatever its plan for getting the tray was). A Wait with no
    /// extension above it is needed no longer once served.
    fn still_needed(&self, id: DelegationId) -> bool {
        let Some(del) = self.active.get(&id) else {
            return false;
        };
        let tree = &self.mirrors[del.requester.index()];
        let Some(mut s) = tree.find(del.wait) else {
            return false;
        };
        let mut under_extension = false;
        while let Some(p) = tree.parent(s) {
            if let hbt_protocol::tree::NodeTag::Expansion { condition, .. } = &tree.slot(p).tag {
                if holds(self.view.state(), condition) {
                    return false;
                }
                under_extension = true;
            }
            s = p;
        }
        under_extension
    }

    fn retire(&mut self, id: DelegationId) {
        let Some(del) = self.active.remove(&id) else {
            return;
        };
        if self.mirrors[del.helper.index()].contains(del.subtree) {
            self.send(del.helper, vec![PatchOp::Remove { target: del.subtree }]);
        }
        if self.mirrors[del.requester.index()].contains(del.wait) {
            // The requester checks the condition itself again, so a later
            // disturbance becomes a new failure node and a new delegation.
            let subtree = Subtree::leaf(self.ids.node(), NodeKind::Condition(del.condition));
            self.send(
                del.requester,
                vec![PatchOp::Replace {
                    target: del.wait,
                    subtree,
                }],
            );
        }
        self.stats.retired += 1;
        self.events.push(Event::Retired {
            tick: 0,
            helper: del.helper,
            requester: del.requester,
            condition: del.condition,
        });
    }

    /// [`Alex::delegate_once`], timed as an assignment when it asked the
    /// reasoner (see [`Alex::take_assignment_times`]).
    fn delegate(&mut self, requester: RobotIdx, help: CallHelp) -> Result<(), MissionFailure> {
        let (calls, t0) = (self.stats.reasoner_calls, std::time::Instant::now());
        let out = self.delegate_once(requester, help);
        if self.stats.reasoner_calls > calls {
            self.assignment_us
                .push(hbt_protocol::message::micros(t0.elapsed()));
        }
        out
    }

    /// How long each assignment took since the last call, in microseconds:
    /// a call for help answered (the protections, the reasoner's choice,
    /// the patches), one decision each however many come in a tick.
    pub fn take_assignment_times(&mut self) -> Vec<u32> {
        std::mem::take(&mut self.assignment_us)
    }

    fn delegate_once(&mut self, requester: RobotIdx, help: CallHelp) -> Result<(), MissionFailure> {
        let d = self.planner.domain().clone();
        if !self.mirrors[requester.index()].contains(help.node) || self.lost[requester.index()] {
            return Ok(()); // The node is gone already (patched away), or its robot: nothing to do.
        }
        // A requester's wait handed back by a lost helper whose condition
        // holds (the helper served it before it could say so): nothing to
        // achieve; the requester checks the condition itself again.
        let req = &self.mirrors[requester.index()];
        let waits = req
            .find(help.node)
            .is_some_and(|s| matches!(req.slot(s).kind, NodeKind::Wait { .. }));
        if waits && holds(self.view.state(), &help.condition) {
            let subtree = Subtree::leaf(self.ids.node(), NodeKind::Condition(help.condition));
            self.send(
                requester,
                vec![PatchOp::Replace {
                    target: help.node,
                    subtree,
                }],
            );
            return Ok(());
        }
        let n = self.per_condition.entry(help.condition).or_insert(0);
        *n += 1;
        if *n > MAX_DELEGATIONS_PER_CONDITION {
            return Err(MissionFailure {
                reason: format!(
                    "livelock: {} was delegated {} times and keeps failing",
                    d.fmt_lit(&help.condition),
                    MAX_DELEGATIONS_PER_CONDITION
                ),
            });
        }
        let load = self.loads();
        // What the robots rely on, less what achieving this condition will
        // consume (grabbing the apple takes it off the table: that is the point).
        let consumed = {
            let state = self.view.state();
            self.planner
                .relaxed_needs(&help.condition, state, &self.planner.h_add(state))
        };
        let protected: Vec<Literal> = self
            .in_use()
            .into_iter()
            .flatten()
            .map(|(l, _)| l)
            .filter(|l| !consumed.contains(l))
            .collect();
        let alive = self.alive();
        let req = AssignRequest {
            condition: help.condition,
            requester: Some(requester),
            ancestors: &help.ancestors,
            view: self.view.state(),
            load: &load,
            alive: &alive,
            protected: &protected,
        };
        let a = ask(&self.reasoner, &mut self.given, &mut self.stats, &req).map_err(|e| {
            let lost: Vec<&str> = (0..self.lost.len())
                .filter(|i| self.lost[*i])
                .map(|i| d.robots[i].name.as_str())
                .collect();
            let lost = if lost.is_empty() {
                String::new()
            } else {
                format!(" (lost: {})", lost.join(", "))
            };
            let (who, what) = (&d.robots[requester.index()].name, d.fmt_lit(&help.condition));
            MissionFailure {
                reason: if e.gave_up {
                    format!(
                        "the mission stopped: no helper was chosen for {who}'s {what}: {}{lost}",
                        e.why
                    )
                } else {
                    format!(
                        "this task cannot be completed: {who} needs {what}, and {}{lost}",
                        e.why
                    )
                },
            }
        })?;
        self.hand_over(requester, help.node, help.condition, &a);
        self.stats.delegations += 1;
        self.events.push(Event::Delegated {
            tick: 0,
            requester,
            helper: a.robot,
            condition: help.condition,
            action: a.action,
            reason: a.reason,
        });
        Ok(())
    }

    /// Puts `a` (the job of achieving `condition`) where it goes: in place
    /// of `node` when the requester does it itself, else under the helper's
    /// root (see [`Alex::help_slot`]) with `node` turned into a `Wait` for it.
    fn hand_over(
        &mut self,
        requester: RobotIdx,
        node: NodeId,
        condition: Literal,
        a: &crate::reasoner::Assignment,
    ) {
        let delegation = DelegationId(self.next_delegation);
        self.next_delegation += 1;
        let by = ExpandedBy::Delegated {
            delegation,
            requester,
        };
        let subtree = expansion_subtree(condition, &a.pre, &a.action, by, &mut self.ids);
        let root = subtree.id;
        if a.robot == requester {
            // The requester itself after all (e.g. once it is less busy): extend in place.
            self.send(
                requester,
                vec![PatchOp::Replace {
                    target: node,
                    subtree,
                }],
            );
        } else {
            let index = self.help_slot(a.robot, requester, node, &condition, &a.action);
            self.send(
                a.robot,
                vec![PatchOp::Insert {
                    parent: NodeId::ROOT,
                    index,
                    subtree,
                }],
            );
            let wait = self.ids.node();
            let w = Subtree::leaf(
                wait,
                NodeKind::Wait {
                    condition,
                    delegation,
                    helper: a.robot,
                },
            );
            self.send(
                requester,
                vec![PatchOp::Replace {
                    target: node,
                    subtree: w,
                }],
            );
            self.active.insert(
                delegation,
                Delegation {
                    condition,
                    requester,
                    wait,
                    helper: a.robot,
                    subtree: root,
                    cost: a.cost,
                },
            );
        }
    }

    /// Where a helper's root Sequence takes the job of achieving `condition`
    /// with `action`. The paper puts help first, and so does this, unless
    /// the helper's step in progress (the first root step whose condition
    /// does not hold) is better finished first; then the job goes right
    /// after it:
    /// - the way to the job's action (its relaxed plan) would undo what the
    ///   step has achieved on its way (a condition it was extended for that
    ///   holds now: the dog carrying the apple would put it down to fetch
    ///   the parcel; the job's own action may undo it: the drone on its way
    ///   to land on the table lands elsewhere first);
    /// - the job needs another robot's work first (its relaxed plan has
    ///   their actions): the helper would only wait for it (the dog would
    ///   stand at the porch until the drone has landed the parcel, instead of
    ///   fetching the bottle from the fridge meanwhile; S3 T19 13 -> 11).
    ///
    /// A step that waits for another robot may wait for this very job: the
    /// job goes before it. (The helper's estimated finish time counts its
    /// whole queue either way.)
    fn help_slot(
        &self,
        helper: RobotIdx,
        requester: RobotIdx,
        node: NodeId,
        condition: &Literal,
        action: &GroundAction,
    ) -> u32 {
        let tree = &self.mirrors[helper.index()];
        let state = self.view.state();
        let children = &tree.slot(Tree::ROOT_SLOT).children;
        let Some(i) = children
            .iter()
            .position(|c| tree.checked_condition(*c).is_some_and(|l| !holds(state, &l)))
        else {
            return 0;
        };
        let step = children[i];
        if Self::has_wait(tree, step) {
            return i as u32;
        }
        let mut in_hand: Vec<Literal> = Vec::new();
        let mut stack = vec![step];
        while let Some(s) = stack.pop() {
            let n = tree.slot(s);
            if let NodeTag::Expansion { condition, .. } = &n.tag
                && holds(state, condition)
            {
                in_hand.push(*condition);
            }
            stack.extend(n.children.iter().copied());
        }
        let plan = self
            .planner
            .relaxed_plan_actions(condition, state, &self.planner.h_add(state));
        let needs_others = plan.iter().any(|a| a.robot != helper);
        // The job's own action counts too: the drone that took off for the
        // dog's basket and is asked to land back where it was for the arm
        // would undo the flight it holds in hand, and the two jobs would
        // take turns undoing each other (COHERENT env3, task 9).
        let undoes = plan
            .iter()
            .chain(std::iter::once(action))
            .filter(|a| a.robot == helper)
            .any(|a| in_hand.iter().any(|l| self.planner.may_undo(a, l, state)));
        let slot = if undoes || needs_others { i + 1 } else { i };
        // Among the same requester's jobs, the order in which its tree needs
        // them (the dog takes the parcel, then the letter: the drone lands
        // them in that order).
        let (lo, hi) = self.requester_order(helper, requester, node);
        let slot = slot.max(lo);
        hi.map_or(slot, |hi| slot.min(hi.max(lo))) as u32
    }

    /// Where in `helper`'s root a job for `requester`'s failure node `node`
    /// fits among the jobs `helper` already has for `requester`: after every
    /// one whose Wait comes before `node` in the requester's tree (the first
    /// index it may take), and before the first whose Wait comes after it.
    fn requester_order(&self, helper: RobotIdx, requester: RobotIdx, node: NodeId) -> (usize, Option<usize>) {
        let req = &self.mirrors[requester.index()];
        let order: HashMap<u32, usize> = req
            .preorder()
            .into_iter()
            .enumerate()
            .map(|(i, s)| (s, i))
            .collect();
        let at = |id: NodeId| req.find(id).and_then(|s| order.get(&s).copied());
        let Some(new) = at(node) else {
            return (0, None);
        };
        let tree = &self.mirrors[helper.index()];
        let (mut lo, mut hi) = (0, None);
        for (j, &c) in tree.slot(Tree::ROOT_SLOT).children.iter().enumerate() {
            let NodeTag::Expansion {
                by:
                    ExpandedBy::Delegated {
                        delegation,
                        requester: r,
                    },
                ..
            } = &tree.slot(c).tag
            else {
                continue;
            };
            let Some(wait) = self
                .active
                .get(delegation)
                .filter(|_| *r == requester)
                .and_then(|d| at(d.wait))
            else {
                continue;
            };
            if wait < new {
                lo = j + 1;
            } else if hi.is_none() {
                hi = Some(j);
            }
        }
        (lo, hi)
    }

    /// What Alex decided since the last call, as events at `tick` (Alex
    /// decides without the mission's clock: its node knows the tick).
    pub fn take_events(&mut self, tick: u64) -> Vec<Event> {
        std::mem::take(&mut self.events)
            .into_iter()
            .map(|e| e.at(tick))
            .collect()
    }
}

/// Everything of Alex's state but its planner and reasoner (which a
/// restart makes again from the joins), for the snapshot that compacts its
/// journal (see `crate::journal::Snapshot`). Maps are kept sorted, so that
/// equal states are equal values and equal bytes.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AlexState {
    goals: Vec<Literal>,
    mirrors: Vec<Tree>,
    view: Vec<hbt_protocol::Atom>,
    joined: Vec<bool>,
    lost: Vec<bool>,
    assigned: Vec<Vec<(Literal, u32)>>,
    deferred: Vec<(Literal, Vec<Literal>)>,
    queue: Vec<(RobotIdx, CallHelp)>,
    failure: Option<String>,
    active: Vec<(DelegationId, Delegation)>,
    to_retire: Vec<DelegationId>,
    next_delegation: u64,
    ids: IdAllocator,
    per_condition: Vec<(Literal, u32)>,
    moves_per_goal: Vec<(Literal, u32)>,
    seen_states: Vec<(u64, u32)>,
    last_state: Option<u64>,
    outbox: Vec<PatchMsg>,
    unacked: Vec<PatchMsg>,
    events: Vec<Event>,
    stats: AlexStats,
    protect: Vec<(RobotIdx, Vec<Literal>)>,
    started: Vec<Option<(GroundAction, u64)>>,
    now: u64,
}

impl Alex {
    /// Alex's state, or `None` while answers from outside are pending (a
    /// question the reasoner has not answered yet is no state to keep).
    pub fn snapshot(&self) -> Option<AlexState> {
        if self
            .given
            .as_ref()
            .is_some_and(|g| g.pending.is_some() || !g.answers.is_empty())
        {
            return None;
        }
        let sorted = |m: &HashMap<Literal, u32>| {
            let mut v: Vec<(Literal, u32)> = m.iter().map(|(k, v)| (*k, *v)).collect();
            v.sort();
            v
        };
        let mut seen_states: Vec<(u64, u32)> = self.seen_states.iter().map(|(k, v)| (*k, *v)).collect();
        seen_states.sort();
        Some(AlexState {
            goals: self.goals.clone(),
            mirrors: self.mirrors.clone(),
            view: self.view.state().iter().collect(),
            joined: self.joined.clone(),
            lost: self.lost.clone(),
            assigned: self.assigned.clone(),
            deferred: self.deferred.clone(),
            queue: self.queue.iter().cloned().collect(),
            failure: self.failure.as_ref().map(|f| f.reason.clone()),
            active: self.active.iter().map(|(k, v)| (*k, v.clone())).collect(),
            to_retire: self.to_retire.clone(),
            next_delegation: self.next_delegation,
            ids: self.ids.clone(),
            per_condition: sorted(&self.per_condition),
            moves_per_goal: sorted(&self.moves_per_goal),
            seen_states,
            last_state: self.last_state,
            outbox: self.outbox.clone(),
            unacked: self.unacked.values().cloned().collect(),
            events: self.events.clone(),
            stats: self.stats.clone(),
            protect: self.protect.clone(),
            started: self.started.clone(),
            now: self.now,
        })
    }

    /// Takes the state of a snapshot (this Alex's planner and reasoner
    /// stay). `Err` names what does not fit this mission's team.
    pub fn restore(&mut self, s: &AlexState) -> Result<(), String> {
        let n = self.planner.domain().robots.len();
        if [s.mirrors.len(), s.joined.len(), s.lost.len(), s.assigned.len()] != [n; 4] {
            return Err(format!(
                "a snapshot of {} robots for a team of {n}",
                s.mirrors.len()
            ));
        }
        let d = self.planner.domain();
        if let Some(a) = s.view.iter().find(|a| !d.is_valid_atom(a)) {
            return Err(format!(
                "a snapshot whose view holds {a:?}, not an atom of this domain"
            ));
        }
        let mut view = d.empty_set();
        for a in &s.view {
            view.insert(a);
        }
        self.view = Belief::new(view);
        self.goals = s.goals.clone();
        self.mirrors = s.mirrors.clone();
        self.foresight.borrow_mut().uses.clear();
        self.joined = s.joined.clone();
        self.lost = s.lost.clone();
        self.assigned = s.assigned.clone();
        self.deferred = s.deferred.clone();
        self.queue = s.queue.iter().cloned().collect();
        self.failure = s.failure.clone().map(|reason| MissionFailure { reason });
        self.active = s.active.iter().cloned().collect();
        self.to_retire = s.to_retire.clone();
        self.next_delegation = s.next_delegation;
        self.ids = s.ids.clone();
        self.per_condition = s.per_condition.iter().cloned().collect();
        self.moves_per_goal = s.moves_per_goal.iter().cloned().collect();
        self.seen_states = s.seen_states.iter().cloned().collect();
        self.last_state = s.last_state;
        self.outbox = s.outbox.clone();
        self.unacked = s.unacked.iter().map(|p| (p.patch.id, p.clone())).collect();
        self.events = s.events.clone();
        self.stats = s.stats.clone();
        self.protect = s.protect.clone();
        self.started = s.started.clone();
        self.started.resize(n, None);
        self.now = s.now;
        self.given = None;
        Ok(())
    }
}

/// [`crate::protection::Foresight`] from the relaxed plans of Alex's planner
/// in one state: the costs computed once, each condition's plan once.
struct RelaxedForesight<'a> {
    planner: &'a Planner,
    state: &'a hbt_protocol::AtomSet,
    cache: &'a mut ForesightCache,
}

/// The answers of [`RelaxedForesight`] in one view. Alex asks what the
/// trees rely on after every delegation and every tick, and the view only
/// changes with the robots' reports: on the staged depot two thirds of
/// Alex's time went into asking the same relaxed plans again within a tick.
/// Not carried over by a clone (a cache, empty is always right).
#[derive(Default)]
struct ForesightCache {
    /// The view these answers are for.
    state: Option<hbt_protocol::AtomSet>,
    costs: Option<hbt_planning::Costs>,
    plans: HashMap<Literal, Vec<hbt_protocol::GroundAction>>,
    needs: HashMap<Literal, Vec<(Literal, RobotIdx)>>,
    undoes: HashMap<(Literal, Literal), bool>,
    /// The achievers of a condition that can be done from the view.
    /// (`None`: more than [`MAX_WAYS`].)
    ways: HashMap<Literal, Option<Vec<hbt_planning::Operator>>>,
    /// Per robot, what its mirror relied on at the version it had
    /// (`Alex::in_use`). A mirror replaced by another (a resync, a
    /// restore) may have the same version: those clear the cache.
    uses: Vec<Option<(u64, Vec<crate::protection::Use>)>>,
}

impl Clone for ForesightCache {
    fn clone(&self) -> Self {
        ForesightCache::default()
    }
}

impl crate::protection::Foresight for RelaxedForesight<'_> {
    fn needs(&mut self, c: &Literal) -> Vec<(Literal, RobotIdx)> {
        let (planner, state) = (self.planner, self.state);
        let cache = &mut *self.cache;
        if let Some(n) = cache.needs.get(c) {
            return n.clone();
        }
        let costs = cache.costs.get_or_insert_with(|| planner.h_add(state));
        let n = planner.relaxed_needs_by(c, state, costs);
        cache.needs.insert(*c, n.clone());
        n
    }

    /// Every way to `c` undoes `l`: each achiever of `c` (at most
    /// [`MAX_WAYS`] of them; more, and the answer is no) undoes it itself
    /// or on the relaxed plan to one of its unmet preconditions. One way
    /// that keeps `l` is enough to keep protecting it: the drone that is to
    /// land in the dog's room for it lands there, not where the dog's next
    /// step would have it fly through the door.
    fn undoes_on_way(&mut self, c: &Literal, l: &Literal) -> bool {
        let (planner, state) = (self.planner, self.state);
        let cache = &mut *self.cache;
        if let Some(&u) = cache.undoes.get(&(*c, *l)) {
            return u;
        }
        let costs = cache.costs.get_or_insert_with(|| planner.h_add(state));
        // The ways to `c` are the same whatever `l` is asked about; past
        // MAX_WAYS the rest are not valued (the answer is no): an idle robot
        // more that could also achieve `c` costs nothing here.
        let ways = cache.ways.entry(*c).or_insert_with(|| {
            let mut ways = Vec::new();
            let mut more = false;
            planner.for_each_operator_making(c, &mut |op| {
                if planner.op_cost(&op, state, costs) < hbt_planning::INF {
                    if ways.len() == MAX_WAYS {
                        more = true;
                        return false;
                    }
                    ways.push(op);
                }
                true
            });
            (!more).then_some(ways)
        });
        let Some(ways) = ways else {
            cache.undoes.insert((*c, *l), false);
            return false;
        };
        let u = !ways.is_empty()
            && ways.iter().all(|op| {
                op.effects.contains(&l.negated())
                    || op.pre.iter().filter(|p| !holds(state, p)).any(|p| {
                        cache
                            .plans
                            .entry(*p)
                            .or_insert_with(|| planner.relaxed_plan_actions(p, state, costs))
                            .iter()
                            .any(|a| {
                                planner.domain().action_may_ever_undo(a, l)
                                    && a.undoes(planner.domain(), state, l)
                            })
                    })
            });
        cache.undoes.insert((*c, *l), u);
        u
    }
}

/// The most achievers [`RelaxedForesight::undoes_on_way`] looks through.
const MAX_WAYS: usize = 32;

/// The things the robots' unmet goals name: per thing, the one robot
/// whose goals name it, or `None` where several robots' do.
type GoalThings = HashMap<hbt_protocol::ObjId, Option<usize>>;

fn goal_things(assigned: &[Vec<(Literal, u32)>], state: &hbt_protocol::AtomSet) -> GoalThings {
    let mut out: GoalThings = HashMap::new();
    for (r, goals) in assigned.iter().enumerate() {
        for (g, _) in goals.iter().filter(|(g, _)| !holds(state, g)) {
            for &o in g.atom.args.iter().filter(|o| **o != hbt_protocol::ObjId::NONE) {
                out.entry(o)
                    .and_modify(|w| {
                        if *w != Some(r) {
                            *w = None;
                        }
                    })
                    .or_insert(Some(r));
            }
        }
    }
    out
}

/// `uses` of robot `r`'s tree with what the branch of its next goal relies
/// on, where that names a thing another robot's own goal names: two
/// robots' goals on one thing (the manipulator is to switch the alarm on
/// where it stands, next; the dog is to carry it to the table) go in the
/// order the first robot's tree has them, instead of the dog carrying the
/// alarm off and the two passing it to and fro. Not what merely another
/// robot could fetch: that held back the very help Alex offers.
fn with_next_goal(
    things: &GoalThings,
    r: usize,
    tree: &Tree,
    state: &hbt_protocol::AtomSet,
    mut uses: Vec<crate::protection::Use>,
) -> Vec<crate::protection::Use> {
    let named_by_another = |o: &hbt_protocol::ObjId| things.get(o).is_some_and(|w| *w != Some(r));
    for u in crate::protection::next_goal_in_use(tree, state) {
        if !uses.contains(&u) && u.0.atom.args.iter().any(named_by_another) {
            uses.push(u);
        }
    }
    uses
}
