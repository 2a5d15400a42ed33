//! The local runner: every unfinished cell of a grid, `--jobs` at a time, each as its own
//! process, with a progress bar per cell and one for the sweep; Ctrl-C asks every running cell
//! to checkpoint and stop.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::Error;
use crate::tools::sweep::cell::{CellState, cell_state, episodes_logged, error_line, log_path};
use crate::tools::sweep::grid::{Cell, Grid, absolute};

/// Options of `eamarl sweep` on this machine.
#[derive(Clone, Debug)]
pub struct SweepOptions {
    /// Cells trained at once.
    pub jobs: usize,
    /// Draw progress bars (when stderr is a terminal).
    pub progress: bool,
    /// The `eamarl` executable each cell runs (the current one).
    pub exe: PathBuf,
    /// Train only the cells whose run name contains one of these (all when empty).
    pub only: Vec<String>,
}

/// What a sweep did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SweepOutcome {
    pub skipped: Vec<String>,
    pub trained: Vec<String>,
    pub failed: Vec<(String, String)>,
    pub interrupted: Vec<String>,
    /// Being trained by another process (another sweep, a Slurm task) when this one looked.
    pub busy: Vec<String>,
}

impl SweepOutcome {
    pub fn line(&self) -> String {
        let busy = if self.busy.is_empty() {
            String::new()
        } else {
            format!(", {} left to the process training them", self.busy.len())
        };
        format!(
            "{} trained, {} already finished, {} failed, {} interrupted{busy}",
            self.trained.len(),
            self.skipped.len(),
            self.failed.len(),
            self.interrupted.len()
        )
    }
}

struct Running {
    k: usize,
    child: Child,
    bar: ProgressBar,
    /// SIGTERM sent (once: a second one would end the run without its checkpoint).
    stopping: bool,
}

/// Send SIGTERM to a cell's process (it checkpoints at the next episode boundary and exits).
fn terminate(child: &Child) {
    // SAFETY: kill(2) with a pid we spawned and have not yet reaped; no memory is touched.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
}

/// Train every cell of `grid` that is not finished, `opts.jobs` at a time, each as its own
/// process (`eamarl sweep FILE --cell K`). Ctrl-C / SIGTERM: every running cell is asked to
/// checkpoint and stop, no new cell starts; the same command later resumes them.
pub fn sweep(grid: &Grid, opts: &SweepOptions) -> Result<SweepOutcome, Error> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())
            .map_err(|e| Error::Usage(format!("cannot install signal handlers: {e}")))?;
    }
    let logs = grid.runs.join(".sweep-logs");
    fs::create_dir_all(&logs).map_err(|e| Error::io(&logs, e))?;
    let mut local = Local::scan(grid, opts)?;
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        if !stopping {
            local.start_cells()?;
        }
        if local.running.is_empty() {
            break;
        }
        if stopping {
            local.stop_cells();
        }
        std::thread::sleep(Duration::from_millis(200));
        local.poll()?;
    }
    local.total.finish_and_clear();
    if stop.load(Ordering::Relaxed) {
        let left = local
            .pending
            .iter()
            .map(|(k, _)| grid.cells[*k].name.clone());
        local.out.interrupted.extend(left);
    }
    Ok(local.out)
}

/// A sweep on this machine as it goes: the cells waiting (with the episodes each has done),
/// the running ones, what became of the others, and the progress bars.
struct Local<'a> {
    grid: &'a Grid,
    opts: &'a SweepOptions,
    mp: MultiProgress,
    /// The sweep's bar (episodes of every chosen cell) and a running cell's bar's style.
    total: ProgressBar,
    style: ProgressStyle,
    out: SweepOutcome,
    pending: std::collections::VecDeque<(usize, u64)>,
    running: Vec<Running>,
    /// Episodes of the cells done, busy or failed.
    finished_eps: u64,
    /// The experiment file, absolute, for the cells' processes.
    file: PathBuf,
}

impl<'a> Local<'a> {
    /// The bars, and every chosen cell's state: finished, busy and failed ones reported, new
    /// and interrupted ones queued.
    fn scan(grid: &'a Grid, opts: &'a SweepOptions) -> Result<Self, Error> {
        let mp = MultiProgress::with_draw_target(if opts.progress {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        });
        let chosen =
            |c: &Cell| opts.only.is_empty() || opts.only.iter().any(|o| c.name.contains(o));
        let cells: Vec<(usize, &Cell)> = grid
            .cells
            .iter()
            .enumerate()
            .filter(|(_, c)| chosen(c))
            .collect();
        if cells.is_empty() {
            return Err(Error::Usage(format!(
                "{}: --only {}: no run of the grid has such a name",
                grid.file.display(),
                opts.only.join(", ")
            )));
        }
        let total_eps: u64 = cells.iter().map(|(_, c)| c.episodes as u64).sum();
        let total = mp.add(ProgressBar::new(total_eps));
        total.set_style(
            ProgressStyle::with_template(
                "{prefix:>12} [{bar:30}] {pos}/{len} episodes  {elapsed_precise} ETA {eta_precise}  {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        total.set_prefix(grid.name.clone());
        let style = ProgressStyle::with_template("{prefix:>28} [{bar:30}] {pos}/{len}  ETA {eta}")
            .expect("valid template")
            .progress_chars("=> ");
        let mut local = Self {
            grid,
            opts,
            mp,
            total,
            style,
            out: SweepOutcome::default(),
            pending: Default::default(),
            running: Vec::new(),
            finished_eps: 0,
            file: absolute(&grid.file),
        };
        for (k, cell) in cells {
            match cell_state(&grid.dir(cell), cell)? {
                CellState::Done { .. } => local.skipped(cell),
                CellState::Busy => local.busy(cell),
                CellState::Failed { error } => {
                    local.say(format!("failed   {} (earlier): {error}", cell.name));
                    local.out.failed.push((cell.name.clone(), error));
                    local.finished_eps += cell.episodes as u64;
                }
                CellState::New => local.pending.push_back((k, 0u64)),
                CellState::Resume { episodes_done } => {
                    local.pending.push_back((k, episodes_done as u64))
                }
            }
        }
        local.total.set_position(local.finished_eps);
        // ETA from this sweep's own pace, not from the cells finished before it
        local.total.reset_eta();
        Ok(local)
    }

    /// A line above the bars (on stderr when they are hidden).
    fn say(&self, line: String) {
        if self.mp.is_hidden() {
            eprintln!("{line}");
        } else {
            let _ = self.mp.println(line);
        }
    }

    fn skipped(&mut self, cell: &Cell) {
        self.out.skipped.push(cell.name.clone());
        self.finished_eps += cell.episodes as u64;
    }

    fn busy(&mut self, cell: &Cell) {
        self.say(busy_line(&cell.name));
        self.out.busy.push(cell.name.clone());
        self.finished_eps += cell.episodes as u64;
    }

    /// Start waiting cells until `--jobs` run, each checked again first: another process may
    /// have taken (or finished) it since the scan.
    fn start_cells(&mut self) -> Result<(), Error> {
        let grid = self.grid;
        while self.running.len() < self.opts.jobs.max(1) {
            let Some((k, base)) = self.pending.pop_front() else {
                break;
            };
            let cell = &grid.cells[k];
            match cell_state(&grid.dir(cell), cell)? {
                CellState::Busy => self.busy(cell),
                CellState::Done { .. } => self.skipped(cell),
                _ => self.start(k, base)?,
            }
        }
        Ok(())
    }

    /// Cell `k`'s process (`base` episodes done), its log, its bar.
    fn start(&mut self, k: usize, base: u64) -> Result<(), Error> {
        let (grid, exe) = (self.grid, &self.opts.exe);
        let cell = &grid.cells[k];
        let log = log_path(grid, cell);
        let log_file = fs::File::create(&log).map_err(|e| Error::io(&log, e))?;
        let mut cmd = Command::new(exe);
        cmd.arg("sweep")
            .arg(&self.file)
            .arg("--cell")
            .arg(k.to_string())
            .args(grid.scale_args())
            .arg("--quiet")
            .stdin(Stdio::null())
            .stdout(log_file.try_clone().map_err(|e| Error::io(&log, e))?)
            .stderr(log_file);
        // its own process group: a terminal's Ctrl-C reaches the sweep only, which then stops
        // each cell with exactly one SIGTERM (a second signal would kill it at once)
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let child = cmd
            .spawn()
            .map_err(|e| Error::io(exe, format!("cannot start a cell: {e}")))?;
        let bar = self
            .mp
            .insert_before(&self.total, ProgressBar::new(cell.episodes as u64));
        bar.set_style(self.style.clone());
        bar.set_prefix(cell.name.clone());
        bar.set_position(base);
        bar.reset_eta();
        let verb = if base > 0 { "resume  " } else { "start   " };
        self.say(format!("{verb} {}", cell.name));
        self.running.push(Running {
            k,
            child,
            bar,
            stopping: false,
        });
        Ok(())
    }

    /// Ask every running cell, once, to checkpoint and exit.
    fn stop_cells(&mut self) {
        for r in &mut self.running {
            if !r.stopping {
                terminate(&r.child);
                r.stopping = true;
            }
        }
        self.total
            .set_message("stopping: each run checkpoints, then exits");
    }

    /// Every running cell's bar moved to the episodes its metrics.csv has logged, and each
    /// one that exited reported: done (0), stopped to resume (130), or failed.
    fn poll(&mut self) -> Result<(), Error> {
        let grid = self.grid;
        let mut live = 0u64;
        let mut still = vec![];
        for mut r in std::mem::take(&mut self.running) {
            let cell = &grid.cells[r.k];
            let status = match r.child.try_wait() {
                Ok(None) => {
                    let now = episodes_logged(&grid.dir(cell)) as u64;
                    r.bar.set_position(now);
                    live += now;
                    still.push(r);
                    continue;
                }
                Ok(Some(status)) => status,
                Err(e) => {
                    let m = format!("cannot wait for the cell's process: {e}");
                    return Err(Error::io(Path::new(&cell.name), m));
                }
            };
            r.bar.finish_and_clear();
            self.mp.remove(&r.bar);
            match status.code() {
                Some(0) => {
                    self.say(format!("done     {}", cell.name));
                    self.out.trained.push(cell.name.clone());
                    self.finished_eps += cell.episodes as u64;
                }
                Some(130) => {
                    self.say(format!("stopped  {} (resumes next time)", cell.name));
                    self.out.interrupted.push(cell.name.clone());
                }
                code => {
                    let err = error_line(&log_path(grid, cell));
                    let code = code.map_or("by signal".to_string(), |c| c.to_string());
                    self.say(format!("FAILED   {} (exit {code}): {err}", cell.name));
                    self.out.failed.push((cell.name.clone(), err));
                    self.finished_eps += cell.episodes as u64;
                }
            }
        }
        self.running = still;
        self.total.set_position(self.finished_eps + live);
        Ok(())
    }
}

/// The sweep's line for a cell another process is training.
fn busy_line(name: &str) -> String {
    format!("busy     {name} (another process trains it; left to it)")
}
