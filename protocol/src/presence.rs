//! What Alex and the robots know of the sim from its liveliness token, without
//! I/O: gone since when (after it was seen once), so that a wait ends at most
//! the grace period after the sim went. Both roles' nodes hold one.

use std::time::{Duration, Instant};

#[derive(Debug, Default)]
pub struct SimWatch {
    seen: bool,
    gone_since: Option<Instant>,
}

/// A change [`SimWatch::on_presence`] saw.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimChange {
    Went,
    Back,
}

impl SimWatch {
    /// Takes one liveliness change of the sim's token (`up`: it appeared).
    pub fn on_presence(&mut self, up: bool, now: Instant) -> Option<SimChange> {
        if up {
            self.seen = true;
            self.gone_since.take().map(|_| SimChange::Back)
        } else if self.seen && self.gone_since.is_none() {
            self.gone_since = Some(now);
            Some(SimChange::Went)
        } else {
            None
        }
    }

    /// `deadline`, or earlier: the end of the grace period if the sim is gone.
    pub fn until(&self, deadline: Instant, grace: Duration) -> Instant {
        self.gone_since.map_or(deadline, |t| deadline.min(t + grace))
    }

    /// Whether the sim has been gone for the whole grace period at `now`.
    pub fn grace_over(&self, now: Instant, grace: Duration) -> bool {
        self.gone_since.is_some_and(|t| now >= t + grace)
    }

    /// Why a wait that ended at [`Self::until`] failed, if the sim is gone.
    pub fn gone(&self, grace: Duration) -> Option<String> {
        self.gone_since.map(|_| {
            format!(
                "the sim has been gone for {grace:?} (its liveliness token went: the sim died or the link to it broke)"
            )
        })
    }
}

/// The note of a sim that went, for `role`.
pub fn sim_went_note(role: &str, grace: Duration) -> crate::note::Note {
    crate::note::Note::new(
        crate::note::NoteKind::SimGone,
        format!("{role}: the sim's liveliness token is gone; waiting up to {grace:?} for it"),
    )
}
