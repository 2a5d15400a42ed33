//! The MASAC learner (discrete SAC on MPE's movement): one update against its equations
//! recomputed on the host (the soft target with the other agents' offered actions, both
//! critics, the actor's expectation, α's step), and its acting.

use eamarl::algo::mlp_critic::Critics;
use eamarl::algo::{Learners, Scalar};
use eamarl::data::buffer::Minibatch;
use eamarl::nets::gumbel_noise;
use eamarl::rng::Pcg64;

use crate::common::{resolved, tiny};
use crate::learner::{host_mlp, host_softmax, net, record, warm_trainer};
use crate::shared_params::indexed;

/// Learner k's log α on the host.
fn log_alpha_of(algo: &Learners, k: usize) -> f32 {
    record::<Scalar>(algo, k, "log_alpha").host()
}

/// The target entropy of a categorical head of `ad` choices: `entropy_fraction`·ln|A|.
fn target_entropy(cfg: &eamarl::config::RunConfig, ad: usize) -> f64 {
    cfg.algo.masac.entropy_fraction * (ad as f64).ln()
}

fn close(a: f64, b: f32) -> bool {
    (a - b as f64).abs() <= 1e-4 * (1.0 + a.abs())
}

/// A MASAC config (batch 8, `extra` [algo] lines), a trainer with a warm buffer, and fresh
/// learners (no update yet: α = alpha_init, a first Adam step) on that buffer's layout.
fn fresh_masac(
    extra: &str,
) -> (
    eamarl::config::RunConfig,
    eamarl::run::train::Trainer,
    Learners,
) {
    let mut cfg = tiny(&format!("kind = \"masac\"\n{extra}"));
    cfg.algo.batch_size = 8;
    let t = warm_trainer(&cfg);
    let algo = Learners::new(
        &cfg.algo,
        &resolved(&cfg).learners,
        t.algo.layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(5),
    );
    (cfg, t, algo)
}

#[test]
fn masac_update_follows_its_equations() {
    let (cfg, t, mut algo) = fresh_masac("");
    let (h, i) = (cfg.algo.hidden, 1);
    let l = algo.layout.clone();
    let (n, to, ta, w) = (l.n_agents(), l.total_obs, l.total_act, l.critic_width());
    let (oo, od, ao, ad) = (
        l.obs_offsets[i],
        l.obs_dims[i],
        l.act_offsets[i],
        l.act_dims[i],
    );
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(8, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather(i, &idx, None, &mut mb);
    let b = mb.batch;
    let p = |algo: &Learners, j: usize, name: &str| net(algo, j, name).flat_params();
    let actors: Vec<Vec<f32>> = (0..n).map(|j| p(&algo, j, "actor")).collect();
    let (tq1, tq2) = (p(&algo, i, "target_critic"), p(&algo, i, "target_critic2"));
    let (q1, q2) = (p(&algo, i, "critic"), p(&algo, i, "critic2"));
    let log_alpha = log_alpha_of(&algo, i) as f64;
    let alpha = log_alpha.exp();
    assert!(
        (alpha - cfg.algo.masac.alpha_init).abs() < 1e-7,
        "α starts at alpha_init"
    );
    let h_target = target_entropy(&cfg, l.act_dims[i]);
    assert!((h_target - 0.5 * (ad as f64).ln()).abs() < 1e-12);

    // the noise, as staged: every agent's offered next action (Gumbel), then the actor's
    let rng = Pcg64::from_seed_u64(11);
    let mut r = rng.clone();
    let mut g_next = vec![0.0f32; b * ta];
    gumbel_noise(&mut r, &mut g_next);
    let f = |v: &[f32]| -> Vec<f64> { v.iter().map(|&x| x as f64).collect() };
    let crit = |p: &[f32], x: &[f64]| host_mlp(p, &[w, h, h, 1], x)[0];
    let one_hot = |k: usize| -> Vec<f64> { (0..ad).map(|c| (c == k) as u8 as f64).collect() };
    // 1. y = r + γ(1 − d)·Σ_k π(k|o')·(min Q'(o', a'_{−i}, e_k) − α log π(k|o'))
    let mut y = Vec::new();
    for row in 0..b {
        let next = f(&mb.next_obs[row * to..(row + 1) * to]);
        let mut q_in = next.clone();
        for j in 0..n {
            let (oj, dj, aj, kj) = (
                l.obs_offsets[j],
                l.obs_dims[j],
                l.act_offsets[j],
                l.act_dims[j],
            );
            if j == i {
                q_in.extend(vec![0.0; kj]); // filled per choice below
                continue;
            }
            // the other agent's offered action: the one-hot of argmax(ℓ_j(o'_j) + g)
            let logits = host_mlp(&actors[j], &[dj, h, h, kj], &next[oj..oj + dj]);
            let z: Vec<f64> = (0..kj)
                .map(|k| logits[k] + g_next[row * ta + aj + k] as f64)
                .collect();
            let best = (0..kj).fold(0, |a, c| if z[c] > z[a] { c } else { a });
            q_in.extend((0..kj).map(|c| (c == best) as u8 as f64));
        }
        let logits = host_mlp(&actors[i], &[od, h, h, ad], &next[oo..oo + od]);
        let pi = host_softmax(&logits);
        let v: f64 = (0..ad)
            .map(|k| {
                q_in[to + ao..to + ao + ad].copy_from_slice(&one_hot(k));
                let q = crit(&tq1, &q_in).min(crit(&tq2, &q_in));
                pi[k] * (q - alpha * pi[k].ln())
            })
            .sum();
        y.push(mb.rew[row] as f64 + cfg.algo.gamma * (1.0 - mb.done[row] as f64) * v);
    }
    let critic_loss = |p: &[f32]| -> f64 {
        (0..b)
            .map(|row| (crit(p, &f(&mb.critic_in[row * w..(row + 1) * w])) - y[row]).powi(2))
            .sum::<f64>()
            / b as f64
    };

    let stats = algo.update(i, &mb, true, &mut rng.clone()).unwrap();
    let (want1, want2) = (critic_loss(&q1), critic_loss(&q2));
    let got1 = stats.loss("critic_loss").unwrap();
    let got2 = stats.loss("critic2_loss").unwrap();
    assert!(close(want1, got1), "critic 1: {want1} vs {got1}");
    assert!(close(want2, got2), "critic 2: {want2} vs {got2}");
    // |δ| (PER) is critic 1's
    let td0 = crit(&q1, &f(&mb.critic_in[..w])) - y[0];
    assert!((td0.abs() - stats.td_abs[0] as f64).abs() < 1e-4 * (1.0 + td0.abs()));

    // 3. L_π = mean Σ_k π(k|o)·(α log π(k|o) − min Q⁺(o, a_{−i}, e_k)), the updated critics
    let (q1n, q2n) = (p(&algo, i, "critic"), p(&algo, i, "critic2"));
    let (mut actor_loss, mut neg_entropy) = (0.0, 0.0);
    for row in 0..b {
        let mut x = f(&mb.critic_in[row * w..(row + 1) * w]);
        let logits = host_mlp(&actors[i], &[od, h, h, ad], &x[oo..oo + od]);
        let pi = host_softmax(&logits);
        for k in 0..ad {
            x[to + ao..to + ao + ad].copy_from_slice(&one_hot(k));
            let q = crit(&q1n, &x).min(crit(&q2n, &x));
            actor_loss += pi[k] * (alpha * pi[k].ln() - q) / b as f64;
            neg_entropy += pi[k] * pi[k].ln() / b as f64;
        }
    }
    let got = stats.loss("actor_loss").unwrap();
    assert!(close(actor_loss, got), "actor: {actor_loss} vs {got}");

    // 4. dL_α/dlog α = −α·(Σπ log π + H̄): Adam's first step moves log α by lr against its sign
    let grad = -alpha * (neg_entropy + h_target);
    let want_alpha = (log_alpha - cfg.algo.lr * grad.signum()).exp();
    let got = stats.loss("alpha").unwrap();
    assert!(
        (want_alpha - got as f64).abs() < 1e-5,
        "α after its first step: {want_alpha} vs {got} (gradient {grad})"
    );
    assert_eq!(log_alpha_of(&algo, i).exp(), got);
}

#[test]
fn masac_acts_with_one_hot_samples_and_greedily_with_the_mode() {
    let cfg = tiny("kind = \"masac\"\n");
    let t = warm_trainer(&cfg);
    let l = t.algo.layout.clone();
    let obs = vec![0.25f64; l.total_obs];
    let mut out = vec![0.0f32; l.total_act];
    let mut seen = std::collections::HashSet::new();
    let mut rng = Pcg64::from_seed_u64(9);
    for _ in 0..200 {
        t.algo.act(&obs, false, 0, &mut rng, &mut out);
        for j in 0..l.n_agents() {
            let a = &out[l.act_offsets[j]..l.act_offsets[j] + l.act_dims[j]];
            assert_eq!(a.iter().filter(|&&v| v == 1.0).count(), 1, "{a:?}");
            assert_eq!(a.iter().filter(|&&v| v == 0.0).count(), a.len() - 1);
            seen.insert((j, a.iter().position(|&v| v == 1.0).unwrap()));
        }
    }
    assert!(
        seen.len() > l.n_agents(),
        "exploring samples several choices"
    );
    // greedy: always the policy's most likely choice, no draw
    let before = rng.clone();
    t.algo.act(&obs, true, 0, &mut rng, &mut out);
    assert_eq!(rng, before, "greedy acting draws nothing");
    let h = cfg.algo.hidden;
    for j in 0..l.n_agents() {
        let (oo, od, ao, ad) = (
            l.obs_offsets[j],
            l.obs_dims[j],
            l.act_offsets[j],
            l.act_dims[j],
        );
        let logits = host_mlp(
            &net(&t.algo, j, "actor").flat_params(),
            &[od, h, h, ad],
            &obs[oo..oo + od],
        );
        let best = (0..ad).fold(0, |a, c| if logits[c] > logits[a] { c } else { a });
        assert_eq!(out[ao + best], 1.0, "agent {j}");
    }
}

#[test]
fn report_tells_masacs_alpha_from_the_scenarios_metrics() {
    // metrics.csv of a MASAC run ends with critic_loss, critic2_loss, actor_loss, alpha: the
    // learner's columns, which report and plot leave out of the values they compare
    let cfg = tiny("kind = \"masac\"\n");
    let t = warm_trainer(&cfg);
    for c in t.algo.loss_names() {
        assert!(eamarl::algo::is_learner_column(c), "{c}");
    }
    for (m, _) in &resolved(&cfg).spec.metrics {
        assert!(!eamarl::algo::is_learner_column(m), "{m}");
    }
}

/// One update of spread's three agents sharing MASAC's policy (and with "all" its twin
/// critics) against the host's recomputation: the soft target per member with the others'
/// sampled next actions, both critics on the m·b rows, the policy's expectation per member,
/// the group's one α step, PER's largest |δ| per sample.
fn shared_masac_update_follows_its_equations(share: &str) {
    let (cfg, t, mut algo) = fresh_masac(&format!("share_params = \"{share}\"\n"));
    assert_eq!(algo.agents.len(), 1, "one learner for the group");
    let l = algo.layout.clone();
    let (m, to, ta, w, h) = (
        3,
        l.total_obs,
        l.total_act,
        l.critic_width(),
        cfg.algo.hidden,
    );
    let (od, ad) = (l.obs_dims[0], l.act_dims[0]);
    let all = share == "all";
    let cw = if all { w + m } else { w };
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(8, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather_each(&[0, 1, 2], &idx, None, &mut mb);
    let b = mb.batch;
    // learner 0's critic set `name`, one parameter vector per network
    let flat = |algo: &Learners, name: &str| -> Vec<Vec<f32>> {
        let c: &Critics = record(algo, 0, name);
        c.nets.iter().map(|n| n.flat_params()).collect()
    };
    assert_eq!(
        record::<Critics>(&algo, 0, "critic").nets.len(),
        if all { 1 } else { 3 }
    );
    let actor = net(&algo, 0, "actor").flat_params();
    let (q1, q2) = (flat(&algo, "critic"), flat(&algo, "critic2"));
    let (tq1, tq2) = (flat(&algo, "target_critic"), flat(&algo, "target_critic2"));
    assert_eq!((&q1, &q2), (&tq1, &tq2), "the targets start as copies");
    let log_alpha = log_alpha_of(&algo, 0) as f64;
    let alpha = log_alpha.exp();
    let h_target = target_entropy(&cfg, ad);

    let rng = Pcg64::from_seed_u64(11);
    let mut r = rng.clone();
    let mut g_next = vec![0.0f32; b * ta];
    gumbel_noise(&mut r, &mut g_next);
    let f = |v: &[f32]| -> Vec<f64> { v.iter().map(|&x| x as f64).collect() };
    let q = |nets: &[Vec<f32>], k: usize, x: &[f64]| {
        if all {
            host_mlp(&nets[0], &[cw, h, h, 1], &indexed(x, k, m))[0]
        } else {
            host_mlp(&nets[k], &[cw, h, h, 1], x)[0]
        }
    };
    let min_q = |a: &[Vec<f32>], b: &[Vec<f32>], k: usize, x: &[f64]| q(a, k, x).min(q(b, k, x));
    let pi = |k: usize, o: &[f64]| {
        host_softmax(&host_mlp(&actor, &[od + m, h, h, ad], &indexed(o, k, m)))
    };
    let one_hot = |c: usize| -> Vec<f64> { (0..ad).map(|i| (i == c) as u8 as f64).collect() };
    // 1. y_k per sample and member
    let mut y = vec![[0.0f64; 3]; b];
    for (row, y) in y.iter_mut().enumerate() {
        let next = f(&mb.next_obs[row * to..(row + 1) * to]);
        let mut q_in = next.clone();
        for j in 0..m {
            let (oo, ao) = (l.obs_offsets[j], l.act_offsets[j]);
            let logits = host_mlp(
                &actor,
                &[od + m, h, h, ad],
                &indexed(&next[oo..oo + od], j, m),
            );
            let z: Vec<f64> = (0..ad)
                .map(|c| logits[c] + g_next[row * ta + ao + c] as f64)
                .collect();
            let best = (0..ad).fold(0, |a, c| if z[c] > z[a] { c } else { a });
            q_in.extend(one_hot(best));
        }
        for (k, yk) in y.iter_mut().enumerate() {
            let (oo, ao) = (l.obs_offsets[k], l.act_offsets[k]);
            let p = pi(k, &next[oo..oo + od]);
            let mut q_in = q_in.clone();
            let v: f64 = (0..ad)
                .map(|c| {
                    q_in[to + ao..to + ao + ad].copy_from_slice(&one_hot(c));
                    p[c] * (min_q(&tq1, &tq2, k, &q_in) - alpha * p[c].ln())
                })
                .sum();
            let (rw, d) = (mb.rew[row * 3 + k] as f64, mb.done[row * 3 + k] as f64);
            *yk = rw + cfg.algo.gamma * (1.0 - d) * v;
        }
    }
    let x_of = |row: usize| f(&mb.critic_in[row * w..(row + 1) * w]);
    let critic_loss = |nets: &[Vec<f32>]| -> f64 {
        let mut sum = 0.0;
        for (row, y) in y.iter().enumerate() {
            for (k, yk) in y.iter().enumerate() {
                sum += (q(nets, k, &x_of(row)) - yk).powi(2);
            }
        }
        sum / (m * b) as f64
    };
    let stats = algo.update(0, &mb, true, &mut rng.clone()).unwrap();
    for (col, nets) in [("critic_loss", &q1), ("critic2_loss", &q2)] {
        let (want, got) = (critic_loss(nets), stats.loss(col).unwrap());
        assert!(close(want, got), "{share} {col}: {want} vs {got}");
    }
    for (row, y) in y.iter().enumerate() {
        let worst = (0..m).fold(0.0f64, |a, k| a.max((q(&q1, k, &x_of(row)) - y[k]).abs()));
        assert!(
            (worst - stats.td_abs[row] as f64).abs() < 1e-4 * (1.0 + worst),
            "td {row}"
        );
    }

    // 3. the policy's expectation through the updated critics, every member in its own slot
    let (q1n, q2n) = (flat(&algo, "critic"), flat(&algo, "critic2"));
    let (mut actor_loss, mut neg_entropy) = (0.0, 0.0);
    for row in 0..b {
        for k in 0..m {
            let mut x = x_of(row);
            let (oo, ao) = (l.obs_offsets[k], l.act_offsets[k]);
            let p = pi(k, &x[oo..oo + od]);
            for c in 0..ad {
                x[to + ao..to + ao + ad].copy_from_slice(&one_hot(c));
                let mq = min_q(&q1n, &q2n, k, &x);
                actor_loss += p[c] * (alpha * p[c].ln() - mq) / (m * b) as f64;
                neg_entropy += p[c] * p[c].ln() / (m * b) as f64;
            }
        }
    }
    let got = stats.loss("actor_loss").unwrap();
    assert!(
        close(actor_loss, got),
        "{share} actor: {actor_loss} vs {got}"
    );
    // 4. the group's α: Adam's first step moves log α by lr against the gradient's sign
    let grad = -alpha * (neg_entropy + h_target);
    let want_alpha = (log_alpha - cfg.algo.lr * grad.signum()).exp();
    let got = stats.loss("alpha").unwrap();
    assert!(
        (want_alpha - got as f64).abs() < 1e-5,
        "{share} α: {want_alpha} vs {got}"
    );
}

#[test]
fn a_shared_masac_group_update_follows_its_equations() {
    shared_masac_update_follows_its_equations("all");
    shared_masac_update_follows_its_equations("actor");
}

/// A shared policy tells the agents apart by their index: agent k's greedy action is the
/// argmax of π(·|o ⊕ e_k), computed on the host.
#[test]
fn a_shared_masac_policy_acts_by_the_agents_index() {
    let cfg = tiny("kind = \"masac\"\nshare_params = \"all\"\n");
    let t = warm_trainer(&cfg);
    let (h, od, ad) = (
        cfg.algo.hidden,
        t.algo.layout.obs_dims[0],
        t.algo.layout.act_dims[0],
    );
    let params = net(&t.algo, 0, "actor").flat_params();
    let dev = cfg.device.device().inner();
    let o: Vec<f32> = (0..od).map(|c| (c as f32 * 0.37).sin()).collect();
    let mut picks = Vec::new();
    for k in 0..3 {
        let obs = eamarl::nets::upload(o.clone(), 1, od, &dev);
        let mut how = eamarl::algo::Acting {
            greedy: true,
            rng: &mut Pcg64::from_seed_u64(1),
            env_steps: 0,
        };
        let a = t.algo.agents[0].act(k, obs, &mut how);
        let a: Vec<f32> = a.into_data().try_to_vec().unwrap();
        let logits = host_mlp(
            &params,
            &[od + 3, h, h, ad],
            &indexed(&o.iter().map(|&v| v as f64).collect::<Vec<_>>(), k, 3),
        );
        let best = (0..ad).fold(0, |b, c| if logits[c] > logits[b] { c } else { b });
        let want: Vec<f32> = (0..ad).map(|c| (c == best) as u8 as f32).collect();
        assert_eq!(a, want, "agent {k}");
        picks.push(best);
    }
    eprintln!("greedy choices per index: {picks:?}");
}
