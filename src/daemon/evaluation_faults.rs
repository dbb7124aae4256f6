//! Faults planned for the simulated robot's coming evaluations (tests), injected at simulated
//! times counted from each evaluation's world reset.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use dyret_sim::Fault;

/// Faults planned for the coming evaluations: each list is injected at its evaluation's world
/// reset plus each fault's delay, in simulated time — so a test's fault lands at the same point
/// of the walk however fast the daemon runs and however late the test's thread is.
#[derive(Debug, Clone, Default)]
pub struct EvaluationFaults(Arc<Mutex<VecDeque<FaultPlan>>>);

/// One evaluation's planned faults: each with its delay after the evaluation's reset.
pub type FaultPlan = Vec<(Duration, Fault)>;

impl EvaluationFaults {
    /// Plans `faults` (each `delay` after the reset) for the next evaluation without a plan.
    pub fn push(&self, faults: FaultPlan) {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .push_back(faults);
    }

    /// The plan of the evaluation whose reset is now (none: no faults).
    pub fn next(&self) -> Option<FaultPlan> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .pop_front()
    }
}
