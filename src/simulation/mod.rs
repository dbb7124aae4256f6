//! The simulated robot in this process: [`sim_evaluator::SimEvaluator`] runs the robot's own
//! start-up, control loop and safety rules on the emulated devices of a physics world, stepping
//! the loop on simulated time; [`parallel_evaluator::ParallelSimEvaluator`] runs a generation on
//! several such robots at once.

pub mod parallel_evaluator;
pub mod sim_evaluator;
