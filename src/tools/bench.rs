//! `eamarl bench`: throughput of the simulator, acting, the update and whole training, measured
//! in one process as medians over repeats.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::algo::Product;
use crate::config::Resolved;
use crate::data::buffer::{Layout, Minibatch, ReplayBuffer};
use crate::data::per::{PerConfig, Prioritized};
use crate::device::minor_page_faults;
use crate::env::EnvError;
use crate::rng::Pcg64;
use crate::run::checkpoint;
use crate::run::train::{Diverged, Stopped, Trainer};

/// Medians (and all samples) of each measurement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub config: String,
    pub device: String,
    pub repeats: usize,
    pub env_steps_per_s: Stat,
    pub acting_steps_per_s: Stat,
    pub update_round_ms: Stat,
    /// Minor page faults of the process per update round (the same rounds): memory the
    /// allocator handed back to the kernel and faults in again, which a round should not do.
    #[serde(default = "Stat::missing")]
    pub update_round_page_faults: Stat,
    pub s_per_1000_episodes: Stat,
    /// The same config with EA-times E = 3 (`algo.ea.times = 3`).
    pub ea3_s_per_1000_episodes: Stat,
    /// Microseconds to sample and gather one minibatch from a full buffer of
    /// [`BenchReport::sample_slots`] slots.
    pub sample_uniform_us: Stat,
    pub sample_per_us: Stat,
    /// The sampled buffer's slots: 10^6 (the paper's buffer), or the config's
    /// `algo.buffer_capacity` where that is smaller (spread with 24 agents fills 28 GB at 10^6).
    #[serde(default)]
    pub sample_slots: usize,
}

/// Writing (and resuming from) one checkpoint whose new buffer segment holds `transitions`
/// (`eamarl bench --checkpoint`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointCost {
    pub transitions: usize,
    /// Bytes on disk (networks, optimisers, state, priorities, the segment).
    pub bytes: u64,
    pub save_ms: Stat,
    /// Verify + restore (networks, buffer, priorities) into a fresh trainer.
    pub restore_ms: Stat,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    pub median: f64,
    pub samples: Vec<f64>,
}

impl Stat {
    /// No samples (a report written before the measurement existed).
    fn missing() -> Self {
        Self::of(Vec::new())
    }

    fn of(samples: Vec<f64>) -> Self {
        let mut s = samples.clone();
        s.sort_by(f64::total_cmp);
        let median = if s.is_empty() {
            f64::NAN
        } else if s.len() % 2 == 1 {
            s[s.len() / 2]
        } else {
            0.5 * (s[s.len() / 2 - 1] + s[s.len() / 2])
        };
        Self { median, samples }
    }
}

impl CheckpointCost {
    pub fn line(&self) -> String {
        format!(
            "checkpoint with {:>8} new transitions: {:>9.1} ms to write, {:>9.1} ms to verify and resume, {:.1} MB\n",
            self.transitions,
            self.save_ms.median,
            self.restore_ms.median,
            self.bytes as f64 / 1e6
        )
    }
}

impl BenchReport {
    pub fn table(&self) -> String {
        format!(
            "bench {} on {} (median of {})\n\
             env joint steps/s (random actions)  {:>14.0}\n\
             acting steps/s (actors + env)       {:>14.0}\n\
             ms per update round (all agents)    {:>14.2}\n\
             page faults per update round        {:>14.0}\n\
             s per 1000 training episodes        {:>14.2}\n\
             s per 1000 episodes, EA(E=3)        {:>14.2}  ({:.2}x)\n\
             {:<36}{:>14.1}\n\
             {:<36}{:>14.1}  ({:.2}x)\n",
            self.config,
            self.device,
            self.repeats,
            self.env_steps_per_s.median,
            self.acting_steps_per_s.median,
            self.update_round_ms.median,
            self.update_round_page_faults.median,
            self.s_per_1000_episodes.median,
            self.ea3_s_per_1000_episodes.median,
            self.ea3_s_per_1000_episodes.median / self.s_per_1000_episodes.median,
            format!(
                "us per minibatch, uniform ({:.0e})",
                self.sample_slots as f64
            ),
            self.sample_uniform_us.median,
            format!("us per minibatch, PER ({:.0e})", self.sample_slots as f64),
            self.sample_per_us.median,
            self.sample_per_us.median / self.sample_uniform_us.median,
        )
    }
}

/// Sizes of the measurements.
#[derive(Clone, Debug)]
pub struct BenchSizes {
    pub repeats: usize,
    pub env_steps: usize,
    pub acting_steps: usize,
    pub update_rounds: usize,
    pub train_episodes: usize,
    pub sample_slots: usize,
    pub sample_draws: usize,
}

impl BenchSizes {
    /// A pass in seconds even where every op is slow (`bench --quick`: a software GPU).
    pub fn quick(repeats: usize) -> Self {
        Self {
            repeats,
            env_steps: 100_000,
            acting_steps: 100,
            update_rounds: 3,
            train_episodes: 8,
            sample_slots: 100_000,
            sample_draws: 20,
        }
    }
}

impl Default for BenchSizes {
    fn default() -> Self {
        Self {
            repeats: 5,
            env_steps: 1_000_000,
            acting_steps: 5_000,
            update_rounds: 10,
            train_episodes: 200,
            sample_slots: 1_000_000,
            sample_draws: 200,
        }
    }
}

/// Soft random actions: a fresh probability vector per agent block.
fn random_actions(rng: &mut Pcg64, dims: &[usize], out: &mut [f32]) {
    let mut o = 0;
    for &d in dims {
        let block = &mut out[o..o + d];
        let mut sum = 0.0;
        for x in block.iter_mut() {
            *x = rng.next_f32() + 1e-6;
            sum += *x;
        }
        block.iter_mut().for_each(|x| *x /= sum);
        o += d;
    }
}

/// Run every measurement for `cfg`.
pub fn bench(run: &Resolved, label: &str, sizes: &BenchSizes) -> Result<BenchReport, Error> {
    let diverged = |d: Diverged| Error::Diverged(format!("{label}: {d}"));
    let stopped = |s: Stopped| match s {
        Stopped::Diverged(d) => diverged(d),
        Stopped::Env(e) => Error::Env(format!("{label}: {e}")),
    };
    let env_err = |e: EnvError| Error::Env(format!("{label}: {e}"));
    let cfg = &run.cfg;
    let mut rng = Pcg64::from_seed_u64(cfg.seed);
    let mut env = cfg.env.make(cfg.seed).map_err(Error::Usage)?;
    let dims = env.spec().act_dims.clone();
    // a pool of actions, so the measurement is the simulator, not the RNG
    let pool_len = 4096;
    let width: usize = dims.iter().sum();
    let mut pool = vec![0.0f32; pool_len * width];
    for k in 0..pool_len {
        random_actions(&mut rng, &dims, &mut pool[k * width..(k + 1) * width]);
    }
    let mut env_rates = Vec::new();
    for _ in 0..sizes.repeats {
        let t = Instant::now();
        let mut sink = 0.0;
        for k in 0..sizes.env_steps {
            let a = &pool[(k % pool_len) * width..(k % pool_len + 1) * width];
            let out = env.step(a);
            sink += out.rewards[0];
            if out.truncated {
                env.reset(None);
            }
        }
        std::hint::black_box(sink);
        env_rates.push(sizes.env_steps as f64 / t.elapsed().as_secs_f64());
    }

    let mut tr = Trainer::new(run)?;
    // acting: actors + env, no learning
    let mut act_rates = Vec::new();
    let mut actions = vec![0.0f32; width];
    let mut obs = tr.env.observations().to_vec();
    for _ in 0..sizes.repeats {
        let t = Instant::now();
        for _ in 0..sizes.acting_steps {
            tr.algo.act(&obs, false, 0, &mut tr.act_rng, &mut actions);
            let out = tr.env.step(&actions).map_err(env_err)?;
            let ended = out.ended();
            obs.copy_from_slice(out.observations);
            if ended {
                obs.copy_from_slice(tr.env.reset(None).map_err(env_err)?);
            }
        }
        act_rates.push(sizes.acting_steps as f64 / t.elapsed().as_secs_f64());
    }

    // warm the buffer, then time update rounds
    warm_up(&mut tr, &mut rng).map_err(env_err)?;
    tr.update_round().map_err(diverged)?; // first round allocates optimiser state
    let (mut round_ms, mut round_faults) = (Vec::new(), Vec::new());
    for _ in 0..sizes.repeats {
        let (t, faults) = (Instant::now(), minor_page_faults(libc::RUSAGE_SELF));
        for _ in 0..sizes.update_rounds {
            tr.update_round().map_err(diverged)?;
        }
        round_ms.push(1000.0 * t.elapsed().as_secs_f64() / sizes.update_rounds as f64);
        let faulted = minor_page_faults(libc::RUSAGE_SELF) - faults;
        round_faults.push(faulted / sizes.update_rounds as f64);
    }
    let per_1000 = training_speed(&mut tr, sizes).map_err(stopped)?;
    drop(tr);
    let mut ea_cfg = cfg.clone();
    ea_cfg.algo.ea.times = 3;
    let ea_run = ea_cfg.resolve(&format!("{label} with algo.ea.times = 3"))?;
    let mut ea = Trainer::new(&ea_run)?;
    warm_up(&mut ea, &mut rng).map_err(env_err)?;
    let ea_per_1000 = training_speed(&mut ea, sizes).map_err(stopped)?;
    drop(ea);
    let slots = sizes.sample_slots.min(run.cfg.algo.buffer_capacity);
    let (uniform_us, per_us) = sampling_speed(run, sizes, slots);
    Ok(BenchReport {
        config: label.to_string(),
        device: cfg.device.to_string(),
        repeats: sizes.repeats,
        env_steps_per_s: Stat::of(env_rates),
        acting_steps_per_s: Stat::of(act_rates),
        update_round_ms: Stat::of(round_ms),
        update_round_page_faults: Stat::of(round_faults),
        s_per_1000_episodes: per_1000,
        ea3_s_per_1000_episodes: ea_per_1000,
        sample_uniform_us: uniform_us,
        sample_per_us: per_us,
        sample_slots: slots,
    })
}

/// Where an update round's time goes (`eamarl bench --profile`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfileReport {
    pub config: String,
    pub device: String,
    pub rounds: usize,
    /// Median ms per round without profiling (the device is not synchronised per phase).
    pub round_ms: f64,
    /// Phase name and ms per round, in the order of the update.
    pub phases: Vec<(String, f64)>,
    /// The round's matrix products alone (every forward and backward GEMM of every update,
    /// same shapes, on the same device): the floor of the round without fusing or dropping work.
    /// `None` where a learner's update is not modelled ([`crate::algo::AgentLearner::products`]).
    pub matmul_floor_ms: Option<f64>,
    pub round_gflop: Option<f64>,
}

impl ProfileReport {
    pub fn table(&self) -> String {
        let total: f64 = self.phases.iter().map(|p| p.1).sum();
        let mut s = format!(
            "profile {} on {} ({} update rounds; {:.2} ms per round unprofiled, {:.2} profiled)\n\
             {:<28} {:>10} {:>7}\n",
            self.config,
            self.device,
            self.rounds,
            self.round_ms,
            total,
            "phase",
            "ms/round",
            "share"
        );
        for (name, ms) in &self.phases {
            s += &format!("{name:<28} {ms:>10.3} {:>6.1}%\n", 100.0 * ms / total);
        }
        match (self.matmul_floor_ms, self.round_gflop) {
            (Some(floor), Some(gflop)) => {
                s += &format!(
                    "matrix products alone: {floor:.2} ms per round ({gflop:.2} GFLOP, {:.0} \
                     GFLOP/s); the other {:.2} ms are elementwise ops, autodiff bookkeeping, \
                     copies and the optimiser\n",
                    gflop / floor * 1000.0,
                    self.round_ms - floor
                )
            }
            _ => {
                s += "matrix products alone: not modelled for this config's learners (MADDPG's \
                       and DDPG's are, shared or not)\n"
            }
        }
        s
    }
}

/// Time every phase of `rounds` update rounds of a warm trainer, after timing the same number
/// unprofiled.
pub fn profile(run: &Resolved, label: &str, rounds: usize) -> Result<ProfileReport, Error> {
    let cfg = &run.cfg;
    let diverged = |d: Diverged| Error::Diverged(format!("{label}: {d}"));
    let mut tr = Trainer::new(run)?;
    warm_up(&mut tr, &mut Pcg64::from_seed_u64(cfg.seed))
        .map_err(|e| Error::Env(format!("{label}: {e}")))?;
    tr.update_round().map_err(diverged)?; // first round allocates optimiser state
    let mut plain = Vec::new();
    for _ in 0..rounds {
        let t = Instant::now();
        tr.update_round().map_err(diverged)?;
        plain.push(1000.0 * t.elapsed().as_secs_f64());
    }
    tr.algo.profile = Some(Default::default());
    for _ in 0..rounds {
        tr.update_round().map_err(diverged)?;
    }
    let prof = tr.algo.profile.take().unwrap_or_default();
    let shapes = round_gemms(&tr);
    let round_gflop = shapes.as_ref().map(|shapes| {
        let flop = shapes.iter().map(|&(m, k, n)| 2.0 * (m * k * n) as f64);
        flop.sum::<f64>() / 1e9
    });
    let matmul_floor_ms = shapes.map(|s| gemm_ms(&s, &tr.algo.device, rounds.clamp(3, 11)));
    Ok(ProfileReport {
        config: label.to_string(),
        device: cfg.device.to_string(),
        rounds,
        round_ms: Stat::of(plain).median,
        phases: prof
            .phases()
            .into_iter()
            .map(|(n, t)| (n.to_string(), 1000.0 * t / rounds as f64))
            .collect(),
        matmul_floor_ms,
        round_gflop,
    })
}

/// Every matrix product of one update round of `tr`: each learner's
/// ([`crate::algo::AgentLearner::products`]) times its updates per round; `None` when some
/// learner's update is not modelled.
fn round_gemms(tr: &Trainer) -> Option<Vec<Product>> {
    let a = &tr.algo;
    let mut out = Vec::new();
    for (learner, members) in a.agents.iter().zip(&a.members) {
        let i = members[0];
        let one = learner.products(a.cfg.batch_size, &a.layout)?;
        for _ in 0..tr.schedule.updates_per_agent(i) {
            out.extend(one.iter().copied());
        }
    }
    Some(out)
}

/// Median ms to compute every product of `shapes` once, on `device`, over `repeats` passes.
fn gemm_ms(shapes: &[Product], device: &burn::tensor::Device, repeats: usize) -> f64 {
    use burn::tensor::{Distribution, Tensor};
    let pairs: Vec<(Tensor<2>, Tensor<2>)> = shapes
        .iter()
        .map(|&(m, k, n)| {
            (
                Tensor::random([m, k], Distribution::Default, device),
                Tensor::random([k, n], Distribution::Default, device),
            )
        })
        .collect();
    let mut ms = Vec::new();
    for _ in 0..repeats {
        let _ = device.sync();
        let t = Instant::now();
        for (a, w) in &pairs {
            std::hint::black_box(a.clone().matmul(w.clone()));
        }
        let _ = device.sync();
        ms.push(1000.0 * t.elapsed().as_secs_f64());
    }
    Stat::of(ms).median
}

/// Fill `tr`'s buffer to its warm-up size with random soft actions: the update's cost does not
/// depend on what the transitions hold, and acting with the policy would make the warm-up, not
/// the measurement, the slow part on a device with a high cost per op (a software GPU).
fn warm_up(tr: &mut Trainer, rng: &mut Pcg64) -> Result<(), EnvError> {
    let dims = tr.env.spec().act_dims.clone();
    let mut actions = vec![0.0f32; dims.iter().sum()];
    let mut obs = tr.env.observations().to_vec();
    while !tr.warm() {
        random_actions(rng, &dims, &mut actions);
        let out = tr.env.step(&actions)?;
        let ended = out.ended();
        let slot = tr.buffer.push(
            &obs,
            &actions,
            out.rewards,
            out.observations,
            out.terminated,
        );
        if let Some(p) = tr.per.as_mut() {
            p.on_push(slot);
        }
        obs.copy_from_slice(out.observations);
        if ended {
            obs.copy_from_slice(tr.env.reset(None)?);
        }
    }
    Ok(())
}

/// Wall seconds per 1000 training episodes of a warm trainer.
fn training_speed(tr: &mut Trainer, sizes: &BenchSizes) -> Result<Stat, Stopped> {
    tr.run_episode()?; // the first update allocates optimiser state
    let mut per_1000 = Vec::new();
    for _ in 0..sizes.repeats {
        let t = Instant::now();
        for _ in 0..sizes.train_episodes {
            tr.run_episode()?;
        }
        per_1000.push(1000.0 * t.elapsed().as_secs_f64() / sizes.train_episodes as f64);
    }
    Ok(Stat::of(per_1000))
}

/// Cost of one checkpoint whose buffer segment holds `n` new transitions (and of resuming
/// from it): `n` synthetic transitions are pushed into a trainer, then saved and restored.
/// (The buffer's capacity and `save_buffer` are raised on a copy of `run`: neither enters the
/// environment spec or the learners.)
pub fn checkpoint_cost(run: &Resolved, n: usize, repeats: usize) -> CheckpointCost {
    let cfg = &run.cfg;
    let mut big = run.clone();
    big.cfg.algo.buffer_capacity = big.cfg.algo.buffer_capacity.max(n);
    big.cfg.train.save_buffer = true;
    let c = &big.cfg;
    let mut rng = Pcg64::from_seed_u64(cfg.seed);
    let (mut save_ms, mut restore_ms, mut bytes) = (Vec::new(), Vec::new(), 0);
    for r in 0..repeats {
        let Ok(mut tr) = Trainer::new(&big) else {
            continue; // a built-in world: making it cannot fail
        };
        let l = tr.buffer.layout().clone();
        let obs: Vec<f64> = (0..l.total_obs).map(|_| rng.next_double()).collect();
        let act: Vec<f32> = (0..l.total_act).map(|_| rng.next_f32()).collect();
        let (rew, done) = (vec![0.5; l.n_agents()], vec![false; l.n_agents()]);
        for _ in 0..n {
            let k = tr.buffer.push(&obs, &act, &rew, &obs, &done);
            if let Some(p) = tr.per.as_mut() {
                p.on_push(k);
            }
        }
        let root =
            std::env::temp_dir().join(format!("eamarl-bench-ckpt-{}-{n}-{r}", std::process::id()));
        let t = Instant::now();
        let saved = tr.checkpoint(&root, 0.0, 0, Default::default());
        save_ms.push(1000.0 * t.elapsed().as_secs_f64());
        if let Ok(dir) = saved {
            bytes = dir_bytes(&root);
            let t = Instant::now();
            let ok = checkpoint::verify(&dir, &c.setup()).and_then(|v| {
                let fresh = Trainer::new(&big).map(|mut t| t.restore(&v, &root));
                fresh.unwrap_or(Ok(())) // a built-in world: making it cannot fail
            });
            if ok.is_ok() {
                restore_ms.push(1000.0 * t.elapsed().as_secs_f64());
            }
        }
        // the folder is this function's own, made above under a unique name
        let _ = std::fs::remove_dir_all(&root);
    }
    CheckpointCost {
        transitions: n,
        bytes,
        save_ms: Stat::of(save_ms),
        restore_ms: Stat::of(restore_ms),
    }
}

/// Bytes of every file under `dir`.
fn dir_bytes(dir: &std::path::Path) -> u64 {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => dir_bytes(&e.path()),
            _ => e.metadata().map_or(0, |m| m.len()),
        })
        .sum()
}

/// Microseconds per minibatch (indices + gather) from a full buffer: uniform vs. PER.
fn sampling_speed(run: &Resolved, sizes: &BenchSizes, slots: usize) -> (Stat, Stat) {
    let cfg = &run.cfg;
    let layout = Layout::new(&run.spec);
    let n = layout.n_agents();
    let mut buf = ReplayBuffer::new(layout.clone(), slots);
    let per_cfg = PerConfig {
        enabled: true,
        ..Default::default()
    };
    let mut per = Prioritized::new(vec![per_cfg; n], slots);
    let mut rng = Pcg64::from_seed_u64(cfg.seed);
    let obs: Vec<f64> = (0..layout.total_obs).map(|_| rng.next_double()).collect();
    let act: Vec<f32> = (0..layout.total_act).map(|_| rng.next_f32()).collect();
    let (rew, done) = (vec![0.0; n], vec![false; n]);
    for _ in 0..slots {
        let k = buf.push(&obs, &act, &rew, &obs, &done);
        per.on_push(k);
    }
    let all: Vec<usize> = (0..slots).collect();
    let td: Vec<f32> = (0..slots).map(|_| rng.next_f32()).collect();
    per.update(0, &all, &td);
    let batch = cfg.algo.batch_size;
    let (mut idx, mut w, mut mb) = (Vec::new(), Vec::new(), Minibatch::default());
    let mut uniform = Vec::new();
    let mut prioritized = Vec::new();
    for _ in 0..sizes.repeats {
        let t = Instant::now();
        for _ in 0..sizes.sample_draws {
            buf.sample_indices(batch, &mut rng, &mut idx);
            buf.gather(0, &idx, None, &mut mb);
        }
        uniform.push(1e6 * t.elapsed().as_secs_f64() / sizes.sample_draws as f64);
        let t = Instant::now();
        for _ in 0..sizes.sample_draws {
            per.sample(0, batch, buf.len(), 0.5, &mut rng, &mut idx, &mut w);
            buf.gather(0, &idx, None, &mut mb);
        }
        prioritized.push(1e6 * t.elapsed().as_secs_f64() / sizes.sample_draws as f64);
    }
    (Stat::of(uniform), Stat::of(prioritized))
}
