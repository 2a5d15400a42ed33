//! `eamarl sweep`: an experiment file (configs × overrides × seeds) expanded into a grid of
//! runs, trained `--jobs` at a time on this machine, or emitted as a Slurm job array or a GNU
//! parallel job list. Every cell is `eamarl sweep FILE --cell K`, which starts its run, resumes
//! it from its checkpoint or skips it when finished, so running a sweep again after a crash,
//! a Ctrl-C or a cancelled job finishes what is left and nothing more.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Deserialize;

use crate::Error;
use crate::config::{DeviceKind, Flags, Source, resolve};
use crate::run::metrics::Summary;

/// Seeds of an experiment: a list, or a count `n` meaning seeds 1..=n.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Seeds {
    Count(u64),
    List(Vec<u64>),
}

/// An experiment file (TOML). Paths are relative to the folder the command runs in, like
/// `--config` of `eamarl train`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Names the sweep (the Slurm job name).
    pub name: String,
    /// Folder the runs go in (`--runs` overrides it).
    pub runs: PathBuf,
    /// The configs of the grid, in order.
    pub configs: Vec<PathBuf>,
    /// Seeds of every cell: `[1, 2, 3]` or a count (`10` = seeds 1..=10).
    pub seeds: Seeds,
    /// Training episodes of every run.
    pub episodes: usize,
    /// Device of every run (default: each config's).
    #[serde(default)]
    pub device: Option<DeviceKind>,
    /// Compute threads of every run (default: each config's).
    #[serde(default)]
    pub threads: Option<usize>,
    /// Values set in every run's config (dotted keys: `"train.log_every" = 100`).
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// Values to cross with the configs: each key's list is one axis of the grid
    /// (`"algo.ea.times" = [0, 1, 3]`); a run's name gains `-<last key part><value>`.
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
}

/// Command-line changes to an experiment (scale it down, put the runs elsewhere).
#[derive(Clone, Debug, Default)]
pub struct Scale {
    pub runs: Option<PathBuf>,
    pub episodes: Option<usize>,
    /// Keep the first N seeds.
    pub seeds: Option<usize>,
    /// Train every run on this device instead of the file's (or each config's).
    pub device: Option<DeviceKind>,
}

/// One run of the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub name: String,
    pub config: PathBuf,
    pub seed: u64,
    /// `set` then this cell's grid values.
    pub overrides: Vec<(String, toml::Value)>,
    pub episodes: usize,
    pub device: Option<DeviceKind>,
    pub threads: Option<usize>,
}

impl Cell {
    /// What the cell sets on top of its config, as command-line flags would.
    pub fn flags(&self) -> Flags {
        Flags {
            seed: Some(self.seed),
            episodes: Some(self.episodes),
            device: self.device,
            name: Some(self.name.clone()),
            threads: self.threads,
        }
    }
}

/// The grid of an experiment file: its cells in order (seed-major: every config and override
/// of seed 1 first, so a sweep stopped half-way has all of its rows at fewer seeds).
#[derive(Clone, Debug)]
pub struct Grid {
    pub file: PathBuf,
    pub name: String,
    pub runs: PathBuf,
    pub cells: Vec<Cell>,
    pub scale: Scale,
    /// The most compute threads any new run of the grid uses (its config's, or the file's).
    pub threads_per_run: usize,
    /// The devices new runs of the grid train on (each opened before a sweep starts).
    pub devices: Vec<DeviceKind>,
}

fn bad(file: &Path, key: &str, msg: impl std::fmt::Display) -> Error {
    Error::Usage(format!("{}: {key}: {msg}", file.display()))
}

/// A grid value as it appears in a run name: `3`, `0.01`, `fresh` (other characters → `_`).
fn name_part(v: &toml::Value) -> String {
    let s = match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Grid {
    /// Read an experiment file, expand its grid and check every cell's config (with its
    /// overrides) before anything runs.
    pub fn load(file: &Path, scale: Scale) -> Result<Self, Error> {
        let text = fs::read_to_string(file)
            .map_err(|e| bad(file, "(file)", format!("cannot read: {e}")))?;
        let exp: Experiment = toml::from_str(&text)
            .map_err(|e| bad(file, "(file)", e.message().replace('\n', " ")))?;
        Self::expand(file, exp, scale)
    }

    /// The cells of `exp` (read from `file`).
    pub fn expand(file: &Path, exp: Experiment, scale: Scale) -> Result<Self, Error> {
        let mut seeds: Vec<u64> = match &exp.seeds {
            Seeds::Count(n) => (1..=*n).collect(),
            Seeds::List(v) => v.clone(),
        };
        if seeds.is_empty() {
            return Err(bad(file, "seeds", "no seeds"));
        }
        if seeds.iter().collect::<BTreeSet<_>>().len() != seeds.len() {
            return Err(bad(file, "seeds", "a seed is listed twice"));
        }
        if let Some(n) = scale.seeds {
            if n == 0 {
                return Err(Error::Usage("--seeds must be at least 1".into()));
            }
            seeds.truncate(n);
        }
        let episodes = scale.episodes.unwrap_or(exp.episodes);
        if episodes == 0 {
            return Err(bad(file, "episodes", "must be at least 1"));
        }
        if exp.configs.is_empty() {
            return Err(bad(file, "configs", "no configs"));
        }
        if let Some(t) = exp.threads
            && t == 0
        {
            return Err(bad(file, "threads", "must be at least 1"));
        }
        for (k, vs) in &exp.grid {
            if vs.is_empty() {
                return Err(bad(file, &format!("grid.{k}"), "an empty list"));
            }
        }
        // the grid's value combinations, the last key varying fastest
        let mut combos: Vec<Vec<(String, toml::Value)>> = vec![vec![]];
        for (k, vs) in &exp.grid {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    vs.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((k.clone(), v.clone()));
                        c
                    })
                })
                .collect();
        }
        let fixed: Vec<(String, toml::Value)> = exp
            .set
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let mut cells = Vec::new();
        let mut names = BTreeMap::new();
        let mut threads_per_run = 1;
        let mut devices = Vec::new();
        let device = scale.device.or(exp.device);
        for &seed in &seeds {
            for config in &exp.configs {
                for combo in &combos {
                    let overrides: Vec<_> = fixed.iter().chain(combo).cloned().collect();
                    let flags = Flags {
                        seed: Some(seed),
                        episodes: Some(episodes),
                        device,
                        threads: exp.threads,
                        ..Default::default()
                    };
                    // every cell must be a valid run before any is trained
                    let source = Source::File {
                        path: config,
                        set: &overrides,
                    };
                    let run = resolve(source, &flags)
                        .map_err(|e| Error::Usage(format!("{}: configs: {e}", file.display())))?;
                    let cfg = &run.cfg;
                    threads_per_run = threads_per_run.max(cfg.threads);
                    if !devices.contains(&cfg.device) {
                        devices.push(cfg.device);
                    }
                    let mut name = cfg.name.clone();
                    for (k, v) in combo {
                        let last = k.rsplit('.').next().unwrap_or(k);
                        name += &format!("-{last}{}", name_part(v));
                    }
                    name += &format!("-s{seed}");
                    if let Some(prev) = names.insert(name.clone(), config.clone()) {
                        return Err(bad(
                            file,
                            "configs",
                            format!(
                                "two cells are both named {name} ({} and {}): give the configs different names",
                                prev.display(),
                                config.display()
                            ),
                        ));
                    }
                    crate::config::check_name(&name).map_err(|m| bad(file, "configs", m))?;
                    cells.push(Cell {
                        name,
                        config: config.clone(),
                        seed,
                        overrides,
                        episodes,
                        device,
                        threads: exp.threads,
                    });
                }
            }
        }
        Ok(Self {
            file: file.to_path_buf(),
            name: exp.name,
            runs: scale.runs.clone().unwrap_or(exp.runs),
            cells,
            scale,
            threads_per_run,
            devices,
        })
    }

    /// The run folder of a cell.
    pub fn dir(&self, cell: &Cell) -> PathBuf {
        self.runs.join(&cell.name)
    }

    /// The flags that reproduce this grid's scaling in another `eamarl sweep` (a cell).
    fn scale_args(&self) -> Vec<String> {
        let mut a = vec![];
        if let Some(r) = &self.scale.runs {
            a.extend(["--runs".to_string(), absolute(r).display().to_string()]);
        }
        if let Some(e) = self.scale.episodes {
            a.extend(["--episodes".to_string(), e.to_string()]);
        }
        if let Some(s) = self.scale.seeds {
            a.extend(["--seeds".to_string(), s.to_string()]);
        }
        if let Some(d) = self.scale.device {
            a.extend(["--device".to_string(), d.to_string()]);
        }
        a
    }
}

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
fn episodes_logged(dir: &Path) -> usize {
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

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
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

/// The log of a cell's process: `<runs>/.sweep-logs/<name>.log` (eamarl's own folder).
pub fn log_path(grid: &Grid, cell: &Cell) -> PathBuf {
    grid.runs
        .join(".sweep-logs")
        .join(format!("{}.log", cell.name))
}

/// The error line a failed cell printed (its log's last `error:` line).
fn error_line(log: &Path) -> String {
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
    fs::create_dir_all(&logs).map_err(|e| Error::Io {
        path: logs.display().to_string(),
        message: e.to_string(),
    })?;
    let mp = MultiProgress::with_draw_target(if opts.progress {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let say = |mp: &MultiProgress, line: String| {
        if mp.is_hidden() {
            eprintln!("{line}");
        } else {
            let _ = mp.println(line);
        }
    };
    let chosen = |c: &Cell| opts.only.is_empty() || opts.only.iter().any(|o| c.name.contains(o));
    let total_eps: u64 = grid
        .cells
        .iter()
        .filter(|c| chosen(c))
        .map(|c| c.episodes as u64)
        .sum();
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

    let mut out = SweepOutcome::default();
    let mut pending = std::collections::VecDeque::new();
    let mut done_eps = 0u64;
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
    for &(k, cell) in &cells {
        match cell_state(&grid.dir(cell), cell)? {
            CellState::Done { .. } => {
                out.skipped.push(cell.name.clone());
                done_eps += cell.episodes as u64;
            }
            CellState::Busy => {
                say(&mp, busy_line(&cell.name));
                out.busy.push(cell.name.clone());
                done_eps += cell.episodes as u64;
            }
            CellState::Failed { error } => {
                say(&mp, format!("failed   {} (earlier): {error}", cell.name));
                out.failed.push((cell.name.clone(), error));
                done_eps += cell.episodes as u64;
            }
            CellState::New => pending.push_back((k, 0u64)),
            CellState::Resume { episodes_done } => pending.push_back((k, episodes_done as u64)),
        }
    }
    total.set_position(done_eps);
    // ETA from this sweep's own pace, not from the cells finished before it
    total.reset_eta();
    let mut running: Vec<Running> = vec![];
    let mut finished_eps = done_eps;
    let exe = &opts.exe;
    let file = absolute(&grid.file);
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        while !stopping && running.len() < opts.jobs.max(1) {
            let Some((k, base)) = pending.pop_front() else {
                break;
            };
            let cell = &grid.cells[k];
            // another process may have taken (or finished) it since the scan above
            match cell_state(&grid.dir(cell), cell)? {
                CellState::Busy => {
                    say(&mp, busy_line(&cell.name));
                    out.busy.push(cell.name.clone());
                    finished_eps += cell.episodes as u64;
                    continue;
                }
                CellState::Done { .. } => {
                    out.skipped.push(cell.name.clone());
                    finished_eps += cell.episodes as u64;
                    continue;
                }
                _ => {}
            }
            let log = log_path(grid, cell);
            let log_file = fs::File::create(&log).map_err(|e| Error::Io {
                path: log.display().to_string(),
                message: e.to_string(),
            })?;
            let mut cmd = Command::new(exe);
            cmd.arg("sweep")
                .arg(&file)
                .arg("--cell")
                .arg(k.to_string())
                .args(grid.scale_args())
                .arg("--quiet")
                .stdin(Stdio::null())
                .stdout(log_file.try_clone().map_err(|e| Error::Io {
                    path: log.display().to_string(),
                    message: e.to_string(),
                })?)
                .stderr(log_file);
            // its own process group: a terminal's Ctrl-C reaches the sweep only, which then
            // stops each cell with exactly one SIGTERM (a second signal would kill it at once)
            std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
            let child = cmd.spawn().map_err(|e| Error::Io {
                path: exe.display().to_string(),
                message: format!("cannot start a cell: {e}"),
            })?;
            let bar = mp.insert_before(&total, ProgressBar::new(cell.episodes as u64));
            bar.set_style(style.clone());
            bar.set_prefix(cell.name.clone());
            bar.set_position(base);
            bar.reset_eta();
            say(
                &mp,
                format!(
                    "{} {}",
                    if base > 0 { "resume  " } else { "start   " },
                    cell.name
                ),
            );
            running.push(Running {
                k,
                child,
                bar,
                stopping: false,
            });
        }
        if running.is_empty() {
            break;
        }
        if stopping {
            for r in &mut running {
                if !r.stopping {
                    terminate(&r.child);
                    r.stopping = true;
                }
            }
            total.set_message("stopping: each run checkpoints, then exits");
        }
        std::thread::sleep(Duration::from_millis(200));
        let mut live = 0u64;
        let mut still = vec![];
        for mut r in running.drain(..) {
            let cell = &grid.cells[r.k];
            match r.child.try_wait() {
                Ok(None) => {
                    let now = episodes_logged(&grid.dir(cell)) as u64;
                    r.bar.set_position(now);
                    live += now;
                    still.push(r);
                }
                Ok(Some(status)) => {
                    r.bar.finish_and_clear();
                    mp.remove(&r.bar);
                    match status.code() {
                        Some(0) => {
                            say(&mp, format!("done     {}", cell.name));
                            out.trained.push(cell.name.clone());
                            finished_eps += cell.episodes as u64;
                        }
                        Some(130) => {
                            say(&mp, format!("stopped  {} (resumes next time)", cell.name));
                            out.interrupted.push(cell.name.clone());
                        }
                        code => {
                            let err = error_line(&log_path(grid, cell));
                            say(
                                &mp,
                                format!(
                                    "FAILED   {} (exit {}): {err}",
                                    cell.name,
                                    code.map_or("by signal".to_string(), |c| c.to_string())
                                ),
                            );
                            out.failed.push((cell.name.clone(), err));
                            finished_eps += cell.episodes as u64;
                        }
                    }
                }
                Err(e) => {
                    return Err(Error::Io {
                        path: cell.name.clone(),
                        message: format!("cannot wait for the cell's process: {e}"),
                    });
                }
            }
        }
        running = still;
        total.set_position(finished_eps + live);
    }
    total.finish_and_clear();
    if stop.load(Ordering::Relaxed) {
        out.interrupted
            .extend(pending.iter().map(|(k, _)| grid.cells[*k].name.clone()));
    }
    Ok(out)
}

/// The sweep's line for a cell another process is training.
fn busy_line(name: &str) -> String {
    format!("busy     {name} (another process trains it; left to it)")
}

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
