//! The report's wording: failures counted by cause.

use volt_policy::deploy::TRACKING_STOP_FAILURE;

/// "3 tipped", "2 tracking-error stops": the task's causes are participles ("spilled", "short
/// of the bowl"), the safety stop's a noun.
pub fn counted_cause(rollouts: u64, cause: &str) -> String {
    let plural = if rollouts > 1 && cause == TRACKING_STOP_FAILURE { "s" } else { "" };
    format!("{rollouts} {cause}{plural}")
}
