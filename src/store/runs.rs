//! Which run of a job may end it, and what becomes of a run that was lost: the rules
//! every backend applies inside its transactions, apart from its SQL.

use super::state::{transition, Event, Outcome, Status};
use super::{JobError, Run, StoreError};

impl Run<'_> {
    /// Whether this run is the job's current one: the job is running, claimed by this
    /// run's node on this run's attempt (`node` and `attempts` as its row holds them).
    pub fn holds(&self, status: Status, node: Option<&str>, attempts: i64) -> bool {
        status == Status::Running && node == Some(self.node) && attempts == i64::from(self.attempt)
    }
}

/// The status a job that is `status`, held by `node` on attempt `attempts`, takes when
/// `run` ends it with `outcome`; `None` if `run` no longer holds it (its lease expired:
/// the rerun decides).
pub fn finish_status(
    run: Run,
    status: Status,
    node: Option<&str>,
    attempts: i64,
    outcome: Outcome,
) -> Result<Option<Status>, StoreError> {
    if !run.holds(status, node, attempts) {
        return Ok(None);
    }
    Ok(Some(transition(status, Event::Finish(outcome))?.0))
}

/// What becomes of a running job whose run was lost (its lease expired, or its node
/// released it).
#[derive(Clone, Debug, PartialEq)]
pub enum LostRun {
    /// A cancel was asked for it: it ends canceled.
    Canceled,
    /// It has used its attempts: it fails, with this error.
    Failed(JobError),
    /// It goes back to the queue; the rerun starts over (no progress, no frames).
    Requeued,
}

/// The status a job in `from` takes when its run, attempt number `attempts`, is lost,
/// and what the backend must do: cancel it if a cancel was asked, fail it once it has
/// had `max_attempts`, else requeue it.
pub fn lost_run(
    from: Status,
    attempts: i64,
    cancel_requested: bool,
    max_attempts: u32,
) -> Result<(Status, LostRun), StoreError> {
    let (event, end) = if cancel_requested {
        (Event::Finish(Outcome::Canceled), LostRun::Canceled)
    } else if attempts as u64 >= u64::from(max_attempts) {
        let error = JobError {
            code: "attempts_exhausted".into(),
            message: format!("the job's worker was lost {attempts} times"),
        };
        (Event::Finish(Outcome::Failed), LostRun::Failed(error))
    } else {
        (Event::Requeue, LostRun::Requeued)
    };
    Ok((transition(from, event)?.0, end))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_current_run_of_a_running_job_holds_it() {
        let run = Run { node: "a", attempt: 2 };
        assert!(run.holds(Status::Running, Some("a"), 2));
        assert!(!run.holds(Status::Running, Some("b"), 2), "another node");
        assert!(!run.holds(Status::Running, Some("a"), 3), "a later claim by the same node");
        assert!(!run.holds(Status::Running, None, 2));
        assert!(!run.holds(Status::Queued, Some("a"), 2), "requeued");
        assert_eq!(finish_status(run, Status::Running, Some("a"), 2, Outcome::Failed).unwrap(), Some(Status::Failed));
        assert_eq!(finish_status(run, Status::Queued, Some("a"), 2, Outcome::Failed).unwrap(), None);
    }

    #[test]
    fn a_lost_run_is_canceled_failed_or_requeued() {
        assert_eq!(lost_run(Status::Running, 1, true, 3).unwrap(), (Status::Canceled, LostRun::Canceled));
        assert_eq!(lost_run(Status::Running, 2, false, 3).unwrap(), (Status::Queued, LostRun::Requeued));
        let (to, end) = lost_run(Status::Running, 3, false, 3).unwrap();
        assert_eq!(to, Status::Failed);
        let LostRun::Failed(error) = end else { panic!("{end:?}") };
        assert_eq!(error.code, "attempts_exhausted");
        assert!(lost_run(Status::Queued, 1, false, 3).is_err());
    }
}
