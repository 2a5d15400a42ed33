//! QMIX and VDN: one learner for the team, its joint update against the equations recomputed
//! on the host (double-Q target through the target mixer, the team's summed reward), the
//! mixer's monotonicity, ε-greedy acting and its anneal.

use burn::tensor::{Tensor, TensorData};
use eamarl::algo::Learners;
use eamarl::algo::qmix::{Mixer, QmixTeam};
use eamarl::data::buffer::Minibatch;
use eamarl::rng::Pcg64;

use crate::common::{resolved, tiny};
use crate::learner::{host_mlp, warm_trainer};

fn team(algo: &Learners) -> &QmixTeam {
    algo.agents[0].as_any().downcast_ref().expect("a QMIX team")
}

fn host_elu(x: f64) -> f64 {
    if x > 0.0 { x } else { x.exp() - 1.0 }
}

/// QMIX's mixer on the host: `elu(q·|W1(s)| + b1(s))·|Wf(s)| + V(s)`.
fn host_mix(m: &Mixer, q: &[f64], s: &[f64], he: usize, me: usize) -> f64 {
    let n = q.len();
    let st = s.len();
    let w1 = host_mlp(&m.w1.flat_params(), &[st, he, n * me], s);
    let b1 = host_mlp(&m.b1.flat_params(), &[st, me], s);
    let wf = host_mlp(&m.w_final.flat_params(), &[st, he, me], s);
    let v = host_mlp(&m.v.flat_params(), &[st, me, 1], s)[0];
    (0..me)
        .map(|c| {
            let z = b1[c] + (0..n).map(|j| q[j] * w1[j * me + c].abs()).sum::<f64>();
            host_elu(z) * wf[c].abs()
        })
        .sum::<f64>()
        + v
}

fn argmax(v: &[f64]) -> usize {
    (0..v.len()).fold(0, |a, c| if v[c] > v[a] { c } else { a })
}

/// One joint update of `kind` (qmix or vdn) against the host's loss.
fn joint_update_follows_its_equations(kind: &str) {
    let mut cfg = tiny(&format!("kind = \"{kind}\"\n"));
    cfg.algo.batch_size = 8;
    let mut t = warm_trainer(&cfg);
    assert_eq!(t.algo.agents.len(), 1, "one learner for the team");
    assert!(t.algo.leads(0) && !t.algo.leads(1) && !t.algo.leads(2));
    assert_eq!(t.schedule.updates_per_agent(1), 0, "the team updates once");
    let l = t.algo.layout.clone();
    let (n, to, h) = (l.n_agents(), l.total_obs, cfg.algo.hidden);
    let (he, me) = (cfg.algo.qmix.hypernet_embed, cfg.algo.qmix.mixing_embed);
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(8, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather_team(&[0, 1, 2], &idx, None, &mut mb);
    // the team's reward is the sum of its agents' (in agent order), done when all are
    for (row, &k) in idx.iter().enumerate() {
        let (_, _, rew, _, done) = t.buffer.row(k);
        assert_eq!(mb.rew[row], rew[0] + rew[1] + rew[2]);
        assert_eq!(mb.done[row], done.iter().cloned().fold(1.0, f32::min));
    }
    let q = team(&t.algo);
    let online: Vec<Vec<f32>> = q.online.qs.iter().map(|m| m.flat_params()).collect();
    let target: Vec<Vec<f32>> = q.target.qs.iter().map(|m| m.flat_params()).collect();
    let b = mb.batch;
    let w = l.critic_width();
    let f = |v: &[f32]| -> Vec<f64> { v.iter().map(|&x| x as f64).collect() };
    let qnet =
        |p: &[f32], j: usize, o: &[f64]| host_mlp(p, &[l.obs_dims[j], h, h, l.act_dims[j]], o);
    let mix = |nets: &eamarl::algo::qmix::QNets, qs: &[f64], s: &[f64]| match &nets.mixer {
        Some(m) => host_mix(m, qs, s, he, me),
        None => qs.iter().sum(),
    };
    assert_eq!(q.online.mixer.is_some(), kind == "qmix");
    let mut loss = 0.0;
    for row in 0..b {
        let next = f(&mb.next_obs[row * to..(row + 1) * to]);
        let x = f(&mb.critic_in[row * w..(row + 1) * w]);
        let (mut qn, mut qc) = (Vec::new(), Vec::new());
        for j in 0..n {
            let (oo, od, ao, ad) = (
                l.obs_offsets[j],
                l.obs_dims[j],
                l.act_offsets[j],
                l.act_dims[j],
            );
            // double Q: the online net picks, the target net values
            let pick = argmax(&qnet(&online[j], j, &next[oo..oo + od]));
            qn.push(qnet(&target[j], j, &next[oo..oo + od])[pick]);
            let a = &x[to + ao..to + ao + ad];
            let qo = qnet(&online[j], j, &x[oo..oo + od]);
            qc.push((0..ad).map(|k| qo[k] * a[k]).sum());
        }
        let y = mb.rew[row] as f64
            + cfg.algo.gamma * (1.0 - mb.done[row] as f64) * mix(&q.target, &qn, &next);
        loss += (mix(&q.online, &qc, &x[..to]) - y).powi(2) / b as f64;
    }
    let before = team(&t.algo).online.qs[2].flat_params();
    let stats = t
        .algo
        .update(0, &mb, false, &mut Pcg64::from_seed_u64(1))
        .unwrap();
    let got = stats.loss("q_loss").unwrap();
    assert!(
        (loss - got as f64).abs() <= 1e-4 * (1.0 + loss.abs()),
        "{kind}: {loss} vs {got}"
    );
    assert_ne!(
        before,
        team(&t.algo).online.qs[2].flat_params(),
        "one joint step trains every agent's Q"
    );
}

#[test]
fn qmix_joint_update_follows_its_equations() {
    joint_update_follows_its_equations("qmix");
}

#[test]
fn vdn_joint_update_sums_the_agents_qs() {
    joint_update_follows_its_equations("vdn");
}

#[test]
fn the_mixer_is_monotonic_in_every_agents_q() {
    let cfg = tiny("kind = \"qmix\"\n");
    let t = warm_trainer(&cfg);
    let mixer = team(&t.algo).target.mixer.as_ref().unwrap();
    let dev = cfg.device.device();
    let (b, n, st) = (256, 3, t.algo.layout.total_obs);
    let mut rng = Pcg64::from_seed_u64(2);
    let mut draw = |k: usize, scale: f64| -> Vec<f32> {
        (0..k).map(|_| rng.uniform(-scale, scale) as f32).collect()
    };
    let (q, s) = (draw(b * n, 5.0), draw(b * st, 2.0));
    let up = |v: Vec<f32>, c: usize| Tensor::<2>::from_data(TensorData::new(v, [b, c]), &dev);
    let base: Vec<f32> = mixer
        .forward(up(q.clone(), n), up(s.clone(), st))
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    for j in 0..n {
        let mut q2 = q.clone();
        (0..b).for_each(|r| q2[r * n + j] += 0.5);
        let more: Vec<f32> = mixer
            .forward(up(q2, n), up(s.clone(), st))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for r in 0..b {
            assert!(
                more[r] >= base[r] - 1e-5,
                "agent {j}, row {r}: {} < {}",
                more[r],
                base[r]
            );
        }
    }
}

#[test]
fn qmix_acts_epsilon_greedily_with_an_annealed_epsilon() {
    let cfg = tiny(
        "kind = \"qmix\"\n[algo.qmix]\nepsilon_start = 1.0\nepsilon_finish = 0.0\nepsilon_anneal_steps = 1000\n",
    );
    let mut algo = Learners::new(
        &cfg.algo,
        &resolved(&cfg).learners,
        warm_trainer(&cfg).algo.layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(5),
    );
    let l = algo.layout.clone();
    let obs = vec![0.5f64; l.total_obs];
    let mut out = vec![0.0f32; l.total_act];
    let greedy = |algo: &mut Learners, out: &mut Vec<f32>| {
        algo.act(&obs, true, &mut Pcg64::from_seed_u64(0), out);
        out.clone()
    };
    let g = greedy(&mut algo, &mut out);
    // the share of greedy choices as ε falls from 1 to 0 over 1000 steps
    let mut share = |algo: &mut Learners, steps: u64| {
        algo.env_steps = steps;
        let mut rng = Pcg64::from_seed_u64(steps);
        let mut same = 0;
        for _ in 0..400 {
            algo.act(&obs, false, &mut rng, &mut out);
            same += (0..l.n_agents())
                .filter(|&j| {
                    let (a, d) = (l.act_offsets[j], l.act_dims[j]);
                    out[a..a + d] == g[a..a + d]
                })
                .count();
        }
        same as f64 / (400 * l.n_agents()) as f64
    };
    let (start, half, end) = (
        share(&mut algo, 0),
        share(&mut algo, 500),
        share(&mut algo, 5000),
    );
    // ε = 1: uniform over 5 moves (1/5 greedy by chance); ε = 0.5: 0.5 + 0.5/5; ε = 0: all
    assert!((start - 0.2).abs() < 0.05, "{start}");
    assert!((half - 0.6).abs() < 0.05, "{half}");
    assert_eq!(end, 1.0);
    // every action is a one-hot
    assert!(out.iter().all(|&v| v == 0.0 || v == 1.0));
    assert_eq!(out.iter().sum::<f32>(), l.n_agents() as f32);
}

#[test]
fn the_mixer_has_finite_gradients_where_its_hidden_layer_is_large() {
    // burn's elu computes eˣ in the branch it masks out, so a large positive pre-activation
    // (eˣ = ∞) gave a NaN gradient (0·∞) and stopped EA3-QMIX at update 4459 of a real run
    use burn::optim::GradientsParams;
    let cfg = tiny("kind = \"qmix\"\n");
    let t = warm_trainer(&cfg);
    let online = &team(&t.algo).online;
    let mixer = online.mixer.as_ref().unwrap();
    let dev = cfg.device.device().autodiff();
    let (b, n, st) = (4, 3, t.algo.layout.total_obs);
    let q = Tensor::<2>::from_data(TensorData::new(vec![200.0f32; b * n], [b, n]), &dev);
    let s = Tensor::<2>::from_data(TensorData::new(vec![1.0f32; b * st], [b, st]), &dev);
    let loss = mixer.forward(q, s).mean();
    let grads = GradientsParams::from_grads(loss.backward(), online);
    let g = mixer
        .w1
        .grad_sq_norm(&grads)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap()[0];
    assert!(g.is_finite(), "{g}");
}
