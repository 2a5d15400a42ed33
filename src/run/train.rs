//! The training loop (`mpe-spec.md` §7.7): act, step, store, update every `train_every`
//! steps once the buffer is warm, log a metrics row every `log_every` episodes, checkpoint
//! every `save_every` episodes and at the end. The run folder's rules live in
//! [`crate::run::rundir`], the CSV in [`crate::run::metrics`].

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::Error;
use crate::algo::schedule::Schedule;
use crate::algo::{Learners, NonFinite, UpdateStats};
use crate::config::{Resolved, RunConfig};
use crate::data::buffer::{Layout, ReplayBuffer};
use crate::data::per::Prioritized;
use crate::env::{EnvError, Environment, EpisodeMetrics};
use crate::rng::Pcg64;
use crate::run::checkpoint::{
    self, BufferState, CheckpointError, Extras, SegmentRef, TrainState, Verified,
};
use crate::run::evaluation::{EVAL_CSV, Evaluator};
use crate::run::metrics::{LogWindow, MetricsWriter, Summary, WindowState, mean_std};
use crate::run::rundir::RunDir;
use crate::run::tensorboard::EventWriter;

/// RNG stream tags derived from the run seed.
const STREAM_INIT: u64 = 1;
const STREAM_ACT: u64 = 2;
const STREAM_LEARN: u64 = 3;

/// Everything a run holds in memory.
pub struct Trainer {
    pub cfg: RunConfig,
    pub env: Box<dyn Environment>,
    pub algo: Learners,
    pub buffer: ReplayBuffer,
    pub schedule: Schedule,
    /// Priorities, when PER is on.
    pub per: Option<Prioritized>,
    pub act_rng: Pcg64,
    pub learn_rng: Pcg64,
    /// Finished episodes.
    pub episode: usize,
    /// Environment steps.
    pub step: usize,
    /// Update rounds (all agents) done.
    pub rounds: usize,
    /// Single-agent updates done.
    pub updates: usize,
    /// The env RNG just before the reset that started the current episode (what a checkpoint
    /// at this episode boundary saves, so a resume redoes that reset).
    episode_start_rng: Pcg64,
    /// The persisted part of the replay buffer, as of the last checkpoint.
    saved_buffer: BufferState,
    /// Length of `eval.csv` now, for runs that evaluate while training (the loop keeps it;
    /// each checkpoint saves it, a restore sets it).
    pub eval_bytes: Option<u64>,
    obs: Vec<f64>,
    actions: Vec<f32>,
    ep_metrics: EpisodeMetrics,
}

/// What one episode produced.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeResult {
    /// The scenario's episode metrics ([`crate::env::EnvSpec::metrics`]).
    pub metrics: Vec<f64>,
    /// Losses of the updates done during the episode.
    pub updates: Vec<UpdateStats>,
}

/// Why an episode stopped before its end.
#[derive(Clone, Debug, PartialEq)]
pub enum Stopped {
    /// A non-finite value in an update.
    Diverged(Diverged),
    /// The environment failed.
    Env(EnvError),
}

impl From<Diverged> for Stopped {
    fn from(d: Diverged) -> Self {
        Stopped::Diverged(d)
    }
}

impl From<EnvError> for Stopped {
    fn from(e: EnvError) -> Self {
        Stopped::Env(e)
    }
}

/// Training stopped on a non-finite value.
#[derive(Clone, Debug, PartialEq)]
pub struct Diverged {
    pub what: NonFinite,
    /// The failing single-agent update, counted from 1 over the run.
    pub update: usize,
    /// The update round it belonged to, counted from 1.
    pub round: usize,
    /// The episode it happened in, counted from 1.
    pub episode: usize,
}

impl std::fmt::Display for Diverged {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "non-finite {} ({}) of agent {} at update {} (update round {}, episode {})",
            self.what.quantity,
            self.what.value,
            self.what.agent,
            self.update,
            self.round,
            self.episode
        )
    }
}

impl Trainer {
    /// Fresh run state: env, networks, buffer, all seeded from `cfg.seed`.
    pub fn new(run: &Resolved) -> Result<Self, Error> {
        let cfg = &run.cfg;
        let env = run.make_env(cfg.seed)?;
        let layout = Layout::new(&run.spec);
        let mut init_rng = Pcg64::derived(cfg.seed, STREAM_INIT);
        // one learner per agent (its team's, or [algo]): the table everything is built from
        let learners = &run.learners;
        let mut algo = Learners::new(
            &cfg.algo,
            learners,
            layout.clone(),
            &cfg.device.device(),
            &mut init_rng,
        );
        algo.parallel = cfg.parallel_agents();
        let n_act = layout.total_act;
        let ep_metrics = EpisodeMetrics::new(env.spec());
        let a = &cfg.algo;
        let mut schedule = Schedule::new(
            a.updates_per_interval,
            a.repeat_minibatch,
            learners
                .iter()
                .map(|l| (l.ea.clone(), l.groups.clone(), l.per.enabled))
                .collect(),
            a.batch_size,
            a.update_order,
        );
        schedule.leads = (0..layout.n_agents()).map(|i| algo.leads(i)).collect();
        let per = learners.iter().any(|l| l.per.enabled).then(|| {
            Prioritized::new(
                learners.iter().map(|l| l.per.clone()).collect(),
                a.buffer_capacity,
            )
        });
        Ok(Self {
            schedule,
            per,
            cfg: cfg.clone(),
            obs: env.observations().to_vec(),
            actions: vec![0.0; n_act],
            buffer: ReplayBuffer::new(layout, cfg.algo.buffer_capacity),
            env,
            algo,
            act_rng: Pcg64::derived(cfg.seed, STREAM_ACT),
            learn_rng: Pcg64::derived(cfg.seed, STREAM_LEARN),
            episode: 0,
            step: 0,
            rounds: 0,
            updates: 0,
            episode_start_rng: Pcg64::from_seed_u64(cfg.seed),
            saved_buffer: BufferState::default(),
            eval_bytes: None,
            ep_metrics,
        })
    }

    /// Whether the buffer holds enough transitions to train.
    pub fn warm(&self) -> bool {
        self.buffer.len() >= self.cfg.algo.warmup.max(1)
    }

    /// One training interval: every agent in index order does the schedule's updates, each
    /// on minibatches it samples itself.
    pub fn update_round(&mut self) -> Result<Vec<UpdateStats>, Diverged> {
        // each agent's PER β, annealed over its learner's anneal_episodes
        let betas: Vec<f64> = match self.per.as_ref() {
            Some(p) => (0..p.cfgs.len())
                .map(|i| {
                    let anneal = p.cfgs[i].anneal_episodes.unwrap_or(self.cfg.train.episodes);
                    let total = (anneal * self.env.spec().max_steps).max(1);
                    p.beta(i, self.step as f64 / total as f64)
                })
                .collect(),
            None => vec![1.0; self.buffer.layout().n_agents()],
        };
        let stats = self
            .schedule
            .interval(
                &mut self.algo,
                &self.buffer,
                self.per.as_mut(),
                &betas,
                &mut self.learn_rng,
            )
            .map_err(|(done, what)| Diverged {
                what,
                update: self.updates + done + 1,
                round: self.rounds + 1,
                episode: self.episode + 1,
            })?;
        self.rounds += 1;
        self.updates += stats.len();
        Ok(stats)
    }

    /// Run one training episode (acting, storing, updating on schedule) until the env
    /// terminates or truncates it.
    pub fn run_episode(&mut self) -> Result<EpisodeResult, Stopped> {
        let mut updates = Vec::new();
        let every = self.cfg.algo.train_every;
        loop {
            let trained = self.step as u64;
            self.algo
                .act(&self.obs, false, trained, &mut self.act_rng, &mut self.actions);
            let out = self.env.step(&self.actions)?;
            let ended = out.ended();
            let slot = self.buffer.push(
                &self.obs,
                &self.actions,
                out.rewards,
                out.observations,
                out.terminated,
            );
            if let Some(p) = self.per.as_mut() {
                p.on_push(slot);
            }
            self.obs.copy_from_slice(out.observations);
            self.ep_metrics.add_step(self.env.step_metrics());
            self.step += 1;
            if self.warm() && self.step % every == 0 {
                updates.extend(self.update_round()?);
            }
            if ended {
                break;
            }
        }
        self.episode_start_rng = self.env.rng().clone();
        self.restart_episode()?;
        self.episode += 1;
        Ok(EpisodeResult {
            metrics: self.ep_metrics.finish(),
            updates,
        })
    }

    /// Reset the env for the next episode (continuing its reset RNG).
    pub fn restart_episode(&mut self) -> Result<(), EnvError> {
        let obs = self.env.reset(None)?;
        self.obs.copy_from_slice(obs);
        Ok(())
    }

    /// The run state at this episode boundary (the buffer as of the last checkpoint).
    pub fn state(&self, wall_s: f64, metrics_bytes: u64, window: WindowState) -> TrainState {
        TrainState {
            version: checkpoint::STATE_VERSION,
            episode: self.episode,
            step: self.step,
            rounds: self.rounds,
            updates: self.updates,
            wall_s,
            setup: self.cfg.setup().keys,
            env_rng: self.episode_start_rng.clone(),
            act_rng: self.act_rng.clone(),
            learn_rng: self.learn_rng.clone(),
            metrics_bytes,
            eval_bytes: self.eval_bytes,
            window,
            learner_steps: self.algo.steps.clone(),
            buffer: self
                .cfg
                .train
                .save_buffer
                .then(|| self.saved_buffer.clone()),
            per: self.per.is_some() && self.cfg.train.save_buffer,
        }
    }

    /// Write a checkpoint under `root`: networks, optimisers, state, PER priorities, and the
    /// transitions pushed since the previous checkpoint as one new buffer segment.
    pub fn checkpoint(
        &mut self,
        root: &Path,
        wall_s: f64,
        metrics_bytes: u64,
        window: WindowState,
    ) -> Result<PathBuf, CheckpointError> {
        let mut segment = None;
        if self.cfg.train.save_buffer {
            let pushed = self.buffer.pushed();
            let oldest_live = pushed.saturating_sub(self.buffer.capacity() as u64);
            // segments whose pushes were all overwritten since are no longer needed
            self.saved_buffer
                .segments
                .retain(|s| segment_end(&s.file).is_some_and(|end| end > oldest_live));
            if pushed > self.saved_buffer.pushed {
                let (start, bytes) = self.buffer.segment_bytes(self.saved_buffer.pushed);
                self.saved_buffer.segments.push(SegmentRef {
                    file: checkpoint::segment_name(start, pushed),
                    sha256: checkpoint::sha256_hex(&bytes),
                });
                segment = Some(bytes);
            }
            self.saved_buffer.pushed = pushed;
        }
        let state = self.state(wall_s, metrics_bytes, window);
        let per = state
            .per
            .then(|| self.per.as_ref().map(|p| p.to_bytes(self.buffer.len())))
            .flatten();
        checkpoint::save(
            root,
            &self.algo,
            &state,
            Extras {
                per,
                segment: segment.as_deref(),
            },
        )
    }

    /// Restore networks, optimisers, counters, RNG states, the replay buffer and PER
    /// priorities from a verified checkpoint (`root` is the run's `checkpoints/`); the env's
    /// reset RNG is set to the episode's start, for [`Trainer::restart_episode`] to redo. A
    /// checkpoint without a buffer (or a config with `save_buffer = false`) starts with an
    /// empty buffer that warm-up refills.
    pub fn restore(&mut self, ckpt: &Verified, root: &Path) -> Result<(), CheckpointError> {
        let state = &ckpt.state;
        checkpoint::load_nets(ckpt, &mut self.algo)?;
        self.episode = state.episode;
        self.eval_bytes = state.eval_bytes;
        self.step = state.step;
        self.rounds = state.rounds;
        self.updates = state.updates;
        self.env.set_rng(state.env_rng.clone());
        self.episode_start_rng = state.env_rng.clone();
        self.act_rng = state.act_rng.clone();
        self.learn_rng = state.learn_rng.clone();
        self.algo.steps = if state.learner_steps.is_empty() {
            // an older checkpoint: every round, learner k did its first agent's
            // updates_per_agent updates
            (0..self.algo.steps.len())
                .map(|k| {
                    let i = self.algo.members[k][0];
                    (state.rounds * self.schedule.updates_per_agent(i)) as u64
                })
                .collect()
        } else if state.learner_steps.len() == self.algo.steps.len() {
            state.learner_steps.clone()
        } else {
            return Err(CheckpointError::Corrupt {
                path: ckpt.dir.join(checkpoint::STATE).display().to_string(),
                message: format!(
                    "learner_steps has {} entries, this run has {} learners",
                    state.learner_steps.len(),
                    self.algo.steps.len()
                ),
            });
        };
        let Some(b) = state.buffer.as_ref().filter(|_| self.cfg.train.save_buffer) else {
            return Ok(());
        };
        let first = b
            .segments
            .first()
            .and_then(|s| segment_start(&s.file))
            .unwrap_or(0);
        if first > b.pushed.saturating_sub(self.buffer.capacity() as u64) {
            return Err(CheckpointError::Corrupt {
                path: ckpt.dir.join(checkpoint::STATE).display().to_string(),
                message: format!(
                    "its buffer segments start at push {first}, after the oldest transition still in the buffer"
                ),
            });
        }
        for seg in &b.segments {
            let bytes = checkpoint::read_segment(root, seg)?;
            self.buffer
                .apply_segment(&bytes)
                .map_err(|m| CheckpointError::Corrupt {
                    path: root
                        .join(checkpoint::BUFFER_DIR)
                        .join(&seg.file)
                        .display()
                        .to_string(),
                    message: m,
                })?;
        }
        if self.buffer.pushed() != b.pushed {
            return Err(CheckpointError::Corrupt {
                path: ckpt.dir.join(checkpoint::STATE).display().to_string(),
                message: format!(
                    "its buffer segments hold {} transitions, the state says {}",
                    self.buffer.pushed(),
                    b.pushed
                ),
            });
        }
        self.saved_buffer = b.clone();
        if let (true, Some(p)) = (state.per, self.per.as_mut()) {
            let path = ckpt.file(checkpoint::PER)?;
            let bytes = std::fs::read(&path).map_err(|e| CheckpointError::Io {
                path: path.display().to_string(),
                message: e.to_string(),
            })?;
            p.load_bytes(&bytes).map_err(|m| CheckpointError::Corrupt {
                path: path.display().to_string(),
                message: m,
            })?;
        }
        Ok(())
    }
}

fn segment_start(file: &str) -> Option<u64> {
    checkpoint::segment_range(file).map(|r| r.0)
}

fn segment_end(file: &str) -> Option<u64> {
    checkpoint::segment_range(file).map(|r| r.1)
}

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

fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Write the resolved config as the run's `config.toml` (temporary name, then renamed).
fn write_config(run: &RunDir, cfg: &RunConfig) -> Result<(), Error> {
    let path = run.file("config.toml");
    let tmp = run.file(crate::run::rundir::CONFIG_TMP);
    std::fs::write(&tmp, cfg.to_toml())
        .and_then(|_| std::fs::rename(&tmp, &path))
        .map_err(|e| io_err(&path, e))
}

/// The run restored from its newest valid checkpoint (older ones are tried when newer ones
/// are corrupt, saying so on stderr), or a fresh one when it has none. A checkpoint of another
/// setup is an error, not something to skip.
fn resume_latest(
    run: &RunDir,
    cfg: &Resolved,
    names: &[&str],
    final_window: usize,
) -> Result<Started, Error> {
    let root = run.checkpoints();
    let csv = run.file("metrics.csv");
    let mut skipped = 0;
    for (path, v) in run.checkpoints_verified(&cfg.cfg.setup()) {
        let restored = match v {
            Ok(v) => {
                let mut t = Trainer::new(cfg)?;
                t.restore(&v, &root).map(|()| (t, v))
            }
            Err(e) => Err(e),
        };
        match restored {
            Ok((mut t, v)) => {
                let losses = t.algo.loss_names();
                let mut window = LogWindow::new(final_window, &losses);
                window.restore(&v.state.window, names.len()).map_err(|m| {
                    CheckpointError::Corrupt {
                        path: path.join(checkpoint::STATE).display().to_string(),
                        message: m,
                    }
                })?;
                t.restart_episode().map_err(|e| Error::Env(e.0))?;
                eprintln!(
                    "resuming from {} (episode {}){}",
                    path.display(),
                    v.state.episode,
                    if skipped > 0 {
                        ", the newest valid checkpoint"
                    } else {
                        ""
                    }
                );
                let metrics = MetricsWriter::resume(&csv, names, &losses, v.state.metrics_bytes)?;
                // a process killed between a checkpoint's rename and `latest`'s left `latest`
                // naming the one before; eval and Policy.load read it, so it names this one
                let name = path.file_name().and_then(|n| n.to_str());
                checkpoint::point_latest(&root, name.expect("checkpoint folders are epNNNNNNN"))?;
                return Ok((t, metrics, window, v.state.wall_s));
            }
            Err(e @ CheckpointError::Foreign { .. }) => return Err(e.into()),
            Err(e) => {
                eprintln!("warning: skipping checkpoint {}: {e}", path.display());
                skipped += 1;
            }
        }
    }
    // starting over is only safe when nothing would be lost: a run killed before its first
    // checkpoint. A run with a summary, or whose checkpoints are all corrupt, is left alone.
    if skipped > 0 || run.file("summary.json").exists() {
        return Err(Error::Usage(format!(
            "{}: no valid checkpoint to resume from{}; nothing was changed (train it again with --config … --force)",
            run.path.display(),
            if skipped > 0 {
                format!(" ({skipped} corrupt, see above)")
            } else {
                String::new()
            }
        )));
    }
    eprintln!(
        "{}: no checkpoint yet (stopped before the first); starting from episode 0",
        run.path.display()
    );
    start_fresh(run, cfg, names, final_window)
}

/// A run at its start: the trainer, `metrics.csv`, the log window, wall seconds before now.
type Started = (Trainer, MetricsWriter, LogWindow, f64);

/// A fresh trainer with a new `metrics.csv` (header only) and an empty log window.
fn start_fresh(
    run: &RunDir,
    cfg: &Resolved,
    names: &[&str],
    final_window: usize,
) -> Result<Started, Error> {
    let t = Trainer::new(cfg)?;
    let losses = t.algo.loss_names();
    let metrics = MetricsWriter::create(&run.file("metrics.csv"), names, &losses)?;
    Ok((t, metrics, LogWindow::new(final_window, &losses), 0.0))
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
    let ckpt_root = run.checkpoints();
    let names: Vec<&str> = resolved.spec.metrics.iter().map(|m| m.0).collect();
    let total = cfg.train.episodes;
    let final_window = cfg.train.log_every.min(total);
    let (mut trainer, mut metrics, mut window, wall_offset) = if opts.resume {
        resume_latest(&run, resolved, &names, final_window)?
    } else {
        start_fresh(&run, resolved, &names, final_window)?
    };
    // a run killed after its last checkpoint but before its summary: only the summary is left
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
    let mut evaluator = Evaluator::open(resolved, &run.path, trainer.eval_bytes)?;
    // rebuilt from the CSVs as they are now (a resume has cut them back to its checkpoint)
    let mut events = if cfg.train.tensorboard {
        let eval = evaluator.as_ref().map(|_| run.path.join(EVAL_CSV));
        Some(EventWriter::open(
            &run.path,
            &run.file("metrics.csv"),
            eval.as_deref(),
            wall_offset,
        )?)
    } else {
        None
    };
    let reward_col = names.iter().position(|n| n.contains("reward")).unwrap_or(0);
    let bar = progress_bar(opts.progress, total, trainer.episode);
    let mut clock = Clock::new(wall_offset);
    let mut last_bar = (Instant::now(), trainer.step);
    let mut last_saved = trainer.episode;
    let write_summary = |s: &Summary| {
        let sp = run.file("summary.json");
        std::fs::write(
            &sp,
            serde_json::to_string_pretty(s).expect("summary serialises"),
        )
        .map_err(|e| io_err(&sp, e))
    };
    while trainer.episode < total {
        if opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst)) {
            bar.abandon();
            let wall = clock.wall();
            let dir = if last_saved == trainer.episode
                && ckpt_root
                    .join(checkpoint::name_of(trainer.episode))
                    .is_dir()
            {
                ckpt_root.join(checkpoint::name_of(trainer.episode))
            } else {
                metrics.sync()?;
                evaluator.as_ref().map(Evaluator::sync).transpose()?;
                trainer.checkpoint(&ckpt_root, wall, metrics.bytes(), window.state())?
            };
            write_summary(&clock.summary(cfg, &names, &trainer, &mut window, "interrupted", None))?;
            return Err(Error::Interrupted(format!(
                "interrupted at episode {}: checkpoint {} written; continue with: {} {}",
                trainer.episode,
                dir.display(),
                if cfg.env.scenario == crate::config::ScenarioKind::Python {
                    "python -m eamarl train --resume"
                } else {
                    "eamarl train --resume"
                },
                run.path.display()
            )));
        }
        let r = match trainer.run_episode() {
            Ok(r) => r,
            Err(Stopped::Env(e)) => {
                bar.abandon();
                let message = format!(
                    "{}: episode {}: {e}; training stopped (continue from the last checkpoint with --resume)",
                    run.path.display(),
                    trainer.episode + 1
                );
                write_summary(&clock.summary(
                    cfg,
                    &names,
                    &trainer,
                    &mut window,
                    "env error",
                    Some(e.0),
                ))?;
                return Err(Error::Env(message));
            }
            Err(Stopped::Diverged(d)) => {
                bar.abandon();
                let last_good = checkpoint::list(&ckpt_root)
                    .first()
                    .map_or("none".to_string(), |(_, p)| p.display().to_string());
                let message = format!(
                    "{}: {d}; training stopped (last good checkpoint: {last_good})",
                    run.path.display()
                );
                let error = Some(d.to_string());
                write_summary(&clock.summary(
                    cfg,
                    &names,
                    &trainer,
                    &mut window,
                    "diverged",
                    error,
                ))?;
                return Err(Error::Diverged(message));
            }
        };
        if !r.updates.is_empty() {
            clock.training_started(trainer.episode - 1);
        }
        window.add(r.metrics, r.updates.iter().flat_map(|u| &u.losses));
        let ep = trainer.episode;
        let wall = clock.wall();
        if ep % cfg.train.log_every == 0 || ep == total {
            let (means, losses) = window.take_row(&names);
            let line = metrics.row(ep, trainer.step, wall, &means, &losses)?;
            if let Some(tb) = events.as_mut() {
                tb.add("train", metrics.header_line(), &line)?;
            }
        }
        if let Some(ev) = evaluator.as_mut().filter(|e| e.due(ep, total)) {
            let line = ev.evaluate(resolved, &mut trainer.algo, ep, trainer.step, wall)?;
            trainer.eval_bytes = Some(ev.bytes());
            if let Some(tb) = events.as_mut() {
                tb.add("eval", ev.header_line(), &line)?;
            }
        }
        if ep % cfg.train.save_every == 0 || ep == total {
            metrics.sync()?;
            evaluator.as_ref().map(Evaluator::sync).transpose()?;
            trainer.checkpoint(&ckpt_root, wall, metrics.bytes(), window.state())?;
            run.prune(cfg.train.keep_checkpoints, &cfg.setup())?;
            last_saved = ep;
        }
        if last_bar.0.elapsed().as_secs_f64() > 0.5 || ep == total {
            let dt = last_bar.0.elapsed().as_secs_f64().max(1e-9);
            let sps = (trainer.step - last_bar.1) as f64 / dt;
            let rew = window.last().map_or(f64::NAN, |m| m[reward_col]);
            let evaluated = evaluator.as_ref().and_then(|e| e.last.as_ref());
            let eval = evaluated.map_or(String::new(), |(at, v)| {
                format!(" | eval {:.3} (ep {at})", v[reward_col].mean)
            });
            bar.set_message(format!(
                "| {sps:.0} steps/s | {} {rew:.3}{eval}",
                names[reward_col]
            ));
            last_bar = (Instant::now(), trainer.step);
        }
        bar.set_position(ep as u64);
    }
    bar.finish();
    let s = clock.summary(cfg, &names, &trainer, &mut window, "finished", None);
    write_summary(&s)?;
    Ok(s)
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
