//! Interned identifiers. Every process loads the same scenario files and interns
//! names in file order, so these small integers mean the same thing everywhere.

use serde::{Deserialize, Serialize};
use std::fmt;

/// An object of the scenario (robots, places and items are all objects).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ObjId(pub u16);

impl ObjId {
    /// Filler for the unused argument slots of an atom whose predicate has fewer
    /// than [`crate::atom::MAX_ARITY`] parameters.
    pub const NONE: ObjId = ObjId(u16::MAX);
}

/// A predicate of the domain.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct PredId(pub u16);

/// A type tag. Objects carry a set of tags; a parameter of type `t` accepts every
/// object tagged `t` (no hierarchy: tags are simpler and cover what PDDL's
/// `either` types would).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TypeId(pub u8);

/// A robot of the team, by its position in the scenario's `[[robot]]` list.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct RobotIdx(pub u16);

impl RobotIdx {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl fmt::Display for RobotIdx {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "robot#{}", self.0)
    }
}
