//! Evaluation: a checkpoint in fresh networks, episodes without training, the scenario's
//! metrics as a table.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::algo::Learners;
use crate::config::Resolved;
use crate::data::buffer::Layout;
use crate::env::{ActionHead, Environment};
use crate::rng::Pcg64;
use crate::run::checkpoint;
use crate::run::metrics::{MetricValue, mean_std};

/// Result of `eamarl eval`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub run: String,
    pub policy: Policy,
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
            "run {}  policy {:?}  checkpoint {} ({} training episodes)  {} episodes, seed {}, {} actions\n",
            self.run,
            self.policy,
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

/// Who acts in `eamarl eval`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// The run's trained actors (a checkpoint).
    Trained,
    /// A uniformly random soft action per segment (a flat Dirichlet draw): the floor any
    /// learned policy must beat.
    Random,
    /// No movement and the first comm symbol: the no-op action.
    Still,
}

/// Write a baseline action for every agent into `out`.
fn baseline_action(policy: Policy, layout: &Layout, rng: &mut Pcg64, out: &mut [f32]) {
    for (i, head) in layout.act_heads.iter().enumerate() {
        let mut o = layout.act_offsets[i];
        let segs = match head {
            ActionHead::Soft(segs) | ActionHead::Hard(segs) => segs,
            ActionHead::Tanh => {
                // uniform in the bounds, or their midpoint
                let block = &mut out[o..o + layout.act_dims[i]];
                for x in block.iter_mut() {
                    *x = match policy {
                        Policy::Random => (2.0 * rng.next_double() - 1.0) as f32,
                        Policy::Still | Policy::Trained => 0.0,
                    };
                }
                continue;
            }
        };
        for &d in segs {
            let block = &mut out[o..o + d];
            match policy {
                Policy::Random => {
                    // −ln u normalised: uniform on the simplex
                    block
                        .iter_mut()
                        .for_each(|x| *x = -(1.0 - rng.next_double()).ln() as f32);
                    let sum: f32 = block.iter().sum();
                    block.iter_mut().for_each(|x| *x /= sum);
                }
                Policy::Still | Policy::Trained => {
                    block.iter_mut().for_each(|x| *x = 0.0);
                    block[0] = 1.0;
                }
            }
            o += d;
        }
    }
}

/// Which episodes to play, and who acts in them.
#[derive(Clone, Debug, PartialEq)]
pub struct Episodes {
    pub policy: Policy,
    /// `latest` or an episode number (for [`Policy::Trained`]).
    pub checkpoint: String,
    pub episodes: usize,
    /// Seed of the episodes and of the action noise.
    pub seed: u64,
    /// Act with the softmax mode instead of Gumbel-softmax samples.
    pub greedy: bool,
}

/// A run's trained networks, loaded from one of its checkpoints.
pub struct Trained {
    pub learners: Learners,
    /// The checkpoint's folder name.
    pub checkpoint: String,
    /// Episodes the run had trained when it wrote that checkpoint.
    pub episodes: usize,
}

/// The networks of the run in `run_dir` (resolved as `run`) from its checkpoint `which`
/// (`latest`, `best` or a folder name), verified first; `seed` seeds the (overwritten) initial
/// networks. What `eamarl eval` and the Python package's `Policy` act with.
pub fn load_trained(
    run: &Resolved,
    run_dir: &Path,
    which: &str,
    layout: Layout,
    seed: u64,
) -> Result<Trained, Error> {
    let cfg = &run.cfg;
    crate::run::rundir::check_own_files(run_dir)?;
    let dir = checkpoint::resolve(&run_dir.join("checkpoints"), which)?;
    let ckpt = checkpoint::verify(&dir, &cfg.setup())?;
    let mut learners = Learners::new(
        &cfg.algo,
        &run.learners,
        layout,
        &cfg.device.open().map_err(Error::Usage)?,
        &mut Pcg64::from_seed_u64(seed),
    );
    checkpoint::load_nets(&ckpt, &mut learners)?;
    Ok(Trained {
        learners,
        checkpoint: dir
            .file_name()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default(),
        episodes: ckpt.state.episode,
    })
}

/// Evaluate `e.policy` on `cfg`: the checkpoint `e.checkpoint` of the run in `run_dir` for
/// [`Policy::Trained`] (the only policy that needs a run), or a baseline.
///
/// # Example
///
/// `eamarl eval --random` on a config: baselines need no run folder.
///
/// ```
/// use eamarl::config::RunConfig;
/// use eamarl::tools::eval::{Episodes, Policy, eval};
///
/// let text = "name = \"doc\"\n[env]\nscenario = \"simple_spread\"\n";
/// let run = RunConfig::from_toml(text, "doc.toml")?.resolve("doc.toml")?;
/// let e = Episodes { policy: Policy::Random, checkpoint: "latest".into(), episodes: 20, seed: 0, greedy: false };
/// let report = eval(&run, None, &e)?;
/// assert_eq!(report.episodes, 20);
/// let names: Vec<&str> = report.metrics.iter().map(|m| m.name.as_str()).collect();
/// assert_eq!(names, ["distance", "collision", "reward"]);
/// assert_eq!(eval(&run, None, &e)?, report, "the same seed, the same episodes");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn eval(run: &Resolved, run_dir: Option<&Path>, e: &Episodes) -> Result<EvalReport, Error> {
    rollout(run, run_dir, e, &mut |_, _| Ok(()))
}

/// [`eval`], calling `on_state(env, episode)` on every state of every episode: after each
/// reset and after each step (`eamarl render` draws them).
pub fn rollout(
    run: &Resolved,
    run_dir: Option<&Path>,
    e: &Episodes,
    on_state: &mut dyn FnMut(&dyn Environment, usize) -> Result<(), Error>,
) -> Result<EvalReport, Error> {
    let Episodes {
        policy,
        ref checkpoint,
        episodes,
        seed,
        greedy,
    } = *e;
    let cfg = &run.cfg;
    if episodes == 0 {
        return Err(Error::Usage("--episodes must be at least 1".into()));
    }
    let mut env = run.make_env(seed)?;
    let layout = Layout::new(env.spec());
    let mut trained = None;
    let (mut checkpoint_name, mut trained_episodes) = ("-".to_string(), 0);
    if policy == Policy::Trained {
        let run_dir = run_dir.ok_or_else(|| {
            Error::Usage("--policy trained needs --run (a trained run folder)".into())
        })?;
        let t = load_trained(run, run_dir, checkpoint, layout.clone(), seed)?;
        (checkpoint_name, trained_episodes) = (t.checkpoint, t.episodes);
        trained = Some(t.learners);
    }
    let mut rng = Pcg64::derived(seed, crate::run::evaluation::STREAM_EVAL_ACT);
    let rows = crate::run::evaluation::play(
        env.as_mut(),
        episodes,
        &mut |obs, out| match trained.as_mut() {
            Some(algo) => algo.act(obs, greedy, 0, &mut rng, out),
            None => baseline_action(policy, &layout, &mut rng, out),
        },
        on_state,
    )?;
    let names: Vec<&str> = env.spec().metrics.iter().map(|m| m.0).collect();
    Ok(EvalReport {
        run: run_dir.map_or_else(|| cfg.name.clone(), |d| d.display().to_string()),
        policy,
        checkpoint: checkpoint_name,
        trained_episodes,
        episodes,
        seed,
        greedy,
        metrics: mean_std(&names, &rows),
    })
}
