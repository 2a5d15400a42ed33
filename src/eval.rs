//! Evaluation: a checkpoint in fresh networks, episodes without training, the scenario's
//! metrics as a table.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::algo::maddpg::Maddpg;
use crate::buffer::Layout;
use crate::checkpoint;
use crate::config::RunConfig;
use crate::env::EpisodeMetrics;
use crate::rng::Pcg64;
use crate::train::{MetricValue, mean_std};

/// Result of `eamarl eval`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub run: String,
    pub checkpoint: String,
    /// Episodes the checkpoint had trained.
    pub trained_episodes: usize,
    pub episodes: usize,
    pub seed: u64,
    pub greedy: bool,
    pub metrics: Vec<MetricValue>,
}

impl EvalReport {
    /// A plain-text table: one row per metric.
    pub fn table(&self) -> String {
        let mut s = format!(
            "run {}  checkpoint {} ({} training episodes)  {} episodes, seed {}, {} actions\n",
            self.run,
            self.checkpoint,
            self.trained_episodes,
            self.episodes,
            self.seed,
            if self.greedy { "greedy" } else { "stochastic" }
        );
        s += &format!("{:<20} {:>14} {:>14}\n", "metric", "mean", "std");
        for m in &self.metrics {
            s += &format!("{:<20} {:>14.6} {:>14.6}\n", m.name, m.mean, m.std);
        }
        s
    }
}

/// Evaluate the checkpoint `which` (`latest` or an episode number) of the run in `run_dir`.
pub fn eval(
    run_dir: &Path,
    which: &str,
    episodes: usize,
    seed: u64,
    greedy: bool,
) -> Result<EvalReport, Error> {
    if episodes == 0 {
        return Err(Error::Usage("--episodes must be at least 1".into()));
    }
    let cfg = RunConfig::load(&run_dir.join("config.toml"))?;
    let dir = checkpoint::resolve(&run_dir.join("checkpoints"), which)?;
    let ckpt = checkpoint::verify(&dir, &cfg.setup())?;
    let state = &ckpt.state;
    let mut env = cfg.env.make(seed);
    let layout = Layout::new(env.spec());
    let mut algo = Maddpg::new(
        &cfg.algo,
        layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(seed),
    );
    checkpoint::load_nets(&ckpt, &mut algo)?;
    let mut rng = Pcg64::derived(seed, 7);
    let mut actions = vec![0.0f32; layout.total_act];
    let mut obs = env.observations().to_vec();
    let mut acc = EpisodeMetrics::new(env.spec());
    let mut rows = Vec::with_capacity(episodes);
    for _ in 0..episodes {
        loop {
            algo.act(&obs, greedy, &mut rng, &mut actions);
            let truncated = env.step(&actions).truncated;
            obs.copy_from_slice(env.observations());
            acc.add_step(env.step_metrics());
            if truncated {
                break;
            }
        }
        rows.push(acc.finish());
        env.reset(None);
        obs.copy_from_slice(env.observations());
    }
    let names: Vec<&str> = env.spec().metrics.iter().map(|m| m.0).collect();
    Ok(EvalReport {
        run: run_dir.display().to_string(),
        checkpoint: dir
            .file_name()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default(),
        trained_episodes: state.episode,
        episodes,
        seed,
        greedy,
        metrics: mean_std(&names, &rows),
    })
}
