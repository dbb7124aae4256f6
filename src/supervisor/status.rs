//! Where an experiment stands, how a run ends, and why the supervisor fails.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::config::ConfigError;
use super::journal::{JournalError, Summary};

/// Where an experiment stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// In progress.
    Running,
    /// Was running when its process went away (killed, crashed, the machine stopped); the same
    /// command resumes it. Never journaled: a listing finds it from the run lock.
    Interrupted,
    /// Paused by the operator.
    Paused,
    /// Stopped by the operator; resumable.
    Aborted,
    /// The budget is spent.
    Finished,
}

/// How a call to [`Supervisor::run`] ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnd {
    /// The experiment is complete.
    Finished(Summary),
    /// The operator aborted; [`Supervisor::resume`] (or `run` again) continues.
    Aborted,
}

/// A supervisor failure. Faults of the robot are not errors (they are journaled and handled);
/// these are problems with the files or the journal itself.
#[derive(Debug, Error)]
pub enum SupervisorError {
    /// The configuration is unusable.
    #[error("experiment configuration: {0}")]
    Config(#[from] ConfigError),
    /// A file or journal problem.
    #[error(transparent)]
    Journal(#[from] JournalError),
    /// Another process runs the experiment.
    #[error(transparent)]
    Lock(#[from] super::lock::LockError),
    /// `create` found an experiment already there.
    #[error("{0}: an experiment already exists there")]
    AlreadyExists(PathBuf),
    /// No `config.json` in the directory.
    #[error("{0}: not an experiment directory (no config.json)")]
    NotAnExperiment(PathBuf),
    /// `open_or_create` found an experiment with another configuration under the same id.
    #[error(
        "{}: holds an experiment of the same id with a different configuration ({}); run the \
         command that created it to resume it, or give this one another --id",
        .dir.display(), .differences.join("; ")
    )]
    ConfigMismatch {
        /// The experiment directory.
        dir: PathBuf,
        /// What differs (see [`ExperimentConfig::differences`]).
        differences: Vec<String>,
    },
    /// The journal's lines contradict each other or the engine.
    #[error("{path}:{line}: journal does not replay: {reason}")]
    Replay {
        /// The journal.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What did not match.
        reason: String,
    },
}
