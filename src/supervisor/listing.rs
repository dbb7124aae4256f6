//! Experiments read without running them: one experiment's progress, and the listing of a
//! state directory.

use std::path::{Path, PathBuf};

use super::journal::{ExperimentDir, JournalError};

use super::run::{replay, view_of, ExperimentView};
use super::status::*;

/// The progress of the experiment in `dir`, read without changing anything (a torn last line is
/// reported, not cut off).
pub fn show_experiment(dir: &Path) -> Result<ExperimentView, SupervisorError> {
    let (state, _, _, torn) = replay(&ExperimentDir::new(dir))?;
    let mut view = view_of(&state, dir, torn);
    if view.status == Status::Running && super::lock::is_held(dir) == Some(false) {
        view.status = Status::Interrupted;
    }
    Ok(view)
}

/// One directory of a listing.
#[derive(Debug)]
pub struct ExperimentListing {
    /// The directory.
    pub dir: PathBuf,
    /// Its progress, or why it cannot be read (one bad experiment does not hide the others).
    pub view: Result<ExperimentView, SupervisorError>,
}

/// Every experiment under `state_dir` (subdirectories holding a `config.json`), sorted by
/// directory name. A missing state directory lists nothing.
pub fn list_experiments(state_dir: &Path) -> Result<Vec<ExperimentListing>, SupervisorError> {
    let entries = match std::fs::read_dir(state_dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(JournalError::Io {
                path: state_dir.to_path_buf(),
                source,
            }
            .into())
        }
    };
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(super::journal::CONFIG_FILE).is_file())
        .collect();
    dirs.sort();
    Ok(dirs
        .into_iter()
        .map(|dir| ExperimentListing {
            view: show_experiment(&dir),
            dir,
        })
        .collect())
}
