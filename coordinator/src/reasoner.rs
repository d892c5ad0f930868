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
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error, serde::Serialize, serde::Deserialize)]
#[error("{why}")]
pub struct NoAchiever {
    pub why: String,
}

pub trait Reasoner {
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

/// Wraps a reasoner so that its answers can be journaled and given back in
/// the same order after a restart: Alex rebuilt from its journal asks the
/// same questions in the same order, and must get the same answers even from
/// an LLM (which might answer differently the second time), so that its
/// copies of the trees match the robots' trees. Once the recorded answers
/// are used up, the inner reasoner answers (and those answers are recorded).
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
