//! `eamarl train`'s driver: a run folder made or reopened, the trainer started fresh or
//! resumed ([`crate::run::resume`]), then episodes ([`crate::run::trainer`]) until the run's
//! length, a metrics row every `log_every` episodes, an evaluation every `eval_every`, a
//! checkpoint every `save_every` and at the end, the progress bar and `summary.json`. The run
//! folder's rules live in [`crate::run::rundir`], the CSV in [`crate::run::metrics`].

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::Error;
use crate::config::{Resolved, RunConfig};
use crate::run::checkpoint;
use crate::run::evaluation::{EVAL_CSV, Evaluator};
use crate::run::metrics::{LogWindow, Summary, mean_std};
use crate::run::resume::{resume_latest, start_fresh, write_config};
use crate::run::rundir::RunDir;
use crate::run::tensorboard::EventWriter;
pub use crate::run::trainer::{Diverged, EpisodeResult, Stopped, Trainer};

/// Options of `eamarl train` beyond the config.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Folder holding `runs/<name>/`.
    pub runs_root: PathBuf,
    /// Continue the run from its newest valid checkpoint.
    pub resume: bool,
    /// Replace an existing run of the same name.
    pub force: bool,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// Set (by SIGINT/SIGTERM) to stop at the next episode boundary with a checkpoint.
    pub stop: Option<Arc<AtomicBool>>,
}

impl TrainOptions {
    /// A new run under `runs_root`: no resume, no replacement, no progress bar, no stop flag.
    pub fn new(runs_root: impl Into<PathBuf>) -> Self {
        Self {
            runs_root: runs_root.into(),
            resume: false,
            force: false,
            progress: false,
            stop: None,
        }
    }
}

/// `eamarl train` once its flags are read: Ctrl-C / SIGTERM stop the run at the next episode
/// boundary with a checkpoint (a second one ends the process at once), and the run trains on
/// a worker of a pool of `cfg.threads` threads. Call it from the main thread of a process that
/// has started no other thread (see [`crate::limit_matmul_threads`]).
pub fn train_command(
    run: &Resolved,
    runs_root: PathBuf,
    resume: bool,
    force: bool,
    progress: bool,
) -> Result<Summary, Error> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let threads = run.cfg.threads;
    crate::limit_matmul_threads(run.cfg.matmul_threads());
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 130, stop.clone())
            .and_then(|_| signal_hook::flag::register(sig, stop.clone()))
            .map_err(|e| Error::Usage(format!("cannot install signal handlers: {e}")))?;
    }
    let opts = TrainOptions {
        runs_root,
        resume,
        force,
        progress,
        stop: Some(stop),
    };
    crate::on_worker(threads, || train(run, &opts))?
}

/// Train `cfg` with outputs under `opts.runs_root/<name>/`.
///
/// Errors: bad input (exit 2), [`Error::Diverged`] after a non-finite value (exit 3; the last
/// good checkpoint is kept and `summary.json` says what happened), [`Error::Interrupted`] when
/// `opts.stop` was set (exit 130, after writing a checkpoint).
///
/// # Example
///
/// What `eamarl train` does, from Rust: a config (here a small EA-MADDPG run on
/// simple_spread), resolved once, trained into a runs folder, then trained on by a resume.
///
/// ```
/// use eamarl::config::RunConfig;
/// use eamarl::run::train::{TrainOptions, train};
///
/// let text = "name = \"doc-train\"\nseed = 1\n[env]\nscenario = \"simple_spread\"\n\
///             [algo]\nwarmup = 200\n[algo.ea]\ntimes = 1\n[train]\nepisodes = 20\n\
///             log_every = 10\nsave_every = 10\n";
/// let mut cfg = RunConfig::from_toml(text, "doc.toml")?;
/// let runs = std::env::temp_dir().join(format!("eamarl-doc-train-{}", std::process::id()));
/// # assert!(!runs.exists(), "a folder of this example's own, removed at its end");
/// let summary = train(&cfg.clone().resolve("doc.toml")?, &TrainOptions::new(&runs))?;
/// assert_eq!((summary.status.as_str(), summary.episodes), ("finished", 20));
/// assert!(summary.final_metrics.iter().any(|m| m.name == "reward"));
/// let metrics = std::fs::read_to_string(runs.join("doc-train/metrics.csv"))?;
/// assert_eq!(metrics.lines().count(), 3); // the header, episodes 10 and 20
///
/// // ten more episodes from the run's latest checkpoint
/// cfg.train.episodes = 30;
/// let opts = TrainOptions { resume: true, ..TrainOptions::new(&runs) };
/// assert_eq!(train(&cfg.resolve("doc.toml")?, &opts)?.episodes, 30);
/// # std::fs::remove_dir_all(&runs)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn train(resolved: &Resolved, opts: &TrainOptions) -> Result<Summary, Error> {
    let mut d = Driver::start(resolved, opts)?;
    while d.trainer.episode < d.total {
        if opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst)) {
            return Err(d.interrupted()?);
        }
        match d.trainer.run_episode() {
            Ok(r) => d.after_episode(r)?,
            Err(stopped) => return Err(d.stopped(stopped)?),
        }
    }
    d.bar.finish();
    d.summary("finished", None)
}

/// A run being trained: its folder, trainer, CSVs and event files, log window, clock and
/// progress bar, from its start (or resume) to its summary.
struct Driver<'a> {
    resolved: &'a Resolved,
    run: RunDir,
    /// The scenario's metric columns; the one the progress bar shows.
    names: Vec<&'a str>,
    reward_col: usize,
    /// The episodes to train to.
    total: usize,
    trainer: Trainer,
    metrics: crate::run::metrics::MetricsWriter,
    window: LogWindow,
    evaluator: Option<Evaluator>,
    events: Option<EventWriter>,
    clock: Clock,
    bar: indicatif::ProgressBar,
    /// When the bar last moved, at which step.
    last_bar: (Instant, usize),
    /// The episode of the last checkpoint.
    last_saved: usize,
}

impl<'a> Driver<'a> {
    /// The run folder made (or reopened for a resume, with its config written again), the
    /// trainer started fresh or from the newest valid checkpoint, the evaluator and event
    /// files opened on the CSVs as they now are (a resume has cut them back to its checkpoint).
    fn start(resolved: &'a Resolved, opts: &TrainOptions) -> Result<Self, Error> {
        let cfg = &resolved.cfg;
        cfg.device.open().map_err(Error::Usage)?;
        let run = if opts.resume {
            RunDir::open(&opts.runs_root.join(&cfg.name))?
        } else {
            RunDir::create(&opts.runs_root, &cfg.name, opts.force)?
        };
        if !opts.resume {
            // first, so that a run killed from here on is recognisably a run
            write_config(&run, cfg)?;
        }
        let names: Vec<&str> = resolved.spec.metrics.iter().map(|m| m.0).collect();
        let total = cfg.train.episodes;
        let final_window = cfg.train.log_every.min(total);
        let (trainer, metrics, window, wall_offset) = if opts.resume {
            resume_latest(&run, resolved, &names, final_window)?
        } else {
            start_fresh(&run, resolved, &names, final_window)?
        };
        // a run killed after its last checkpoint but before its summary: only the summary is
        // left
        let finished_before = std::fs::read_to_string(run.file("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Summary>(&t).ok())
            .is_some_and(|s| s.status == "finished" && s.episodes == trainer.episode);
        if trainer.episode >= total && (finished_before || trainer.episode > total) {
            return Err(Error::Usage(format!(
                "{}: already trained {} episodes; pass --episodes N with N > {} to continue",
                run.path.display(),
                trainer.episode,
                trainer.episode
            )));
        }
        if opts.resume {
            write_config(&run, cfg)?;
        }
        let evaluator = Evaluator::open(resolved, &run.path, trainer.eval_bytes)?;
        let events = if cfg.train.tensorboard {
            let eval = evaluator.as_ref().map(|_| run.path.join(EVAL_CSV));
            let csv = run.file("metrics.csv");
            Some(EventWriter::open(
                &run.path,
                &csv,
                eval.as_deref(),
                wall_offset,
            )?)
        } else {
            None
        };
        Ok(Self {
            reward_col: names.iter().position(|n| n.contains("reward")).unwrap_or(0),
            bar: progress_bar(opts.progress, total, trainer.episode),
            clock: Clock::new(wall_offset),
            last_bar: (Instant::now(), trainer.step),
            last_saved: trainer.episode,
            resolved,
            run,
            names,
            total,
            trainer,
            metrics,
            window,
            evaluator,
            events,
        })
    }

    /// After an episode: its metrics and losses into the log window; a metrics row, an
    /// evaluation and a checkpoint when due; the progress bar.
    fn after_episode(&mut self, r: EpisodeResult) -> Result<(), Error> {
        let cfg = &self.resolved.cfg;
        let t = &mut self.trainer;
        if !r.updates.is_empty() {
            self.clock.training_started(t.episode - 1);
        }
        self.window
            .add(r.metrics, r.updates.iter().flat_map(|u| &u.losses));
        let (ep, total) = (t.episode, self.total);
        let wall = self.clock.wall();
        if ep % cfg.train.log_every == 0 || ep == total {
            let (means, losses) = self.window.take_row(&self.names);
            let line = self.metrics.row(ep, t.step, wall, &means, &losses)?;
            if let Some(tb) = self.events.as_mut() {
                tb.add("train", self.metrics.header_line(), &line)?;
            }
        }
        if let Some(ev) = self.evaluator.as_mut().filter(|e| e.due(ep, total)) {
            let line = ev.evaluate(self.resolved, &mut t.algo, ep, t.step, wall)?;
            t.eval_bytes = Some(ev.bytes());
            if let Some(tb) = self.events.as_mut() {
                tb.add("eval", ev.header_line(), &line)?;
            }
        }
        if ep % cfg.train.save_every == 0 || ep == total {
            self.checkpoint(wall)?;
            self.run.prune(cfg.train.keep_checkpoints, &cfg.setup())?;
            self.last_saved = ep;
        }
        self.progress(ep);
        Ok(())
    }

    /// The CSVs synced, then a checkpoint of the trainer now; its folder.
    fn checkpoint(&mut self, wall: f64) -> Result<PathBuf, Error> {
        self.metrics.sync()?;
        self.evaluator.as_ref().map(Evaluator::sync).transpose()?;
        let (bytes, window) = (self.metrics.bytes(), self.window.state());
        Ok(self
            .trainer
            .checkpoint(&self.run.checkpoints(), wall, bytes, window)?)
    }

    /// The progress bar at episode `ep`, its message (steps per second, the reward, the last
    /// evaluation's) at most every half second.
    fn progress(&mut self, ep: usize) {
        if self.last_bar.0.elapsed().as_secs_f64() > 0.5 || ep == self.total {
            let dt = self.last_bar.0.elapsed().as_secs_f64().max(1e-9);
            let sps = (self.trainer.step - self.last_bar.1) as f64 / dt;
            let col = self.reward_col;
            let rew = self.window.last().map_or(f64::NAN, |m| m[col]);
            let evaluated = self.evaluator.as_ref().and_then(|e| e.last.as_ref());
            let eval = evaluated.map_or(String::new(), |(at, v)| {
                format!(" | eval {:.3} (ep {at})", v[col].mean)
            });
            self.bar.set_message(format!(
                "| {sps:.0} steps/s | {} {rew:.3}{eval}",
                self.names[col]
            ));
            self.last_bar = (Instant::now(), self.trainer.step);
        }
        self.bar.set_position(ep as u64);
    }

    /// Stopped by SIGINT/SIGTERM: a checkpoint at this episode (unless one was just written),
    /// the summary, and the error that says how to go on.
    fn interrupted(&mut self) -> Result<Error, Error> {
        self.bar.abandon();
        let ep = self.trainer.episode;
        let written = self.run.checkpoints().join(checkpoint::name_of(ep));
        let dir = if self.last_saved == ep && written.is_dir() {
            written
        } else {
            self.checkpoint(self.clock.wall())?
        };
        self.summary("interrupted", None)?;
        let resume = if self.resolved.cfg.env.scenario == crate::config::ScenarioKind::Python {
            "python -m eamarl train --resume"
        } else {
            "eamarl train --resume"
        };
        Ok(Error::Interrupted(format!(
            "interrupted at episode {ep}: checkpoint {} written; continue with: {resume} {}",
            dir.display(),
            self.run.path.display()
        )))
    }

    /// An episode that stopped (the env failed, or an update diverged): the summary, and the
    /// error that says why and from where to go on.
    fn stopped(&mut self, stopped: Stopped) -> Result<Error, Error> {
        self.bar.abandon();
        let path = self.run.path.display().to_string();
        Ok(match stopped {
            Stopped::Env(e) => {
                let message = format!(
                    "{path}: episode {}: {e}; training stopped (continue from the last \
                     checkpoint with --resume)",
                    self.trainer.episode + 1
                );
                self.summary("env error", Some(e.0))?;
                Error::Env(message)
            }
            Stopped::Diverged(d) => {
                let last_good = checkpoint::list(&self.run.checkpoints())
                    .first()
                    .map_or("none".to_string(), |(_, p)| p.display().to_string());
                let message =
                    format!("{path}: {d}; training stopped (last good checkpoint: {last_good})");
                self.summary("diverged", Some(d.to_string()))?;
                Error::Diverged(message)
            }
        })
    }

    /// Write `summary.json` with `status` (and the error, if any); the summary.
    fn summary(&mut self, status: &str, error: Option<String>) -> Result<Summary, Error> {
        let cfg = &self.resolved.cfg;
        let s = self.clock.summary(
            cfg,
            &self.names,
            &self.trainer,
            &mut self.window,
            status,
            error,
        );
        let sp = self.run.file("summary.json");
        let text = serde_json::to_string_pretty(&s).expect("summary serialises");
        std::fs::write(&sp, text).map_err(|e| Error::io(&sp, e))?;
        Ok(s)
    }
}

/// The progress bar (hidden when `show` is false).
fn progress_bar(show: bool, total: usize, at: usize) -> indicatif::ProgressBar {
    let bar = if show {
        indicatif::ProgressBar::new(total as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} episodes {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_position(at as u64);
    bar
}

/// Wall time of a run across resumes, and when its training (after warm-up) started.
struct Clock {
    start: Instant,
    /// Wall seconds of the run before this process.
    offset: f64,
    /// Seconds into this process and episode when the first update happened.
    train_start: Option<(f64, usize)>,
}

impl Clock {
    fn new(offset: f64) -> Self {
        Self {
            start: Instant::now(),
            offset,
            train_start: None,
        }
    }

    /// Wall seconds of the whole run so far.
    fn wall(&self) -> f64 {
        self.offset + self.start.elapsed().as_secs_f64()
    }

    fn training_started(&mut self, episode: usize) {
        if self.train_start.is_none() {
            self.train_start = Some((self.start.elapsed().as_secs_f64(), episode));
        }
    }

    /// The run's `summary.json` content now.
    fn summary(
        &self,
        cfg: &RunConfig,
        names: &[&str],
        trainer: &Trainer,
        window: &mut LogWindow,
        status: &str,
        error: Option<String>,
    ) -> Summary {
        let here = self.start.elapsed().as_secs_f64();
        let recent = window.recent();
        Summary {
            name: cfg.name.clone(),
            status: status.to_string(),
            error,
            seed: cfg.seed,
            device: cfg.device.to_string(),
            episodes: trainer.episode,
            steps: trainer.step,
            update_rounds: trainer.rounds,
            wall_s: self.offset + here,
            s_per_1000_episodes: 1000.0 * (self.offset + here) / trainer.episode.max(1) as f64,
            s_per_1000_episodes_training: self.train_start.and_then(|(t0, e0)| {
                let eps = trainer.episode.saturating_sub(e0);
                (eps > 0).then(|| 1000.0 * (here - t0) / eps as f64)
            }),
            final_window: recent.len(),
            final_window_is: format!(
                "the last {} episodes (train.log_every = {}); eamarl report's default window is the last 25% of episodes",
                recent.len(),
                cfg.train.log_every
            ),
            final_metrics: mean_std(names, recent),
        }
    }
}
