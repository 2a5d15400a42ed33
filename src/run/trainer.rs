//! The trainer: everything a run holds in memory (env, learners, buffer, schedule, PER, the
//! RNG streams, counters) and its steps — one episode (act, step, store, update every
//! `train_every` steps once the buffer is warm, `mpe-spec.md` §7.7), one update round, a
//! checkpoint's state, and its restore.

use std::path::{Path, PathBuf};

use crate::Error;
use crate::algo::schedule::Schedule;
use crate::algo::settings::{RewardNorm, WarmupActions};
use crate::algo::{Learners, NonFinite, UpdateStats};
use crate::config::{Resolved, RunConfig};
use crate::data::buffer::{Layout, ReplayBuffer};
use crate::data::per::Prioritized;
use crate::env::{EnvError, Environment, EpisodeMetrics};
use crate::rng::Pcg64;
use crate::run::checkpoint::{
    self, BufferState, CheckpointError, Extras, SegmentRef, TrainState, Verified,
};
use crate::run::metrics::WindowState;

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
        // a linear learning-rate decay (PIC's schedule) at the episode being played
        let lr_scale = match self.cfg.algo.lr_decay_episodes {
            Some(n) => (1.0 - self.episode as f64 / n as f64).max(0.0),
            None => 1.0,
        };
        let stats = self
            .schedule
            .interval(
                &mut self.algo,
                &self.buffer,
                self.per.as_mut(),
                &betas,
                lr_scale,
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
            if self.cfg.algo.warmup_actions == WarmupActions::Uniform && !self.warm() {
                // uniform over every agent's action space until the buffer is warm
                let l = self.buffer.layout();
                for (i, head) in l.act_heads.iter().enumerate() {
                    let (o, d) = (l.act_offsets[i], l.act_dims[i]);
                    head.uniform(&mut self.act_rng, &mut self.actions[o..o + d]);
                }
            } else {
                self.algo.act(
                    &self.obs,
                    false,
                    trained,
                    &mut self.act_rng,
                    &mut self.actions,
                );
            }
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
            reward_moments: match self.cfg.algo.reward_norm {
                RewardNorm::Running => self.algo.reward_moments.clone(),
                RewardNorm::None => Vec::new(),
            },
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
        if self.cfg.algo.reward_norm == RewardNorm::Running {
            if state.reward_moments.len() != self.algo.reward_moments.len() {
                return Err(CheckpointError::Corrupt {
                    path: ckpt.dir.join(checkpoint::STATE).display().to_string(),
                    message: format!(
                        "reward_moments has {} entries, this run (reward_norm = \"running\") has \
                         {} learners",
                        state.reward_moments.len(),
                        self.algo.reward_moments.len()
                    ),
                });
            }
            self.algo.reward_moments = state.reward_moments.clone();
        }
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
