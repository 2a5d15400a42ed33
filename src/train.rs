//! The training loop (`mpe-spec.md` §7.7): act, step, store, update every `train_every`
//! steps once the buffer is warm, log a metrics row every `log_every` episodes, checkpoint
//! every `save_every` episodes and at the end.

use std::collections::VecDeque;
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::algo::maddpg::{Maddpg, UpdateStats};
use crate::algo::per::Prioritized;
use crate::algo::schedule::Schedule;
use crate::buffer::{Layout, ReplayBuffer};
use crate::checkpoint::{self, TrainState};
use crate::config::RunConfig;
use crate::env::{Env, EpisodeMetrics};
use crate::rng::Pcg64;

/// RNG stream tags derived from the run seed.
const STREAM_INIT: u64 = 1;
const STREAM_ACT: u64 = 2;
const STREAM_LEARN: u64 = 3;

/// Everything a run holds in memory.
pub struct Trainer {
    pub cfg: RunConfig,
    pub env: Env,
    pub algo: Maddpg,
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

/// Hash of the parts of a config that shape the networks and the data.
pub fn setup_hash(cfg: &RunConfig) -> String {
    let env = toml::to_string(&cfg.env).expect("env config serialises");
    checkpoint::fnv_hex(&format!("{env}|{:?}|{}", cfg.algo.kind, cfg.algo.hidden))
}

impl Trainer {
    /// Fresh run state: env, networks, buffer, all seeded from `cfg.seed`.
    pub fn new(cfg: &RunConfig) -> Self {
        let env = cfg.env.make(cfg.seed);
        let layout = Layout::new(env.spec());
        let mut init_rng = Pcg64::derived(cfg.seed, STREAM_INIT);
        let algo = Maddpg::new(
            &cfg.algo,
            layout.clone(),
            &cfg.device.device(),
            &mut init_rng,
        );
        let n_act = layout.total_act;
        let ep_metrics = EpisodeMetrics::new(env.spec());
        let a = &cfg.algo;
        let groups = a
            .groups(env.spec())
            .expect("groups were validated with the config");
        let schedule = Schedule::new(
            a.updates_per_interval,
            a.repeat_minibatch,
            a.ea.clone(),
            groups,
            a.batch_size,
        );
        let per = a
            .per
            .enabled
            .then(|| Prioritized::new(a.per.clone(), layout.n_agents(), a.buffer_capacity));
        Self {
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
            ep_metrics,
        }
    }

    /// Whether the buffer holds enough transitions to train.
    pub fn warm(&self) -> bool {
        self.buffer.len() >= self.cfg.algo.warmup.max(1)
    }

    /// One training interval: every agent in index order does the schedule's updates, each
    /// on minibatches it samples itself.
    pub fn update_round(&mut self) -> Vec<UpdateStats> {
        let total = (self.cfg.train.episodes * self.cfg.env.max_steps).max(1);
        let progress = self.step as f64 / total as f64;
        let stats = self.schedule.interval(
            &mut self.algo,
            &self.buffer,
            self.per.as_mut(),
            progress,
            &mut self.learn_rng,
        );
        self.rounds += 1;
        stats
    }

    /// Run one training episode (acting, storing, updating on schedule).
    pub fn run_episode(&mut self) -> EpisodeResult {
        let mut updates = Vec::new();
        let every = self.cfg.algo.train_every;
        loop {
            self.algo
                .act(&self.obs, false, &mut self.act_rng, &mut self.actions);
            let out = self.env.step(&self.actions);
            let truncated = out.truncated;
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
                updates.extend(self.update_round());
            }
            if truncated {
                break;
            }
        }
        self.env.reset(None);
        self.obs.copy_from_slice(self.env.observations());
        self.episode += 1;
        EpisodeResult {
            metrics: self.ep_metrics.finish(),
            updates,
        }
    }

    pub fn state(&self, wall_s: f64) -> TrainState {
        TrainState {
            version: checkpoint::STATE_VERSION,
            episode: self.episode,
            step: self.step,
            rounds: self.rounds,
            wall_s,
            config_hash: setup_hash(&self.cfg),
            env_rng: self.env.rng().clone(),
            act_rng: self.act_rng.clone(),
            learn_rng: self.learn_rng.clone(),
        }
    }

    /// Restore networks, optimisers, counters and RNG states from a checkpoint folder. The
    /// replay buffer starts empty and is refilled by warm-up, as the reference does.
    pub fn restore(&mut self, dir: &Path) -> Result<TrainState, Error> {
        let state = checkpoint::read_state(dir, &setup_hash(&self.cfg))?;
        checkpoint::load_nets(dir, &mut self.algo)?;
        self.episode = state.episode;
        self.step = state.step;
        self.rounds = state.rounds;
        self.env.set_rng(state.env_rng.clone());
        self.env.reset(None);
        self.obs.copy_from_slice(self.env.observations());
        self.act_rng = state.act_rng.clone();
        self.learn_rng = state.learn_rng.clone();
        Ok(state)
    }
}

/// Options of `eamarl train` beyond the config.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Folder holding `runs/<name>/`.
    pub runs_root: PathBuf,
    /// Continue the run from its latest checkpoint.
    pub resume: bool,
    /// Replace an existing run of the same name.
    pub force: bool,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

/// What a finished run reports in `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub name: String,
    pub seed: u64,
    pub device: String,
    pub episodes: usize,
    pub steps: usize,
    pub update_rounds: usize,
    pub wall_s: f64,
    /// Wall seconds per 1000 episodes over the whole run.
    pub s_per_1000_episodes: f64,
    /// Wall seconds per 1000 episodes once training had started (after warm-up).
    pub s_per_1000_episodes_training: Option<f64>,
    /// Episodes averaged in `final`.
    pub final_window: usize,
    /// Scenario metrics averaged over the last `final_window` episodes (mean and std).
    pub final_metrics: Vec<MetricValue>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricValue {
    pub name: String,
    pub mean: f64,
    pub std: f64,
}

/// Mean and (population) standard deviation of each column of `rows`.
pub fn mean_std(names: &[&str], rows: &[Vec<f64>]) -> Vec<MetricValue> {
    let n = rows.len().max(1) as f64;
    names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let mean = rows.iter().map(|r| r[k]).sum::<f64>() / n;
            let var = rows.iter().map(|r| (r[k] - mean).powi(2)).sum::<f64>() / n;
            MetricValue {
                name: name.to_string(),
                mean,
                std: var.sqrt(),
            }
        })
        .collect()
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Keep only the header and the rows up to `episode` of a metrics.csv (rows written after the
/// checkpoint a run resumes from would otherwise appear twice).
fn drop_rows_after(csv_path: &Path, episode: usize) -> Result<(), Error> {
    let Ok(text) = fs::read_to_string(csv_path) else {
        return Ok(());
    };
    let kept: Vec<&str> = text
        .lines()
        .enumerate()
        .filter(|(i, l)| {
            *i == 0
                || l.split(',')
                    .next()
                    .and_then(|e| e.parse::<usize>().ok())
                    .is_some_and(|e| e <= episode)
        })
        .map(|(_, l)| l)
        .collect();
    let tmp = csv_path.with_extension("csv.tmp");
    fs::write(&tmp, kept.join("\n") + "\n").map_err(|e| io_err(&tmp, e))?;
    fs::rename(&tmp, csv_path).map_err(|e| io_err(csv_path, e))
}

/// Train `cfg` with outputs under `opts.runs_root/<name>/`.
pub fn train(cfg: &RunConfig, opts: &TrainOptions) -> Result<Summary, Error> {
    let dir = opts.runs_root.join(&cfg.name);
    let ckpt_root = dir.join("checkpoints");
    let csv_path = dir.join("metrics.csv");
    let mut trainer = Trainer::new(cfg);
    let mut wall_offset = 0.0;
    if opts.resume {
        let latest = checkpoint::resolve(&ckpt_root, "latest")?;
        let state = trainer.restore(&latest)?;
        wall_offset = state.wall_s;
        drop_rows_after(&csv_path, state.episode)?;
        if trainer.episode >= cfg.train.episodes {
            return Err(Error::Usage(format!(
                "{}: already trained {} episodes; pass --episodes N with N > {} to continue",
                dir.display(),
                trainer.episode,
                trainer.episode
            )));
        }
    } else if dir.join("config.toml").exists() && !opts.force {
        return Err(Error::Usage(format!(
            "{}: a run of this name exists; use --resume {} to continue it, --force to replace it, or --name",
            dir.display(),
            dir.display()
        )));
    } else if dir.exists() {
        fs::remove_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
    }
    fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
    let cfg_path = dir.join("config.toml");
    fs::write(&cfg_path, cfg.to_toml()).map_err(|e| io_err(&cfg_path, e))?;

    let spec = trainer.env.spec().clone();
    let names: Vec<&str> = spec.metrics.iter().map(|m| m.0).collect();
    let mut csv = if opts.resume && csv_path.exists() {
        OpenOptions::new().append(true).open(&csv_path)
    } else {
        File::create(&csv_path)
    }
    .map_err(|e| io_err(&csv_path, e))?;
    if !opts.resume || csv.metadata().map(|m| m.len() == 0).unwrap_or(true) {
        writeln!(
            csv,
            "episode,step,wall_s,{},critic_loss,actor_loss",
            names.join(",")
        )
        .map_err(|e| io_err(&csv_path, e))?;
    }
    let reward_col = names.iter().position(|n| n.contains("reward")).unwrap_or(0);

    let total = cfg.train.episodes;
    let bar = if opts.progress {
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
    bar.set_position(trainer.episode as u64);

    let start = Instant::now();
    let final_window = cfg.train.log_every.min(total);
    let mut recent: VecDeque<Vec<f64>> = VecDeque::with_capacity(final_window + 1);
    let mut window: Vec<Vec<f64>> = Vec::new();
    let mut window_losses = (0.0f64, 0.0f64, 0usize);
    let mut train_start: Option<(f64, usize)> = None;
    let mut last_bar = (Instant::now(), trainer.step);
    while trainer.episode < total {
        let r = trainer.run_episode();
        if train_start.is_none() && !r.updates.is_empty() {
            train_start = Some((start.elapsed().as_secs_f64(), trainer.episode - 1));
        }
        for u in &r.updates {
            window_losses.0 += u.critic_loss as f64;
            window_losses.1 += u.actor_loss as f64;
            window_losses.2 += 1;
        }
        recent.push_back(r.metrics.clone());
        if recent.len() > final_window {
            recent.pop_front();
        }
        window.push(r.metrics);
        let ep = trainer.episode;
        let wall = wall_offset + start.elapsed().as_secs_f64();
        if ep % cfg.train.log_every == 0 || ep == total {
            let means = mean_std(&names, &window);
            let cols: Vec<String> = means.iter().map(|m| format!("{:.6}", m.mean)).collect();
            let (cl, al) = if window_losses.2 > 0 {
                let k = window_losses.2 as f64;
                (
                    format!("{:.6}", window_losses.0 / k),
                    format!("{:.6}", window_losses.1 / k),
                )
            } else {
                (String::new(), String::new())
            };
            writeln!(
                csv,
                "{ep},{},{wall:.3},{},{cl},{al}",
                trainer.step,
                cols.join(",")
            )
            .and_then(|_| csv.flush())
            .map_err(|e| io_err(&csv_path, e))?;
            window.clear();
            window_losses = (0.0, 0.0, 0);
        }
        if ep % cfg.train.save_every == 0 || ep == total {
            checkpoint::save(&ckpt_root, &trainer.algo, &trainer.state(wall))?;
        }
        if last_bar.0.elapsed().as_secs_f64() > 0.5 || ep == total {
            let dt = last_bar.0.elapsed().as_secs_f64().max(1e-9);
            let sps = (trainer.step - last_bar.1) as f64 / dt;
            let rew = recent.back().map_or(f64::NAN, |m| m[reward_col]);
            bar.set_message(format!(
                "| {sps:.0} steps/s | {} {rew:.3}",
                names[reward_col]
            ));
            last_bar = (Instant::now(), trainer.step);
        }
        bar.set_position(ep as u64);
    }
    bar.finish();
    let wall = start.elapsed().as_secs_f64();
    let summary = Summary {
        name: cfg.name.clone(),
        seed: cfg.seed,
        device: format!("{:?}", cfg.device).to_lowercase(),
        episodes: trainer.episode,
        steps: trainer.step,
        update_rounds: trainer.rounds,
        wall_s: wall_offset + wall,
        s_per_1000_episodes: 1000.0 * (wall_offset + wall) / trainer.episode.max(1) as f64,
        s_per_1000_episodes_training: train_start.and_then(|(t0, e0)| {
            let eps = trainer.episode.saturating_sub(e0);
            (eps > 0).then(|| 1000.0 * (wall - t0) / eps as f64)
        }),
        final_window: recent.len(),
        final_metrics: mean_std(&names, recent.make_contiguous()),
    };
    let sp = dir.join("summary.json");
    fs::write(
        &sp,
        serde_json::to_string_pretty(&summary).expect("summary serialises"),
    )
    .map_err(|e| io_err(&sp, e))?;
    Ok(summary)
}
