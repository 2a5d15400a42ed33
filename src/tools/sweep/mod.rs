//! `eamarl sweep`: an experiment file (configs × overrides × seeds) expanded into a grid of
//! runs, trained `--jobs` at a time on this machine, or emitted as a Slurm job array or a GNU
//! parallel job list. Every cell is `eamarl sweep FILE --cell K`, which starts its run, resumes
//! it from its checkpoint or skips it when finished, so running a sweep again after a crash,
//! a Ctrl-C or a cancelled job finishes what is left and nothing more.
//!
//! ```text
//! sweep/grid.rs   the experiment file and its grid of cells (configs × overrides × seeds)
//! sweep/cell.rs   one cell: where its run folder stands, running it, its log
//! sweep/local.rs  the local runner: --jobs cells at a time as processes, progress bars
//! sweep/emit.rs   the grid as a Slurm job array or a GNU parallel job list
//! ```

mod cell;
mod emit;
mod grid;
mod local;

pub use cell::{CellState, cell_state, log_path, run_cell};
pub use emit::{SlurmOptions, default_jobs, emit_parallel, emit_slurm};
pub use grid::{Cell, Experiment, Grid, Scale, Seeds};
pub use local::{SweepOptions, SweepOutcome, sweep};
