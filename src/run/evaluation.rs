//! Evaluation while training (`[train] eval_every`): every K training episodes, and at the end,
//! M episodes with exploration off on an env of their own, one row of `eval.csv` each. And
//! [`play`], the episode loop that `eamarl eval` runs too, so that the row of episode K equals
//! `eamarl eval --run RUN --checkpoint K --episodes M --greedy --seed S`.
//!
//! Evaluation never touches what training draws from: its env is made anew for each evaluation
//! with the evaluation seed S (the same M episodes every time, so a change along the curve is
//! the policy's, not the episodes'), and its action noise (with `eval_greedy = false`) comes from
//! S's own stream. A run's `metrics.csv` is the same bit for bit with evaluation on or off.
//!
//! ```text
//! runs/<name>/eval.csv   episode,step,wall_s,<metric>…,<metric>_std…   (mean and sample std
//!                        over the M episodes; step and wall_s: training's at that episode)
//! ```

use std::path::Path;

use crate::Error;
use crate::algo::Learners;
use crate::config::{Resolved, TrainConfig};
use crate::env::{Environment, EpisodeMetrics};
use crate::rng::Pcg64;
use crate::run::metrics::{MetricValue, MetricsWriter, mean_std};

/// The file evaluation rows go to, in the run folder.
pub const EVAL_CSV: &str = "eval.csv";

/// RNG stream (of the evaluation seed) of the action noise in evaluation episodes: the one
/// `eamarl eval` draws from.
pub const STREAM_EVAL_ACT: u64 = 7;

/// Play `episodes` episodes on `env`, starting from its current reset state; `act` writes every
/// agent's action for the flat observation, `on_state` sees every state (after each reset and
/// each step). Returns each episode's metrics ([`crate::env::EnvSpec::metrics`]).
pub fn play(
    env: &mut dyn Environment,
    episodes: usize,
    act: &mut dyn FnMut(&[f64], &mut [f32]),
    on_state: &mut dyn FnMut(&dyn Environment, usize) -> Result<(), Error>,
) -> Result<Vec<Vec<f64>>, Error> {
    let env_err = |e: crate::env::EnvError| Error::Env(e.0);
    let mut actions = vec![0.0f32; env.spec().total_act()];
    let mut obs = env.observations().to_vec();
    let mut acc = EpisodeMetrics::new(env.spec());
    let mut rows = Vec::with_capacity(episodes);
    for episode in 0..episodes {
        on_state(&*env, episode)?;
        loop {
            act(&obs, &mut actions);
            let out = env.step(&actions).map_err(env_err)?;
            let ended = out.ended();
            obs.copy_from_slice(out.observations);
            acc.add_step(env.step_metrics());
            on_state(&*env, episode)?;
            if ended {
                break;
            }
        }
        rows.push(acc.finish());
        obs.copy_from_slice(env.reset(None).map_err(env_err)?);
    }
    Ok(rows)
}

/// The evaluation seed of a run: `train.eval_seed`, or the run's seed + 1000 (episodes apart
/// from the run's own training episodes).
pub fn eval_seed(seed: u64, t: &TrainConfig) -> u64 {
    t.eval_seed.unwrap_or(seed.wrapping_add(1000))
}

/// Evaluation while training: when it is due, the episodes, and `eval.csv`.
pub struct Evaluator {
    every: usize,
    episodes: usize,
    greedy: bool,
    seed: u64,
    names: Vec<&'static str>,
    csv: MetricsWriter,
    /// The latest evaluation (for the progress bar and the summary).
    pub last: Option<(usize, Vec<MetricValue>)>,
}

impl Evaluator {
    /// `eval.csv`'s header for metrics `names`: their means, then their standard deviations.
    fn columns(names: &[&'static str]) -> Vec<String> {
        names.iter().map(|n| format!("{n}_std")).collect()
    }

    /// The evaluator of `run` (None when `eval_every = 0`), its `eval.csv` new (`bytes` None)
    /// or cut back to `bytes`, the length a checkpoint recorded.
    pub fn open(run: &Resolved, dir: &Path, bytes: Option<u64>) -> Result<Option<Self>, Error> {
        let t = &run.cfg.train;
        if t.eval_every == 0 {
            return Ok(None);
        }
        let names: Vec<&'static str> = run.spec.metrics.iter().map(|m| m.0).collect();
        let stds = Self::columns(&names);
        let stds: Vec<&str> = stds.iter().map(String::as_str).collect();
        let path = dir.join(EVAL_CSV);
        let csv = match bytes {
            Some(b) => MetricsWriter::resume(&path, &names, &stds, b)?,
            None => MetricsWriter::create(&path, &names, &stds)?,
        };
        Ok(Some(Self {
            every: t.eval_every,
            episodes: t.eval_episodes,
            greedy: t.eval_greedy,
            seed: eval_seed(run.cfg.seed, t),
            names,
            csv,
            last: None,
        }))
    }

    /// Whether an evaluation follows training episode `episode` of `total`.
    pub fn due(&self, episode: usize, total: usize) -> bool {
        episode % self.every == 0 || episode == total
    }

    /// Evaluate `algo` (after training episode `episode`, at training step `step` and wall
    /// seconds `wall_s`) and append the row; returns the line written.
    pub fn evaluate(
        &mut self,
        run: &Resolved,
        algo: &mut Learners,
        episode: usize,
        step: usize,
        wall_s: f64,
    ) -> Result<String, Error> {
        let mut env = run.make_env(self.seed)?;
        let mut rng = Pcg64::derived(self.seed, STREAM_EVAL_ACT);
        let greedy = self.greedy;
        // an exploration schedule (QMIX's ε) where the episode's last action left it: after
        // `step − 1` environment steps
        let trained = (step as u64).saturating_sub(1);
        let rows = play(
            env.as_mut(),
            self.episodes,
            &mut |obs, out| algo.act(obs, greedy, trained, &mut rng, out),
            &mut |_, _| Ok(()),
        )?;
        let values = mean_std(&self.names, &rows);
        let means: Vec<f64> = values.iter().map(|m| m.mean).collect();
        let stds: Vec<Option<f64>> = values.iter().map(|m| Some(m.std)).collect();
        let line = self.csv.row(episode, step, wall_s, &means, &stds)?;
        self.last = Some((episode, values));
        Ok(line)
    }

    /// `eval.csv`'s header line.
    pub fn header_line(&self) -> &str {
        self.csv.header_line()
    }

    /// Bytes of `eval.csv` so far (for a checkpoint).
    pub fn bytes(&self) -> u64 {
        self.csv.bytes()
    }

    /// Flush `eval.csv` to disk (before a checkpoint records its length).
    pub fn sync(&self) -> Result<(), Error> {
        self.csv.sync()
    }
}
