//! Which run of a job may end it, what a heartbeat learns, and what becomes of a run that
//! was lost or given back: the rules every backend applies inside its transactions,
//! apart from its SQL.

use super::state::{transition, Event, Outcome, Status};
use super::{Holder, JobError, Lease, Run, StoreError};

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

/// What `run`'s heartbeat learns of a job whose row reads `status`, `node`, `attempts`
/// and `cancel_requested` (no row: `status` is `None`, the job was deleted). The backend
/// extends the lease only when [`Lease::held`].
pub fn heartbeat_lease(
    run: Run,
    status: Option<Status>,
    node: Option<&str>,
    attempts: i64,
    cancel_requested: bool,
) -> Lease {
    let holder = match (status, node) {
        (Some(s), _) if run.holds(s, node, attempts) => Holder::ThisRun,
        (Some(Status::Running), Some(node)) => {
            Holder::OtherRun { node: node.to_string(), attempt: u32::try_from(attempts).unwrap_or(0) }
        }
        (status, _) => Holder::Nobody(status),
    };
    // A deleted job is as good as cancelled: its run must stop.
    Lease { holder, cancel_requested: cancel_requested || status.is_none() }
}

/// Why a node gives back the jobs it was running ([`Backend::release_node`](super::Backend::release_node)).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Release {
    /// It is shutting down cleanly: its runs stopped, and cost their jobs nothing.
    Shutdown,
    /// It starts again after a crash: its runs were lost, and each costs its job one of
    /// its `max_attempts`, as an expired lease does.
    Restart { max_attempts: u32 },
}

/// What becomes of a running job whose run was lost (its lease expired, or its node
/// crashed) or given back (its node shut down).
#[derive(Clone, Debug, PartialEq)]
pub enum LostRun {
    /// A cancel was asked for it: it ends canceled.
    Canceled,
    /// It has used its attempts: it fails, with this error.
    Failed(JobError),
    /// It goes back to the queue; the rerun starts over (no progress, no frames).
    /// `lost` says whether the run counts as lost (the backend adds one to the job's
    /// lost runs) or was given back cleanly.
    Requeued { lost: bool },
}

/// The status a running job in `from` takes when its run ends unfinished, and what the
/// backend must do. `lost_before` counts the job's earlier lost runs; `limit` is the
/// `max_attempts` a lost run counts against, `None` for a run given back at shutdown.
/// A cancel that was asked wins; a lost run that brings the job's lost runs to the limit
/// fails it; anything else is requeued.
pub fn lost_run(
    from: Status,
    lost_before: i64,
    cancel_requested: bool,
    limit: Option<u32>,
) -> Result<(Status, LostRun), StoreError> {
    let lost = lost_before.max(0) as u64 + 1;
    let (event, end) = match limit {
        _ if cancel_requested => (Event::Finish(Outcome::Canceled), LostRun::Canceled),
        Some(max_attempts) if lost >= u64::from(max_attempts) => {
            let error = JobError {
                code: "attempts_exhausted".into(),
                message: format!("the job's worker was lost {lost} times (the node died, or its lease expired)"),
            };
            (Event::Finish(Outcome::Failed), LostRun::Failed(error))
        }
        Some(_) => (Event::Requeue, LostRun::Requeued { lost: true }),
        None => (Event::Requeue, LostRun::Requeued { lost: false }),
    };
    Ok((transition(from, event)?.0, end))
}

/// The limit [`lost_run`] applies to a run ended by `release`.
pub fn release_limit(release: Release) -> Option<u32> {
    match release {
        Release::Shutdown => None,
        Release::Restart { max_attempts } => Some(max_attempts),
    }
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
    fn a_heartbeat_says_who_holds_the_job_or_that_nobody_does() {
        let run = Run { node: "a", attempt: 2 };
        let lease = |status, node, attempts| heartbeat_lease(run, status, node, attempts, false);
        assert!(lease(Some(Status::Running), Some("a"), 2).held());
        assert_eq!(
            lease(Some(Status::Running), Some("b"), 3).holder,
            Holder::OtherRun { node: "b".into(), attempt: 3 }
        );
        assert_eq!(
            lease(Some(Status::Running), Some("a"), 3).holder,
            Holder::OtherRun { node: "a".into(), attempt: 3 }
        );
        assert_eq!(lease(Some(Status::Succeeded), Some("a"), 2).holder, Holder::Nobody(Some(Status::Succeeded)));
        assert_eq!(lease(Some(Status::Queued), Some("a"), 2).holder, Holder::Nobody(Some(Status::Queued)));
        let gone = lease(None, None, 0);
        assert_eq!((gone.holder, gone.cancel_requested), (Holder::Nobody(None), true));
    }

    #[test]
    fn a_lost_run_is_canceled_failed_or_requeued() {
        let limit = Some(3);
        assert_eq!(lost_run(Status::Running, 0, true, limit).unwrap(), (Status::Canceled, LostRun::Canceled));
        assert_eq!(
            lost_run(Status::Running, 1, false, limit).unwrap(),
            (Status::Queued, LostRun::Requeued { lost: true })
        );
        let (to, end) = lost_run(Status::Running, 2, false, limit).unwrap();
        assert_eq!(to, Status::Failed);
        let LostRun::Failed(error) = end else { panic!("{end:?}") };
        assert_eq!(error.code, "attempts_exhausted");
        assert!(error.message.contains("lost 3 times"), "{}", error.message);
        assert!(lost_run(Status::Queued, 0, false, limit).is_err());
    }

    #[test]
    fn a_run_given_back_at_shutdown_never_fails_its_job_and_is_not_counted() {
        let limit = release_limit(Release::Shutdown);
        assert_eq!(
            lost_run(Status::Running, 99, false, limit).unwrap(),
            (Status::Queued, LostRun::Requeued { lost: false })
        );
        assert_eq!(lost_run(Status::Running, 0, true, limit).unwrap().1, LostRun::Canceled);
        let restart = release_limit(Release::Restart { max_attempts: 2 });
        assert!(matches!(lost_run(Status::Running, 1, false, restart).unwrap().1, LostRun::Failed(_)));
    }
}
