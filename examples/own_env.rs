//! Your own environment, in Rust, trained by eamarl: no Python, nothing posing as anything.
//!
//! `Rendezvous` is a small `Environment`: two agents on a plane, each moving itself (a bounded
//! 2-d action, `ActionHead::Tanh`), both rewarded by how close they are to a goal drawn at each
//! reset. The two agents are interchangeable (one group), so EA can shuffle them. The program
//! trains it from `examples/own_env.toml`, evaluates the result against random actions, and
//! shows that a run stopped half way and resumed is the same run, bit for bit.
//!
//!     cargo run --release --example own_env
//!
//! What a Rust env must keep (each checked by eamarl with one line naming it) is listed on
//! `eamarl::env::Environment`.

use std::path::{Path, PathBuf};

use eamarl::config::{Flags, Source};
use eamarl::env::scenario::Agg;
use eamarl::env::{ActionHead, EnvError, EnvSpec, Environment, StepOutput, offsets};
use eamarl::rng::Pcg64;
use eamarl::run::own::OwnEnv;
use eamarl::run::train::{TrainOptions, train};
use eamarl::tools::eval::{Episodes, Policy, eval};

const N: usize = 2;

/// Two agents walk to a goal; each sees itself and the goal relative to itself.
struct Rendezvous {
    spec: EnvSpec,
    /// How far a full action moves an agent in one step.
    speed: f64,
    pos: [[f64; 2]; N],
    goal: [f64; 2],
    obs: Vec<f64>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    metric: Vec<f64>,
    /// The reset RNG: every random draw comes from it (checkpoints save it).
    rng: Pcg64,
    t: usize,
}

impl Rendezvous {
    /// The maker eamarl calls: the run's `[env.rust.params]` and a seed in, an env reset with
    /// that seed out.
    fn make(params: &toml::Table, seed: u64) -> Result<Box<dyn Environment>, EnvError> {
        let speed = match params.get("speed") {
            None => 0.1,
            Some(v) => v
                .as_float()
                .filter(|s| *s > 0.0 && *s <= 1.0)
                .ok_or_else(|| EnvError("env.rust.params.speed: a number in (0, 1]".into()))?,
        };
        let obs_dims = vec![4; N];
        let act_dims = vec![2; N];
        let spec = EnvSpec {
            scenario: "rendezvous".into(),
            agent_names: (0..N).map(|i| format!("walker_{i}")).collect(),
            obs_offsets: offsets(&obs_dims),
            act_offsets: offsets(&act_dims),
            obs_dims,
            act_dims,
            act_heads: vec![ActionHead::Tanh; N],
            groups: vec![(0..N).collect()],
            teams: vec![("walkers".into(), (0..N).collect())],
            cooperative: vec![true],
            metrics: vec![("distance", Agg::Mean), ("reward", Agg::Mean)],
            max_steps: 25,
        };
        let mut env = Self {
            spec,
            speed,
            pos: [[0.0; 2]; N],
            goal: [0.0; 2],
            obs: vec![0.0; 4 * N],
            rewards: vec![0.0; N],
            terminated: vec![false; N],
            metric: vec![0.0; 2],
            rng: Pcg64::from_seed_u64(seed),
            t: 0,
        };
        env.reset(Some(seed))?;
        Ok(Box::new(env))
    }

    fn dist(&self, i: usize) -> f64 {
        let (p, g) = (self.pos[i], self.goal);
        ((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2)).sqrt()
    }

    fn observe(&mut self) {
        for i in 0..N {
            let (p, g) = (self.pos[i], self.goal);
            self.obs[4 * i..4 * i + 4].copy_from_slice(&[p[0], p[1], g[0] - p[0], g[1] - p[1]]);
        }
    }
}

impl Environment for Rendezvous {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<&[f64], EnvError> {
        if let Some(s) = seed {
            self.rng = Pcg64::from_seed_u64(s);
        }
        for p in &mut self.pos {
            *p = [self.rng.uniform(-1.0, 1.0), self.rng.uniform(-1.0, 1.0)];
        }
        self.goal = [self.rng.uniform(-0.5, 0.5), self.rng.uniform(-0.5, 0.5)];
        self.t = 0;
        self.observe();
        Ok(&self.obs)
    }

    fn step(&mut self, actions: &[f32]) -> Result<StepOutput<'_>, EnvError> {
        for i in 0..N {
            for k in 0..2 {
                let a = (actions[2 * i + k] as f64).clamp(-1.0, 1.0);
                self.pos[i][k] = (self.pos[i][k] + self.speed * a).clamp(-1.5, 1.5);
            }
        }
        let mean = (0..N).map(|i| self.dist(i)).sum::<f64>() / N as f64;
        self.rewards.iter_mut().for_each(|r| *r = -mean);
        self.metric = vec![mean, -mean];
        self.t += 1;
        self.observe();
        Ok(StepOutput {
            observations: &self.obs,
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated: self.t >= self.spec.max_steps,
        })
    }

    fn observations(&self) -> &[f64] {
        &self.obs
    }

    fn step_metrics(&mut self) -> &[f64] {
        &self.metric
    }

    fn rng(&self) -> &Pcg64 {
        &self.rng
    }

    fn set_rng(&mut self, rng: Pcg64) {
        self.rng = rng;
    }
}

/// metrics.csv without its wall-clock column: what two equal runs share.
fn metrics_without_wall(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).expect("metrics.csv");
    let wall = text
        .lines()
        .next()
        .and_then(|h| h.split(',').position(|c| c == "wall_s"))
        .expect("a wall_s column");
    text.lines()
        .map(|l| {
            let mut cols: Vec<&str> = l.split(',').collect();
            cols.remove(wall);
            cols.join(",") + "\n"
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let env = OwnEnv::new("rendezvous", Rendezvous::make);
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/own_env.toml");
    // a folder of this program's own, removed at the end
    let runs: PathBuf = std::env::temp_dir().join(format!("eamarl-own-env-{}", std::process::id()));
    std::fs::create_dir_all(&runs)?;
    let new_run = |name: &str, episodes: Option<usize>| {
        let flags = Flags {
            name: Some(name.into()),
            episodes,
            ..Flags::default()
        };
        env.resolve(
            Source::File {
                path: &config,
                set: &[],
            },
            &flags,
        )
    };

    // 1. train the whole run
    let run = new_run("whole", None)?;
    let summary = train(&run, &TrainOptions::new(&runs))?;
    println!(
        "trained {} episodes of {:?} in {:.1} s ({} update rounds)",
        summary.episodes,
        env.name(),
        summary.wall_s,
        summary.update_rounds
    );

    // 2. evaluate it (greedy) beside random actions, from the run folder as any program would
    let whole = runs.join("whole");
    let again = env.resolve(Source::Run(&whole), &Flags::default())?;
    let episodes = |policy| Episodes {
        policy,
        checkpoint: "latest".into(),
        episodes: 50,
        seed: 0,
        greedy: true,
    };
    let distance = |r: &eamarl::tools::eval::EvalReport| {
        r.metrics
            .iter()
            .find(|m| m.name == "distance")
            .map(|m| m.mean)
            .unwrap_or(f64::NAN)
    };
    let trained = eval(&again, Some(&whole), &episodes(Policy::Trained))?;
    let random = eval(&again, Some(&whole), &episodes(Policy::Random))?;
    println!(
        "mean distance to the goal over 50 episodes: trained {:.3}, random {:.3}",
        distance(&trained),
        distance(&random)
    );

    // 3. the same run stopped half way and resumed is the same run
    let half = new_run("halves", Some(summary.episodes / 2))?;
    train(&half, &TrainOptions::new(&runs))?;
    let halves = runs.join("halves");
    let flags = Flags {
        episodes: Some(summary.episodes),
        ..Flags::default()
    };
    let rest = env.resolve(Source::Run(&halves), &flags)?;
    train(
        &rest,
        &TrainOptions {
            resume: true,
            ..TrainOptions::new(&runs)
        },
    )?;
    let same = metrics_without_wall(&whole) == metrics_without_wall(&halves);
    println!(
        "resumed at episode {} and went on to {}: metrics.csv {} the uninterrupted run's",
        summary.episodes / 2,
        summary.episodes,
        if same { "equals" } else { "DIFFERS FROM" }
    );
    std::fs::remove_dir_all(&runs)?;
    if !same || !(distance(&trained) < distance(&random)) {
        return Err("the example did not learn or did not resume exactly".into());
    }
    Ok(())
}
