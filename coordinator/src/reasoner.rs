//! The reasoner trait: who achieves a failed condition, with which action.
//! The symbolic reasoner is the default; an LLM reasoner plugs in here too.

use hbt_protocol::{AtomSet, GroundAction, Literal, RobotIdx};

/// A question for the reasoner.
#[derive(Clone, Debug)]
pub struct AssignRequest<'a> {
    pub condition: Literal,
    /// The robot that failed on the condition; `None` at task initialization.
    pub requester: Option<RobotIdx>,
    /// Conditions the requester is achieving above this one: an achiever must
    /// not need one of them undone.
    pub ancestors: &'a [Literal],
    /// Alex's shared view of the world (every robot's observations merged).
    pub view: &'a AtomSet,
    /// Per robot, the estimated ticks of work it has queued (its goals not
    /// yet achieved and the conditions it is achieving for others): a helper
    /// is chosen by when it would finish, not by its cost alone.
    pub load: &'a [u32],
    /// Per robot, whether it is there to help (has joined and was not lost);
    /// empty: every robot is.
    pub alive: &'a [bool],
    /// Conditions the robots' trees rely on now (`crate::protection`): an
    /// achiever that would undo one is a worse choice.
    pub protected: &'a [Literal],
}

/// The answer: a robot and a grounded action whose effects contain the condition.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Assignment {
    pub robot: RobotIdx,
    pub action: GroundAction,
    /// The action's preconditions, in the order the subtree should check them.
    pub pre: Vec<Literal>,
    /// The robot's estimated cost of achieving the condition (its load not
    /// included).
    pub cost: u32,
    /// Why this robot, in words, for the log and the viewer.
    pub reason: String,
}

/// No robot of the team can achieve the condition; `why` says what is missing.
/// `gave_up`: not an impossible task but a reasoner that gave no answer it
/// may use (an LLM with `--llm-fallback fail`): the mission says so.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error, serde::Serialize, serde::Deserialize)]
#[error("{why}")]
pub struct NoAchiever {
    pub why: String,
    #[serde(default)]
    pub gave_up: bool,
}

/// Send: a reasoner that waits on a model is asked on a thread of the
/// driver's, not Alex's (see [`SharedReasoner`]).
pub trait Reasoner: Send {
    fn name(&self) -> &str;
    fn assign(&mut self, req: &AssignRequest<'_>) -> Result<Assignment, NoAchiever>;
    /// Task initialization: which robot takes the goal `req.condition`,
    /// and at what estimated cost, given every robot's estimate of it
    /// (`estimates`, INF where it cannot; see `crate::allocation`) and
    /// their loads so far (`req.load`). By default the reasoner is asked as
    /// for a failure node.
    fn choose_for_goal(
        &mut self,
        req: &AssignRequest<'_>,
        estimates: &[u32],
    ) -> Result<(RobotIdx, u32), NoAchiever> {
        let _ = estimates;
        self.assign(req).map(|a| (a.robot, a.cost))
    }
    /// Whether the answers follow from the question alone (the same
    /// question in the same view, the same answer): they need no journal.
    fn deterministic(&self) -> bool {
        false
    }
    /// The LLM's counters, for reasoners that use one.
    fn llm_stats(&self) -> Option<crate::llm::LlmStats> {
        None
    }
}

/// A reasoner's answer, as a journal keeps it.
pub type Answer = Result<Assignment, NoAchiever>;

/// A question for the reasoner that owns what it asks about: what Alex's
/// node hands its driver when the reasoner takes its time (an LLM), so that
/// the answer comes back as an input and Alex never waits on a call.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Question {
    pub condition: Literal,
    pub requester: Option<RobotIdx>,
    pub ancestors: Vec<Literal>,
    pub view: AtomSet,
    pub load: Vec<u32>,
    pub alive: Vec<bool>,
    pub protected: Vec<Literal>,
}

impl Question {
    pub fn of(req: &AssignRequest<'_>) -> Question {
        Question {
            condition: req.condition,
            requester: req.requester,
            ancestors: req.ancestors.to_vec(),
            view: req.view.clone(),
            load: req.load.to_vec(),
            alive: req.alive.to_vec(),
            protected: req.protected.to_vec(),
        }
    }

    pub fn request(&self) -> AssignRequest<'_> {
        AssignRequest {
            condition: self.condition,
            requester: self.requester,
            ancestors: &self.ancestors,
            view: &self.view,
            load: &self.load,
            alive: &self.alive,
            protected: &self.protected,
        }
    }
}

/// A reasoner behind a lock: Alex asks it in its own calls, and a driver
/// asks it on a thread of its own ([`AskJob`]) while Alex goes on. Cloning
/// shares the reasoner.
#[derive(Clone)]
pub struct SharedReasoner {
    name: String,
    deterministic: bool,
    inner: std::sync::Arc<std::sync::Mutex<Box<dyn Reasoner>>>,
}

impl SharedReasoner {
    pub fn new(inner: Box<dyn Reasoner>) -> SharedReasoner {
        SharedReasoner {
            name: inner.name().to_string(),
            deterministic: inner.deterministic(),
            inner: std::sync::Arc::new(std::sync::Mutex::new(inner)),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether its answers follow from the question alone (then it answers
    /// at once: the symbolic reasoner).
    pub fn deterministic(&self) -> bool {
        self.deterministic
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Box<dyn Reasoner>> {
        // A reasoner that panicked mid-answer left nothing half-done that
        // the next question depends on: go on with it.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn assign(&self, req: &AssignRequest<'_>) -> Answer {
        self.lock().assign(req)
    }

    pub fn choose_for_goal(
        &self,
        req: &AssignRequest<'_>,
        estimates: &[u32],
    ) -> Result<(RobotIdx, u32), NoAchiever> {
        self.lock().choose_for_goal(req, estimates)
    }

    pub fn llm_stats(&self) -> Option<crate::llm::LlmStats> {
        self.lock().llm_stats()
    }

    /// The job of answering `question`, for a driver to run where it may wait.
    pub fn job(&self, question: Question) -> AskJob {
        AskJob {
            reasoner: self.clone(),
            question,
        }
    }
}

impl std::fmt::Debug for SharedReasoner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SharedReasoner({})", self.name)
    }
}

/// One question for the reasoner with the reasoner to ask: the driver runs
/// it (in one process at once; over Zenoh on a blocking thread) and hands
/// the answer to `AlexNode::handle_answer`.
#[derive(Debug)]
pub struct AskJob {
    reasoner: SharedReasoner,
    pub question: Question,
}

impl AskJob {
    pub fn run(self) -> Answer {
        self.reasoner.assign(&self.question.request())
    }
}

/// Wraps a reasoner so that its answers can be journaled and given back in
/// the same order after a restart: Alex rebuilt from its journal asks the
/// same questions in the same order, and must get the same answers even from
/// an LLM (which might answer differently the second time), so that its
/// copies of the trees match the robots' trees. Once the recorded answers
/// are used up, the inner reasoner answers (and those answers are recorded).
/// The reasoner of a replay whose every answer is recorded (a journal's
/// compaction): asked, it has no answer, and the compaction is given up.
pub struct Unrecorded;

impl Reasoner for Unrecorded {
    fn name(&self) -> &str {
        "unrecorded"
    }

    fn assign(&mut self, _: &AssignRequest<'_>) -> Result<Assignment, NoAchiever> {
        Err(NoAchiever {
            why: "no answer recorded in the journal".into(),
            gave_up: false,
        })
    }
}

pub struct JournaledReasoner {
    inner: Box<dyn Reasoner>,
    replay: std::collections::VecDeque<Answer>,
    fresh: std::sync::Arc<std::sync::Mutex<Vec<Answer>>>,
}

impl JournaledReasoner {
    /// `replay`: answers from the journal. The returned handle holds the new
    /// answers, to be drained into the journal.
    pub fn new(
        inner: Box<dyn Reasoner>,
        replay: Vec<Answer>,
    ) -> (JournaledReasoner, std::sync::Arc<std::sync::Mutex<Vec<Answer>>>) {
        let fresh = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let r = JournaledReasoner {
            inner,
            replay: replay.into(),
            fresh: fresh.clone(),
        };
        (r, fresh)
    }
}

impl Reasoner for JournaledReasoner {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn assign(&mut self, req: &AssignRequest<'_>) -> Result<Assignment, NoAchiever> {
        if let Some(a) = self.replay.pop_front() {
            return a;
        }
        let a = self.inner.assign(req);
        self.fresh.lock().expect("answers").push(a.clone());
        a
    }

    fn choose_for_goal(
        &mut self,
        req: &AssignRequest<'_>,
        estimates: &[u32],
    ) -> Result<(RobotIdx, u32), NoAchiever> {
        if self.inner.deterministic() {
            return self.inner.choose_for_goal(req, estimates);
        }
        self.assign(req).map(|a| (a.robot, a.cost))
    }

    fn deterministic(&self) -> bool {
        self.inner.deterministic()
    }

    fn llm_stats(&self) -> Option<crate::llm::LlmStats> {
        self.inner.llm_stats()
    }
}
