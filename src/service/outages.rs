//! Store failures that repeat (every worker's claim each second, every maintenance
//! round's heartbeats while the disk is full or the database is away) logged as
//! outages: a warning when one starts, a reminder with the count at most every
//! [`REMIND_EVERY`] while it lasts, and one line when it ends.

use std::collections::HashMap;
use std::fmt::Display;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a lasting outage is logged again.
pub const REMIND_EVERY: Duration = Duration::from_secs(30);

/// The operations of this node that fail and are retried, each logged as its outages.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Operation {
    Claim,
    Heartbeat,
    Requeue,
    Evict,
    Register,
}

impl Operation {
    /// What the node cannot do, for "cannot ..." and "can ... again".
    fn doing(self) -> &'static str {
        match self {
            Operation::Claim => "claim jobs",
            Operation::Heartbeat => "extend this node's leases",
            Operation::Requeue => "requeue expired jobs",
            Operation::Evict => "forget old jobs",
            Operation::Register => "refresh this node's registration",
        }
    }
}

struct Outage {
    since: Instant,
    failures: u64,
    last_logged: Instant,
}

/// What to log for one failure or success.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Note {
    /// The first failure of an outage.
    Started,
    /// A reminder: `failures` so far, over `lasting`.
    Lasting { failures: u64, lasting: Duration },
    /// The first success after an outage of `failures` over `lasted`.
    Ended { failures: u64, lasted: Duration },
}

#[derive(Default)]
pub struct Outages {
    open: Mutex<HashMap<Operation, Outage>>,
}

impl Outages {
    /// Records a failure of `op`, logging it if it starts an outage or a reminder is due.
    pub fn failed(&self, op: Operation, error: &dyn Display) {
        match self.failure_at(op, Instant::now()) {
            Some(Note::Started) => tracing::warn!("cannot {}: {error}", op.doing()),
            Some(Note::Lasting { failures, lasting }) => {
                tracing::warn!(failures, seconds = lasting.as_secs(), "still cannot {}: {error}", op.doing())
            }
            Some(Note::Ended { .. }) | None => {}
        }
    }

    /// Records a success of `op`, logging the end of its outage if there was one.
    pub fn succeeded(&self, op: Operation) {
        if let Some(Note::Ended { failures, lasted }) = self.success_at(op, Instant::now()) {
            tracing::info!(failures, seconds = lasted.as_secs(), "can {} again", op.doing());
        }
    }

    /// The note a failure at `now` takes, if any.
    pub fn failure_at(&self, op: Operation, now: Instant) -> Option<Note> {
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        let Some(outage) = open.get_mut(&op) else {
            open.insert(op, Outage { since: now, failures: 1, last_logged: now });
            return Some(Note::Started);
        };
        outage.failures += 1;
        if now.saturating_duration_since(outage.last_logged) < REMIND_EVERY {
            return None;
        }
        outage.last_logged = now;
        Some(Note::Lasting { failures: outage.failures, lasting: now.saturating_duration_since(outage.since) })
    }

    /// The note a success at `now` takes, if any.
    pub fn success_at(&self, op: Operation, now: Instant) -> Option<Note> {
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        let outage = open.remove(&op)?;
        Some(Note::Ended { failures: outage.failures, lasted: now.saturating_duration_since(outage.since) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outage_of_two_failures_a_second_for_90_seconds_takes_four_lines() {
        let outages = Outages::default();
        let start = Instant::now();
        let mut notes = Vec::new();
        for k in 0..176u64 {
            let at = start + Duration::from_millis(k * 90_000 / 176);
            notes.extend(outages.failure_at(Operation::Claim, at));
        }
        notes.extend(outages.success_at(Operation::Claim, start + Duration::from_secs(90)));
        // Started, reminders at 30 s and 60 s, ended.
        assert_eq!(notes.len(), 4, "{notes:?}");
        assert_eq!(notes[0], Note::Started);
        assert!(matches!(notes[1], Note::Lasting { failures: 60, lasting } if lasting >= REMIND_EVERY), "{notes:?}");
        assert!(matches!(notes[3], Note::Ended { failures: 176, .. }), "{notes:?}");
        assert_eq!(outages.success_at(Operation::Claim, start), None, "recovery is logged once");
    }

    #[test]
    fn operations_have_outages_of_their_own() {
        let outages = Outages::default();
        let now = Instant::now();
        assert_eq!(outages.failure_at(Operation::Heartbeat, now), Some(Note::Started));
        assert_eq!(outages.failure_at(Operation::Evict, now), Some(Note::Started));
        assert_eq!(outages.failure_at(Operation::Heartbeat, now), None);
        assert!(outages.success_at(Operation::Evict, now).is_some());
        assert_eq!(outages.failure_at(Operation::Evict, now), Some(Note::Started), "a new outage");
    }
}
