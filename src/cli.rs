//! Command line (clap derive).
// The doc comments here are clap's help text, printed as written (`runs/<name>`), not Markdown.
#![allow(rustdoc::invalid_html_tags)]

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::config::DeviceKind;

#[derive(Parser, Debug)]
#[command(
    name = "eamarl",
    version,
    about = "Experience Augmentation for multi-agent RL on an MPE-exact particle world"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Train from a config; writes runs/<name>/{config.toml, metrics.csv, checkpoints/, summary.json}.
    Train(TrainArgs),
    /// Evaluate a run's checkpoint without training and print its metrics.
    Eval(EvalArgs),
    /// Draw evaluation episodes as an animated GIF and/or PNG frames.
    Render(RenderArgs),
    /// Replay golden MPE traces and compare every number.
    Conformance(ConformanceArgs),
    /// Results tables: runs grouped by config, each metric's mean ± std and 95% CI over seeds
    /// in the final window, wall time, and time to a baseline's final reward.
    Report(ReportArgs),
    /// Learning curves of run groups (mean over seeds and a quantile band) against episodes
    /// and wall-clock seconds, one row per metric, as PNG or SVG.
    Plot(PlotArgs),
    /// Train an experiment file's grid (configs × overrides × seeds), `--jobs` runs at a time;
    /// finished runs are skipped, interrupted ones resumed. Or emit it for Slurm / GNU parallel.
    Sweep(SweepArgs),
    /// Measure simulator, acting, update and training speed.
    Bench(BenchArgs),
}

/// `eamarl train`'s flags.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Experiment config (TOML). Not needed with --resume.
    #[arg(long, required_unless_present = "resume")]
    pub config: Option<PathBuf>,
    /// Override the config's seed (not with --resume: a resumed run keeps its seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the number of training episodes.
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Override the device: ndarray, flex, wgpu, cuda or cuda:N (GPUs need a build with
    /// the cargo feature of that name).
    #[arg(long)]
    pub device: Option<DeviceKind>,
    /// Override the run name.
    #[arg(long)]
    pub name: Option<String>,
    /// Override the number of compute threads.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Folder that holds the runs.
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
    /// Continue runs/<name> from its latest checkpoint (its config.toml is used).
    #[arg(long, conflicts_with_all = ["config", "name"])]
    pub resume: Option<PathBuf>,
    /// Replace an existing run of the same name.
    #[arg(long)]
    pub force: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Override one config value (dotted key, TOML value), e.g. `--set algo.ea.times=3`;
    /// repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE", conflicts_with = "resume")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub consent: EnvConsent,
}

/// `eamarl eval`'s flags.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    #[command(flatten)]
    pub who: PolicyArgs,
    /// Evaluation episodes.
    #[arg(long, default_value_t = 100, value_parser = count(1, usize::MAX))]
    pub episodes: usize,
    /// Compute threads.
    #[arg(long, default_value_t = 1, value_parser = count(1, 256))]
    pub threads: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub consent: EnvConsent,
}

/// Consent to import a Python-env run's recorded env constructor (`[env.python] factory`): a run
/// folder is data, and that import path runs whatever code it names.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct EnvConsent {
    /// For a run on a Python env: the env constructor you expect it to record
    /// (MODULE:FUNCTION); it must match, and is then imported.
    #[arg(
        long = "env",
        value_name = "MODULE:FUNCTION",
        conflicts_with = "trust_env"
    )]
    pub env: Option<String>,
    /// For a run on a Python env: import and call whatever constructor it records (only for
    /// runs you made or whose maker you trust).
    #[arg(long)]
    pub trust_env: bool,
}

/// `eamarl render`'s flags.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub who: PolicyArgs,
    /// Episodes to draw (1 to 1000).
    #[arg(long, default_value_t = 1, value_parser = count(1, 1000))]
    pub episodes: usize,
    /// The animated GIF to write.
    #[arg(long, required_unless_present = "frames")]
    pub out: Option<PathBuf>,
    /// Also (or instead) write one PNG per state into this folder (new or empty).
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// Replace the GIF, and frame files of the same names, if they exist.
    #[arg(long)]
    pub force: bool,
    /// Side of the square image in pixels (64 to 4096).
    #[arg(long, default_value_t = 480, value_parser = clap::value_parser!(u32).range(64..=4096))]
    pub size: u32,
    /// GIF delay between frames, in milliseconds.
    #[arg(long, default_value_t = 100)]
    pub delay_ms: u32,
}

/// `eamarl conformance`'s flags.
#[derive(clap::Args, Debug)]
pub struct ConformanceArgs {
    /// Trace files (JSON, schema 1).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// `eamarl report`'s flags.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    #[command(flatten)]
    pub runs: RunsArgs,
    /// The final window: the last N episodes of each run (default: the last 25%).
    #[arg(long, value_parser = count(1, usize::MAX))]
    pub window: Option<usize>,
    /// The final window as a fraction of each run's episodes, in (0, 1].
    #[arg(long, default_value_t = 0.25, conflicts_with = "window", value_parser = fraction)]
    pub window_frac: f64,
    /// End the window at this episode instead of each run's last row.
    #[arg(long)]
    pub at: Option<usize>,
    /// Confidence interval over seeds.
    #[arg(long, value_enum, default_value = "t")]
    pub ci: crate::tools::report::CiMethod,
    /// Baseline group of the time-to-target table (a group's name, or the one ending in
    /// `-<it>`; default maddpg when there is one).
    #[arg(long)]
    pub baseline: Option<String>,
    /// Metric of the time-to-target table.
    #[arg(long, default_value = "reward")]
    pub metric: String,
    /// The target metric is better when lower (distance, collisions).
    #[arg(long)]
    pub minimize: bool,
    /// Trailing moving average, in episodes, of the mean curve for time-to-target.
    #[arg(long, default_value_t = 1000)]
    pub smooth: usize,
    /// Also write the table as CSV (one line per group and metric) to this file.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Replace the --csv file if it exists.
    #[arg(long, requires = "csv")]
    pub force: bool,
}

/// `eamarl plot`'s flags.
#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    #[command(flatten)]
    pub runs: RunsArgs,
    /// The figure: a .png or .svg file.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the figure if the file exists.
    #[arg(long)]
    pub force: bool,
    /// Metric to draw (repeatable; default: every metric of the scenario).
    #[arg(long)]
    pub metric: Vec<String>,
    /// X axis: episodes, wall-clock seconds, or both side by side.
    #[arg(long, value_enum, default_value = "both")]
    pub x: crate::tools::plot::XAxis,
    /// Band over seeds: 25–75% quantiles, min–max, or none.
    #[arg(long, value_enum, default_value = "iqr")]
    pub band: crate::tools::plot::Band,
    /// Figure title (default: the scenario, seeds and band).
    #[arg(long)]
    pub title: Option<String>,
    /// Width of one panel in pixels (100 to 4000).
    #[arg(long, default_value_t = 640, value_parser = clap::value_parser!(u32).range(100..=4000))]
    pub panel_width: u32,
    /// Height of one panel in pixels (100 to 4000).
    #[arg(long, default_value_t = 380, value_parser = clap::value_parser!(u32).range(100..=4000))]
    pub panel_height: u32,
}

/// `eamarl sweep`'s flags.
#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// Experiment file (TOML; see configs/experiments/).
    pub file: PathBuf,
    /// Put the runs in this folder instead of the file's `runs`.
    #[arg(long)]
    pub runs: Option<PathBuf>,
    /// Train this many episodes per run instead of the file's.
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Keep only the first N seeds of the file.
    #[arg(long)]
    pub seeds: Option<usize>,
    /// Train every run on this device instead of the file's or the configs'.
    #[arg(long)]
    pub device: Option<DeviceKind>,
    /// Runs trained at once (default: cores / threads per run).
    #[arg(long, value_parser = count(1, 4096))]
    pub jobs: Option<usize>,
    /// Train only the runs whose name contains this text (repeatable).
    #[arg(long)]
    pub only: Vec<String>,
    /// Run only cell K of the grid in this process (what each job of --emit runs).
    #[arg(long, conflicts_with_all = ["emit", "list"])]
    pub cell: Option<usize>,
    /// Print the grid's cells and where each stands, and train nothing.
    #[arg(long, conflicts_with = "emit")]
    pub list: bool,
    /// Write a Slurm job-array script or a GNU parallel job list instead of training.
    #[arg(long, value_enum)]
    pub emit: Option<Emit>,
    /// Write the emitted script to this file instead of stdout.
    #[arg(long, requires = "emit")]
    pub out: Option<PathBuf>,
    /// Replace the --out file if it exists.
    #[arg(long, requires = "out")]
    pub force: bool,
    /// Slurm: CPUs per array task (default: threads per run).
    #[arg(long)]
    pub cpus_per_task: Option<usize>,
    /// Slurm: memory per array task.
    #[arg(long, default_value = "4G")]
    pub mem: String,
    /// Slurm: time limit per array task.
    #[arg(long, default_value = "24:00:00")]
    pub time: String,
    /// Slurm: partition.
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm: at most this many array tasks at once.
    #[arg(long)]
    pub max_parallel: Option<usize>,
    /// No progress bars (one line per started / finished run instead).
    #[arg(long)]
    pub quiet: bool,
}

/// `eamarl bench`'s flags.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Config to measure.
    #[arg(long, default_value = "configs/spread/maddpg.toml")]
    pub config: PathBuf,
    /// Override the device: ndarray, flex, wgpu, cuda or cuda:N (GPUs need a build with
    /// the cargo feature of that name).
    #[arg(long)]
    pub device: Option<DeviceKind>,
    /// Override the number of compute threads.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Override one config value (dotted key, TOML value), e.g.
    /// `--set algo.update_order="simultaneous"`; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Repeats per measurement (the median is reported).
    #[arg(long, default_value_t = 5, value_parser = count(1, 10_000))]
    pub repeats: usize,
    /// Measure only a checkpoint (write, verify + resume, size) at 10^5 and 10^6 new
    /// transitions.
    #[arg(long)]
    pub checkpoint: bool,
    /// Measure only where an update round's time goes: time per phase (sample + gather,
    /// upload, target actions, target Q, critic and actor forward / backward / step,
    /// read-back, polyak) over this many rounds.
    #[arg(long, value_name = "ROUNDS", num_args = 0..=1, default_missing_value = "50", conflicts_with = "checkpoint", value_parser = count(1, 100_000))]
    pub profile: Option<usize>,
    /// Small measurements (10^5 env steps, 100 acting steps, 3 update rounds, 8 training
    /// episodes): seconds, where every op is slow (a software GPU).
    #[arg(long)]
    pub quick: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// What `eamarl sweep --emit` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    /// An `sbatch` job-array script (one array task per run).
    Slurm,
    /// A GNU parallel job list (one command per run).
    Parallel,
}

/// The runs `report` and `plot` read: run folders, or the runs of an experiment file's grid.
#[derive(clap::Args, Debug, Clone)]
pub struct RunsArgs {
    /// Run folders (what is not a run is skipped, saying so).
    #[arg(required_unless_present = "sweep")]
    pub runs: Vec<PathBuf>,
    /// Take the runs of this experiment file's grid instead.
    #[arg(long)]
    pub sweep: Option<PathBuf>,
    /// With --sweep: the runs are in this folder instead of the file's `runs`.
    #[arg(long = "runs-dir", requires = "sweep")]
    pub runs_dir: Option<PathBuf>,
    /// With --sweep: the sweep was scaled to this many episodes.
    #[arg(long, requires = "sweep")]
    pub episodes: Option<usize>,
    /// With --sweep: the sweep was scaled to its first N seeds.
    #[arg(long, requires = "sweep")]
    pub seeds: Option<usize>,
    /// Read each run's evaluation episodes (eval.csv: exploration off, train.eval_every)
    /// instead of its training episodes (metrics.csv).
    #[arg(long)]
    pub eval: bool,
}

impl RunsArgs {
    /// The curves to read: evaluation with `--eval`, else training.
    pub fn curves(&self) -> crate::tools::report::Curves {
        if self.eval {
            crate::tools::report::Curves::Evaluation
        } else {
            crate::tools::report::Curves::Training
        }
    }

    /// The run folders to read: the arguments, or the existing runs of the sweep's grid.
    pub fn dirs(&self) -> Result<Vec<PathBuf>, crate::Error> {
        let Some(file) = &self.sweep else {
            return Ok(self.runs.clone());
        };
        let grid = crate::tools::sweep::Grid::load(
            file,
            crate::tools::sweep::Scale {
                runs: self.runs_dir.clone(),
                episodes: self.episodes,
                seeds: self.seeds,
                device: None,
            },
        )?;
        let dirs: Vec<PathBuf> = grid
            .cells
            .iter()
            .map(|c| grid.dir(c))
            .filter(|d| crate::run::rundir::is_run(d))
            .collect();
        if dirs.is_empty() {
            return Err(crate::Error::Usage(format!(
                "{}: none of its {} runs exists yet under {}",
                file.display(),
                grid.cells.len(),
                grid.runs.display()
            )));
        }
        Ok(dirs)
    }
}

/// Who acts in `eval` and `render`: a run's checkpoint, or a baseline policy on a config.
#[derive(clap::Args, Debug, Clone)]
pub struct PolicyArgs {
    /// The run folder (runs/<name>).
    #[arg(long, required_unless_present = "config")]
    pub run: Option<PathBuf>,
    /// A config to run a baseline policy on, instead of a run.
    #[arg(long, conflicts_with = "run")]
    pub config: Option<PathBuf>,
    /// `trained` (the run's checkpoint), or a baseline: `random` actions or `still`.
    #[arg(long, value_enum, default_value = "trained")]
    pub policy: crate::tools::eval::Policy,
    /// `latest` or an episode number.
    #[arg(long, default_value = "latest")]
    pub checkpoint: String,
    /// Seed of the episodes and action noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Act with the softmax mode instead of Gumbel-softmax samples.
    #[arg(long)]
    pub greedy: bool,
    /// Compute on this device instead of the run's or config's (checkpoints load on any).
    #[arg(long)]
    pub device: Option<DeviceKind>,
}

impl PolicyArgs {
    /// The episodes to play.
    pub fn episodes(&self, episodes: usize) -> crate::tools::eval::Episodes {
        crate::tools::eval::Episodes {
            policy: self.policy,
            checkpoint: self.checkpoint.clone(),
            episodes,
            seed: self.seed,
            greedy: self.greedy,
        }
    }

    /// The run's configuration, or the given config's, resolved with `--device`.
    pub fn resolve(&self) -> Result<crate::config::Resolved, crate::Error> {
        use crate::config::{Flags, Source};
        let source = match (&self.run, &self.config) {
            (Some(r), _) => Source::Run(r),
            (None, Some(c)) => Source::File { path: c, set: &[] },
            (None, None) => return Err(crate::Error::Usage("needs --run or --config".into())),
        };
        let flags = Flags {
            device: self.device,
            ..Default::default()
        };
        Ok(crate::config::resolve(source, &flags)?)
    }
}

/// A clap value parser for a whole number in `lo..=hi`.
fn count(lo: usize, hi: usize) -> impl Fn(&str) -> Result<usize, String> + Clone {
    move |s: &str| {
        let n: usize = s
            .parse()
            .map_err(|e| format!("{s:?} is not a whole number: {e}"))?;
        if (lo..=hi).contains(&n) {
            Ok(n)
        } else if hi == usize::MAX {
            Err(format!("{n} is less than {lo}"))
        } else {
            Err(format!("{n} is outside {lo}..={hi}"))
        }
    }
}

/// A clap value parser for a fraction in (0, 1].
fn fraction(s: &str) -> Result<f64, String> {
    let f: f64 = s
        .parse()
        .map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if f > 0.0 && f <= 1.0 {
        Ok(f)
    } else {
        Err(format!("{f} is outside (0, 1]"))
    }
}

/// A clap error as one line: the text before its `Usage:` / `For more information` footer,
/// its lines joined.
pub fn one_line(text: &str) -> String {
    let body = text
        .split("\n\nUsage:")
        .next()
        .unwrap_or(text)
        .split("\n\nFor more information")
        .next()
        .unwrap_or(text);
    body.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The environment variable that scales every command's episodes down to at most K, so that
/// the manual's examples run as written in CI (its tests set it): each `--episodes N` becomes
/// min(N, K), and a new `train`, a `sweep`, or a `report`/`plot` of a sweep without one trains
/// or reads K; a `train --resume` that extends a run to N episodes extends it to min(N, 2K),
/// so that an example extending a run it trained still extends it. Unset (a user's shell):
/// nothing changes.
pub const EXAMPLE_EPISODES: &str = "EAMARL_EXAMPLE_EPISODES";

impl Command {
    /// The command under [`EXAMPLE_EPISODES`], when it is set to a positive number.
    pub fn with_example_budget(self) -> Self {
        let Some(k) = std::env::var(EXAMPLE_EPISODES)
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            .filter(|&k| k > 0)
        else {
            return self;
        };
        let cap = |e: Option<usize>| Some(e.map_or(k, |e| e.min(k)));
        let sweep = |r: &mut RunsArgs| {
            if r.sweep.is_some() {
                r.episodes = cap(r.episodes);
            }
        };
        match self {
            Command::Train(mut a) => {
                if a.resume.is_none() {
                    a.episodes = cap(a.episodes);
                } else if let Some(e) = a.episodes {
                    a.episodes = Some(e.min(2 * k));
                }
                Command::Train(a)
            }
            Command::Sweep(mut a) => {
                a.episodes = cap(a.episodes);
                Command::Sweep(a)
            }
            Command::Eval(mut a) => {
                a.episodes = a.episodes.min(k);
                Command::Eval(a)
            }
            Command::Report(mut a) => {
                sweep(&mut a.runs);
                Command::Report(a)
            }
            Command::Plot(mut a) => {
                sweep(&mut a.runs);
                Command::Plot(a)
            }
            other => other,
        }
    }
}
