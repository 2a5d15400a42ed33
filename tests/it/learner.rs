//! The MADDPG learner: Gumbel-softmax, one update, determinism, checkpoints, E = 0.

use burn::tensor::activation::softmax;
use eamarl::algo::Learners;
use eamarl::config::{DeviceKind, RunConfig};
use eamarl::data::buffer::Minibatch;
use eamarl::env::ActionHead;
use eamarl::nets::{Mlp, gumbel_noise, gumbel_softmax, upload};
use eamarl::rng::Pcg64;
use eamarl::run::checkpoint;
use eamarl::run::train::Trainer;

use crate::common::{TempDir, resolved, tiny};

pub fn all_params(algo: &Learners) -> Vec<Vec<f32>> {
    algo.agents
        .iter()
        .flat_map(|a| a.records().into_iter().map(|(_, n)| n.flat_params()))
        .filter(|p| !p.is_empty())
        .collect()
}

/// Learner k's network `name` (its checkpoint name).
pub fn net<'a>(algo: &'a Learners, k: usize, name: &str) -> &'a Mlp {
    record(algo, k, name)
}

/// Learner k's record `name` (its checkpoint name) as the type it is: a network, a group's
/// critics, log α, QMIX's Q-networks.
pub fn record<'a, T: 'static>(algo: &'a Learners, k: usize, name: &str) -> &'a T {
    algo.agents[k]
        .records()
        .into_iter()
        .find(|(n, _)| *n == name)
        .and_then(|(_, r)| r.as_any().downcast_ref::<T>())
        .unwrap_or_else(|| panic!("learner {k} has no {name} of that type"))
}

/// Learner k's optimisers, in record order.
pub fn optims_mut(algo: &mut Learners, k: usize) -> Vec<&mut burn::optim::ModuleOptimizer> {
    algo.agents[k]
        .records_mut()
        .into_iter()
        .filter_map(|(_, r)| r.as_any_mut().downcast_mut())
        .collect()
}

#[test]
fn gumbel_softmax_gives_probability_vectors_with_the_right_mean() {
    let dev = eamarl::config::DeviceKind::Ndarray.device();
    let logits = [1.5f32, -0.5, 0.0, 2.0, -1.0];
    let b = 20_000;
    let mut rng = Pcg64::from_seed_u64(3);
    let mut noise = vec![0.0f32; b * 5];
    gumbel_noise(&mut rng, &mut noise);
    let l = upload(
        logits.iter().cycle().take(b * 5).copied().collect(),
        b,
        5,
        &dev,
    );
    let y = gumbel_softmax(l.clone(), upload(noise.clone(), b, 5, &dev), 1.0);
    let y: Vec<f32> = y.into_data().try_to_vec().unwrap();
    let mut mean = [0.0f64; 5];
    for row in y.chunks(5) {
        assert!(row.iter().all(|&p| (0.0..=1.0).contains(&p)));
        assert!((row.iter().map(|&p| p as f64).sum::<f64>() - 1.0).abs() < 1e-5);
        for k in 0..5 {
            mean[k] += row[k] as f64 / b as f64;
        }
    }
    // independent Monte-Carlo reference in f64 with its own noise stream
    let mut rng2 = Pcg64::from_seed_u64(77);
    let mut want = [0.0f64; 5];
    let n = 200_000;
    for _ in 0..n {
        let z: Vec<f64> = logits
            .iter()
            .map(|&x| x as f64 - (-(rng2.next_double().max(1e-300)).ln()).ln())
            .collect();
        let m = z.iter().cloned().fold(f64::MIN, f64::max);
        let e: Vec<f64> = z.iter().map(|v| (v - m).exp()).collect();
        let s: f64 = e.iter().sum();
        for k in 0..5 {
            want[k] += e[k] / s / n as f64;
        }
    }
    for k in 0..5 {
        assert!((mean[k] - want[k]).abs() < 0.01, "{mean:?} vs {want:?}");
    }
    // temperature 1, no noise: plain softmax
    let g = gumbel_softmax(l.clone(), upload(vec![0.0; b * 5], b, 5, &dev), 1.0);
    let s = softmax(l, 1);
    assert_eq!(
        g.into_data().try_to_vec::<f32>().unwrap(),
        s.into_data().try_to_vec::<f32>().unwrap()
    );
}

/// A trainer with a warm buffer.
pub fn warm_trainer(cfg: &RunConfig) -> Trainer {
    let mut t = Trainer::new(&resolved(cfg)).unwrap();
    while !t.warm() {
        t.run_episode().unwrap();
    }
    t
}

#[test]
fn one_update_on_a_fixed_batch_lowers_the_critic_loss() {
    let cfg = tiny("");
    let mut t = warm_trainer(&cfg);
    let mut rng = Pcg64::from_seed_u64(1);
    let mut idx = Vec::new();
    t.buffer.sample_indices(32, &mut rng, &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather(0, &idx, None, &mut mb);
    // the same minibatch and the same noise each time: the reported loss is before the step
    let noise = Pcg64::from_seed_u64(2);
    let first = t
        .algo
        .update(0, &mb, false, &mut noise.clone())
        .unwrap()
        .loss("critic_loss")
        .unwrap();
    let mut last = first;
    for _ in 0..5 {
        last = t
            .algo
            .update(0, &mb, false, &mut noise.clone())
            .unwrap()
            .loss("critic_loss")
            .unwrap();
    }
    assert!(last < first, "critic loss {first} -> {last}");
}

#[test]
fn identically_seeded_training_runs_agree_exactly() {
    let cfg = tiny("");
    let run = |cfg: &RunConfig| {
        let mut t = Trainer::new(&resolved(cfg)).unwrap();
        let metrics: Vec<Vec<f64>> = (0..12).map(|_| t.run_episode().unwrap().metrics).collect();
        assert!(t.rounds > 0, "the run must train");
        (metrics, all_params(&t.algo))
    };
    let (m1, p1) = run(&cfg);
    let (m2, p2) = run(&cfg);
    assert_eq!(m1, m2);
    assert_eq!(p1, p2);
    let mut other = cfg.clone();
    other.seed += 1;
    let (m3, _) = run(&other);
    assert_ne!(m1, m3);
}

#[test]
fn the_same_seed_writes_the_same_network_files_byte_for_byte() {
    // burn gives each parameter an id from its own unseeded generator and writes it into the
    // file; eamarl's ids come from the seeded RNG's state, so a trained network's file (its
    // checksum) is the seed's. Optimiser files keep burn's hash-map order of their entries.
    for (kind, extra) in [
        ("maddpg", vec![]),
        ("masac", vec!["--set", "algo.kind=\"masac\""]),
        ("shared", vec!["--set", "algo.share_params=\"all\""]),
    ] {
        let files = |tag: &str| {
            let runs = TempDir::new(tag);
            crate::common::train_smoke(runs.path().to_str().unwrap(), &extra);
            let ckpt = runs.path().join("smoke/checkpoints/ep0000020");
            let mut nets: Vec<(String, Vec<u8>)> = std::fs::read_dir(&ckpt)
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|x| x == "bpk"))
                .filter(|p| !p.to_string_lossy().ends_with("_optim.bpk"))
                .map(|p| {
                    (
                        p.file_name().unwrap().to_string_lossy().into(),
                        std::fs::read(&p).unwrap(),
                    )
                })
                .collect();
            nets.sort();
            nets
        };
        let (a, b) = (files(&format!("{kind}-a")), files(&format!("{kind}-b")));
        assert!(
            a.len() >= 2,
            "{kind}: {:?}",
            a.iter().map(|f| &f.0).collect::<Vec<_>>()
        );
        for ((name, x), (_, y)) in a.iter().zip(&b) {
            assert!(
                x == y,
                "{kind}: {name} differs between two runs of one seed"
            );
        }
        assert_eq!(a.len(), b.len());
    }
}

/// Plain MADDPG driven by hand, without the schedule: act, step, store, and every
/// `train_every` steps one update per agent in index order on a fresh uniform minibatch.
fn plain_maddpg_by_hand(cfg: &RunConfig, episodes: usize) -> (Vec<f64>, Vec<Vec<f32>>) {
    let mut t = Trainer::new(&resolved(cfg)).unwrap();
    let l = t.algo.layout.clone();
    let mut obs = t.env.observations().to_vec();
    let mut actions = vec![0.0f32; l.total_act];
    let (mut idx, mut mb) = (Vec::new(), Minibatch::default());
    let mut rewards = Vec::new();
    let mut step = 0;
    for _ in 0..episodes {
        loop {
            t.algo.act(&obs, false, 0, &mut t.act_rng, &mut actions);
            let out = t.env.step(&actions).unwrap();
            let truncated = out.truncated;
            rewards.push(out.rewards[0]);
            t.buffer.push(
                &obs,
                &actions,
                out.rewards,
                out.observations,
                out.terminated,
            );
            obs.copy_from_slice(out.observations);
            step += 1;
            if t.buffer.len() >= cfg.algo.warmup && step % cfg.algo.train_every == 0 {
                for i in 0..l.n_agents() {
                    t.buffer
                        .sample_indices(cfg.algo.batch_size, &mut t.learn_rng, &mut idx);
                    t.buffer.gather(i, &idx, None, &mut mb);
                    t.algo.update(i, &mb, false, &mut t.learn_rng).unwrap();
                }
            }
            if truncated {
                break;
            }
        }
        obs.copy_from_slice(t.env.reset(None).unwrap());
    }
    (rewards, all_params(&t.algo))
}

#[test]
fn ea_zero_is_plain_maddpg_bit_for_bit() {
    // E = 0 with every EA option set away from its default: the schedule must then be exactly
    // the hand-written MADDPG loop (no extra RNG draws, no permuted gathers, no extra updates)
    let e0 = tiny(
        "[algo.ea]\ntimes = 0\npermutation = \"per_batch\"\ninclude_identity = true\nminibatch = \"own\"\n",
    );
    let by_hand = plain_maddpg_by_hand(&e0, 10);
    let run = |cfg: &RunConfig| {
        let mut t = Trainer::new(&resolved(cfg)).unwrap();
        for _ in 0..10 {
            t.run_episode().unwrap();
        }
        assert!(t.rounds > 0, "the run must train");
        all_params(&t.algo)
    };
    assert_eq!(run(&e0), by_hand.1);
    // the comparison can fail: one extra shuffled update per agent changes the networks
    assert_ne!(
        run(&tiny("[algo.ea]\ntimes = 1\n")),
        by_hand.1,
        "E = 1 must change training"
    );
}

/// `sizes = [in, h, h, out]`, `params` as [`Mlp::flat_params`] lays them out (per layer W row-major
/// `[in, out]`, then b): the network's output in f64.
pub fn host_mlp(params: &[f32], sizes: &[usize], x: &[f64]) -> Vec<f64> {
    let mut h = x.to_vec();
    let mut o = 0;
    for (k, w) in sizes.windows(2).enumerate() {
        let (fi, fo) = (w[0], w[1]);
        let (wts, bias) = (
            &params[o..o + fi * fo],
            &params[o + fi * fo..o + fi * fo + fo],
        );
        o += fi * fo + fo;
        h = (0..fo)
            .map(|j| {
                let z =
                    bias[j] as f64 + (0..fi).map(|i| h[i] * wts[i * fo + j] as f64).sum::<f64>();
                if k + 2 < sizes.len() { z.max(0.0) } else { z }
            })
            .collect();
    }
    h
}

pub fn host_softmax(z: &[f64]) -> Vec<f64> {
    let m = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = z.iter().map(|v| (v - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

#[test]
fn the_update_reports_the_losses_of_its_equations() {
    // recompute one update of agent 1 on a tiny batch on the host, from the networks'
    // parameters and the same Gumbel noise: y = r + γ(1 − d)·Q'_1(o', μ'(o') + g),
    // L_Q = mean (Q_1(o, a) − y)², L_π = −mean Q_1⁺(o, a with â_1 in slot 1) + p·mean μ_1(o_1)²
    let mut cfg = tiny("");
    cfg.algo.batch_size = 8;
    let mut t = warm_trainer(&cfg);
    let l = t.algo.layout.clone();
    let (n, to, ta, w) = (l.n_agents(), l.total_obs, l.total_act, l.critic_width());
    let h = cfg.algo.hidden;
    let i = 1;
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(8, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather(i, &idx, None, &mut mb);
    let b = mb.batch;
    let target_actors: Vec<Vec<f32>> = (0..t.algo.agents.len())
        .map(|j| net(&t.algo, j, "target_actor").flat_params())
        .collect();
    let target_critic = net(&t.algo, i, "target_critic").flat_params();
    let critic_before = net(&t.algo, i, "critic").flat_params();
    let actor_before = net(&t.algo, i, "actor").flat_params();
    let rng = Pcg64::from_seed_u64(11);
    let stats = t.algo.update(i, &mb, true, &mut rng.clone()).unwrap();
    let critic_after = net(&t.algo, i, "critic").flat_params();
    assert_ne!(critic_before, critic_after, "the critic stepped");

    let mut host_rng = rng.clone();
    let mut g_target = vec![0.0f32; b * ta];
    gumbel_noise(&mut host_rng, &mut g_target);
    let mut g_actor = vec![0.0f32; b * l.act_dims[i]];
    gumbel_noise(&mut host_rng, &mut g_actor);
    let (mut critic_loss, mut actor_q, mut p_reg) = (0.0f64, 0.0f64, 0.0f64);
    for row in 0..b {
        let next = &mb.next_obs[row * to..(row + 1) * to];
        let mut q_in: Vec<f64> = next.iter().map(|&v| v as f64).collect();
        for j in 0..n {
            let (oo, od, ao, ad) = (
                l.obs_offsets[j],
                l.obs_dims[j],
                l.act_offsets[j],
                l.act_dims[j],
            );
            let x: Vec<f64> = next[oo..oo + od].iter().map(|&v| v as f64).collect();
            let logits = host_mlp(&target_actors[j], &[od, h, h, ad], &x);
            let z: Vec<f64> = (0..ad)
                .map(|k| logits[k] + g_target[row * ta + ao + k] as f64)
                .collect();
            q_in.extend(host_softmax(&z));
        }
        let q_next = host_mlp(&target_critic, &[w, h, h, 1], &q_in)[0];
        let y = mb.rew[row] as f64 + cfg.algo.gamma * (1.0 - mb.done[row] as f64) * q_next;
        let x: Vec<f64> = mb.critic_in[row * w..(row + 1) * w]
            .iter()
            .map(|&v| v as f64)
            .collect();
        let td = host_mlp(&critic_before, &[w, h, h, 1], &x)[0] - y;
        assert!(
            (td.abs() - stats.td_abs[row] as f64).abs() < 1e-4 * (1.0 + td.abs()),
            "td {row}"
        );
        critic_loss += td * td / b as f64;
        // actor: slot i's action replaced by the Gumbel-softmax of the (pre-step) actor
        let (oo, od, ao, ad) = (
            l.obs_offsets[i],
            l.obs_dims[i],
            l.act_offsets[i],
            l.act_dims[i],
        );
        let logits = host_mlp(&actor_before, &[od, h, h, ad], &x[oo..oo + od]);
        p_reg += logits.iter().map(|v| v * v).sum::<f64>() / (b * ad) as f64;
        let z: Vec<f64> = (0..ad)
            .map(|k| logits[k] + g_actor[row * ad + k] as f64)
            .collect();
        let mut xa = x.clone();
        xa[to + ao..to + ao + ad].copy_from_slice(&host_softmax(&z));
        actor_q += host_mlp(&critic_after, &[w, h, h, 1], &xa)[0] / b as f64;
    }
    let actor_loss = -actor_q + cfg.algo.p_reg * p_reg;
    let close = |a: f64, b: f32| (a - b as f64).abs() <= 1e-4 * (1.0 + a.abs());
    let (got_critic, got_actor) = (
        stats.loss("critic_loss").unwrap(),
        stats.loss("actor_loss").unwrap(),
    );
    assert!(
        close(critic_loss, got_critic),
        "{critic_loss} vs {got_critic}"
    );
    assert!(close(actor_loss, got_actor), "{actor_loss} vs {got_actor}");
    // and the recomputation is sensitive: without the p-regulariser it no longer matches
    assert!(!close(-actor_q, got_actor) || p_reg * cfg.algo.p_reg < 1e-7);
}

#[test]
fn every_schedule_row_trains() {
    for extra in [
        "updates_per_interval = 4",
        "updates_per_interval = 4\nrepeat_minibatch = true",
        "kind = \"ddpg\"",
        "[algo.ea]\ntimes = 2\nminibatch = \"own\"",
        "[algo.ea]\ntimes = 2\npermutation = \"per_batch\"\ninclude_identity = true",
        "[algo.per]\nenabled = true",
        "[algo.per]\nenabled = true\n[algo.ea]\ntimes = 1",
    ] {
        let cfg = tiny(extra);
        let mut t = Trainer::new(&resolved(&cfg)).unwrap();
        let mut updates = 0;
        for _ in 0..8 {
            let r = t.run_episode().unwrap();
            assert!(
                r.updates
                    .iter()
                    .all(|u| u.losses.len() == 2 && u.losses.iter().all(|l| l.1.is_finite())),
                "{extra}"
            );
            updates += r.updates.len();
        }
        let per_agent = cfg.algo.updates_per_interval + cfg.algo.ea.times;
        assert_eq!(t.schedule.updates_per_agent(0), per_agent);
        assert_eq!(updates, t.rounds * 3 * per_agent, "{extra}");
        assert!(t.rounds > 0, "{extra}");
        if cfg.algo.per.enabled {
            let tree = t.per.as_ref().unwrap().tree(0);
            let k = (0..t.buffer.len()).find(|&k| tree.get(k) != tree.get(0));
            assert!(k.is_some(), "PER priorities never changed");
        }
    }
}

#[test]
fn a_reloaded_checkpoint_acts_and_trains_identically() {
    for kind in ["maddpg", "masac", "qmix"] {
        reloaded_checkpoint_acts_and_trains_identically(kind);
    }
}

fn reloaded_checkpoint_acts_and_trains_identically(kind: &str) {
    let cfg = tiny(&format!("kind = \"{kind}\"\n"));
    let mut t = warm_trainer(&cfg);
    for _ in 0..3 {
        t.update_round().unwrap();
    }
    let dir = TempDir::new("ckpt");
    let saved = t
        .checkpoint(dir.path(), 1.0, 0, Default::default())
        .unwrap();
    assert_eq!(checkpoint::resolve(dir.path(), "latest").unwrap(), saved);
    let saved = checkpoint::verify(&saved, &cfg.setup()).unwrap();
    // fresh networks from another seed, then the checkpoint
    let mut other = Learners::new(
        &cfg.algo,
        &resolved(&cfg).learners,
        t.algo.layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(999),
    );
    assert_ne!(all_params(&other), all_params(&t.algo));
    checkpoint::load_nets(&saved, &mut other).unwrap();
    assert_eq!(all_params(&other), all_params(&t.algo));
    let obs = t.env.observations().to_vec();
    let (mut a1, mut a2) = (vec![0.0f32; 15], vec![0.0f32; 15]);
    let rng = Pcg64::from_seed_u64(5);
    t.algo.act(&obs, false, 0, &mut rng.clone(), &mut a1);
    other.act(&obs, false, 0, &mut rng.clone(), &mut a2);
    assert_eq!(a1, a2);
    // one further update (Adam moments included) gives bit-identical parameters
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(32, &mut Pcg64::from_seed_u64(6), &mut idx);
    let mut mb = Minibatch::default();
    let leaders: Vec<usize> = (0..3).filter(|&i| t.algo.leads(i)).collect();
    for agent in leaders {
        let team = t.algo.rewarded(agent).to_vec();
        t.buffer.gather_team(&team, &idx, None, &mut mb);
        let s1 = t.algo.update(agent, &mb, false, &mut rng.clone()).unwrap();
        let s2 = other.update(agent, &mb, false, &mut rng.clone()).unwrap();
        assert_eq!(s1, s2, "{kind}");
    }
    assert_eq!(all_params(&other), all_params(&t.algo), "{kind}");
    // a fresh optimiser would not give the same step
    let mut fresh = Learners::new(
        &cfg.algo,
        &resolved(&cfg).learners,
        t.algo.layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(999),
    );
    checkpoint::load_nets(&saved, &mut fresh).unwrap();
    *optims_mut(&mut fresh, 0)[0] = eamarl::algo::adam(&cfg.algo);
    let team = t.algo.rewarded(0).to_vec();
    t.buffer.gather_team(&team, &idx, None, &mut mb);
    let mut reference = Learners::new(
        &cfg.algo,
        &resolved(&cfg).learners,
        t.algo.layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(999),
    );
    checkpoint::load_nets(&saved, &mut reference).unwrap();
    fresh.update(0, &mb, false, &mut rng.clone()).unwrap();
    reference.update(0, &mb, false, &mut rng.clone()).unwrap();
    assert_ne!(all_params(&fresh), all_params(&reference), "{kind}");
}

#[test]
fn world_comm_leader_acts_with_one_soft_categorical_per_segment() {
    let text = "name = \"w\"\nseed = 2\n[env]\nscenario = \"simple_world_comm\"\n[algo]\nhidden = 16\n\
                batch_size = 32\nbuffer_capacity = 1000\nwarmup = 100\ntrain_every = 25\n";
    let cfg = RunConfig::from_toml(text, "w.toml").unwrap();
    let mut t = Trainer::new(&resolved(&cfg)).unwrap();
    let l = t.algo.layout.clone();
    assert_eq!(
        l.act_heads[0],
        ActionHead::Soft(vec![5, 4]),
        "the leader moves and speaks"
    );
    assert!(
        l.act_heads[1..]
            .iter()
            .all(|h| h == &ActionHead::Soft(vec![5]))
    );
    let obs = t.env.observations().to_vec();
    let mut a = vec![0.0f32; l.total_act];
    for greedy in [false, true] {
        t.algo
            .act(&obs, greedy, 0, &mut Pcg64::from_seed_u64(3), &mut a);
        for (i, head) in l.act_heads.iter().enumerate() {
            let ActionHead::Soft(segs) = head else {
                panic!("agent {i}: MPE actions are soft")
            };
            let mut o = l.act_offsets[i];
            for &d in segs {
                let sum: f32 = a[o..o + d].iter().sum();
                assert!((sum - 1.0).abs() < 1e-5, "agent {i} segment at {o}: {sum}");
                o += d;
            }
        }
    }
    // updates run and stay finite
    let mut updates = 0;
    for _ in 0..8 {
        let r = t.run_episode().unwrap();
        assert!(
            r.updates
                .iter()
                .all(|u| u.losses.len() == 2 && u.losses.iter().all(|l| l.1.is_finite()))
        );
        updates += r.updates.len();
    }
    assert!(updates > 0);
}

/// The paper's world_comm variant with tiny networks and `teams` appended.
fn world(teams: &str) -> Result<RunConfig, eamarl::config::ConfigError> {
    let text = format!(
        "name = \"w\"\nseed = 4\n[env]\nscenario = \"simple_world_comm\"\n[env.simple_world_comm]\n\
         num_forests = 1\ncatch_reward = 10.0\n[algo]\nhidden = 16\nbatch_size = 32\n\
         buffer_capacity = 1000\nwarmup = 100\ntrain_every = 25\n{teams}\n"
    );
    RunConfig::from_toml(&text, "world.toml")
}

#[test]
fn teams_get_their_own_learners() {
    // Table 3's MADDPG prey vs EA-MADDPG(E=3) predators
    let cfg = world("[teams.predators.ea]\ntimes = 3\n").unwrap();
    let mut t = Trainer::new(&resolved(&cfg)).unwrap();
    let spec = t.env.spec().clone();
    assert_eq!(
        spec.obs_dims,
        vec![31, 31, 31, 31, 25, 25],
        "paper-spec §3.3"
    );
    assert_eq!(
        spec.teams,
        vec![
            ("predators".to_string(), vec![0, 1, 2, 3]),
            ("prey".to_string(), vec![4, 5])
        ]
    );
    let learners = resolved(&cfg).learners;
    assert!(
        learners[..4]
            .iter()
            .all(|l| l.ea.times == 3 && l.team == "predators")
    );
    assert!(
        learners[4..]
            .iter()
            .all(|l| l.ea.times == 0 && l.team == "prey")
    );
    // the predators' σ range over every group: {leader}, {3 predators}, {prey}: 3!·2! = 12
    assert_eq!(learners[0].groups.n_permutations(), 12);
    let mut updates = 0;
    for _ in 0..8 {
        updates += t.run_episode().unwrap().updates.len();
    }
    assert!(t.rounds > 0);
    // predators 1 + 3 updates each, prey 1 each
    assert_eq!(updates, t.rounds * (4 * 4 + 2));

    // own_team: the predators' shuffles leave the prey in place (3! = 6)
    let own = world("[teams.predators.ea]\ntimes = 3\nown_team = true\n").unwrap();
    let l = resolved(&own).learners;
    assert_eq!(l[0].groups.n_permutations(), 6);
    assert!(l[0].groups.groups().contains(&vec![4]) && l[0].groups.groups().contains(&vec![5]));

    // DDPG prey: local critics; the predators keep centralised ones
    let cfg = world("[teams.prey]\nkind = \"ddpg\"\nlr = 0.01\n").unwrap();
    let mut t = Trainer::new(&resolved(&cfg)).unwrap();
    let width = t.algo.layout.critic_width();
    let first_layer = |i: usize| net(&t.algo, i, "critic").layers[0].weight.val().dims()[0];
    assert_eq!(first_layer(0), width);
    assert_eq!(first_layer(4), 25 + 5);
    assert_eq!(t.algo.lr(4), 0.01);
    assert_eq!(t.algo.lr(0), cfg.algo.lr);
    for _ in 0..8 {
        let r = t.run_episode().unwrap();
        assert!(
            r.updates
                .iter()
                .all(|u| u.losses.len() == 2 && u.losses.iter().all(|l| l.1.is_finite()))
        );
    }
    // a checkpoint of the DDPG-prey run is refused by an all-MADDPG config, naming the key
    assert_ne!(cfg.setup(), world("").unwrap().setup());
    let diff =
        eamarl::run::checkpoint::setup_differences(&cfg.setup().keys, &world("").unwrap().setup());
    assert!(
        diff.contains("teams.prey.kind = ddpg in the checkpoint"),
        "{diff}"
    );
}

#[test]
fn bad_team_sections_name_the_key() {
    let e = world("[teams.wolves]\nlr = 0.1\n").unwrap_err();
    assert_eq!(e.key, "teams.wolves");
    assert!(e.message.contains("predators, prey"), "{e}");
    let e = world("[teams.prey]\nlr = -1.0\n").unwrap_err();
    assert_eq!(e.key, "teams.prey.lr", "{e}");
    let e = world("[teams.prey]\nspeed = 2\n").unwrap_err();
    assert!(e.to_string().contains("speed"), "{e}");
    let e =
        world("[teams.prey.ea]\ntimes = 2\ngroups = [[0], [1], [2], [3], [4], [5]]\n").unwrap_err();
    assert_eq!(e.key, "teams.prey.ea.groups", "{e}");
    // spread has one team, `agents`
    let e = RunConfig::from_toml(
        "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n[teams.agents]\nlr = 0.5\n[teams.good]\nlr = 0.1\n",
        "s.toml",
    )
    .unwrap_err();
    assert_eq!(e.key, "teams.good", "{e}");
}

/// Every agent's parameters after `episodes` episodes of `cfg`.
fn trained_params(run: &eamarl::config::Resolved, episodes: usize) -> Vec<Vec<f32>> {
    let mut t = Trainer::new(run).unwrap();
    for _ in 0..episodes {
        t.run_episode().unwrap();
    }
    all_params(&t.algo)
}

#[test]
fn the_simultaneous_order_differs_from_the_reference_only_by_its_target_snapshot() {
    // one update per agent per interval: both orders do the same updates with the same random
    // draws; only which target networks agent j > 0 reads differs (agent i < j's averaged ones
    // in the reference order, the interval's starting ones in the simultaneous order). With
    // tau = 0 the target networks never move, so the two must agree bit for bit; with tau > 0
    // they must not.
    // (tau = 0 is no valid config, so it is set on the resolved one)
    let with = |extra: &str, tau: f64| {
        let mut run = resolved(&tiny(extra));
        run.cfg.algo.tau = tau;
        run
    };
    for (tau, same) in [(0.0, true), (0.01, false)] {
        let reference = with("", tau);
        let simultaneous = with("update_order = \"simultaneous\"", tau);
        assert_eq!(
            trained_params(&reference, 12) == trained_params(&simultaneous, 12),
            same,
            "tau = {tau}"
        );
    }
    // and with E = 1 (two updates per agent) under tau = 0: the same updates, reordered
    // (slot by slot instead of agent by agent), draw their minibatches in another order
    let reference = with("[algo.ea]\ntimes = 1", 0.0);
    let simultaneous = with("update_order = \"simultaneous\"\n[algo.ea]\ntimes = 1", 0.0);
    assert_ne!(
        trained_params(&reference, 12),
        trained_params(&simultaneous, 12)
    );
}

#[test]
fn the_retired_stacked_update_is_refused_and_its_old_default_accepted() {
    // `stacked = true` names an update that no longer exists: one line naming the key
    let text = "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n[algo]\n\
                update_order = \"simultaneous\"\nstacked = true\n";
    let e = RunConfig::from_toml(text, "s.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("s.toml") && e.contains("algo.stacked") && e.contains("retired"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
    // `stacked = false`, which every run folder written before the retirement holds, loads,
    // and a run written now no longer names the key
    let old = "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n[algo]\nstacked = false\n";
    let cfg = RunConfig::from_toml(old, "s.toml").unwrap();
    assert!(!toml::to_string(&cfg).unwrap().contains("stacked"));
}

#[test]
fn parallel_agents_give_the_one_thread_run_bit_for_bit() {
    // threads = 2 under the simultaneous order: each agent's update of a slot is a task of its
    // own; the draws are made in staging order and the priorities set after the slot, so the
    // run is the one-thread run
    let spread_ea_per = || tiny("[algo.ea]\ntimes = 2\n[algo.per]\nenabled = true\n");
    let world_teams = || world("[teams.prey.ea]\ntimes = 2\n").unwrap();
    // each team's homogeneous group one shared learner (predators' followers, the prey)
    let world_shared = || {
        let mut c =
            world("[teams.prey.ea]\ntimes = 2\n[teams.prey.per]\nenabled = true\n").unwrap();
        c.algo.share_params = eamarl::algo::settings::ShareParams::All;
        c
    };
    // the same with MATD3's shared groups (twin critics, the delay counted per group)
    let world_shared_matd3 = || {
        let mut c =
            world("[teams.prey.ea]\ntimes = 2\n[teams.prey.per]\nenabled = true\n").unwrap();
        c.algo.share_params = eamarl::algo::settings::ShareParams::All;
        c.algo.kind = eamarl::algo::settings::AlgoKind::Matd3;
        c
    };
    // shared MASAC prey (one policy, twin critics and α for the two) beside shared MADDPG
    let world_shared_masac = || {
        let mut c = world(
            "[teams.prey]\nkind = \"masac\"\n[teams.prey.ea]\ntimes = 2\n[teams.prey.per]\nenabled = true\n",
        )
        .unwrap();
        c.algo.share_params = eamarl::algo::settings::ShareParams::All;
        c
    };
    let cases: [(&str, fn() -> RunConfig, DeviceKind); 6] = [
        ("spread EA + PER", spread_ea_per, DeviceKind::Ndarray),
        ("spread EA + PER", spread_ea_per, DeviceKind::Flex),
        ("world, EA prey", world_teams, DeviceKind::Flex),
        (
            "world, shared groups, EA + PER prey",
            world_shared,
            DeviceKind::Flex,
        ),
        (
            "world, shared MATD3 groups, EA + PER prey",
            world_shared_matd3,
            DeviceKind::Flex,
        ),
        (
            "world, shared MASAC prey (EA + PER)",
            world_shared_masac,
            DeviceKind::Flex,
        ),
    ];
    for (what, make, device) in cases {
        let run = |threads: usize| {
            let mut cfg = make();
            cfg.device = device;
            cfg.threads = threads;
            cfg.algo.update_order = eamarl::config::UpdateOrder::Simultaneous;
            eamarl::on_worker(threads, || {
                let mut t = Trainer::new(&resolved(&cfg)).unwrap();
                assert_eq!(t.algo.parallel, threads > 1);
                let mut losses = Vec::new();
                for _ in 0..10 {
                    losses.extend(t.run_episode().unwrap().updates);
                }
                assert!(t.rounds > 0);
                (losses, all_params(&t.algo))
            })
            .unwrap()
        };
        let (one, two) = (run(1), run(2));
        assert!(one == two, "{what} on {device}");
    }
}

/// A bounded (Box) head: tanh of the actor's outputs, greedy exactly that, explored with
/// Gaussian noise of σ = `action_noise` clipped to [−1, 1]; MADDPG and MATD3 updates on it run
/// and stay finite (the Python package's Box actions).
#[test]
fn tanh_heads_act_in_bounds_and_train() {
    for kind in ["maddpg", "matd3"] {
        let cfg = tiny(&format!("kind = \"{kind}\"\naction_noise = 0.5"));
        let t = warm_trainer(&cfg);
        let mut layout = t.algo.layout.clone();
        layout.act_heads = vec![ActionHead::Tanh; layout.n_agents()];
        let mut algo = Learners::new(
            &cfg.algo,
            &resolved(&cfg).learners,
            layout.clone(),
            &cfg.device.device(),
            &mut Pcg64::from_seed_u64(3),
        );
        let obs = t.env.observations().to_vec();
        let n = layout.total_act;
        let (mut greedy, mut again, mut noisy) =
            (vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]);
        algo.act(&obs, true, 0, &mut Pcg64::from_seed_u64(1), &mut greedy);
        algo.act(&obs, true, 0, &mut Pcg64::from_seed_u64(2), &mut again);
        assert_eq!(greedy, again, "greedy actions draw no noise");
        let mut spread = 0.0f64;
        let draws = 200;
        let mut rng = Pcg64::from_seed_u64(4);
        for _ in 0..draws {
            algo.act(&obs, false, 0, &mut rng, &mut noisy);
            assert!(noisy.iter().all(|a| (-1.0..=1.0).contains(a)), "{noisy:?}");
            spread += noisy
                .iter()
                .zip(&greedy)
                .map(|(a, g)| ((a - g) as f64).powi(2))
                .sum::<f64>();
        }
        // the greedy action is tanh of the logits (inside the bounds, not a soft vector)
        assert!(greedy.iter().all(|a| a.abs() < 1.0));
        // clipped noise of σ = 0.5: RMS deviation a little under 0.5
        let rms = (spread / (draws * n) as f64).sqrt();
        assert!(rms > 0.3 && rms < 0.5, "rms {rms}");
        let mut idx = Vec::new();
        t.buffer
            .sample_indices(32, &mut Pcg64::from_seed_u64(6), &mut idx);
        let mut mb = Minibatch::default();
        for agent in 0..layout.n_agents() {
            t.buffer.gather(agent, &idx, None, &mut mb);
            let s = algo
                .update(agent, &mb, false, &mut Pcg64::from_seed_u64(7))
                .unwrap();
            assert!(s.losses.iter().all(|l| l.1.is_finite()), "{kind}: {s:?}");
        }
    }
}

#[test]
fn capabilities_are_checked_by_capability_not_by_name() {
    use eamarl::algo::settings::AlgoKind;
    use eamarl::algo::{Capabilities, check_capabilities_with};
    // the declarations: DDPG's critic is local, MADDPG's centralised
    assert!(!AlgoKind::Ddpg.capabilities().centralised && AlgoKind::Maddpg.centralised());
    // a kind declaring less is refused by what it lacks, whatever its name
    let run = resolved(&tiny("[algo.per]\nenabled = true\n"));
    let (a, heads, learners) = (&run.cfg.algo, &run.spec, &run.learners);
    let all = |_| AlgoKind::Maddpg.capabilities();
    assert_eq!(check_capabilities_with(all, a, heads, learners), Ok(()));
    let no_td = |_| Capabilities {
        gives_td: false,
        ..AlgoKind::Maddpg.capabilities()
    };
    let (key, m) = check_capabilities_with(no_td, a, heads, learners).unwrap_err();
    assert!(
        key == "algo.per.enabled" && m.contains("maddpg gives no |δ|"),
        "{key}: {m}"
    );
    let no_soft = |_| Capabilities {
        soft_heads: false,
        ..AlgoKind::Maddpg.capabilities()
    };
    let (key, m) = check_capabilities_with(no_soft, a, heads, learners).unwrap_err();
    assert!(
        key == "algo.kind" && m.contains("agent 0's soft (categorical) action"),
        "{key}: {m}"
    );
    // one categorical per agent: world_comm's leader (move + say) is refused, per team
    for kind in ["masac", "qmix", "vdn"] {
        let text = format!(
            "name = \"w\"\n[env]\nscenario = \"simple_world_comm\"\n[teams.predators]\nkind = \"{kind}\"\n"
        );
        let e = RunConfig::from_toml(&text, "w.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("w.toml")
                && e.contains("teams.predators.kind")
                && e.contains(&format!("{kind} acts with one categorical per agent"))
                && e.contains("agent 0's action has 2 segments"),
            "{e}"
        );
    }
    // the prey (one categorical each) may be a QMIX team against MADDPG predators
    let text =
        "name = \"w\"\n[env]\nscenario = \"simple_world_comm\"\n[teams.prey]\nkind = \"qmix\"\n";
    let run = resolved(&RunConfig::from_toml(text, "w.toml").unwrap());
    let t = eamarl::run::train::Trainer::new(&run).unwrap();
    let n = t.algo.layout.n_agents();
    assert_eq!(t.algo.agents.len(), n - 1, "the two prey share one learner");
    assert_eq!(t.algo.rewarded(n - 2), &[n - 2, n - 1]);
    // a team whose agents compete (an env declares it: env.python.competitive) is refused
    // to a team learner, by that capability, and allowed to per-agent learners
    for (kind, refused) in [("qmix", true), ("vdn", true), ("maddpg", false)] {
        let text = format!(
            "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n[algo]\nkind = \"{kind}\"\n"
        );
        let run = resolved(&RunConfig::from_toml(&text, "s.toml").unwrap());
        let caps = |k: AlgoKind| k.capabilities();
        assert_eq!(
            check_capabilities_with(caps, &run.cfg.algo, &run.spec, &run.learners),
            Ok(())
        );
        let mut spec = run.spec.clone();
        spec.cooperative = vec![false];
        let r = check_capabilities_with(caps, &run.cfg.algo, &spec, &run.learners);
        if refused {
            let (key, m) = r.unwrap_err();
            assert!(
                key == "algo.kind"
                    && m.contains(&format!("{kind} trains team agents on its summed reward"))
                    && m.contains("its agents compete"),
                "{key}: {m}"
            );
        } else {
            assert_eq!(r, Ok(()));
        }
    }
}

#[test]
fn hard_heads_act_with_one_hots_and_pass_the_soft_gradient() {
    use burn::tensor::{Device, Tensor, TensorData};
    use eamarl::nets::{gumbel_softmax_segments, head_action, straight_through};
    let dev = Device::flex().autodiff();
    let segments = [3, 4];
    let x = vec![
        0.3f32, -1.0, 2.0, 0.5, 0.1, -0.2, 1.5, -0.7, 0.9, 0.2, 0.0, 3.0, -1.0, 0.4,
    ];
    let leaf = || Tensor::<2>::from_data(TensorData::new(x.clone(), [2, 7]), &dev).require_grad();
    let zeros = Tensor::<2>::zeros([2, 7], &dev);
    let w = Tensor::<2>::from_data(
        TensorData::new(
            (0..14).map(|k| k as f32 * 0.1 - 0.5).collect::<Vec<_>>(),
            [2, 7],
        ),
        &dev,
    );
    // forward: each segment's one-hot of its largest entry (the executed action)
    let (a, b) = (leaf(), leaf());
    let hard = head_action(
        a.clone(),
        zeros.clone(),
        1.0,
        &ActionHead::Hard(segments.to_vec()),
    );
    let v: Vec<f32> = hard.clone().into_data().try_to_vec().unwrap();
    assert_eq!(v, [0., 0., 1., 0., 0., 0., 1., 0., 1., 0., 0., 1., 0., 0.]);
    // backward: the gradient of the soft sample
    let soft = gumbel_softmax_segments(b.clone(), zeros.clone(), 1.0, &segments);
    let ga = hard.mul(w.clone()).sum().backward();
    let gb = soft.clone().mul(w.clone()).sum().backward();
    let ga: Vec<f32> = a.grad(&ga).unwrap().into_data().try_to_vec().unwrap();
    let gb: Vec<f32> = b.grad(&gb).unwrap().into_data().try_to_vec().unwrap();
    assert!(ga.iter().any(|g| g.abs() > 1e-3), "{ga:?}");
    for (x, y) in ga.iter().zip(&gb) {
        assert!((x - y).abs() < 1e-6, "{ga:?} vs {gb:?}");
    }
    // on a single segment too
    let one = straight_through(
        Tensor::<2>::from_data(TensorData::new(vec![0.2f32, 0.5, 0.3], [1, 3]), &dev),
        &[3],
    );
    assert_eq!(one.into_data().try_to_vec::<f32>().unwrap(), [0., 1., 0.]);
}

#[test]
fn optimisers_are_restored_as_their_learner_built_them() {
    // a learner whose optimisers have other settings than [algo]'s Adam (here: epsilon 0.5,
    // no clipping) resumes with those settings, so the updates after a checkpoint round trip
    // equal the uninterrupted run's
    use burn::optim::AdamConfig;
    let built = || AdamConfig::new().with_epsilon(0.5).init();
    let with_built = |t: &mut Trainer| {
        for k in 0..t.algo.agents.len() {
            for o in optims_mut(&mut t.algo, k) {
                *o = built();
            }
        }
    };
    let cfg = tiny("");
    let mut t = Trainer::new(&resolved(&cfg)).unwrap();
    with_built(&mut t);
    while !t.warm() {
        t.run_episode().unwrap();
    }
    t.update_round().unwrap();
    let dir = TempDir::new("optim-built");
    let saved = t
        .checkpoint(dir.path(), 1.0, 0, Default::default())
        .unwrap();
    let v = checkpoint::verify(&saved, &cfg.setup()).unwrap();
    let mut other = Trainer::new(&resolved(&cfg)).unwrap();
    with_built(&mut other);
    other.restore(&v, dir.path()).unwrap();
    for _ in 0..2 {
        assert_eq!(t.update_round().unwrap(), other.update_round().unwrap());
    }
    assert_eq!(all_params(&other.algo), all_params(&t.algo));
}

/// T = 2 gives the one-thread run bit for bit for `kind` at `hidden` and `batch` on flex (EA on,
/// the simultaneous order), over `episodes` (at least two update rounds).
fn parallel_identity_at(kind: &str, hidden: usize, batch: usize, episodes: usize) {
    let text = format!(
        "name = \"big\"\nseed = 5\ndevice = \"flex\"\n[env]\nscenario = \"simple_spread\"\n\
         [algo]\nkind = \"{kind}\"\nhidden = {hidden}\nbatch_size = {batch}\nbuffer_capacity = 2000\n\
         warmup = {batch}\ntrain_every = 100\nupdate_order = \"simultaneous\"\n[algo.ea]\ntimes = 1\n"
    );
    let run = |threads: usize| {
        let mut cfg = RunConfig::from_toml(&text, "big.toml").unwrap();
        cfg.threads = threads;
        eamarl::on_worker(threads, || {
            let mut t = Trainer::new(&resolved(&cfg)).unwrap();
            assert_eq!(t.algo.parallel, threads > 1);
            let mut losses = Vec::new();
            for _ in 0..episodes {
                losses.extend(t.run_episode().unwrap().updates);
            }
            assert!(t.rounds >= 2, "{kind}: {} rounds", t.rounds);
            (losses, all_params(&t.algo))
        })
        .unwrap()
    };
    let (one, two) = (run(1), run(2));
    assert!(
        one == two,
        "{kind}: T = 2 differs from T = 1 at hidden {hidden}, batch {batch}"
    );
}

#[test]
fn parallel_agents_are_bit_identical_at_real_sizes() {
    // the paper's sizes (hidden 128, batch 1024) on flex, where the matrix products are large
    // enough to be split: T = 2 must still give the one-thread run, for MADDPG, MATD3 and
    // MASAC
    for kind in ["maddpg", "matd3", "masac"] {
        parallel_identity_at(kind, 128, 1024, 48);
    }
}

#[test]
fn parallel_agents_are_bit_identical_at_width_2048() {
    // at this width burn's gemm blocks a product by the threads of the pool it runs in, so
    // each agent's task runs in a one-thread pool of its own (before: the last digit of the
    // actor loss differed at episode 55 of `eamarl train --config configs/spread/maddpg.toml
    // --threads 2 --set algo.hidden=2048`)
    parallel_identity_at("maddpg", 2048, 256, 20);
}

#[test]
fn one_hot_of_max_breaks_exact_ties_to_the_first_entry_as_acting_does() {
    use burn::tensor::Device;
    use eamarl::nets::one_hot_of_max;
    let dev = Device::flex();
    let rows = vec![
        1.0, 3.0, 3.0, 0.0, 3.0, // a three-way tie at the top: the first
        2.0, 2.0, 2.0, 2.0, 2.0, // all equal: the first
        0.0, -1.0, 5.0, 4.0, 5.0, // the first of two
        -3.0, -2.0, -1.0, -4.0, -5.0, // no tie
    ];
    let x = upload(rows.clone(), 4, 5, &dev);
    let got: Vec<f32> = one_hot_of_max(x).into_data().try_to_vec().unwrap();
    #[rustfmt::skip]
    let want = vec![
        0.0, 1.0, 0.0, 0.0, 0.0,
        1.0, 0.0, 0.0, 0.0, 0.0,
        0.0, 0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, 1.0, 0.0, 0.0,
    ];
    assert_eq!(got, want);
    // the host's argmax (QMIX's greedy act) picks the same entries
    for (row, w) in rows.chunks(5).zip(want.chunks(5)) {
        let first = (0..5).fold(0, |b, c| if row[c] > row[b] { c } else { b });
        assert_eq!(w[first], 1.0);
    }
    // on the autodiff device too (QMIX's double-Q target picks there)
    let x = upload(rows, 4, 5, &dev.clone().autodiff());
    let got: Vec<f32> = one_hot_of_max(x).into_data().try_to_vec().unwrap();
    assert_eq!(got, want);
}
