//! The NSGA-II engine behind an ask/tell interface, resumable from JSON.
//!
//! The engine holds one *pending generation* of genotypes. [`Nsga2::ask`] hands out the ones not yet
//! handed out, each under a fresh id; [`Nsga2::tell`] records a fitness (objectives maximised) in any
//! order; [`Nsga2::discard`] puts an individual back so the next `ask` re-issues the same genotype
//! under a new id (ids are never reused, so a stale result of a discarded evaluation cannot be told
//! by mistake). When the last individual is told the generation is complete: the first one becomes
//! the parent population, later ones go through elitist (μ + λ) survival with the parents, and the
//! next generation's children are bred at once (tournaments, optional SBX, Gaussian mutation).
//!
//! The RNG is used only when a generation is created, never by ask/tell/discard, so how the
//! evaluations are scheduled, retried or interrupted cannot change the run. The whole state —
//! configuration, RNG, parents, pending generation, counters — serialises to JSON (floats round-trip
//! exactly: serde_json's `float_roundtrip` feature is on), so a resumed run continues bit for bit as
//! an uninterrupted one.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::crossover::{SbxConfig, SbxError};
use super::mutation::{MutationConfig, MutationError};
use super::selection::{select_parents, survivors};
use super::sort::sort_fronts;
use super::widening::{validate_schedule, Widening, WideningError};

/// Re-mutations of a repeated child with the configured operator before single genes are forced.
const FREE_REDRAWS: u32 = 16;
/// Re-mutations after which a repeat is accepted (see `breed`).
const MAX_REDRAWS: u32 = 100_000;

/// Engine settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Nsga2Config {
    /// μ = λ: parents kept and children bred per generation (at least 2).
    pub population_size: usize,
    /// Genes per genotype, each in [0, 1].
    pub genotype_len: usize,
    /// Objectives per fitness, all maximised (DyRET: 2, speed and stability).
    pub objectives: usize,
    /// Gaussian mutation (default: the paper's σ = 1/6 on every gene, reflected).
    pub mutation: MutationConfig,
    /// SBX crossover; `None` (the default and the paper's setting) breeds mutated copies.
    pub crossover: Option<SbxConfig>,
    /// No genotype is placed in a generation twice in a run: a child equal to any genotype the
    /// run has bred (its parent included) is mutated again. Off in states written before the
    /// option existed, as they ran; on for new experiments.
    #[serde(default)]
    pub unique_genotypes: bool,
}

impl Nsga2Config {
    /// The paper's settings for a given population size and genotype length: two objectives,
    /// default mutation, no crossover.
    pub fn new(population_size: usize, genotype_len: usize) -> Self {
        Self {
            population_size,
            genotype_len,
            objectives: 2,
            mutation: MutationConfig::default(),
            crossover: None,
            unique_genotypes: false,
        }
    }

    /// Checks every setting.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.population_size < 2 {
            return Err(ConfigError::PopulationSize(self.population_size));
        }
        if self.genotype_len == 0 {
            return Err(ConfigError::EmptyGenotype);
        }
        if self.objectives == 0 {
            return Err(ConfigError::NoObjectives);
        }
        self.mutation.validate()?;
        if self.unique_genotypes && self.mutation.sigma == 0.0 {
            return Err(ConfigError::UniqueNeedsStep);
        }
        if let Some(sbx) = &self.crossover {
            sbx.validate()?;
        }
        Ok(())
    }
}

/// An unusable engine configuration.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// Fewer than two individuals.
    #[error("population size must be at least 2, got {0}")]
    PopulationSize(usize),
    /// A genotype needs at least one gene.
    #[error("genotype length must be at least 1")]
    EmptyGenotype,
    /// A fitness needs at least one objective.
    #[error("there must be at least one objective")]
    NoObjectives,
    /// Bad mutation settings.
    #[error(transparent)]
    Mutation(#[from] MutationError),
    /// Bad crossover settings.
    #[error(transparent)]
    Crossover(#[from] SbxError),
    /// Unique genotypes need a mutation that can change a gene.
    #[error("unique genotypes need a mutation sigma above 0")]
    UniqueNeedsStep,
    /// A widening schedule the engine cannot follow.
    #[error("schedule: {0}")]
    Schedule(#[from] WideningError),
}

/// A misuse of ask/tell/discard; the engine's state is unchanged by a call that returns one.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AskTellError {
    /// No individual of the pending generation is out under this id.
    #[error("no individual of the pending generation is issued under id {0}")]
    UnknownId(u64),
    /// This id was already told; discard it first to replace its fitness.
    #[error("individual {0} has already been told")]
    AlreadyTold(u64),
    /// The fitness has the wrong number of objectives.
    #[error("expected {expected} objectives, got {got}")]
    ObjectiveCount {
        /// Objectives per fitness in the configuration.
        expected: usize,
        /// Objectives given.
        got: usize,
    },
    /// A NaN or infinite objective.
    #[error("objective {index} of individual {id} is not finite")]
    NonFinite {
        /// The individual.
        id: u64,
        /// Which objective.
        index: usize,
    },
}

/// Why a saved state cannot be restored.
#[derive(Debug, Error)]
pub enum StateError {
    /// Not valid JSON for an engine state.
    #[error("engine state is not valid JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// The saved configuration is unusable.
    #[error("saved configuration: {0}")]
    Config(#[from] ConfigError),
    /// The parts of the state contradict each other.
    #[error("inconsistent engine state: {0}")]
    Inconsistent(String),
}

/// A genotype to evaluate, under the id to tell its fitness with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Identifies this issue of the individual in `tell` and `discard`.
    pub id: u64,
    /// The genes, each in [0, 1].
    pub genotype: Vec<f64>,
}

/// An evaluated member of the population.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Individual {
    /// The genes, each in [0, 1].
    pub genotype: Vec<f64>,
    /// Its fitness, all objectives maximised.
    pub objectives: Vec<f64>,
}

/// What a successful `tell` did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TellOutcome {
    /// Recorded; some of the generation are still untold.
    Recorded,
    /// That was the last one: the engine moved on and the new generation can be asked for.
    GenerationComplete {
        /// The generation now pending.
        next_generation: u64,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "state", rename_all = "snake_case")]
enum SlotState {
    /// Waiting to be asked for.
    Pending,
    /// Handed out, waiting for its fitness.
    Issued { id: u64 },
    /// Evaluated.
    Told { id: u64, objectives: Vec<f64> },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Slot {
    genotype: Vec<f64>,
    #[serde(flatten)]
    state: SlotState,
}

/// NSGA-II with an ask/tell interface; see the module documentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Nsga2 {
    config: Nsga2Config,
    rng: ChaCha8Rng,
    /// Index of the pending generation (0 is the uniform random initial population).
    generation: u64,
    /// The current parents; empty until generation 0 completes.
    parents: Vec<Individual>,
    /// The pending generation, in breeding order (this order, not the telling order, is what
    /// survival sees).
    pending: Vec<Slot>,
    next_id: u64,
    /// Evaluations of completed generations.
    completed_evaluations: u64,
    /// Evaluations thrown away with `discard`.
    discarded: u64,
    /// Children mutated again because they repeated a genotype of the run
    /// (`unique_genotypes`).
    #[serde(default)]
    redrawn: u64,
    /// Fingerprints of every genotype the run has placed in a generation, for
    /// `unique_genotypes`. Not serialised (a run of 8192 evaluations would put 8192 of them
    /// into every journaled snapshot): [`Nsga2::adopt_archive`] carries it from the replayed
    /// engine to a restored snapshot, and [`Nsga2::remember`] rebuilds it from genotypes.
    #[serde(skip)]
    archive: GenotypeArchive,
    /// The widenings still to come, in order (a complexity schedule; empty for a fixed one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    schedule: Vec<Widening>,
    /// Widenings applied so far.
    #[serde(default, skip_serializing_if = "is_zero")]
    stage: usize,
    /// The generation the last widening bred first: its parents are still the smaller
    /// population of before the switch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    widened_at: Option<u64>,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The set of genotypes a run has bred, by a 64-bit fingerprint of their exact bits (two
/// different genotypes share one with probability 2⁻⁶⁴; the cost would be one needless
/// re-mutation, never a lost one).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
struct GenotypeArchive(std::collections::HashSet<u64>);

impl GenotypeArchive {
    fn fingerprint(genotype: &[f64]) -> u64 {
        // splitmix64 over the genes' bits, chained.
        let mut h = 0x243F_6A88_85A3_08D3u64 ^ genotype.len() as u64;
        for g in genotype {
            let mut z = (h ^ g.to_bits()).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            h = z ^ (z >> 31);
        }
        h
    }

    fn contains(&self, genotype: &[f64]) -> bool {
        self.0.contains(&Self::fingerprint(genotype))
    }

    fn insert(&mut self, genotype: &[f64]) {
        self.0.insert(Self::fingerprint(genotype));
    }
}

impl Nsga2 {
    /// A new run: validates `config` and draws the initial population uniformly in [0, 1]ⁿ
    /// from a ChaCha8 generator seeded with `seed`.
    pub fn new(config: Nsga2Config, seed: u64) -> Result<Self, ConfigError> {
        config.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut archive = GenotypeArchive::default();
        let mut pending = Vec::with_capacity(config.population_size);
        while pending.len() < config.population_size {
            let genotype: Vec<f64> = (0..config.genotype_len)
                .map(|_| rng.random::<f64>())
                .collect();
            // Uniform draws repeat with probability ~2⁻⁵³ per gene; checked all the same.
            if config.unique_genotypes {
                if archive.contains(&genotype) {
                    continue;
                }
                archive.insert(&genotype);
            }
            pending.push(Slot {
                genotype,
                state: SlotState::Pending,
            });
        }
        Ok(Self {
            config,
            rng,
            generation: 0,
            parents: Vec::new(),
            pending,
            next_id: 0,
            completed_evaluations: 0,
            discarded: 0,
            redrawn: 0,
            archive,
            schedule: Vec::new(),
            stage: 0,
            widened_at: None,
        })
    }

    /// A new run that widens its genes' ranges during the run: as [`Nsga2::new`], then each
    /// [`Widening`] of `schedule` at the first generation end with at least its evaluations
    /// (the parents re-expressed, keeping their phenotypes; the population grown by breeding).
    ///
    /// # Errors
    /// As [`Nsga2::new`], or a schedule that narrows, shrinks or is out of order.
    pub fn with_schedule(
        config: Nsga2Config,
        seed: u64,
        schedule: Vec<Widening>,
    ) -> Result<Self, ConfigError> {
        let mut engine = Self::new(config, seed)?;
        validate_schedule(
            &schedule,
            engine.config.genotype_len,
            engine.config.population_size,
        )?;
        engine.schedule = schedule;
        Ok(engine)
    }

    /// Widenings applied so far (0 before the first switch, and always without a schedule).
    pub fn stage(&self) -> usize {
        self.stage
    }

    /// The widenings still to come.
    pub fn schedule(&self) -> &[Widening] {
        &self.schedule
    }

    /// Takes over the genotype archive of `replayed` (the same run, replayed up to this state):
    /// what a state restored from JSON needs before it breeds under `unique_genotypes`.
    pub fn adopt_archive(&mut self, replayed: &Nsga2) {
        self.archive = replayed.archive.clone();
    }

    /// Adds genotypes the run has bred to the archive (rebuilding it after a restore from
    /// JSON without the replayed engine).
    pub fn remember<'a>(&mut self, genotypes: impl IntoIterator<Item = &'a [f64]>) {
        for g in genotypes {
            self.archive.insert(g);
        }
    }

    /// Genotypes in the archive (0 unless `unique_genotypes`).
    pub fn archived(&self) -> usize {
        self.archive.0.len()
    }

    /// Children that were mutated again because they repeated a genotype of the run.
    pub fn redrawn(&self) -> u64 {
        self.redrawn
    }

    /// Issues every individual of the pending generation that is not out yet (initially all of
    /// them; after discards, those). Returns an empty list while all are out or told.
    pub fn ask(&mut self) -> Vec<Candidate> {
        let mut issued = Vec::new();
        for slot in &mut self.pending {
            if slot.state == SlotState::Pending {
                let id = self.next_id;
                self.next_id += 1;
                slot.state = SlotState::Issued { id };
                issued.push(Candidate {
                    id,
                    genotype: slot.genotype.clone(),
                });
            }
        }
        issued
    }

    /// The individuals handed out and not yet told (e.g. to re-dispatch them after a restart).
    pub fn issued(&self) -> Vec<Candidate> {
        self.pending
            .iter()
            .filter_map(|slot| match slot.state {
                SlotState::Issued { id } => Some(Candidate {
                    id,
                    genotype: slot.genotype.clone(),
                }),
                _ => None,
            })
            .collect()
    }

    /// Records the fitness of individual `id` (all objectives maximised). The last one of a
    /// generation completes it.
    pub fn tell(&mut self, id: u64, objectives: &[f64]) -> Result<TellOutcome, AskTellError> {
        if objectives.len() != self.config.objectives {
            return Err(AskTellError::ObjectiveCount {
                expected: self.config.objectives,
                got: objectives.len(),
            });
        }
        if let Some(index) = objectives.iter().position(|v| !v.is_finite()) {
            return Err(AskTellError::NonFinite { id, index });
        }
        let slot = self.slot_mut(id)?;
        if matches!(slot.state, SlotState::Told { .. }) {
            return Err(AskTellError::AlreadyTold(id));
        }
        slot.state = SlotState::Told {
            id,
            objectives: objectives.to_vec(),
        };
        if self
            .pending
            .iter()
            .all(|s| matches!(s.state, SlotState::Told { .. }))
        {
            self.complete_generation();
            Ok(TellOutcome::GenerationComplete {
                next_generation: self.generation,
            })
        } else {
            Ok(TellOutcome::Recorded)
        }
    }

    /// Takes individual `id` (issued or already told) back: its fitness, if any, is forgotten and
    /// the next `ask` re-issues the same genotype under a new id.
    pub fn discard(&mut self, id: u64) -> Result<(), AskTellError> {
        let slot = self.slot_mut(id)?;
        let was_told = matches!(slot.state, SlotState::Told { .. });
        slot.state = SlotState::Pending;
        if was_told {
            self.discarded += 1;
        }
        Ok(())
    }

    /// The configuration.
    pub fn config(&self) -> &Nsga2Config {
        &self.config
    }

    /// Index of the pending generation (0: the initial population is being evaluated).
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Fitnesses recorded and kept: completed generations plus those told in the pending one.
    pub fn evaluations(&self) -> u64 {
        let told = self
            .pending
            .iter()
            .filter(|s| matches!(s.state, SlotState::Told { .. }))
            .count();
        self.completed_evaluations + told as u64
    }

    /// Evaluations that were told and then discarded.
    pub fn discarded(&self) -> u64 {
        self.discarded
    }

    /// The current parent population (empty until generation 0 is complete).
    pub fn population(&self) -> &[Individual] {
        &self.parents
    }

    /// The parents no other parent dominates.
    pub fn pareto_front(&self) -> Vec<&Individual> {
        let objectives: Vec<&[f64]> = self
            .parents
            .iter()
            .map(|p| p.objectives.as_slice())
            .collect();
        sort_fronts(&objectives)
            .into_iter()
            .next()
            .unwrap_or_default()
            .into_iter()
            .map(|i| &self.parents[i])
            .collect()
    }

    /// The whole state as JSON.
    pub fn to_json(&self) -> Result<String, StateError> {
        Ok(serde_json::to_string(self)?)
    }

    /// Restores a state saved by [`Nsga2::to_json`], checking that it is consistent.
    pub fn from_json(json: &str) -> Result<Self, StateError> {
        let state: Self = serde_json::from_str(json)?;
        state.check()?;
        Ok(state)
    }

    fn slot_mut(&mut self, id: u64) -> Result<&mut Slot, AskTellError> {
        self.pending
            .iter_mut()
            .find(|s| match s.state {
                SlotState::Issued { id: i } | SlotState::Told { id: i, .. } => i == id,
                SlotState::Pending => false,
            })
            .ok_or(AskTellError::UnknownId(id))
    }

    fn complete_generation(&mut self) {
        let told: Vec<Individual> = std::mem::take(&mut self.pending)
            .into_iter()
            .map(|slot| Individual {
                objectives: match slot.state {
                    SlotState::Told { objectives, .. } => objectives,
                    // Unreachable: only called when every slot is told.
                    SlotState::Pending | SlotState::Issued { .. } => Vec::new(),
                },
                genotype: slot.genotype,
            })
            .collect();
        self.completed_evaluations += told.len() as u64;
        self.parents = if self.parents.is_empty() {
            told
        } else {
            let mut merged = std::mem::take(&mut self.parents);
            merged.extend(told);
            let objectives: Vec<&[f64]> = merged.iter().map(|p| p.objectives.as_slice()).collect();
            let keep = survivors(&objectives, self.config.population_size);
            let mut merged: Vec<Option<Individual>> = merged.into_iter().map(Some).collect();
            keep.into_iter().filter_map(|i| merged[i].take()).collect()
        };
        self.generation += 1;
        if self
            .schedule
            .first()
            .is_some_and(|w| self.completed_evaluations >= w.after_evaluations)
        {
            self.widen();
        }
        self.pending = self.breed();
    }

    /// Applies the next widening before breeding: every parent's genes re-expressed in the new
    /// ranges (its phenotype kept), the population size raised. The re-expressed parents join
    /// the archive, so an unmutated copy of one still counts as a repeat.
    fn widen(&mut self) {
        let widening = self.schedule.remove(0);
        for parent in &mut self.parents {
            widening.reexpress(&mut parent.genotype);
        }
        if self.config.unique_genotypes {
            for parent in &self.parents {
                self.archive.insert(&parent.genotype);
            }
        }
        self.config.population_size = widening.population_size;
        self.stage += 1;
        self.widened_at = Some(self.generation);
    }

    /// λ = μ children: tournament winners, recombined in consecutive pairs if SBX is on, mutated.
    fn breed(&mut self) -> Vec<Slot> {
        let mu = self.config.population_size;
        let objectives: Vec<&[f64]> = self
            .parents
            .iter()
            .map(|p| p.objectives.as_slice())
            .collect();
        let winners = select_parents(&objectives, mu, &mut self.rng);
        let mut children: Vec<Vec<f64>> = winners
            .iter()
            .map(|&w| self.parents[w].genotype.clone())
            .collect();
        if let Some(sbx) = self.config.crossover {
            for pair in children.chunks_exact_mut(2) {
                let (a, b) = pair.split_at_mut(1);
                sbx.cross(
                    &mut a[0],
                    &mut b[0],
                    self.config.mutation.bounds,
                    &mut self.rng,
                );
            }
        }
        for child in &mut children {
            if !self.config.unique_genotypes {
                self.config.mutation.mutate(child, &mut self.rng);
                continue;
            }
            let base = child.clone();
            self.config.mutation.mutate(child, &mut self.rng);
            let mut tries = 0u32;
            while self.archive.contains(child) {
                // A repeat (an unmutated copy, or genes clamped back to where an earlier
                // genotype had them): mutate the same parent again. After a few tries force a
                // change, one gene at a time, so a small per-gene probability still ends.
                tries += 1;
                self.redrawn += 1;
                child.copy_from_slice(&base);
                if tries <= FREE_REDRAWS {
                    self.config.mutation.mutate(child, &mut self.rng);
                } else {
                    let gene = self.rng.random_range(0..child.len());
                    let forced = MutationConfig {
                        gene_probability: 1.0,
                        ..self.config.mutation
                    };
                    forced.mutate(&mut child[gene..=gene], &mut self.rng);
                }
                if tries >= MAX_REDRAWS {
                    // Unreachable with σ > 0 (validated) but for clamped genes that every
                    // draw puts back on their bound; breeding must end all the same.
                    break;
                }
            }
            self.archive.insert(child);
        }
        children
            .into_iter()
            .map(|genotype| Slot {
                genotype,
                state: SlotState::Pending,
            })
            .collect()
    }

    /// Invariants a deserialised state must satisfy before the engine may use it.
    fn check(&self) -> Result<(), StateError> {
        self.config.validate()?;
        let cfg = &self.config;
        let bad = |what: String| Err(StateError::Inconsistent(what));
        if self.pending.len() != cfg.population_size {
            return bad(format!(
                "pending generation has {} individuals, population size is {}",
                self.pending.len(),
                cfg.population_size
            ));
        }
        let expected_parents = if self.generation == 0 {
            0
        } else {
            cfg.population_size
        };
        // Right after a widening the parents are the smaller population of before it.
        let just_widened = self.widened_at == Some(self.generation)
            && (2..=cfg.population_size).contains(&self.parents.len());
        if self.parents.len() != expected_parents && !just_widened {
            return bad(format!(
                "generation {} has {} parents, expected {expected_parents}",
                self.generation,
                self.parents.len()
            ));
        }
        let genes_ok =
            |g: &[f64]| g.len() == cfg.genotype_len && g.iter().all(|x| (0.0..=1.0).contains(x));
        let objectives_ok =
            |o: &[f64]| o.len() == cfg.objectives && o.iter().all(|v| v.is_finite());
        for (i, p) in self.parents.iter().enumerate() {
            if !genes_ok(&p.genotype) || !objectives_ok(&p.objectives) {
                return bad(format!("parent {i} has a bad genotype or fitness"));
            }
        }
        let mut ids = Vec::new();
        for (i, slot) in self.pending.iter().enumerate() {
            if !genes_ok(&slot.genotype) {
                return bad(format!("pending individual {i} has a bad genotype"));
            }
            match &slot.state {
                SlotState::Pending => {}
                SlotState::Issued { id } => ids.push(*id),
                SlotState::Told { id, objectives } => {
                    if !objectives_ok(objectives) {
                        return bad(format!("pending individual {i} has a bad fitness"));
                    }
                    ids.push(*id);
                }
            }
        }
        validate_schedule(&self.schedule, cfg.genotype_len, cfg.population_size)
            .map_err(|e| StateError::Inconsistent(e.to_string()))?;
        ids.sort_unstable();
        if ids.windows(2).any(|w| w[0] == w[1]) {
            return bad("an id is issued twice".into());
        }
        if ids.last().is_some_and(|&max| max >= self.next_id) {
            return bad("an issued id is not below the next id".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolution::mutation::Bounds;
    use crate::evolution::zdt::Zdt;

    fn config() -> Nsga2Config {
        Nsga2Config {
            population_size: 12,
            genotype_len: 6,
            objectives: 2,
            mutation: MutationConfig {
                sigma: 0.2,
                gene_probability: 0.5,
                bounds: Bounds::Reflect,
            },
            crossover: Some(SbxConfig::default()),
            unique_genotypes: false,
        }
    }

    /// ZDT1 on 6 genes, negated so both objectives are maximised.
    fn fitness(genotype: &[f64]) -> Vec<f64> {
        let [f1, f2] = Zdt::Zdt1.evaluate(genotype).unwrap();
        vec![-f1, -f2]
    }

    fn bits(pop: &[Individual]) -> Vec<(Vec<u64>, Vec<u64>)> {
        pop.iter()
            .map(|p| {
                (
                    p.genotype.iter().map(|g| g.to_bits()).collect(),
                    p.objectives.iter().map(|g| g.to_bits()).collect(),
                )
            })
            .collect()
    }

    fn run_generation_in_order(engine: &mut Nsga2) {
        for c in engine.ask() {
            engine.tell(c.id, &fitness(&c.genotype)).unwrap();
        }
    }

    #[test]
    fn resumed_equals_uninterrupted() {
        const GENERATIONS: u64 = 10;
        let mut plain = Nsga2::new(config(), 2024).unwrap();
        while plain.generation() < GENERATIONS {
            run_generation_in_order(&mut plain);
        }

        let mut resumed = Nsga2::new(config(), 2024).unwrap();
        while resumed.generation() < 4 {
            run_generation_in_order(&mut resumed);
        }
        // Generation 4: tell some in reverse order, discard an issued and a told one, save
        // mid-generation, restore, and finish in a different order.
        let batch = resumed.ask();
        assert_eq!(batch.len(), 12);
        for c in batch[6..].iter().rev() {
            resumed.tell(c.id, &fitness(&c.genotype)).unwrap();
        }
        resumed.discard(batch[0].id).unwrap();
        resumed.discard(batch[7].id).unwrap();
        assert_eq!(resumed.discarded(), 1);
        assert_eq!(resumed.evaluations(), 4 * 12 + 5);
        let json = resumed.to_json().unwrap();
        drop(resumed);
        let mut resumed = Nsga2::from_json(&json).unwrap();
        assert_eq!(resumed.to_json().unwrap(), json, "JSON round trip is exact");
        // Stale ids are refused; the discarded ones come back with their genotypes, new ids.
        assert_eq!(
            resumed.tell(batch[0].id, &[0.0, 0.0]),
            Err(AskTellError::UnknownId(batch[0].id))
        );
        let again = resumed.ask();
        assert_eq!(again.len(), 2);
        assert_eq!(again[0].genotype, batch[0].genotype);
        assert_eq!(again[1].genotype, batch[7].genotype);
        assert!(again.iter().all(|c| c.id > batch[11].id));
        assert!(resumed.ask().is_empty(), "nothing left to issue");
        let mut outstanding = resumed.issued();
        outstanding.reverse();
        for c in outstanding {
            resumed.tell(c.id, &fitness(&c.genotype)).unwrap();
        }
        assert_eq!(resumed.generation(), 5);
        // Save again at a generation boundary, then run to the end.
        let mut resumed = Nsga2::from_json(&resumed.to_json().unwrap()).unwrap();
        while resumed.generation() < GENERATIONS {
            run_generation_in_order(&mut resumed);
        }

        assert_eq!(bits(resumed.population()), bits(plain.population()));
        assert_eq!(resumed.evaluations(), plain.evaluations());
        // The RNG states match too: the next generation is identical.
        let (a, b) = (plain.ask(), resumed.ask());
        let genes = |cs: &[Candidate]| -> Vec<Vec<u64>> {
            cs.iter()
                .map(|c| c.genotype.iter().map(|g| g.to_bits()).collect())
                .collect()
        };
        assert_eq!(genes(&a), genes(&b));
    }

    /// Drives `engine` to `generations` with a schedule drawn from `schedule_seed`: tells in a
    /// shuffled order, discards some issued or told individuals, and saves/restores the state
    /// through JSON at random points.
    fn run_scheduled(mut engine: Nsga2, generations: u64, schedule_seed: u64) -> Nsga2 {
        use crate::evolution::selection::shuffle;
        let mut rng = ChaCha8Rng::seed_from_u64(schedule_seed);
        while engine.generation() < generations {
            engine.ask();
            let mut out = engine.issued();
            shuffle(&mut out, &mut rng);
            let mut told = Vec::new();
            for c in out {
                if rng.random_bool(0.1) {
                    engine.discard(c.id).unwrap();
                } else if rng.random_bool(0.1) && !told.is_empty() {
                    let id = told.remove(0);
                    engine.discard(id).unwrap();
                    engine.tell(c.id, &fitness(&c.genotype)).unwrap();
                    told.push(c.id);
                } else {
                    let outcome = engine.tell(c.id, &fitness(&c.genotype)).unwrap();
                    if outcome != TellOutcome::Recorded {
                        break;
                    }
                    told.push(c.id);
                }
                if rng.random_bool(0.2) {
                    engine = Nsga2::from_json(&engine.to_json().unwrap()).unwrap();
                }
            }
        }
        engine
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
        #[test]
        fn any_schedule_gives_the_uninterrupted_run(seed in 0u64..1000, schedule in proptest::prelude::any::<u64>()) {
            let mut plain = Nsga2::new(config(), seed).unwrap();
            while plain.generation() < 6 {
                run_generation_in_order(&mut plain);
            }
            let scheduled = run_scheduled(Nsga2::new(config(), seed).unwrap(), 6, schedule);
            proptest::prop_assert_eq!(bits(scheduled.population()), bits(plain.population()));
            proptest::prop_assert_eq!(scheduled.evaluations(), plain.evaluations());
        }
    }

    #[test]
    fn telling_order_does_not_matter() {
        let mut forward = Nsga2::new(config(), 5).unwrap();
        let mut backward = Nsga2::new(config(), 5).unwrap();
        for _ in 0..6 {
            run_generation_in_order(&mut forward);
            let mut batch = backward.ask();
            batch.reverse();
            for c in batch {
                backward.tell(c.id, &fitness(&c.genotype)).unwrap();
            }
        }
        assert_eq!(bits(forward.population()), bits(backward.population()));
    }

    #[test]
    fn misuse_is_reported_and_harmless() {
        let mut engine = Nsga2::new(config(), 1).unwrap();
        let batch = engine.ask();
        let before = engine.clone();
        assert_eq!(
            engine.tell(batch[0].id, &[1.0]),
            Err(AskTellError::ObjectiveCount {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            engine.tell(batch[0].id, &[1.0, f64::NAN]),
            Err(AskTellError::NonFinite {
                id: batch[0].id,
                index: 1
            })
        );
        assert_eq!(
            engine.tell(999, &[1.0, 1.0]),
            Err(AskTellError::UnknownId(999))
        );
        assert_eq!(engine.discard(999), Err(AskTellError::UnknownId(999)));
        assert_eq!(engine, before);
        engine.tell(batch[0].id, &[1.0, 1.0]).unwrap();
        assert_eq!(
            engine.tell(batch[0].id, &[1.0, 1.0]),
            Err(AskTellError::AlreadyTold(batch[0].id))
        );
    }

    #[test]
    fn bad_configs_and_states_are_rejected() {
        let mut cfg = config();
        cfg.population_size = 1;
        assert_eq!(Nsga2::new(cfg, 0), Err(ConfigError::PopulationSize(1)));
        let mut cfg = config();
        cfg.mutation.gene_probability = -1.0;
        assert!(matches!(Nsga2::new(cfg, 0), Err(ConfigError::Mutation(_))));

        assert!(matches!(Nsga2::from_json("{"), Err(StateError::Json(_))));
        let engine = Nsga2::new(config(), 3).unwrap();
        let mut value: serde_json::Value =
            serde_json::from_str(&engine.to_json().unwrap()).unwrap();
        value["pending"][0]["genotype"][0] = serde_json::json!(1.5);
        assert!(matches!(
            Nsga2::from_json(&value.to_string()),
            Err(StateError::Inconsistent(_))
        ));
        let mut value: serde_json::Value =
            serde_json::from_str(&engine.to_json().unwrap()).unwrap();
        value["generation"] = serde_json::json!(3);
        assert!(matches!(
            Nsga2::from_json(&value.to_string()),
            Err(StateError::Inconsistent(_))
        ));
    }

    #[test]
    fn elitism_never_loses_the_front() {
        // While the merged first front fits in μ it survives whole, so the parents' hypervolume
        // cannot decrease from one generation to the next.
        let mut engine = Nsga2::new(config(), 77).unwrap();
        run_generation_in_order(&mut engine);
        let hv = |e: &Nsga2| {
            let pts: Vec<[f64; 2]> = e
                .pareto_front()
                .iter()
                .map(|p| [-p.objectives[0], -p.objectives[1]])
                .collect();
            crate::evolution::hypervolume::hypervolume_2d_min(&pts, [1.1, 10.0]).unwrap()
        };
        let mut last = hv(&engine);
        let mut checked = 0;
        for _ in 0..30 {
            run_generation_in_order(&mut engine);
            let now = hv(&engine);
            // A front of fewer than μ survivors means no front member was cut by crowding.
            if engine.pareto_front().len() < 12 {
                assert!(now >= last - 1e-12, "{now} < {last}");
                checked += 1;
            }
            last = now;
        }
        assert!(checked >= 5, "only {checked} generations checked");
        assert!(last > 0.0);
    }

    /// Every genotype handed out over `generations` generations of a ZDT1 run with a small
    /// per-gene probability and clamping, where repeats are common.
    fn asked_genotypes(unique: bool, generations: u64, seed: u64) -> (Vec<Vec<u64>>, Nsga2) {
        let cfg = Nsga2Config {
            population_size: 20,
            genotype_len: 30,
            objectives: 2,
            mutation: MutationConfig {
                sigma: 1.0 / 6.0,
                gene_probability: 1.0 / 30.0,
                bounds: Bounds::Clamp,
            },
            crossover: None,
            unique_genotypes: unique,
        };
        let mut engine = Nsga2::new(cfg, seed).unwrap();
        let mut asked = Vec::new();
        while engine.generation() < generations {
            for c in engine.ask() {
                asked.push(c.genotype.iter().map(|g| g.to_bits()).collect());
                let [f1, f2] = Zdt::Zdt1.evaluate(&c.genotype).unwrap();
                engine.tell(c.id, &[-f1, -f2]).unwrap();
            }
        }
        (asked, engine)
    }

    fn repeats(asked: &[Vec<u64>]) -> usize {
        let distinct: std::collections::HashSet<&Vec<u64>> = asked.iter().collect();
        asked.len() - distinct.len()
    }

    #[test]
    fn unique_genotypes_never_evaluates_one_twice() {
        for seed in 0..5 {
            let (asked, engine) = asked_genotypes(true, 60, seed);
            assert_eq!(asked.len(), 1200);
            assert_eq!(repeats(&asked), 0, "seed {seed}");
            assert!(engine.redrawn() > 0, "the rule had repeats to act on");
            assert_eq!(
                engine.archived(),
                1200 + 20,
                "bred, and the pending generation"
            );
            // Without the rule the same operator repeats about (29/30)³⁰ ≈ 36 % of children.
            let (plain, _) = asked_genotypes(false, 60, seed);
            assert!(repeats(&plain) > 200, "seed {seed}: {}", repeats(&plain));
        }
    }

    #[test]
    fn unique_genotypes_resume_with_the_adopted_or_rebuilt_archive() {
        let (_, uninterrupted) = asked_genotypes(true, 30, 9);
        let (_, mut at_10) = asked_genotypes(true, 10, 9);
        let json = at_10.to_json().unwrap();
        // Restored from JSON the archive is empty; taken over from the replayed engine, or
        // rebuilt from every genotype bred so far, the run goes on as if uninterrupted.
        let mut adopted = Nsga2::from_json(&json).unwrap();
        assert_eq!(adopted.archived(), 0);
        adopted.adopt_archive(&at_10);
        let mut rebuilt = Nsga2::from_json(&json).unwrap();
        let (asked, _) = asked_genotypes(true, 10, 9);
        let genes: Vec<Vec<f64>> = asked
            .iter()
            .map(|g| g.iter().map(|b| f64::from_bits(*b)).collect())
            .collect();
        rebuilt.remember(genes.iter().map(|g| g.as_slice()));
        rebuilt.remember(
            at_10
                .ask()
                .iter()
                .map(|c| c.genotype.as_slice())
                .collect::<Vec<_>>(),
        );
        for engine in [&mut adopted, &mut rebuilt] {
            while engine.generation() < 30 {
                run_zdt30_generation(engine);
            }
            assert_eq!(bits(engine.population()), bits(uninterrupted.population()));
            assert_eq!(engine.redrawn(), uninterrupted.redrawn());
        }
    }

    fn run_zdt30_generation(engine: &mut Nsga2) {
        for c in engine.ask() {
            let [f1, f2] = Zdt::Zdt1.evaluate(&c.genotype).unwrap();
            engine.tell(c.id, &[-f1, -f2]).unwrap();
        }
    }

    #[test]
    fn unique_genotypes_need_a_step() {
        let mut cfg = config();
        cfg.unique_genotypes = true;
        cfg.mutation.sigma = 0.0;
        assert_eq!(cfg.validate(), Err(ConfigError::UniqueNeedsStep));
    }

    #[test]
    fn a_widening_re_expresses_the_parents_and_grows_the_population() {
        let mut cfg = config();
        cfg.unique_genotypes = true;
        let widening = Widening {
            after_evaluations: 24,
            population_size: 20,
            from: vec![(0.25, 0.5); 6],
            to: vec![(0.0, 1.0); 6],
        };
        let mut plain = Nsga2::new(cfg.clone(), 9).unwrap();
        let mut scheduled = Nsga2::with_schedule(cfg, 9, vec![widening.clone()]).unwrap();
        for _ in 0..2 {
            run_generation_in_order(&mut plain);
            run_generation_in_order(&mut scheduled);
        }
        // Two generations of 12: the switch happened at the second one's end, before breeding.
        assert_eq!((plain.stage(), scheduled.stage()), (0, 1));
        assert!(scheduled.schedule().is_empty());
        let mut expected = plain.population().to_vec();
        for p in &mut expected {
            widening.reexpress(&mut p.genotype);
        }
        assert_eq!(bits(scheduled.population()), bits(&expected));
        for (old, new) in plain.population().iter().zip(scheduled.population()) {
            for (g, h) in old.genotype.iter().zip(&new.genotype) {
                let (v, w) = (0.25 + g * 0.25, h * 1.0);
                assert!((v - w).abs() <= f64::EPSILON, "{v} became {w}");
            }
        }
        assert_eq!(
            scheduled.ask().len(),
            20,
            "the first wider generation has μ′ children"
        );
        // Its state (mid-switch: 12 parents, 20 pending) round-trips and checks.
        let restored = Nsga2::from_json(&scheduled.to_json().unwrap()).unwrap();
        let mut restored = restored;
        restored.adopt_archive(&scheduled);
        assert_eq!(restored, scheduled);
        for c in scheduled.issued() {
            scheduled.tell(c.id, &fitness(&c.genotype)).unwrap();
        }
        assert_eq!(scheduled.population().len(), 20, "survival keeps μ′");
    }

    #[test]
    fn a_schedule_that_narrows_is_refused() {
        let narrowing = Widening {
            after_evaluations: 24,
            population_size: 12,
            from: vec![(0.0, 1.0); 6],
            to: vec![(0.25, 0.5); 6],
        };
        assert!(matches!(
            Nsga2::with_schedule(config(), 1, vec![narrowing]),
            Err(ConfigError::Schedule(WideningError::Narrows { .. }))
        ));
    }
}
