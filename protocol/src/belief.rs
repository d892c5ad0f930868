//! What a robot (or Alex) believes of the world: the static facts, plus the last
//! observed truth of every dynamic atom. Atoms about objects it cannot see now
//! keep their last known value, so a closed fridge does not make the apple in it
//! vanish from the robot's mind.

use crate::atom::Atom;
use crate::domain::Domain;
use crate::message::Observation;
use crate::state::AtomSet;

#[derive(Clone, Debug)]
pub struct Belief {
    known: AtomSet,
}

impl Belief {
    /// Starts from the static facts alone.
    pub fn new(statics: AtomSet) -> Belief {
        Belief { known: statics }
    }

    /// Takes in an observation: every dynamic atom about visible objects is
    /// replaced by what was observed.
    pub fn update(&mut self, domain: &Domain, obs: &Observation) {
        let mut visible = vec![false; domain.objects.len()];
        for o in &obs.visible {
            if let Some(v) = visible.get_mut(o.0 as usize) {
                *v = true;
            }
        }
        let seen = |a: &Atom| {
            a.used_args()
                .all(|o| visible.get(o.0 as usize).copied().unwrap_or(false))
        };
        let stale: Vec<Atom> = self
            .known
            .iter()
            .filter(|a| !domain.is_static(a.pred) && seen(a))
            .collect();
        for a in &stale {
            self.known.remove(a);
        }
        for a in &obs.atoms {
            if domain.is_valid_atom(a) && !domain.is_static(a.pred) {
                self.known.insert(a);
            }
        }
    }

    /// Takes in what a robot perceived: each dynamic atom as it was seen.
    pub fn perceive(&mut self, domain: &Domain, atoms: &[(Atom, bool)]) {
        for (a, holds) in atoms {
            if !domain.is_valid_atom(a) || domain.is_static(a.pred) {
                continue;
            }
            if *holds {
                self.known.insert(a);
            } else {
                self.known.remove(a);
            }
        }
    }

    pub fn state(&self) -> &AtomSet {
        &self.known
    }
}
