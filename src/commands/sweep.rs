//! `eamarl sweep`: train an experiment file's grid, list it, run one cell, or emit it for
//! Slurm / GNU parallel.

use super::{refuse_existing, write_output};
use crate::Error;
use crate::cli::{Emit, SweepArgs};
use crate::tools::sweep::{self, Grid, Scale, SlurmOptions, SweepOptions};

pub fn run(a: SweepArgs) -> Result<(), Error> {
    let scale = Scale {
        runs: a.runs,
        episodes: a.episodes,
        seeds: a.seeds,
        device: a.device,
    };
    let grid = Grid::load(&a.file, scale)?;
    let exe = std::env::current_exe().map_err(|e| Error::Io {
        path: "eamarl".into(),
        message: format!("cannot find this executable: {e}"),
    })?;
    if let Some(k) = a.cell {
        println!("{}", sweep::run_cell(&grid, k, !a.quiet)?);
        return Ok(());
    }
    if a.list {
        for (k, c) in grid.cells.iter().enumerate() {
            let state = sweep::cell_state(&grid.dir(c), c)?;
            println!("{k:>4}  {:<40} {state:?}", grid.dir(c).display());
        }
        return Ok(());
    }
    if let Some(kind) = a.emit {
        if let Some(path) = &a.out {
            refuse_existing(path, a.force)?;
        }
        let text = match kind {
            Emit::Slurm => {
                let o = SlurmOptions {
                    cpus_per_task: a.cpus_per_task.unwrap_or(grid.threads_per_run),
                    mem: a.mem,
                    time: a.time,
                    partition: a.partition,
                    max_parallel: a.max_parallel,
                };
                // Slurm opens each task's output file before the task runs: its folder
                // (eamarl's own) must exist already
                let logs = grid.runs.join(".sweep-logs");
                std::fs::create_dir_all(&logs).map_err(|e| Error::Io {
                    path: logs.display().to_string(),
                    message: e.to_string(),
                })?;
                sweep::emit_slurm(&grid, &exe, &o)
            }
            Emit::Parallel => sweep::emit_parallel(&grid, &exe),
        };
        match &a.out {
            Some(path) => {
                write_output(path, &text)?;
                println!("wrote {} ({} runs)", path.display(), grid.cells.len());
            }
            None => print!("{text}"),
        }
        return Ok(());
    }
    for d in &grid.devices {
        d.open()
            .map_err(|e| Error::Usage(format!("{}: {e}", a.file.display())))?;
    }
    let opts = SweepOptions {
        jobs: a.jobs.unwrap_or_else(|| sweep::default_jobs(&grid)),
        progress: !a.quiet,
        exe,
        only: a.only,
    };
    let outcome = sweep::sweep(&grid, &opts)?;
    println!(
        "{}: {} -> {}",
        a.file.display(),
        outcome.line(),
        grid.runs.display()
    );
    for (name, err) in &outcome.failed {
        println!("  failed {name}: {err}");
    }
    if !outcome.interrupted.is_empty() {
        return Err(Error::Interrupted(format!(
            "sweep stopped with {} runs left; the same command resumes them",
            outcome.interrupted.len()
        )));
    }
    if !outcome.failed.is_empty() {
        return Err(Error::Failed(format!(
            "{} of {} runs failed (their logs: {})",
            outcome.failed.len(),
            grid.cells.len(),
            grid.runs.join(".sweep-logs").display()
        )));
    }
    Ok(())
}
