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
    /// Active delegations per robot: how busy each one is.
    pub busy: &'a [u32],
    /// Per robot, whether it is there to help (has joined and was not lost);
    /// empty: every robot is.
    pub alive: &'a [bool],
    /// Conditions the robots' trees rely on now (`crate::protection`): an
    /// achiever that would undo one is a worse choice.
    pub protected: &'a [Literal],
}

/// The answer: a robot and a grounded action whose effects contain the condition.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Assignment {
    pub robot: RobotIdx,
    pub action: GroundAction,
    /// The action's preconditions, in the order the subtree should check them.
    pub pre: Vec<Literal>,
    pub cost: u32,
    /// Why this robot, in words, for the log and the viewer.
    pub reason: String,
}

/// No robot of the team can achieve the condition; `why` says what is missing.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{why}")]
pub struct NoAchiever {
    pub why: String,
}

pub trait Reasoner {
    fn name(&self) -> &str;
    fn assign(&mut self, req: &AssignRequest<'_>) -> Result<Assignment, NoAchiever>;
    /// The LLM's counters, for reasoners that use one.
    fn llm_stats(&self) -> Option<crate::llm::LlmStats> {
        None
    }
}
