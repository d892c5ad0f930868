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
    /// The dynamic atoms of `known`, each once, in no order (`None` until
    /// the first update lists them): an observation replaces these, and
    /// reading them from the list, not from the whole bitset, keeps a
    /// thousand robots' updates to the atoms that hold.
    dynamic: Option<Vec<Atom>>,
}

impl Belief {
    /// Starts from the static facts alone.
    pub fn new(statics: AtomSet) -> Belief {
        Belief {
            known: statics,
            dynamic: None,
        }
    }

    fn dynamic(&mut self, domain: &Domain) -> &mut Vec<Atom> {
        let known = &self.known;
        self.dynamic
            .get_or_insert_with(|| known.iter().filter(|a| !domain.is_static(a.pred)).collect())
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
        let mut listed = std::mem::take(self.dynamic(domain));
        listed.retain(|a| {
            let stale = seen(a);
            if stale {
                self.known.remove(a);
            }
            !stale
        });
        for a in &obs.atoms {
            if domain.is_valid_atom(a) && !domain.is_static(a.pred) && !self.known.contains(a) {
                self.known.insert(a);
                listed.push(*a);
            }
        }
        self.dynamic = Some(listed);
    }

    /// Takes in what a robot perceived: each dynamic atom as it was seen.
    pub fn perceive(&mut self, domain: &Domain, atoms: &[(Atom, bool)]) {
        for (a, holds) in atoms {
            if !domain.is_valid_atom(a) || domain.is_static(a.pred) {
                continue;
            }
            if *holds == self.known.contains(a) {
                continue;
            }
            let listed = self.dynamic(domain);
            if *holds {
                listed.push(*a);
                self.known.insert(a);
            } else {
                listed.retain(|x| x != a);
                self.known.remove(a);
            }
        }
    }

    pub fn state(&self) -> &AtomSet {
        &self.known
    }
}
