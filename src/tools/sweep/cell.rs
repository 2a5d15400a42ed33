//! One cell of a grid: where its run folder stands ([`CellState`]), running it in this
//! process (`eamarl sweep FILE --cell K`: start, resume or skip), and its log.

use std::fs;
use std::path::{Path, PathBuf};

use crate::Error;
use crate::config::{Source, resolve};
use crate::run::metrics::Summary;
use crate::tools::sweep::grid::{Cell, Grid};

/// Where a cell stands, read from its run folder.
#[derive(Clone, Debug, PartialEq)]
pub enum CellState {
    /// No run folder yet.
    New,
    /// A run folder without a finished summary (interrupted, killed), or finished with fewer
    /// episodes than the sweep asks: resumed from its newest checkpoint.
    Resume { episodes_done: usize },
    /// Finished with at least the sweep's episodes.
    Done { episodes: usize },
    /// Being trained by another process now (its lock is held): left to it.
    Busy,
    /// Diverged (or otherwise failed) earlier: reported, not retried (its error is in the
    /// run's summary.json; `eamarl train --force` starts it again).
    Failed { error: String },
}

/// Episodes the last row of a run's metrics.csv reached (0 if none).
pub(super) fn episodes_logged(dir: &Path) -> usize {
    let Ok(text) = fs::read_to_string(dir.join("metrics.csv")) else {
        return 0;
    };
    text.lines()
        .skip(1)
        .last()
        .and_then(|l| l.split(',').next())
        .and_then(|e| e.parse().ok())
        .unwrap_or(0)
}

/// The state of `cell`'s run folder `dir`.
pub fn cell_state(dir: &Path, cell: &Cell) -> Result<CellState, Error> {
    if !dir.exists() {
        return Ok(CellState::New);
    }
    // first: a run being created holds its lock before its files are there
    if crate::run::rundir::is_busy(dir) {
        return Ok(CellState::Busy);
    }
    if !crate::run::rundir::is_run(dir) {
        // a folder a run left while being created has run.json but no config.toml yet:
        // train refuses only what is not eamarl's, and says so
        return Ok(CellState::New);
    }
    let summary: Option<Summary> = fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    Ok(match summary {
        Some(s) if s.status == "finished" && s.episodes >= cell.episodes => CellState::Done {
            episodes: s.episodes,
        },
        Some(s) if s.status == "diverged" => CellState::Failed {
            error: s.error.unwrap_or_else(|| "diverged".into()),
        },
        _ => CellState::Resume {
            episodes_done: episodes_logged(dir),
        },
    })
}

/// `eamarl sweep FILE --cell K`: start, resume or skip one cell, in this process.
pub fn run_cell(grid: &Grid, k: usize, progress: bool) -> Result<String, Error> {
    let cell = grid.cells.get(k).ok_or_else(|| {
        Error::Usage(format!(
            "{}: --cell {k}: the grid has cells 0..{}",
            grid.file.display(),
            grid.cells.len()
        ))
    })?;
    let dir = grid.dir(cell);
    let resume = match cell_state(&dir, cell)? {
        CellState::Done { episodes } => {
            return Ok(format!(
                "{}: finished ({episodes} episodes), skipped",
                cell.name
            ));
        }
        CellState::Failed { error } => {
            return Err(Error::Usage(format!(
                "{}: failed earlier: {error}",
                cell.name
            )));
        }
        CellState::Busy => {
            return Ok(format!(
                "{}: being trained by another process, skipped",
                cell.name
            ));
        }
        CellState::New => false,
        CellState::Resume { .. } => true,
    };
    let source = if resume {
        Source::Run(&dir)
    } else {
        Source::File {
            path: &cell.config,
            set: &cell.overrides,
        }
    };
    let run = resolve(source, &cell.flags())?;
    fs::create_dir_all(&grid.runs).map_err(|e| Error::Io {
        path: grid.runs.display().to_string(),
        message: e.to_string(),
    })?;
    let s = crate::run::train::train_command(&run, grid.runs.clone(), resume, false, progress)?;
    Ok(format!(
        "{}: {} {} episodes in {:.1} s",
        cell.name,
        if resume { "resumed to" } else { "trained" },
        s.episodes,
        s.wall_s
    ))
}

/// The log of a cell's process: `<runs>/.sweep-logs/<name>.log` (eamarl's own folder).
pub fn log_path(grid: &Grid, cell: &Cell) -> PathBuf {
    grid.runs
        .join(".sweep-logs")
        .join(format!("{}.log", cell.name))
}

/// The error line a failed cell printed (its log's last `error:` line).
pub(super) fn error_line(log: &Path) -> String {
    fs::read_to_string(log)
        .ok()
        .and_then(|t| {
            t.lines()
                .rev()
                .find(|l| l.starts_with("error: "))
                .map(|l| l.trim_start_matches("error: ").to_string())
        })
        .unwrap_or_else(|| format!("no error line; see {}", log.display()))
}
