//! The settings other references run (issue 45): reward scaling and EPyMARL's running reward
//! standardisation as they enter the update, hard target copies every N updates, the
//! global-norm gradient clip, ε's anneal counted from the warm-up, uniform warm-up actions, and
//! their refusals.

use burn::optim::GradientsParams;
use burn::tensor::Tensor;
use eamarl::algo::learners::RewardMoments;
use eamarl::algo::settings::{AlgoConfig, ClipMode};
use eamarl::algo::steps::clip_global;
use eamarl::data::buffer::Minibatch;
use eamarl::env::ActionHead;
use eamarl::nets::{Mlp, upload};
use eamarl::rng::Pcg64;

use crate::common::{TempDir, metrics_without_wall, resolve_err, resume, tiny, train_smoke_named};
use crate::learner::{net, warm_trainer};

/// A warm trainer for `extra` that has not updated yet, and one of its minibatches (a team's
/// for a team learner).
fn trainer_and_batch(extra: &str, team: bool) -> (eamarl::run::trainer::Trainer, Minibatch) {
    let mut cfg = tiny(extra);
    cfg.algo.batch_size = 16;
    cfg.algo.train_every = 1_000_000; // no update as the buffer warms
    let t = warm_trainer(&cfg);
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(16, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    if team {
        t.buffer.gather_team(&[0, 1, 2], &idx, None, &mut mb);
    } else {
        t.buffer.gather(0, &idx, None, &mut mb);
    }
    (t, mb)
}

#[test]
fn reward_moments_merge_minibatches_into_the_pooled_moments() {
    let mut rng = Pcg64::from_seed_u64(9);
    let mut all = Vec::new();
    let mut m = RewardMoments::default();
    for k in 0..5 {
        let batch: Vec<f32> = (0..200)
            .map(|_| (3.0 * rng.next_double() - 7.0 + k as f64) as f32)
            .collect();
        m.update(&batch);
        all.extend(batch.iter().map(|&x| x as f64));
    }
    let n = all.len() as f64;
    let mean = all.iter().sum::<f64>() / n;
    let var = all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    // the prior (mean 0, variance 1, count 1e-4) weighs nothing against 1000 rewards
    assert!(
        (m.mean - mean).abs() < 1e-5 * mean.abs(),
        "{} vs {mean}",
        m.mean
    );
    assert!((m.var - var).abs() < 2e-3 * var, "{} vs {var}", m.var);
    assert!((m.count - (n + 1e-4)).abs() < 1e-9);
    let z = m.standardise(mean as f32);
    assert!(z.abs() < 1e-5, "the mean standardises to 0: {z}");
    let one_sigma = m.standardise((mean + var.sqrt()) as f32);
    assert!((one_sigma - 1.0).abs() < 1e-3, "{one_sigma}");
}

/// An update under `extra` (reward_scale / reward_norm) gives the loss, bit for bit, of the same
/// learner without it on a minibatch whose rewards were transformed by hand with `f`.
fn rewards_enter_the_targets_as(extra: &str, kind: &str, f: impl Fn(&[f32]) -> Vec<f32>) {
    let team = kind != "maddpg";
    let base = format!("kind = \"{kind}\"\n");
    let (mut with, mb) = trainer_and_batch(&format!("{base}{extra}"), team);
    let (mut plain, mb_plain) = trainer_and_batch(&base, team);
    assert_eq!(mb.rew, mb_plain.rew, "the same seed, the same data");
    let mut by_hand = mb_plain.clone();
    by_hand.rew = f(&mb.rew);
    assert_ne!(by_hand.rew, mb.rew, "the transform changes the rewards");
    let column = if team { "q_loss" } else { "critic_loss" };
    let noise = Pcg64::from_seed_u64(2);
    let got = with.algo.update(0, &mb, false, &mut noise.clone()).unwrap();
    let want = plain
        .algo
        .update(0, &by_hand, false, &mut noise.clone())
        .unwrap();
    assert_eq!(got.loss(column), want.loss(column), "{kind} {extra}");
    let untouched = plain
        .algo
        .update(0, &mb, false, &mut noise.clone())
        .unwrap();
    assert_ne!(
        got.loss(column),
        untouched.loss(column),
        "{kind} {extra}: no effect"
    );
}

#[test]
fn reward_scale_multiplies_every_reward_of_the_minibatch() {
    for kind in ["maddpg", "qmix"] {
        rewards_enter_the_targets_as("reward_scale = 2.5\n", kind, |r| {
            r.iter().map(|x| x * 2.5).collect()
        });
    }
}

#[test]
fn running_reward_norm_standardises_by_the_moments_this_minibatch_updated() {
    for kind in ["maddpg", "vdn"] {
        rewards_enter_the_targets_as(
            "reward_norm = \"running\"\nreward_scale = 0.5\n",
            kind,
            |r| {
                let scaled: Vec<f32> = r.iter().map(|x| x * 0.5).collect();
                let mut m = RewardMoments::default();
                m.update(&scaled);
                scaled.iter().map(|&x| m.standardise(x)).collect()
            },
        );
    }
}

#[test]
fn hard_target_updates_copy_the_online_networks_every_n_updates() {
    let (mut t, mb) = trainer_and_batch("target_update = { every = 3 }\n", false);
    let first = net(&t.algo, 0, "target_actor").flat_params();
    let mut rng = Pcg64::from_seed_u64(1);
    for k in 1..=6 {
        t.algo.update(0, &mb, false, &mut rng).unwrap();
        assert_eq!(t.algo.steps[0], k, "the learner's updates");
        let target = net(&t.algo, 0, "target_actor").flat_params();
        let online = net(&t.algo, 0, "actor").flat_params();
        let critic = (
            net(&t.algo, 0, "target_critic").flat_params(),
            net(&t.algo, 0, "critic").flat_params(),
        );
        if k % 3 == 0 {
            assert_eq!(target, online, "update {k}: a copy");
            assert_eq!(critic.0, critic.1, "update {k}: the critic's too");
        } else {
            assert_ne!(target, online, "update {k}: no copy");
            if k < 3 {
                assert_eq!(target, first, "update {k}: the targets stay put");
            }
        }
    }
}

#[test]
fn the_global_clip_scales_all_gradients_to_the_clip_norm_together() {
    let dev = eamarl::config::DeviceKind::Ndarray.device().autodiff();
    let mlp = Mlp::new(&[4, 8, 3], &mut Pcg64::from_seed_u64(3), &dev);
    let x = upload((0..20).map(|k| k as f32 * 0.7 - 5.0).collect(), 5, 4, &dev);
    let grads_of = || {
        let loss = mlp.forward(x.clone()).square().sum().mul_scalar(100.0);
        GradientsParams::from_grads(loss.backward(), &mlp)
    };
    let norm = |g: &GradientsParams| {
        let sq: Tensor<1> = mlp.grad_sq_norm(g);
        sq.into_data().as_slice::<f32>().unwrap()[0].sqrt()
    };
    let mut grads = grads_of();
    let before = norm(&grads);
    let sq = mlp.grad_sq_norm(&grads);
    let mut cfg = AlgoConfig {
        grad_clip: 0.5,
        grad_clip_mode: ClipMode::Global,
        ..AlgoConfig::default()
    };
    assert!(before > 10.0, "{before}");
    clip_global(&cfg, &mlp, &mut grads, &sq);
    let after = norm(&grads);
    assert!((after - 0.5).abs() < 1e-5, "{before} -> {after}");
    // below the clip nothing changes, and per-tensor mode leaves it to Adam
    let mut again = grads_of();
    cfg.grad_clip = 2.0 * before as f64;
    let sq = mlp.grad_sq_norm(&again);
    clip_global(&cfg, &mlp, &mut again, &sq);
    assert!((norm(&again) - before).abs() < 1e-3 * before);
    let mut per = grads_of();
    cfg.grad_clip = 0.5;
    cfg.grad_clip_mode = ClipMode::PerTensor;
    let sq = mlp.grad_sq_norm(&per);
    clip_global(&cfg, &mlp, &mut per, &sq);
    assert_eq!(norm(&per), before);
}

#[test]
fn a_global_clip_changes_the_update_and_per_tensor_is_the_default() {
    assert_eq!(AlgoConfig::default().grad_clip_mode, ClipMode::PerTensor);
    let steps = |extra: &str| {
        let (mut t, mb) = trainer_and_batch(&format!("kind = \"qmix\"\n{extra}"), true);
        let mut rng = Pcg64::from_seed_u64(1);
        for _ in 0..3 {
            t.algo.update(0, &mb, false, &mut rng).unwrap();
        }
        crate::learner::all_params(&t.algo)
    };
    let per = steps("grad_clip = 0.01\n");
    let global = steps("grad_clip = 0.01\ngrad_clip_mode = \"global\"\n");
    assert_eq!(
        per,
        steps("grad_clip = 0.01\ngrad_clip_mode = \"per_tensor\"\n")
    );
    assert_ne!(per, global);
}

#[test]
fn epsilon_can_count_from_the_end_of_the_warmup() {
    let share = |from: &str, steps: u64| {
        let mut cfg = tiny(&format!(
            "kind = \"qmix\"\n[algo.qmix]\nepsilon_start = 1.0\n\
             epsilon_finish = 0.0\nepsilon_anneal_steps = 1000\nepsilon_from = \"{from}\"\n"
        ));
        cfg.algo.warmup = 500;
        let algo = eamarl::run::trainer::Trainer::new(&crate::common::resolved(&cfg))
            .unwrap()
            .algo;
        crate::qmix::greedy_share(&algo, steps).0
    };
    // from the start: ε = 0.5 at step 500, 0 at 1000; from the warm-up (500): 1 and 0.5
    assert!((share("start", 500) - 0.6).abs() < 0.05);
    assert_eq!(share("start", 1000), 1.0);
    assert!((share("warmup", 500) - 0.2).abs() < 0.05);
    assert!((share("warmup", 1000) - 0.6).abs() < 0.05);
    assert_eq!(share("warmup", 1500), 1.0);
}

#[test]
fn uniform_actions_cover_each_heads_space() {
    let mut rng = Pcg64::from_seed_u64(5);
    let mut counts = [0usize; 15];
    let mut out = [0.0f32; 15];
    for _ in 0..3000 {
        ActionHead::Hard(vec![5, 10]).uniform(&mut rng, &mut out);
        assert_eq!(out[..5].iter().sum::<f32>(), 1.0, "one choice per segment");
        assert_eq!(out[5..].iter().sum::<f32>(), 1.0);
        for (c, &x) in counts.iter_mut().zip(&out) {
            *c += x as usize;
        }
    }
    assert!(
        counts[..5].iter().all(|&c| (500..700).contains(&c)),
        "{counts:?}"
    );
    assert!(
        counts[5..].iter().all(|&c| (220..380).contains(&c)),
        "{counts:?}"
    );
    let mut boxed = [0.0f32; 4];
    let (mut lo, mut hi, mut sum) = (1.0f32, -1.0f32, 0.0f64);
    for _ in 0..2000 {
        ActionHead::Tanh.uniform(&mut rng, &mut boxed);
        for &x in &boxed {
            assert!((-1.0..1.0).contains(&x));
            (lo, hi, sum) = (lo.min(x), hi.max(x), sum + x as f64);
        }
    }
    assert!(lo < -0.99 && hi > 0.99 && (sum / 8000.0).abs() < 0.03);
}

#[test]
fn uniform_warmup_acts_uniformly_until_the_buffer_is_warm_and_policy_is_the_default() {
    assert_eq!(
        AlgoConfig::default().warmup_actions,
        eamarl::algo::settings::WarmupActions::Policy
    );
    let actions = |extra: &str| {
        let cfg = tiny(extra); // warm-up 100 transitions: 4 episodes of 25 steps
        let mut t = eamarl::run::trainer::Trainer::new(&crate::common::resolved(&cfg)).unwrap();
        for _ in 0..6 {
            t.run_episode().unwrap();
        }
        (0..t.buffer.len())
            .map(|k| t.buffer.row(k).1.to_vec())
            .collect::<Vec<_>>()
    };
    let one_hots = |rows: &[Vec<f32>]| {
        rows.iter()
            .all(|a| a.chunks(5).all(|c| c.iter().all(|&x| x == 0.0 || x == 1.0)))
    };
    let uniform = actions("warmup_actions = \"uniform\"\n");
    let policy = actions("");
    assert!(
        one_hots(&uniform[..100]),
        "the warm-up's moves are one-hots"
    );
    assert!(!one_hots(&uniform[100..]), "then the policy's soft actions");
    assert!(
        !one_hots(&policy[..100]),
        "policy: the policy's soft actions from the start"
    );
    assert_eq!(policy, actions("warmup_actions = \"policy\"\n"));
}

#[test]
fn reward_norm_runs_resume_as_they_run_straight() {
    let runs = TempDir::new("rnorm");
    let r = runs.path().to_str().unwrap();
    let sets = [
        "algo.reward_norm=\"running\"",
        "algo.target_update={ every = 4 }",
        "algo.grad_clip_mode=\"global\"",
        "train.save_every=20",
    ];
    let train = |name: &str, episodes: &str| train_smoke_named(r, name, episodes, &sets, &[]);
    let metrics = |name: &str| metrics_without_wall(&runs.path().join(name));
    train("straight", "40");
    train("halves", "20");
    let state =
        std::fs::read_to_string(runs.path().join("halves/checkpoints/ep0000020/state.json"))
            .unwrap();
    assert!(
        state.contains("reward_moments"),
        "the moments are checkpointed"
    );
    let o = resume(&runs.path().join("halves"), Some("40"));
    assert!(o.status.success(), "{}", crate::common::stderr(&o));
    assert_eq!(metrics("straight"), metrics("halves"));
}

#[test]
fn impossible_reference_settings_are_refused_by_key() {
    let cfg =
        |algo: &str| format!("name = \"x\"\n[env]\nscenario = \"simple_spread\"\n[algo]\n{algo}\n");
    for (algo, key, says) in [
        (
            "target_update = { every = 0 }",
            "algo.target_update",
            "at least 1",
        ),
        (
            "kind = \"matd3\"\ntarget_update = { every = 3 }",
            "algo.target_update",
            "policy_delay",
        ),
        ("reward_scale = 0.0", "algo.reward_scale", "positive"),
        ("reward_scale = -2.0", "algo.reward_scale", "positive"),
        ("grad_clip_mode = \"l2\"", "grad_clip_mode", "per_tensor"),
        ("reward_norm = \"batch\"", "reward_norm", "running"),
        ("warmup_actions = \"random\"", "warmup_actions", "uniform"),
        ("target_update = \"hard\"", "target_update", "polyak"),
    ] {
        let e = resolve_err(&cfg(algo));
        assert!(e.contains(key) && e.contains(says), "{algo}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    // a MATD3 whose delay divides N is accepted
    let ok = cfg("kind = \"matd3\"\ntarget_update = { every = 4 }");
    eamarl::config::RunConfig::from_toml(&ok, "s.toml")
        .unwrap()
        .resolve("s.toml")
        .unwrap();
}
