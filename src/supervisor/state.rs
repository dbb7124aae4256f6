//! The replayable state of an experiment: exactly what the journal's lines imply, changed only by
//! applying a journaled entry; and the order in which a generation's candidates are evaluated.

use std::collections::VecDeque;

use super::config::{leg_extension_mm, ExperimentConfig};
use super::fault::EvalFault;
use super::journal::{
    BudgetResult, Decider, Entry, EvaluationRecord, GenerationEnd, Stage, Summary, SummaryMember,
};
use crate::evolution::{hypervolume_2d_max, Candidate, Nsga2, TellOutcome, PAPER_REFERENCE};

use super::roles::*;
use super::status::*;

#[derive(Debug, Clone, PartialEq)]
pub(super) enum Pending {
    Result(Box<EvaluationRecord>),
    Fault(EvalFault),
}

/// The replayable state of an experiment: exactly what the journal's lines imply.
#[derive(Debug, Clone)]
pub(super) struct RunState {
    pub(super) config: ExperimentConfig,
    pub(super) engine: Nsga2,
    pub(super) started: bool,
    pub(super) generation: u64,
    /// The individuals of the generation still to evaluate, in order; the front one is current.
    pub(super) queue: VecDeque<Candidate>,
    pub(super) next_attempt: u64,
    pub(super) open_attempt: Option<(u64, u64)>,
    pub(super) pending: Option<Pending>,
    pub(super) faults_in_a_row: u32,
    pub(super) attempts: u64,
    pub(super) discarded: u64,
    pub(super) faults: u64,
    pub(super) status: Status,
    /// Per candidate id, its attempts that ended with a result or a fault (not an interruption):
    /// the `try_no` of its next [`EvaluationKey`].
    pub(super) tries: std::collections::BTreeMap<u64, u32>,
    /// (genotype, objectives) of every kept evaluation, for the front so far.
    pub(super) kept: Vec<(Vec<f64>, [f64; 2])>,
    /// The population at the end of every completed generation.
    pub(super) generation_ends: Vec<GenerationEnd>,
    /// The population at every budget of the configuration spent so far.
    pub(super) budgets: Vec<BudgetResult>,
    /// Complexity switches the journal has recorded (`complexity_widened` lines).
    pub(super) widenings_logged: usize,
}

impl RunState {
    pub(super) fn new(config: ExperimentConfig) -> Result<Self, SupervisorError> {
        config.validate()?;
        let engine = config.engine()?;
        Ok(Self {
            config,
            engine,
            started: false,
            generation: 0,
            queue: VecDeque::new(),
            next_attempt: 0,
            open_attempt: None,
            pending: None,
            faults_in_a_row: 0,
            attempts: 0,
            discarded: 0,
            faults: 0,
            status: Status::Running,
            kept: Vec::new(),
            tries: std::collections::BTreeMap::new(),
            generation_ends: Vec::new(),
            budgets: Vec::new(),
            widenings_logged: 0,
        })
    }

    /// What the population scores now (after a generation ended).
    fn population_points(&self) -> Vec<[f64; 2]> {
        self.engine
            .population()
            .iter()
            .map(|p| {
                [
                    p.objectives.first().copied().unwrap_or(0.0),
                    p.objectives.get(1).copied().unwrap_or(0.0),
                ]
            })
            .collect()
    }

    /// Records the generation that just ended and, if it spent a budget of the configuration,
    /// the population at that budget.
    fn generation_ended(&mut self) {
        // Objectives are finite (the engine refuses others), so the hypervolume cannot fail.
        let hypervolume =
            hypervolume_2d_max(&self.population_points(), PAPER_REFERENCE).unwrap_or(0.0);
        let end = GenerationEnd {
            generations: self.engine.generation(),
            evaluations: self.engine.evaluations(),
            hypervolume,
        };
        self.generation_ends.push(end);
        if self.config.read_budgets().contains(&end.evaluations) {
            self.budgets.push(BudgetResult {
                evaluations: end.evaluations,
                generations: end.generations,
                hypervolume,
                pareto_front: self.pareto_members(),
                complexity: (!self.config.complexity_schedule.is_empty())
                    .then(|| self.config.complexity_of_stage(self.engine.stage())),
            });
        }
    }

    /// The last generation's end, if a generation has ended.
    pub(super) fn last_generation_end(&self) -> Option<GenerationEnd> {
        self.generation_ends.last().copied()
    }

    fn pareto_members(&self) -> Vec<SummaryMember> {
        self.engine
            .pareto_front()
            .into_iter()
            .map(|p| member(&p.genotype, &p.objectives))
            .collect()
    }

    /// The key the candidate `id` is evaluated with next.
    pub(super) fn key_of(&self, id: u64) -> EvaluationKey {
        EvaluationKey {
            run_seed: self.config.seed,
            candidate: id,
            try_no: self.tries.get(&id).copied().unwrap_or(0),
        }
    }

    pub(super) fn front_id(&self) -> Result<u64, String> {
        self.queue
            .front()
            .map(|c| c.id)
            .ok_or_else(|| "no individual is being evaluated".to_string())
    }

    pub(super) fn expect_front(&self, id: u64) -> Result<(), String> {
        let front = self.front_id()?;
        if front != id {
            return Err(format!(
                "entry is about id {id}, the current one is {front}"
            ));
        }
        Ok(())
    }

    /// The effect of one journal entry. An `Err` means the journal contradicts itself.
    pub(super) fn apply(&mut self, entry: &Entry) -> Result<(), String> {
        match entry {
            Entry::ExperimentStarted {
                population,
                genotype_len,
                ..
            } => {
                let cfg = self.engine.config();
                if (*population, *genotype_len) != (cfg.population_size, cfg.genotype_len) {
                    return Err("population or genotype length differ from config.json".into());
                }
                self.started = true;
            }
            Entry::ExperimentResumed { .. } => {
                if self.status == Status::Aborted {
                    // The operator stopped and came back: the retry policy starts afresh.
                    self.status = Status::Running;
                    self.faults_in_a_row = 0;
                }
            }
            Entry::GenerationAsked {
                generation,
                order,
                engine,
                completed,
            } => {
                if !self.queue.is_empty() || self.pending.is_some() {
                    return Err("a generation was asked before the last one was done".into());
                }
                if completed.is_some() && *completed != self.last_generation_end() {
                    return Err(format!(
                        "generation {generation}'s record of the generation before differs from \
                         the replayed population"
                    ));
                }
                let mut snapshot =
                    Nsga2::from_json(&engine.to_string()).map_err(|e| e.to_string())?;
                // The archive of bred genotypes is not in the snapshot; the replayed engine has it.
                snapshot.adopt_archive(&self.engine);
                if snapshot != self.engine {
                    return Err(format!(
                        "the engine snapshot of generation {generation} differs from the replayed engine"
                    ));
                }
                if snapshot.generation() != *generation {
                    return Err(format!(
                        "snapshot is of generation {}, entry says {generation}",
                        snapshot.generation()
                    ));
                }
                let mut asked = snapshot.ask();
                let mut queue = VecDeque::with_capacity(asked.len());
                for id in order {
                    let i = asked
                        .iter()
                        .position(|c| c.id == *id)
                        .ok_or_else(|| format!("order names id {id}, which was not asked"))?;
                    queue.push_back(asked.swap_remove(i));
                }
                if !asked.is_empty() {
                    return Err("order leaves out asked individuals".into());
                }
                self.engine = snapshot;
                self.generation = *generation;
                self.queue = queue;
                self.faults_in_a_row = 0;
            }
            Entry::ComplexityWidened {
                stage,
                evaluations,
                complexity,
                population,
            } => {
                if !self.queue.is_empty() || self.pending.is_some() {
                    return Err("a complexity switch in the middle of a generation".into());
                }
                let engine = (
                    self.engine.stage(),
                    self.engine.evaluations(),
                    self.config.complexity_of_stage(*stage),
                    self.engine.config().population_size,
                );
                if *stage != self.widenings_logged + 1
                    || engine != (*stage, *evaluations, *complexity, *population)
                {
                    return Err(format!(
                        "complexity switch {stage} at {evaluations} evaluations to {complexity} \
                         (population {population}) is not the replayed engine's (switch {}, {} \
                         evaluations, complexity {}, population {})",
                        engine.0, engine.1, engine.2, engine.3
                    ));
                }
                self.widenings_logged = *stage;
            }
            Entry::EvaluationStarted { attempt, id, .. } => {
                self.expect_front(*id)?;
                if self.pending.is_some() || self.open_attempt.is_some() {
                    return Err("an attempt started while another was undecided".into());
                }
                self.open_attempt = Some((*attempt, *id));
                self.next_attempt = attempt + 1;
                self.attempts += 1;
            }
            Entry::EvaluationResult(rec) => {
                self.expect_front(rec.id)?;
                if self.open_attempt != Some((rec.attempt, rec.id)) {
                    return Err(format!(
                        "result of attempt {} that is not open",
                        rec.attempt
                    ));
                }
                if self.queue.front().map(|c| &c.genotype) != Some(&rec.genotype) {
                    return Err("the result's genotype is not the candidate's".into());
                }
                self.open_attempt = None;
                *self.tries.entry(rec.id).or_default() += 1;
                self.pending = Some(Pending::Result(Box::new(rec.clone())));
            }
            Entry::Fault {
                id, attempt, fault, ..
            } => {
                self.expect_front(*id)?;
                if let Some(a) = attempt {
                    if self.open_attempt != Some((*a, *id)) {
                        return Err(format!("fault of attempt {a} that is not open"));
                    }
                }
                self.open_attempt = None;
                // An attempt that ended (not one a crash cut short) moves the candidate's key on.
                if attempt.is_some() && *fault != EvalFault::Interrupted {
                    *self.tries.entry(*id).or_default() += 1;
                }
                self.pending = Some(Pending::Fault(fault.clone()));
                self.faults += 1;
                self.faults_in_a_row += 1;
            }
            Entry::Action {
                id,
                stage,
                action,
                by,
                new_id,
                ..
            } => {
                self.expect_front(*id)?;
                self.apply_action(*id, *stage, *action, *by, *new_id)?;
            }
            Entry::Maintenance { id, .. } => self.expect_front(*id)?,
            Entry::ExperimentFinished { .. } => {
                if !self.queue.is_empty() || self.engine.evaluations() < self.config.evaluations {
                    return Err("finished before the budget was spent".into());
                }
                self.status = Status::Finished;
            }
        }
        Ok(())
    }

    pub(super) fn apply_action(
        &mut self,
        id: u64,
        stage: Stage,
        action: OperatorAction,
        by: Decider,
        new_id: Option<u64>,
    ) -> Result<(), String> {
        use OperatorAction as A;
        match action {
            A::Pause => self.status = Status::Paused,
            A::Resume if stage == Stage::Paused => self.status = Status::Running,
            A::Abort => self.status = Status::Aborted,
            A::Discard => {
                self.engine.discard(id).map_err(|e| e.to_string())?;
                let again = self.engine.ask();
                match (again.as_slice(), new_id) {
                    ([c], Some(n)) if c.id == n => {
                        self.queue[0] = c.clone();
                    }
                    _ => return Err(format!("discard of {id} did not re-issue it as {new_id:?}")),
                }
                self.pending = None;
                self.open_attempt = None;
                self.faults_in_a_row = 0;
                self.discarded += 1;
            }
            _ if action.is_maintenance() => {}
            A::Continue | A::Resume | A::Retry => match (&self.pending, stage) {
                (Some(Pending::Result(rec)), Stage::Result) if action != A::Retry => {
                    let objectives = rec.fitness.objectives();
                    let genotype = rec.genotype.clone();
                    let outcome = self
                        .engine
                        .tell(id, &objectives)
                        .map_err(|e| e.to_string())?;
                    self.queue.pop_front();
                    let ended = matches!(outcome, TellOutcome::GenerationComplete { .. });
                    if ended != self.queue.is_empty() {
                        return Err("the generation did not end with its queue".into());
                    }
                    self.kept.push((genotype, objectives));
                    if ended {
                        self.generation_ended();
                    }
                    self.pending = None;
                    self.faults_in_a_row = 0;
                }
                (Some(_), Stage::Result | Stage::Fault) => {
                    self.pending = None;
                    if by == Decider::Operator {
                        self.faults_in_a_row = 0;
                    }
                }
                (None, Stage::Reset | Stage::Prepare | Stage::Paused) => {}
                _ => return Err(format!("{action:?} at {stage:?} does not fit the state")),
            },
            _ => {}
        }
        Ok(())
    }

    pub(super) fn view_front(&self) -> (f64, Vec<SummaryMember>) {
        let points: Vec<[f64; 2]> = self.kept.iter().map(|(_, o)| *o).collect();
        let front: Vec<SummaryMember> = self
            .kept
            .iter()
            .filter(|(_, o)| {
                !points
                    .iter()
                    .any(|p| crate::evolution::sort::dominates(p, o))
            })
            .map(|(g, o)| member(g, o))
            .collect();
        let hv = hypervolume_2d_max(&points, PAPER_REFERENCE).unwrap_or(0.0);
        (hv, front)
    }

    pub(super) fn summary(&self) -> Summary {
        let population: Vec<SummaryMember> = self
            .engine
            .population()
            .iter()
            .map(|p| member(&p.genotype, &p.objectives))
            .collect();
        let pareto_front = self.pareto_members();
        let points: Vec<[f64; 2]> = population
            .iter()
            .map(|m| [m.speed_m_per_min, m.stability])
            .collect();
        Summary {
            id: self.config.id.clone(),
            evaluations: self.engine.evaluations(),
            generations: self.engine.generation(),
            // Objectives are finite (the engine refuses others), so this cannot fail.
            hypervolume: hypervolume_2d_max(&points, PAPER_REFERENCE).unwrap_or(0.0),
            reference: PAPER_REFERENCE,
            pareto_front,
            population,
            attempts: self.attempts,
            discarded: self.discarded,
            faults: self.faults,
            budgets: self.budgets.clone(),
            generation_ends: self.generation_ends.clone(),
        }
    }
}

pub(super) fn member(genotype: &[f64], objectives: &[f64]) -> SummaryMember {
    SummaryMember {
        genotype: genotype.to_vec(),
        speed_m_per_min: objectives.first().copied().unwrap_or(0.0),
        stability: objectives.get(1).copied().unwrap_or(0.0),
    }
}

/// The order a generation is evaluated in. Without morphology: as bred. With morphology: by
/// total leg extension (femur + tibia mm; ties by femur, then id), ascending in even generations
/// and descending in odd ones, as the original did — the slow linear actuators then move little
/// between consecutive individuals, and the last of one generation is near the first of the next.
pub fn evaluation_order(candidates: &[Candidate], generation: u64, morphology: bool) -> Vec<u64> {
    let mut keyed: Vec<(f64, f64, u64)> = candidates
        .iter()
        .map(|c| {
            let total = leg_extension_mm(&c.genotype, morphology).unwrap_or(0.0);
            let femur = if morphology {
                c.genotype
                    .get(c.genotype.len().wrapping_sub(2))
                    .copied()
                    .unwrap_or(0.0)
            } else {
                0.0
            };
            (total, femur, c.id)
        })
        .collect();
    if morphology {
        keyed.sort_by(|a, b| {
            a.0.total_cmp(&b.0)
                .then(a.1.total_cmp(&b.1))
                .then(a.2.cmp(&b.2))
        });
        if generation % 2 == 1 {
            keyed.reverse();
        }
    }
    keyed.into_iter().map(|k| k.2).collect()
}
