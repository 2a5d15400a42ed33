//! [`RunConfig`]: a config file's tables as typed settings (`[env]`, `[algo]`, `[train]`,
//! `[teams.<team>]`), every key with its default, and the error every config problem is.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::algo::settings::{AlgoConfig, AlgoKind, EaConfig, ShareParams, UpdateOrder};
use crate::data::per::PerConfig;
use crate::device::DeviceKind;
use crate::env::scenarios::{EnvConfig, ScenarioKind};

/// A configuration problem: which file, which key, what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {key}: {message}")]
pub struct ConfigError {
    pub file: String,
    pub key: String,
    pub message: String,
}

/// One team's learner: what differs from `[algo]` (`[teams.<team>]`; unset keys take
/// `[algo]`'s, and a `[teams.<team>.ea]` or `.per` table replaces `[algo.ea]` / `[algo.per]`
/// whole).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeamConfig {
    /// `maddpg`, `ddpg`, `matd3`, `masac`, `qmix` or `vdn`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<AlgoKind>,
    /// Adam learning rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lr: Option<f64>,
    /// Experience Augmentation for this team's agents.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ea: Option<EaConfig>,
    /// Prioritized replay for this team's agents.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per: Option<PerConfig>,
    /// Parameter sharing within this team's homogeneous groups.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub share_params: Option<ShareParams>,
}

crate::settings! {
    /// `[train]`: the run's length, its metrics rows, checkpoints and evaluation.
    pub struct TrainConfig {
        /// Training episodes.
        pub episodes: usize = 20_000,
        /// Episodes per metrics.csv row.
        pub log_every: usize = 1000,
        /// Episodes between checkpoints (one more is written at the end).
        pub save_every: usize = 5000,
        /// Keep the newest K valid checkpoints (unset: all).
        pub keep_checkpoints: Option<usize> = None,
        /// Persist the replay buffer with each checkpoint (incrementally), so `--resume` continues
        /// exactly; false: resume refills the buffer by warm-up.
        pub save_buffer: bool = true,
        /// Evaluate every K training episodes, and at the end: `eval_episodes` episodes with
        /// exploration off on an env of their own, one `eval.csv` row each; 0: no evaluation.
        pub eval_every: usize = 0,
        /// Episodes per evaluation (the same episodes every time: those of `eval_seed`).
        pub eval_episodes: usize = 10,
        /// Evaluate with exploration off (softmax mode, tanh without noise); false: sampled
        /// actions, from the evaluation seed's own noise stream.
        pub eval_greedy: bool = true,
        /// Seed of the evaluation episodes (`eamarl eval --seed`); unset: the run's seed + 1000.
        pub eval_seed: Option<u64> = None,
        /// Write TensorBoard event files (`runs/<name>/events.out.tfevents.eamarl`): every
        /// metrics.csv and eval.csv column as a scalar, the episode as the step.
        pub tensorboard: bool = false,
    }
}

impl TrainConfig {
    /// The first impossible value, as (dotted key, message).
    pub fn check(&self) -> Result<(), (String, String)> {
        let t = self;
        for (key, v) in [
            ("episodes", t.episodes),
            ("log_every", t.log_every),
            ("save_every", t.save_every),
        ] {
            if v == 0 {
                return Err((format!("train.{key}"), "must be at least 1".into()));
            }
        }
        if t.eval_every > 0 && t.eval_episodes == 0 {
            return Err((
                "train.eval_episodes".into(),
                "must be at least 1 when train.eval_every is on".into(),
            ));
        }
        if t.keep_checkpoints == Some(0) {
            return Err((
                "train.keep_checkpoints".into(),
                "must be at least 1 (leave it unset to keep all)".into(),
            ));
        }
        Ok(())
    }
}

/// Everything a run needs: the TOML file's tables (`[env]`, `[algo]`, `[train]`, `[eval]`,
/// `[teams.<team>]`) as typed settings, every key with its default (docs/configs.md lists
/// them all).
///
/// # Example
///
/// ```
/// use eamarl::config::RunConfig;
///
/// let text = "name = \"spread-ea3\"\n[env]\nscenario = \"simple_spread\"\n[algo.ea]\ntimes = 3\n";
/// let cfg = RunConfig::from_toml(text, "ea3.toml")?;
/// assert_eq!((cfg.algo.kind.name().as_str(), cfg.algo.ea.times), ("maddpg", 3));
/// assert_eq!(cfg.algo.batch_size, 1024); // the paper's settings are the defaults
/// // the file a run folder keeps: every key written out, read back the same
/// assert_eq!(RunConfig::from_toml(&cfg.to_toml(), "config.toml")?, cfg);
///
/// // bad input is one line naming the file and the key
/// let bad = |algo: &str| {
///     let text = format!("name = \"x\"\n[env]\nscenario = \"simple_spread\"\n[algo]\n{algo}\n");
///     RunConfig::from_toml(&text, "x.toml").unwrap_err().to_string()
/// };
/// assert!(bad("batchsize = 64").starts_with("x.toml: algo.batchsize: line 5: unknown field"));
/// assert_eq!(bad("gamma = 1.5"), "x.toml: algo.gamma: 1.5 is outside (0, 1]");
/// # Ok::<(), eamarl::config::ConfigError>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Run name: outputs go to `runs/<name>/`.
    pub name: String,
    /// Master seed: environment resets, network init, noise and sampling derive from it.
    #[serde(default)]
    pub seed: u64,
    /// `ndarray` or `flex`.
    #[serde(default = "default_device")]
    pub device: DeviceKind,
    /// Compute threads for the networks (1 is fastest on 2 cores at these sizes).
    #[serde(default = "default_threads")]
    pub threads: usize,
    pub env: EnvConfig,
    #[serde(default)]
    pub algo: AlgoConfig,
    #[serde(default)]
    pub train: TrainConfig,
    /// Per-team learners (`[teams.predators]`, …); teams without a section use `[algo]`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub teams: BTreeMap<String, TeamConfig>,
}

fn default_threads() -> usize {
    1
}

fn default_device() -> DeviceKind {
    DeviceKind::Ndarray
}

impl RunConfig {
    /// Whether the agents' updates of a slot run as parallel tasks: `threads > 1` under the
    /// simultaneous order (the reference order updates agents one after another, so there its
    /// threads are burn's intra-op threads).
    pub fn parallel_agents(&self) -> bool {
        self.threads > 1 && self.algo.update_order == UpdateOrder::Simultaneous
    }

    /// Threads of ndarray's matrix products: one per task when the agents run in parallel
    /// (not a pool beside ours), the run's threads otherwise.
    pub fn matmul_threads(&self) -> usize {
        if self.parallel_agents() {
            1
        } else {
            self.threads
        }
    }

    /// The config as a TOML file. A Python env's `[env]` holds only what applies to it (no
    /// built-in scenario's table, no particle-world option).
    pub fn to_toml(&self) -> String {
        let own = match self.env.scenario {
            ScenarioKind::Python => "python",
            ScenarioKind::Rust => "rust",
            _ => return toml::to_string_pretty(self).expect("a RunConfig always serialises"),
        };
        let mut v = toml::Value::try_from(self).expect("a RunConfig always serialises");
        if let Some(env) = v.get_mut("env").and_then(|e| e.as_table_mut()) {
            env.retain(|k, v| {
                k == own || !(v.is_table() || k == "integrator" || k == "action_sign")
            });
        }
        toml::to_string_pretty(&v).expect("a TOML value always serialises")
    }

    /// Fix PER's β schedule (`anneal_episodes`) of `[algo.per]` and of every team's `per` at
    /// the current `train.episodes`, where unset: a new run does this once, so extending it
    /// later keeps the schedule.
    pub fn fix_anneal(&mut self) {
        let e = self.train.episodes;
        let fix = |p: &mut PerConfig| {
            p.anneal_episodes.get_or_insert(e);
        };
        fix(&mut self.algo.per);
        for t in self.teams.values_mut() {
            if let Some(p) = t.per.as_mut() {
                fix(p);
            }
        }
    }
}

/// A run name must be one plain path component.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.trim().is_empty()
        || name == "."
        || name == ".."
        || name.contains(['/', '\\', '\0'])
        || name.starts_with('-')
    {
        return Err(format!(
            "{name:?} is not a valid run name (one folder name: no `/`, `\\`, `.` or `..`)"
        ));
    }
    Ok(())
}

/// Where a run's outputs live.
pub fn run_dir(runs_root: &Path, name: &str) -> PathBuf {
    runs_root.join(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = "name = \"t\"\n[env]\nscenario = \"simple_spread\"\n";

    #[test]
    fn defaults_fill_a_minimal_file() {
        let c = RunConfig::from_toml(MIN, "x.toml").unwrap();
        assert_eq!(c.algo.batch_size, 1024);
        assert_eq!(c.env.simple_spread.n_agents, 3);
    }

    #[test]
    fn wrong_type_names_the_key() {
        let text = format!("{MIN}[algo]\nlr = \"fast\"\n");
        let e = RunConfig::from_toml(&text, "x.toml").unwrap_err();
        assert_eq!(e.key, "algo.lr", "{e}");
        assert!(e.to_string().starts_with("x.toml: algo.lr: line 5"), "{e}");
    }

    #[test]
    fn resolved_config_round_trips() {
        let c = RunConfig::from_toml(MIN, "x.toml").unwrap();
        let back = RunConfig::from_toml(&c.to_toml(), "y.toml").unwrap();
        assert_eq!(c, back);
    }
}
