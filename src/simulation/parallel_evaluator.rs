//! [`ParallelSimEvaluator`]: the simulated DyRET evaluating a whole generation at once, one
//! physics world per thread, with results identical to [`SimEvaluator`]'s for any thread count.
//!
//! Every evaluation of a [`SimEvaluator`] starts from the canonical reset of its world, so
//! without morphology an evaluation's outcome is a pure function of its genotype (and the
//! configuration), whichever robot runs it after whatever else. That makes a generation
//! embarrassingly parallel: when the supervisor forms a generation's queue it calls
//! [`Evaluator::upcoming`], and this evaluator runs every queued genotype on `threads` scoped
//! threads, each with a [`SimEvaluator`] of its own, brought up once and kept for the whole run
//! (its own world; rapier is built without its `parallel` feature, so a world is
//! deterministic). The outcomes are cached, keyed by the exact
//! bits of the genotype and the evaluation's [`EvaluationKey`] (which seeds the simulator's
//! randomness, so the same genotype under another key is another evaluation). The supervisor then walks its queue as always — a journal line before
//! every effect, in the same order — and [`Evaluator::prepare`] / [`Evaluator::evaluate`] hand
//! back the cached outcome. A miss (a retry after a fault, an individual re-issued after a
//! discard whose outcome was already used, an evaluator that was not told) is computed on the
//! spot, sequentially, by the same code on the sequential robot, so it is the same outcome.
//!
//! Which thread evaluates which genotype does not matter (work is shared out dynamically), and
//! the journal never sees the threads: the journal lines are bit-identical for any thread count
//! except the `timings` (a cached evaluation reports the time it took to fetch it).
//!
//! With morphology the leg lengths move from one evaluation's to the next at the actuators'
//! 1 mm/s, so an outcome may depend on the evaluations before it; such runs are **not**
//! parallelised: everything goes to one [`SimEvaluator`] in the supervisor's order, whatever
//! the thread count.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::sim_evaluator::{BringUpError, SimEvaluator, SimEvaluatorConfig};
use crate::gait::params::Complexity;
use crate::supervisor::{EvalFault, EvalSpec, EvaluationKey, EvaluationOutcome, Evaluator};

/// An outcome computed ahead: a fault of `prepare`, or what `evaluate` returned.
#[derive(Debug, Clone)]
enum Precomputed {
    PrepareFault(EvalFault),
    Evaluated(Result<EvaluationOutcome, EvalFault>),
}

type Key = (Vec<u64>, Option<EvaluationKey>);

fn key(genotype: &[f64], evaluation: Option<EvaluationKey>) -> Key {
    (genotype.iter().map(|g| g.to_bits()).collect(), evaluation)
}

/// Statistics of the cache (for tests and progress reports).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParallelStats {
    /// Evaluations computed ahead, in parallel.
    pub precomputed: u64,
    /// Evaluations served from the cache.
    pub hits: u64,
    /// Evaluations computed on the spot (cache misses).
    pub misses: u64,
}

/// The simulated robot on `threads` worlds (see the [module docs](self)).
pub struct ParallelSimEvaluator {
    config: SimEvaluatorConfig,
    threads: usize,
    /// One robot per thread, brought up at its first evaluation and kept; the first is also
    /// the robot of sequential evaluations (misses, and everything with morphology).
    workers: Vec<Mutex<Option<SimEvaluator>>>,
    cache: HashMap<Key, Vec<Precomputed>>,
    /// The cached outcome taken by the last `prepare`, for the `evaluate` that follows.
    staged: Option<Result<EvaluationOutcome, EvalFault>>,
    /// Whether `sequential` was prepared for the current individual.
    sequential_prepared: bool,
    /// The key of the evaluation being prepared (the supervisor's [`Evaluator::set_key`]).
    key: Option<EvaluationKey>,
    stats: ParallelStats,
    /// Called with the number of evaluations finished ahead, as they finish (progress bars).
    on_precomputed: Option<Box<dyn Fn(u64) + Send + Sync>>,
}

impl std::fmt::Debug for ParallelSimEvaluator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParallelSimEvaluator")
            .field("config", &self.config)
            .field("threads", &self.threads)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

/// The number of threads "all cores" means here.
pub fn available_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

impl ParallelSimEvaluator {
    /// Brings up the first thread's robot (also the sequential one; the others are brought up
    /// at their first evaluation).
    /// `threads` 0 means all cores.
    ///
    /// # Errors
    /// The simulated robot could not be brought up.
    pub fn new(config: SimEvaluatorConfig, threads: usize) -> Result<Self, BringUpError> {
        let threads = if threads == 0 {
            available_threads()
        } else {
            threads
        };
        Ok(Self {
            workers: std::iter::once(Some(SimEvaluator::new(config.clone())?))
                .chain((1..threads).map(|_| None))
                .map(Mutex::new)
                .collect(),
            config,
            threads,
            cache: HashMap::new(),
            staged: None,
            sequential_prepared: false,
            key: None,
            stats: ParallelStats::default(),
            on_precomputed: None,
        })
    }

    /// The threads used per generation.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Cache statistics so far.
    pub fn stats(&self) -> ParallelStats {
        self.stats
    }

    /// Calls `f(1)` each time an evaluation computed ahead finishes (from the worker threads).
    pub fn set_on_precomputed(&mut self, f: impl Fn(u64) + Send + Sync + 'static) {
        self.on_precomputed = Some(Box::new(f));
    }

    /// The robot of sequential evaluations (the first worker's), brought up again if a panic
    /// took it.
    fn sequential(&mut self) -> Result<&mut SimEvaluator, EvalFault> {
        let slot = self.workers[0]
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if slot.is_none() {
            *slot = Some(SimEvaluator::new(self.config.clone()).map_err(|e| {
                EvalFault::CommFailure {
                    detail: format!("bringing up the simulated robot: {e}"),
                }
            })?);
        }
        slot.as_mut().ok_or(EvalFault::Interrupted)
    }

    /// The sequential robot, told the current evaluation's key.
    fn keyed_sequential(&mut self) -> Result<&mut SimEvaluator, EvalFault> {
        let key = self.key;
        let robot = self.sequential()?;
        if let Some(k) = key {
            robot.set_key(k);
        }
        Ok(robot)
    }

    fn parallel(&self) -> bool {
        !self.config.morphology
    }

    /// Evaluates `upcoming` (each genotype under its key) on up to `threads` robots (one per
    /// thread); the outcomes in input order.
    fn compute_all(
        &self,
        upcoming: &[(Vec<f64>, EvaluationKey)],
        spec: &EvalSpec,
    ) -> Vec<Precomputed> {
        let n = upcoming.len();
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<Option<Precomputed>>> = Mutex::new(vec![None; n]);
        let workers = self.threads.min(n).max(1);
        let config = &self.config;
        let notify = self.on_precomputed.as_deref();
        std::thread::scope(|scope| {
            let next = &next;
            let results = &results;
            for slot in self.workers.iter().take(workers) {
                scope.spawn(move || loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    // A panicking evaluation (a bug) becomes that evaluation's fault instead of
                    // taking the whole run down when the scope re-raises it.
                    let mut robot = slot
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        let (genotype, key) = &upcoming[i];
                        evaluate_on(&mut robot, config, genotype, *key, spec)
                    }))
                    .unwrap_or_else(|panic| {
                        // A robot that panicked is not trusted again: the next one is new.
                        *robot = None;
                        let why = panic
                            .downcast_ref::<&str>()
                            .map(|s| (*s).to_owned())
                            .or_else(|| panic.downcast_ref::<String>().cloned())
                            .unwrap_or_default();
                        Precomputed::PrepareFault(EvalFault::Other {
                            detail: format!("the evaluation panicked: {why}"),
                        })
                    });
                    results
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner)[i] = Some(outcome);
                    if let Some(f) = notify {
                        f(1);
                    }
                });
            }
        });
        results
            .into_inner()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .into_iter()
            .map(|r| {
                r.unwrap_or_else(|| {
                    Precomputed::PrepareFault(EvalFault::Other {
                        detail: "the evaluation did not run".into(),
                    })
                })
            })
            .collect()
    }
}

/// One evaluation on a worker's robot (brought up at its first evaluation).
fn evaluate_on(
    slot: &mut Option<SimEvaluator>,
    config: &SimEvaluatorConfig,
    genotype: &[f64],
    key: EvaluationKey,
    spec: &EvalSpec,
) -> Precomputed {
    if slot.is_none() {
        match SimEvaluator::new(config.clone()) {
            Ok(r) => *slot = Some(r),
            Err(e) => {
                return Precomputed::PrepareFault(EvalFault::CommFailure {
                    detail: format!("bringing up the simulated robot: {e}"),
                })
            }
        }
    }
    let Some(robot) = slot.as_mut() else {
        return Precomputed::PrepareFault(EvalFault::Other {
            detail: "no simulated robot".into(),
        });
    };
    robot.set_key(key);
    let outcome = evaluate_prepared(robot, genotype, spec);
    // A fault can leave state the canonical reset does not undo (a servo's latched overload
    // alert, an overheating cool-down): the next evaluation on this thread gets a new robot.
    if !matches!(
        outcome,
        Precomputed::Evaluated(Ok(_)) | Precomputed::Evaluated(Err(EvalFault::Fell))
    ) {
        *slot = None;
    }
    outcome
}

/// Prepares and evaluates `genotype` on `robot`.
fn evaluate_prepared(robot: &mut SimEvaluator, genotype: &[f64], spec: &EvalSpec) -> Precomputed {
    if let Err(f) = robot.prepare(genotype, spec) {
        return Precomputed::PrepareFault(f);
    }
    Precomputed::Evaluated(robot.evaluate(genotype, spec))
}

impl Evaluator for ParallelSimEvaluator {
    fn upcoming(&mut self, upcoming: &[(Vec<f64>, EvaluationKey)], spec: &EvalSpec) {
        self.cache.clear();
        if !self.parallel() || upcoming.is_empty() {
            return;
        }
        let outcomes = self.compute_all(upcoming, spec);
        self.stats.precomputed += outcomes.len() as u64;
        // Reversed so that `pop` hands out duplicates in queue order (they are equal anyway).
        for ((g, k), o) in upcoming.iter().zip(outcomes).rev() {
            self.cache.entry(key(g, Some(*k))).or_default().push(o);
        }
    }

    fn set_key(&mut self, key: EvaluationKey) {
        self.key = Some(key);
    }

    fn set_complexity(&mut self, complexity: Complexity) {
        // Robots brought up later take it from the configuration.
        self.config.complexity = complexity.value();
        for worker in &mut self.workers {
            let robot = worker
                .get_mut()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            if let Some(robot) = robot.as_mut() {
                robot.set_complexity(complexity);
            }
        }
        // Outcomes computed ahead were computed at the complexity they were asked at.
        self.cache.clear();
    }

    fn prepare(&mut self, genotype: &[f64], spec: &EvalSpec) -> Result<(), EvalFault> {
        self.staged = None;
        self.sequential_prepared = false;
        let cache_key = key(genotype, self.key);
        if let Some(list) = self.cache.get_mut(&cache_key) {
            if let Some(found) = list.pop() {
                if list.is_empty() {
                    self.cache.remove(&cache_key);
                }
                self.stats.hits += 1;
                return match found {
                    Precomputed::PrepareFault(f) => Err(f),
                    Precomputed::Evaluated(r) => {
                        self.staged = Some(r);
                        Ok(())
                    }
                };
            }
        }
        if self.parallel() {
            self.stats.misses += 1;
        }
        self.keyed_sequential()?.prepare(genotype, spec)?;
        self.sequential_prepared = true;
        Ok(())
    }

    fn evaluate(
        &mut self,
        genotype: &[f64],
        spec: &EvalSpec,
    ) -> Result<EvaluationOutcome, EvalFault> {
        if let Some(r) = self.staged.take() {
            return r;
        }
        let prepared = std::mem::take(&mut self.sequential_prepared);
        let robot = self.keyed_sequential()?;
        if !prepared {
            robot.prepare(genotype, spec)?;
        }
        robot.evaluate(genotype, spec)
    }

    fn cool_down(&mut self) -> Result<(), EvalFault> {
        self.sequential()?.cool_down()
    }

    fn restart_servos(&mut self) -> Result<(), EvalFault> {
        self.sequential()?.restart_servos()
    }

    fn rehome_actuators(&mut self) -> Result<(), EvalFault> {
        self.sequential()?.rehome_actuators()
    }
}
