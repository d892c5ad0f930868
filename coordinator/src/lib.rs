//! Alex, the coordinator of hbt: task initialization, the failure queue, the
//! reasoners (symbolic by default), delegated extension and tree mirrors.

pub mod alex;
pub mod allocation;
pub mod journal;
pub mod llm;
pub mod node;
pub mod offering;
pub mod ordering;
pub mod protection;
pub mod reasoner;
pub mod remainder;
pub mod sequencing;
pub mod stacking;
pub mod symbolic;

pub use alex::{Alex, AlexStats, MissionFailure};
pub use reasoner::{
    Answer, AskJob, AssignRequest, Assignment, JournaledReasoner, NoAchiever, Question, Reasoner,
    SharedReasoner,
};
pub use symbolic::SymbolicReasoner;
