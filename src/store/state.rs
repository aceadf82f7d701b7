//! The job state machine: every job-state transition, as one pure function. Handlers
//! and workers never set a status: the store turns their calls into an [`Event`] and
//! applies what [`transition`] returns, inside the transaction that changes the job.
//!
//! ```text
//!   queued --claim--> running --finish(succeeded | failed | canceled)--> terminal
//!   queued --cancel--> canceled           running --cancel--> running (solver told to stop)
//!   running --requeue--> queued (its worker was lost: shutdown, crash, expired lease)
//! ```

/// A job's status; [`Status::as_str`] is its name in the database and on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Status {
    Queued,
    Running,
    Succeeded,
    Failed,
    Canceled,
}

impl Status {
    pub const ALL: [Status; 5] = [Status::Queued, Status::Running, Status::Succeeded, Status::Failed, Status::Canceled];

    pub fn is_terminal(self) -> bool {
        matches!(self, Status::Succeeded | Status::Failed | Status::Canceled)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Status::Queued => "queued",
            Status::Running => "running",
            Status::Succeeded => "succeeded",
            Status::Failed => "failed",
            Status::Canceled => "canceled",
        }
    }

    pub fn parse(s: &str) -> Option<Status> {
        Status::ALL.into_iter().find(|st| st.as_str() == s)
    }
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Succeeded,
    Failed,
    Canceled,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// A worker takes the job.
    Claim,
    /// The worker is done with it.
    Finish(Outcome),
    /// A client asked to cancel.
    Cancel,
    /// The worker was lost before finishing; the job goes back to the queue.
    Requeue,
}

/// What the store must do besides setting the new status.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Effect {
    None,
    /// Leave the queue.
    Dequeue,
    /// Tell the running solve to stop at its next shot.
    StopSolve,
    /// Join the queue.
    Enqueue,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TransitionError {
    #[error("the job has already finished ({0:?})")]
    Finished(Status),
    #[error("a job that is {from:?} cannot take the event {event:?}")]
    Invalid { from: Status, event: Event },
}

/// The state after `event` in state `from`, and the effect to carry out.
pub fn transition(from: Status, event: Event) -> Result<(Status, Effect), TransitionError> {
    use Status::*;
    match (from, event) {
        (Queued, Event::Claim) => Ok((Running, Effect::None)),
        (Queued, Event::Cancel) => Ok((Canceled, Effect::Dequeue)),
        (Running, Event::Cancel) => Ok((Running, Effect::StopSolve)),
        (Running, Event::Finish(Outcome::Succeeded)) => Ok((Succeeded, Effect::None)),
        (Running, Event::Finish(Outcome::Failed)) => Ok((Failed, Effect::None)),
        (Running, Event::Finish(Outcome::Canceled)) => Ok((Canceled, Effect::None)),
        (Running, Event::Requeue) => Ok((Queued, Effect::Enqueue)),
        // Cancelling twice is not an error: cancel is idempotent.
        (Canceled, Event::Cancel) => Ok((Canceled, Effect::None)),
        (Succeeded | Failed, Event::Cancel) => Err(TransitionError::Finished(from)),
        (from, event) => Err(TransitionError::Invalid { from, event }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EVENTS: [Event; 6] = [
        Event::Claim,
        Event::Finish(Outcome::Succeeded),
        Event::Finish(Outcome::Failed),
        Event::Finish(Outcome::Canceled),
        Event::Cancel,
        Event::Requeue,
    ];

    /// The whole table: every state against every event.
    #[test]
    fn every_state_and_event() {
        use Status::*;
        let expected = |from: Status, event: Event| -> Option<(Status, Effect)> {
            Some(match (from, event) {
                (Queued, Event::Claim) => (Running, Effect::None),
                (Queued, Event::Cancel) => (Canceled, Effect::Dequeue),
                (Running, Event::Cancel) => (Running, Effect::StopSolve),
                (Running, Event::Finish(Outcome::Succeeded)) => (Succeeded, Effect::None),
                (Running, Event::Finish(Outcome::Failed)) => (Failed, Effect::None),
                (Running, Event::Finish(Outcome::Canceled)) => (Canceled, Effect::None),
                (Running, Event::Requeue) => (Queued, Effect::Enqueue),
                (Canceled, Event::Cancel) => (Canceled, Effect::None),
                _ => return None,
            })
        };
        let mut allowed = 0;
        for from in Status::ALL {
            for event in EVENTS {
                let got = transition(from, event);
                assert_eq!(got.ok(), expected(from, event), "{from:?} + {event:?}");
                allowed += usize::from(got.is_ok());
            }
        }
        assert_eq!(allowed, 8);
    }

    #[test]
    fn terminal_states_never_change() {
        for from in Status::ALL.into_iter().filter(|s| s.is_terminal()) {
            for event in EVENTS {
                if let Ok((to, _)) = transition(from, event) {
                    assert_eq!(to, from, "{from:?} + {event:?}");
                }
            }
        }
    }

    #[test]
    fn cancelling_a_finished_job_says_so() {
        assert_eq!(transition(Status::Succeeded, Event::Cancel), Err(TransitionError::Finished(Status::Succeeded)));
    }

    #[test]
    fn status_names_round_trip() {
        for s in Status::ALL {
            assert_eq!(Status::parse(s.as_str()), Some(s));
        }
        assert_eq!(Status::parse("done"), None);
    }
}
