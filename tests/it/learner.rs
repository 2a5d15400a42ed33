//! The MADDPG learner: Gumbel-softmax, one update, determinism, checkpoints, E = 0.

use burn::tensor::activation::softmax;
use eamarl::algo::maddpg::Maddpg;
use eamarl::buffer::Minibatch;
use eamarl::checkpoint;
use eamarl::config::RunConfig;
use eamarl::nets::{Mlp, gumbel_noise, gumbel_softmax, upload};
use eamarl::rng::Pcg64;
use eamarl::train::Trainer;

use crate::common::{TempDir, tiny};

fn all_params(algo: &Maddpg) -> Vec<Vec<f32>> {
    algo.agents
        .iter()
        .flat_map(|a| {
            [&a.actor, &a.critic, &a.target_actor, &a.target_critic].map(Mlp::flat_params)
        })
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
fn warm_trainer(cfg: &RunConfig) -> Trainer {
    let mut t = Trainer::new(cfg);
    while !t.warm() {
        t.run_episode();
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
    let first = t.algo.update(0, &mb, false, &mut noise.clone()).critic_loss;
    let mut last = first;
    for _ in 0..5 {
        last = t.algo.update(0, &mb, false, &mut noise.clone()).critic_loss;
    }
    assert!(last < first, "critic loss {first} -> {last}");
}

#[test]
fn identically_seeded_training_runs_agree_exactly() {
    let cfg = tiny("");
    let run = |cfg: &RunConfig| {
        let mut t = Trainer::new(cfg);
        let metrics: Vec<Vec<f64>> = (0..12).map(|_| t.run_episode().metrics).collect();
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
fn ea_zero_is_plain_maddpg_bit_for_bit() {
    let plain = tiny("");
    let e0 = tiny("[algo.ea]\ntimes = 0\npermutation = \"per_batch\"\n");
    let e1 = tiny("[algo.ea]\ntimes = 1\n");
    let run = |cfg: &RunConfig| {
        let mut t = Trainer::new(cfg);
        let m: Vec<Vec<f64>> = (0..10).map(|_| t.run_episode().metrics).collect();
        (m, all_params(&t.algo))
    };
    let a = run(&plain);
    assert_eq!(a, run(&e0));
    assert_ne!(a.1, run(&e1).1, "E = 1 must change training");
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
        let mut t = Trainer::new(&cfg);
        let mut updates = 0;
        for _ in 0..8 {
            let r = t.run_episode();
            assert!(
                r.updates
                    .iter()
                    .all(|u| u.critic_loss.is_finite() && u.actor_loss.is_finite()),
                "{extra}"
            );
            updates += r.updates.len();
        }
        let per_agent = cfg.algo.updates_per_interval + cfg.algo.ea.times;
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
    let cfg = tiny("");
    let mut t = warm_trainer(&cfg);
    for _ in 0..3 {
        t.update_round();
    }
    let dir = TempDir::new("ckpt");
    let saved = checkpoint::save(dir.path(), &t.algo, &t.state(1.0)).unwrap();
    assert_eq!(checkpoint::resolve(dir.path(), "latest").unwrap(), saved);
    // fresh networks from another seed, then the checkpoint
    let mut other = Maddpg::new(
        &cfg.algo,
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
    t.algo.act(&obs, false, &mut rng.clone(), &mut a1);
    other.act(&obs, false, &mut rng.clone(), &mut a2);
    assert_eq!(a1, a2);
    // one further update (Adam moments included) gives bit-identical parameters
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(32, &mut Pcg64::from_seed_u64(6), &mut idx);
    let mut mb = Minibatch::default();
    for agent in 0..3 {
        t.buffer.gather(agent, &idx, None, &mut mb);
        let s1 = t.algo.update(agent, &mb, false, &mut rng.clone());
        let s2 = other.update(agent, &mb, false, &mut rng.clone());
        assert_eq!(s1, s2);
    }
    assert_eq!(all_params(&other), all_params(&t.algo));
    // a fresh optimiser would not give the same step
    let mut fresh = Maddpg::new(
        &cfg.algo,
        t.algo.layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(999),
    );
    checkpoint::load_nets(&saved, &mut fresh).unwrap();
    fresh.agents[0].actor_optim = eamarl::algo::maddpg::adam(&cfg.algo);
    t.buffer.gather(0, &idx, None, &mut mb);
    let mut reference = Maddpg::new(
        &cfg.algo,
        t.algo.layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(999),
    );
    checkpoint::load_nets(&saved, &mut reference).unwrap();
    fresh.update(0, &mb, false, &mut rng.clone());
    reference.update(0, &mb, false, &mut rng.clone());
    assert_ne!(
        fresh.agents[0].actor.flat_params(),
        reference.agents[0].actor.flat_params()
    );
}
