//! The shared language of hbt: the domain model (objects, predicates, atoms,
//! action schemas), the behavior tree as data, tree patches, wire messages and
//! their codec. The relaxed-planning estimates that the agent and Alex both
//! use are the `hbt-planning` crate's. Pure: no I/O beyond reading the files
//! it is asked to load.

pub mod action;
pub mod atom;
pub mod belief;
pub mod codec;
pub mod domain;
pub mod event;
pub mod exec;
pub mod keys;
pub mod load;
pub mod message;
pub mod note;
pub mod patch;
pub mod presence;
pub mod render;
pub mod sample;
pub mod scenario;
pub mod state;
pub mod symbols;
pub mod tree;
pub mod validate;

pub use action::{ActionSchema, GroundAction};
pub use atom::{Atom, Literal};
pub use domain::Domain;
pub use event::Event;
pub use message::Status;
pub use patch::{Patch, PatchError, PatchId, PatchOp};
pub use scenario::Scenario;
pub use state::AtomSet;
pub use symbols::{ObjId, PredId, RobotIdx, TypeId};
pub use tree::{NodeId, NodeKind, Subtree, Tree};
