//! The launcher's one stream of its children's lines, in tick order.
//!
//! Each child's output comes through a pipe of its own, read by a task of
//! its own, so lines of different processes reach the terminal in whatever
//! order the pipes and the scheduler give (Alex's `[t=7]` before the sim's
//! `[t=5]`). Every line is held for [`HOLD`] and lines are let out by tick:
//! a line's tick is the one it names (`[t=5]`, `tick 5:`), or for a line
//! that names none the latest tick any line named when it came (such lines
//! are about the present: "the mission succeeded", "sent 17 messages").
//! Lines of one tick keep the order they came in. A line that waits behind
//! a younger one of an earlier tick goes after twice the hold anyway.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How long a line waits for lines of earlier ticks from other processes.
pub const HOLD: Duration = Duration::from_millis(150);

/// The tick a line names, if it names one: `[t=N]` or `tick N` (not
/// `ticks`).
pub fn tick_of(line: &str) -> Option<u64> {
    let number = |s: &str| {
        let digits: String = s.chars().take_while(char::is_ascii_digit).collect();
        digits.parse().ok()
    };
    if let Some(i) = line.find("[t=") {
        return number(&line[i + 3..]);
    }
    let mut rest = line;
    while let Some(i) = rest.find("tick ") {
        if let Some(t) = number(&rest[i + 5..]) {
            return Some(t);
        }
        rest = &rest[i + 5..];
    }
    None
}

/// Lines held for their turn (sans-IO: the driver gives the time).
#[derive(Default)]
pub struct TickOrder {
    /// (tick, arrival number) -> (arrival time, text).
    held: BTreeMap<(u64, u64), (Instant, String)>,
    /// The latest tick a line named.
    latest: u64,
    arrivals: u64,
}

impl TickOrder {
    /// A line of process `label`, as it came at `now`.
    pub fn push(&mut self, text: String, now: Instant) {
        let tick = match tick_of(&text) {
            Some(t) => {
                self.latest = self.latest.max(t);
                t
            }
            None => self.latest,
        };
        self.arrivals += 1;
        self.held.insert((tick, self.arrivals), (now, text));
    }

    /// The lines whose turn has come at `now`, in order: from the earliest
    /// tick on, each once it has waited [`HOLD`] (a young line of an
    /// earlier tick holds back the older ones of later ticks behind it).
    pub fn ready(&mut self, now: Instant) -> Vec<String> {
        let mut out = Vec::new();
        while let Some((&key, (first, _))) = self.held.first_key_value() {
            if now.duration_since(*first) < HOLD {
                // Waited long enough behind it: the others go anyway.
                let oldest = self.held.values().map(|(t, _)| *t).min();
                if oldest.is_none_or(|t| now.duration_since(t) < HOLD * 2) {
                    break;
                }
            }
            if let Some((_, text)) = self.held.remove(&key) {
                out.push(text);
            }
        }
        out
    }

    /// Every line still held, in order (the stream's end).
    pub fn drain(&mut self) -> Vec<String> {
        std::mem::take(&mut self.held)
            .into_values()
            .map(|(_, t)| t)
            .collect()
    }

    /// When the next line's turn comes, if a line is held: the first
    /// one's hold ends, or the oldest one has waited twice the hold.
    pub fn next_due(&self) -> Option<Instant> {
        let (first, _) = self.held.values().next()?;
        let oldest = self.held.values().map(|(t, _)| *t).min()?;
        Some((*first + HOLD).min(oldest + HOLD * 2))
    }
}

/// The printer of the launcher's stream: lines go in on the channel it
/// returns and come out on stdout in tick order; the task ends (having
/// printed every line) once every sender is dropped.
pub fn printer() -> (
    tokio::sync::mpsc::UnboundedSender<String>,
    tokio::task::JoinHandle<()>,
) {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<String>();
    let task = tokio::spawn(async move {
        let mut order = TickOrder::default();
        loop {
            let due = order.next_due();
            let wait = async {
                match due {
                    Some(t) => tokio::time::sleep_until(tokio::time::Instant::from_std(t)).await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                line = rx.recv() => match line {
                    Some(text) => order.push(text, Instant::now()),
                    None => break,
                },
                _ = wait => {}
            }
            for l in order.ready(Instant::now()) {
                println!("{l}");
            }
        }
        for l in order.drain() {
            println!("{l}");
        }
    });
    (tx, task)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tick_a_line_names() {
        assert_eq!(tick_of("    alex | [t=7] alex: delegated"), Some(7));
        assert_eq!(tick_of("sim: tick 4: rover's liveliness token is gone"), Some(4));
        assert_eq!(tick_of("sim: 6 ticks in 39.7 ms"), None);
        assert_eq!(tick_of("every goal condition holds after 6 ticks"), None);
        assert_eq!(tick_of("sent 17 messages"), None);
    }

    #[test]
    fn lines_come_out_by_tick_and_in_order_within_a_tick() {
        let t0 = Instant::now();
        let mut o = TickOrder::default();
        let at = |ms| t0 + Duration::from_millis(ms);
        o.push("[t=5] start x".into(), at(0));
        o.push("sim: a note after tick 5's start".into(), at(1));
        o.push("[t=7] alex: a".into(), at(2));
        o.push("[t=5] done x".into(), at(10));
        o.push("arm: sent 17 messages".into(), at(11));
        assert!(o.ready(at(20)).is_empty(), "held");
        let out = o.ready(at(20) + HOLD);
        assert_eq!(
            out,
            vec![
                "[t=5] start x",
                "sim: a note after tick 5's start",
                "[t=5] done x",
                "[t=7] alex: a",
                "arm: sent 17 messages"
            ]
        );
        assert!(o.drain().is_empty());
    }

    #[test]
    fn a_young_line_of_an_earlier_tick_holds_the_later_ones_back_only_so_long() {
        let t0 = Instant::now();
        let mut o = TickOrder::default();
        o.push("[t=9] late tick".into(), t0);
        o.push("[t=3] early tick".into(), t0 + HOLD);
        assert!(o.ready(t0 + HOLD + Duration::from_millis(1)).is_empty());
        // The old line has waited twice the hold: out it goes, in order.
        assert_eq!(
            o.ready(t0 + HOLD * 2),
            vec!["[t=3] early tick", "[t=9] late tick"]
        );
    }
}
