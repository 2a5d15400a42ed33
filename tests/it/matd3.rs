//! The MATD3 learner: one update against its equations recomputed on the host, the delayed
//! actor and targets, the twin-critic minimum, checkpoint round trip and exact continuation.

use eamarl::algo::Learners;
use eamarl::data::buffer::Minibatch;
use eamarl::nets::{gumbel_noise, normal_noise};
use eamarl::rng::Pcg64;
use eamarl::run::checkpoint;
use eamarl::run::train::Trainer;

use crate::common::{TempDir, resolved, tiny};
use crate::learner::{all_params, host_mlp, host_softmax, net, warm_trainer};

/// Flat parameters of agent i's network `name`.
fn params(algo: &Learners, i: usize, name: &str) -> Vec<f32> {
    net(algo, i, name).flat_params()
}

/// The host's recomputation of one MATD3 update's target and losses from the networks before
/// it and the noise `rng` gives (Gumbel for every agent's target action and the actor, then the
/// smoothing noise of agent i's own target action).
struct Host {
    /// y with min(Q'_1, Q'_2), and with Q'_1 alone (to show which one the update used).
    y: Vec<f64>,
    y_q1_only: Vec<f64>,
    /// The Gumbel noise of the actor's â_i.
    g_actor: Vec<f32>,
}

fn host_target(algo: &Learners, i: usize, mb: &Minibatch, rng: &Pcg64, h: usize) -> Host {
    let l = &algo.layout;
    let (n, to, ta, w) = (l.n_agents(), l.total_obs, l.total_act, l.critic_width());
    let b = mb.batch;
    let s = &algo.cfg.matd3;
    let mut rng = rng.clone();
    let mut g_target = vec![0.0f32; b * ta];
    gumbel_noise(&mut rng, &mut g_target);
    let mut g_actor = vec![0.0f32; b * l.act_dims[i]];
    gumbel_noise(&mut rng, &mut g_actor);
    let mut eps = vec![0.0f32; b * l.act_dims[i]];
    normal_noise(&mut rng, &mut eps);
    let tq1 = params(algo, i, "target_critic");
    let tq2 = params(algo, i, "target_critic2");
    let (mut y, mut y1) = (Vec::new(), Vec::new());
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
            let ta_j = crate::learner::net(algo, j, "target_actor").flat_params();
            let logits = host_mlp(&ta_j, &[od, h, h, ad], &x);
            let z: Vec<f64> = (0..ad)
                .map(|k| {
                    let smooth = if j == i {
                        let e = eps[row * ad + k] as f64 * s.target_noise;
                        e.clamp(-s.noise_clip, s.noise_clip)
                    } else {
                        0.0
                    };
                    logits[k] + smooth + g_target[row * ta + ao + k] as f64
                })
                .collect();
            q_in.extend(host_softmax(&z));
        }
        let q1 = host_mlp(&tq1, &[w, h, h, 1], &q_in)[0];
        let q2 = host_mlp(&tq2, &[w, h, h, 1], &q_in)[0];
        let bootstrap = algo.cfg.gamma * (1.0 - mb.done[row] as f64);
        y.push(mb.rew[row] as f64 + bootstrap * q1.min(q2));
        y1.push(mb.rew[row] as f64 + bootstrap * q1);
    }
    Host {
        y,
        y_q1_only: y1,
        g_actor,
    }
}

/// mean (Q(o, a) − y)² of the critic with parameters `p` on the minibatch.
fn host_critic_loss(p: &[f32], mb: &Minibatch, y: &[f64], w: usize, h: usize) -> f64 {
    (0..mb.batch)
        .map(|row| {
            let x: Vec<f64> = mb.critic_in[row * w..(row + 1) * w]
                .iter()
                .map(|&v| v as f64)
                .collect();
            (host_mlp(p, &[w, h, h, 1], &x)[0] - y[row]).powi(2)
        })
        .sum::<f64>()
        / mb.batch as f64
}

fn close(a: f64, b: f32) -> bool {
    (a - b as f64).abs() <= 1e-4 * (1.0 + a.abs())
}

#[test]
fn matd3_update_follows_its_equations_with_a_delayed_actor() {
    let mut cfg = tiny("kind = \"matd3\"\n");
    cfg.algo.batch_size = 8;
    let mut t = warm_trainer(&cfg);
    let h = cfg.algo.hidden;
    let i = 2;
    let w = t.algo.layout.critic_width();
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(8, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather(i, &idx, None, &mut mb);
    // an even number of updates so far: the next one is a critic-only step
    if t.algo.steps[i] % 2 == 1 {
        t.algo
            .update(i, &mb, false, &mut Pcg64::from_seed_u64(1))
            .unwrap();
    }
    let names = [
        "actor",
        "critic",
        "critic2",
        "target_actor",
        "target_critic",
        "target_critic2",
    ];
    let before: Vec<Vec<f32>> = names.iter().map(|n| params(&t.algo, i, n)).collect();

    // --- a non-delayed update: both critics step, the actor and every target stay
    let rng = Pcg64::from_seed_u64(11);
    let host = host_target(&t.algo, i, &mb, &rng, h);
    let stats = t.algo.update(i, &mb, true, &mut rng.clone()).unwrap();
    let after: Vec<Vec<f32>> = names.iter().map(|n| params(&t.algo, i, n)).collect();
    assert_ne!(before[1], after[1], "critic 1 stepped");
    assert_ne!(before[2], after[2], "critic 2 stepped");
    assert_eq!(before[0], after[0], "the actor waits for the delayed step");
    assert_eq!(
        before[3..],
        after[3..],
        "the targets wait for the delayed step"
    );
    assert_eq!(stats.loss("actor_loss"), None);
    let l1 = host_critic_loss(&before[1], &mb, &host.y, w, h);
    let l2 = host_critic_loss(&before[2], &mb, &host.y, w, h);
    let got1 = stats.loss("critic_loss").unwrap();
    let got2 = stats.loss("critic2_loss").unwrap();
    assert!(close(l1, got1), "critic 1: {l1} vs {got1}");
    assert!(close(l2, got2), "critic 2: {l2} vs {got2}");
    // the target is the twins' minimum: Q'_1 alone would not give these losses
    let l1_q1 = host_critic_loss(&before[1], &mb, &host.y_q1_only, w, h);
    assert!(
        host.y != host.y_q1_only && !close(l1_q1, got1),
        "{l1_q1} vs {got1}"
    );
    // |δ| (PER) is critic 1's
    let x0: Vec<f64> = mb.critic_in[..w].iter().map(|&v| v as f64).collect();
    let td0 = host_mlp(&before[1], &[w, h, h, 1], &x0)[0] - host.y[0];
    assert!((td0.abs() - stats.td_abs[0] as f64).abs() < 1e-4 * (1.0 + td0.abs()));

    // --- the delayed update: the actor steps through the updated critic 1, then the targets
    let rng = Pcg64::from_seed_u64(12);
    let host = host_target(&t.algo, i, &mb, &rng, h);
    let actor_before = params(&t.algo, i, "actor");
    let online = t
        .algo
        .update_online(i, &mb, false, &mut rng.clone())
        .unwrap();
    let critic1_after = params(&t.algo, i, "critic");
    assert_ne!(
        actor_before,
        params(&t.algo, i, "actor"),
        "the actor stepped"
    );
    let l = t.algo.layout.clone();
    let (oo, od, ao, ad, to) = (
        l.obs_offsets[i],
        l.obs_dims[i],
        l.act_offsets[i],
        l.act_dims[i],
        l.total_obs,
    );
    let (mut actor_q, mut p_reg) = (0.0f64, 0.0f64);
    for row in 0..mb.batch {
        let x: Vec<f64> = mb.critic_in[row * w..(row + 1) * w]
            .iter()
            .map(|&v| v as f64)
            .collect();
        let logits = host_mlp(&actor_before, &[od, h, h, ad], &x[oo..oo + od]);
        p_reg += logits.iter().map(|v| v * v).sum::<f64>() / (mb.batch * ad) as f64;
        let z: Vec<f64> = (0..ad)
            .map(|k| logits[k] + host.g_actor[row * ad + k] as f64)
            .collect();
        let mut xa = x.clone();
        xa[to + ao..to + ao + ad].copy_from_slice(&host_softmax(&z));
        actor_q += host_mlp(&critic1_after, &[w, h, h, 1], &xa)[0] / mb.batch as f64;
    }
    let want = -actor_q + cfg.algo.p_reg * p_reg;
    let got = online.loss("actor_loss").unwrap();
    assert!(close(want, got), "actor: {want} vs {got}");
    let targets: Vec<Vec<f32>> = names[3..].iter().map(|n| params(&t.algo, i, n)).collect();
    assert_eq!(targets, after[3..], "targets move only in the soft update");
    t.algo.polyak(i);
    for (k, n) in names[3..].iter().enumerate() {
        assert_ne!(
            targets[k],
            params(&t.algo, i, n),
            "{n} averaged after the delayed step"
        );
    }
}

#[test]
fn matd3_checkpoint_round_trip_continues_bit_for_bit() {
    let mut cfg = tiny("kind = \"matd3\"\n[algo.ea]\ntimes = 1\n");
    cfg.algo.matd3.policy_delay = 3;
    let mut t = warm_trainer(&cfg);
    // stop mid-way through a delay cycle, where a lost update count would show
    t.update_round().unwrap();
    while t.algo.steps[0] % 3 == 0 {
        t.update_round().unwrap();
    }
    let dir = TempDir::new("matd3ckpt");
    let saved = t
        .checkpoint(dir.path(), 1.0, 0, Default::default())
        .unwrap();
    let files: Vec<String> = std::fs::read_dir(&saved)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    for f in [
        "agent0_critic2.bpk",
        "agent2_target_critic2.bpk",
        "agent1_critic2_optim.bpk",
    ] {
        assert!(files.iter().any(|x| x == f), "{f} in {files:?}");
    }
    let v = checkpoint::verify(&saved, &cfg.setup()).unwrap();
    // another seed's fresh networks, then the checkpoint: the same networks and counters
    let mut other_cfg = cfg.clone();
    other_cfg.seed += 100;
    let mut other = Trainer::new(&resolved(&other_cfg)).unwrap();
    assert_ne!(all_params(&other.algo), all_params(&t.algo));
    other.restore(&v, dir.path()).unwrap();
    assert_eq!(all_params(&other.algo), all_params(&t.algo));
    assert_eq!(other.algo.steps, t.algo.steps);
    // the next rounds (delayed steps, Adam moments, RNG streams) agree exactly
    for _ in 0..3 {
        let a = t.update_round().unwrap();
        let b = other.update_round().unwrap();
        assert_eq!(a, b);
    }
    assert_eq!(all_params(&other.algo), all_params(&t.algo));
    // a MADDPG config refuses the MATD3 checkpoint, naming the key
    let maddpg = tiny("[algo.ea]\ntimes = 1\n");
    let e = checkpoint::verify(&saved, &maddpg.setup()).unwrap_err();
    assert!(e.to_string().contains("algo.kind"), "{e}");
}

#[test]
fn ea_needs_nothing_matd3_specific() {
    // the shuffled updates of EA-MATD3 are MATD3 updates on shuffled minibatches: per agent
    // 1 + E updates per interval, all reporting the twin-critic losses
    let cfg = tiny("kind = \"matd3\"\n[algo.ea]\ntimes = 3\n");
    let mut t = Trainer::new(&resolved(&cfg)).unwrap();
    let mut updates = Vec::new();
    for _ in 0..8 {
        updates.extend(t.run_episode().unwrap().updates);
    }
    assert!(t.rounds > 0);
    assert_eq!(updates.len(), t.rounds * 3 * 4);
    assert!(updates.iter().all(|u| u.loss("critic2_loss").is_some()));
    let actor_steps = updates
        .iter()
        .filter(|u| u.loss("actor_loss").is_some())
        .count();
    assert_eq!(
        actor_steps,
        updates.len() / 2,
        "every second update steps the actor"
    );
    assert_eq!(
        t.algo.loss_names(),
        ["critic_loss", "critic2_loss", "actor_loss"]
    );
}
