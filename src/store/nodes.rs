//! The node registry: which process holds each node id. A node registers at start with
//! an instance id (random per process start) and refreshes its registration every
//! maintenance round; a second process started under a live node's id is refused
//! before it touches that node's jobs (a node releases the jobs held under its id as it
//! starts). Each backend keeps the registry in a table of its own; the rule is here.

use std::time::Duration;

use super::StoreError;

/// A node id's registration as stored: the instance that holds it and how long ago it
/// was last refreshed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Registration {
    pub instance: String,
    pub seen_ago: Duration,
}

/// Whether `instance` may register as `node`, which `held` holds now (`None`: nobody).
/// Refused while another instance refreshed it within `lease`: that node is alive.
pub fn may_register(
    node: &str,
    instance: &str,
    held: Option<&Registration>,
    lease: Duration,
) -> Result<(), StoreError> {
    match held {
        Some(h) if h.instance != instance && h.seen_ago < lease => {
            Err(StoreError::InUse(in_use_message(node, h, lease)))
        }
        _ => Ok(()),
    }
}

fn in_use_message(node: &str, held: &Registration, lease: Duration) -> String {
    let wait = (lease - held.seen_ago).as_secs_f64().ceil() as u64;
    format!(
        "node id {node} is in use by a live node (last seen {} s ago); give this node another --node-id, or wait \
         {wait} s if that node is gone",
        held.seen_ago.as_secs()
    )
}

/// The age of a registration refreshed at `seen_ms` (Unix milliseconds), at `now_ms`; a
/// registration from the future (a clock set back) counts as just refreshed.
pub fn age(seen_ms: i64, now_ms: i64) -> Duration {
    Duration::from_millis(now_ms.saturating_sub(seen_ms).max(0) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEASE: Duration = Duration::from_secs(10);

    fn held(instance: &str, seen_s: u64) -> Registration {
        Registration { instance: instance.into(), seen_ago: Duration::from_secs(seen_s) }
    }

    #[test]
    fn a_live_node_keeps_its_id_and_a_silent_one_gives_it_up() {
        assert!(may_register("n", "me", None, LEASE).is_ok());
        assert!(may_register("n", "me", Some(&held("me", 1)), LEASE).is_ok(), "the same process");
        assert!(may_register("n", "me", Some(&held("other", 10)), LEASE).is_ok(), "silent for a lease: gone");
        let Err(StoreError::InUse(message)) = may_register("n", "me", Some(&held("other", 3)), LEASE) else {
            panic!("a live node's id was taken");
        };
        assert_eq!(
            message,
            "node id n is in use by a live node (last seen 3 s ago); give this node another --node-id, or wait 7 s \
             if that node is gone"
        );
    }

    #[test]
    fn ages_never_go_negative() {
        assert_eq!(age(1_000, 3_500), Duration::from_millis(2_500));
        assert_eq!(age(5_000, 3_500), Duration::ZERO);
    }
}
