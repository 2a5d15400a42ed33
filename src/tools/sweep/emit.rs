//! A grid as a Slurm job array (`sbatch`) or a GNU parallel job list: one `eamarl sweep FILE
//! --cell K` per cell, with absolute paths.

use std::path::Path;

use crate::tools::sweep::grid::{Grid, absolute};

/// Resource requests of an emitted Slurm array.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    pub cpus_per_task: usize,
    pub mem: String,
    pub time: String,
    pub partition: Option<String>,
    /// At most this many array tasks at once (`--array=…%N`).
    pub max_parallel: Option<usize>,
}

/// The command of cell `k`, with absolute paths (it may run from any folder, on any node that
/// sees this file system).
fn cell_command(grid: &Grid, exe: &Path, k: &str) -> String {
    let mut parts = vec![
        shell_quote(&absolute(exe).display().to_string()),
        "sweep".into(),
        shell_quote(&absolute(&grid.file).display().to_string()),
        "--cell".into(),
        k.to_string(),
    ];
    parts.extend(grid.scale_args().iter().map(|a| shell_quote(a)));
    parts.push("--quiet".into());
    parts.join(" ")
}

fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-=:,+".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// An `sbatch` script: one array task per cell, each `eamarl sweep FILE --cell $SLURM_ARRAY_TASK_ID`
/// run from this folder (relative config paths resolve as here). Resubmitting it after a
/// timeout or a cancel resumes the unfinished cells and skips the finished ones.
pub fn emit_slurm(grid: &Grid, exe: &Path, o: &SlurmOptions) -> String {
    let cwd = absolute(Path::new("."));
    let logs = absolute(&grid.runs.join(".sweep-logs"));
    let n = grid.cells.len();
    let mut s = String::from("#!/bin/bash\n");
    s += &format!(
        "# eamarl sweep {} ({n} runs) as a Slurm job array.\n",
        grid.file.display()
    );
    s += "# Submit: sbatch THIS_FILE. Resubmit after a timeout or scancel: finished runs are\n";
    s += "# skipped, interrupted ones resume from their checkpoints.\n";
    s += &format!("#SBATCH --job-name={}\n", shell_quote(&grid.name));
    s += &format!(
        "#SBATCH --array=0-{}{}\n",
        n - 1,
        o.max_parallel.map_or(String::new(), |m| format!("%{m}"))
    );
    s += &format!("#SBATCH --cpus-per-task={}\n", o.cpus_per_task);
    s += &format!("#SBATCH --mem={}\n", o.mem);
    s += &format!("#SBATCH --time={}\n", o.time);
    if let Some(p) = &o.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    s += &format!("#SBATCH --output={}/slurm-%A_%a.out\n", logs.display());
    // SIGTERM 120 s before the time limit: the run checkpoints and exits, a resubmit resumes
    s += "#SBATCH --signal=TERM@120\n";
    s += "set -euo pipefail\n";
    s += &format!("cd {}\n", shell_quote(&cwd.display().to_string()));
    s += &format!(
        "exec {}\n",
        cell_command(grid, exe, "\"$SLURM_ARRAY_TASK_ID\"")
    );
    s
}

/// A GNU parallel job list: one cell command per line (`parallel -j N --joblog LOG < FILE`).
pub fn emit_parallel(grid: &Grid, exe: &Path) -> String {
    let cwd = absolute(Path::new("."));
    (0..grid.cells.len())
        .map(|k| {
            format!(
                "cd {} && {}\n",
                shell_quote(&cwd.display().to_string()),
                cell_command(grid, exe, &k.to_string())
            )
        })
        .collect()
}

/// Default `--jobs`: the cores divided by the threads each run uses.
pub fn default_jobs(grid: &Grid) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (cores / grid.threads_per_run).max(1)
}
