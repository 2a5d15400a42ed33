//! QMIX and VDN: one learner for the team, its joint update against the equations recomputed
//! on the host (double-Q target through the target mixer, the team's summed reward), the
//! mixer's monotonicity, ε-greedy acting and its anneal.

use burn::tensor::{Tensor, TensorData};
use eamarl::algo::Learners;
use eamarl::algo::qmix::{Mixer, QNets};
use eamarl::data::buffer::Minibatch;
use eamarl::rng::Pcg64;

use crate::common::{resolved, tiny};
use crate::learner::{host_mlp, record, warm_trainer};

/// The team learner's online (`"q"`) or target (`"target_q"`) networks.
fn qnets<'a>(algo: &'a Learners, name: &str) -> &'a QNets {
    record(algo, 0, name)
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

/// One joint update of `kind` (qmix or vdn) against the host's loss; `shared`: the three
/// agents' one Q-network (`share_params = "all"`), each agent's rows with its one-hot index.
fn joint_update_follows_its_equations(kind: &str, shared: bool) {
    let share = if shared {
        "share_params = \"all\"\n"
    } else {
        ""
    };
    let mut cfg = tiny(&format!("kind = \"{kind}\"\n{share}"));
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
    let (q_online, q_target) = (qnets(&t.algo, "q"), qnets(&t.algo, "target_q"));
    assert_eq!(q_online.qs.len(), if shared { 1 } else { 3 });
    // each agent's Q-network: the group's one, or its own
    let net: Vec<usize> = if shared { vec![0; 3] } else { vec![0, 1, 2] };
    let online: Vec<Vec<f32>> = q_online.qs.iter().map(|m| m.flat_params()).collect();
    let target: Vec<Vec<f32>> = q_target.qs.iter().map(|m| m.flat_params()).collect();
    let b = mb.batch;
    let w = l.critic_width();
    let f = |v: &[f32]| -> Vec<f64> { v.iter().map(|&x| x as f64).collect() };
    // a shared network reads the agent's observation, then its one-hot index among the 3
    let qnet = |p: &[f32], j: usize, o: &[f64]| {
        if shared {
            let mut x = o.to_vec();
            x.extend((0..n).map(|k| if k == j { 1.0 } else { 0.0 }));
            host_mlp(p, &[l.obs_dims[j] + n, h, h, l.act_dims[j]], &x)
        } else {
            host_mlp(p, &[l.obs_dims[j], h, h, l.act_dims[j]], o)
        }
    };
    let mix = |nets: &eamarl::algo::qmix::QNets, qs: &[f64], s: &[f64]| match &nets.mixer {
        Some(m) => host_mix(m, qs, s, he, me),
        None => qs.iter().sum(),
    };
    assert_eq!(q_online.mixer.is_some(), kind == "qmix");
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
            let pick = argmax(&qnet(&online[net[j]], j, &next[oo..oo + od]));
            qn.push(qnet(&target[net[j]], j, &next[oo..oo + od])[pick]);
            let a = &x[to + ao..to + ao + ad];
            let qo = qnet(&online[net[j]], j, &x[oo..oo + od]);
            qc.push((0..ad).map(|k| qo[k] * a[k]).sum());
        }
        let y = mb.rew[row] as f64
            + cfg.algo.gamma * (1.0 - mb.done[row] as f64) * mix(q_target, &qn, &next);
        loss += (mix(q_online, &qc, &x[..to]) - y).powi(2) / b as f64;
    }
    let before = qnets(&t.algo, "q").qs[net[2]].flat_params();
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
        qnets(&t.algo, "q").qs[net[2]].flat_params(),
        "one joint step trains every agent's Q"
    );
}

#[test]
fn a_shared_q_network_follows_the_equations_with_one_hot_indices() {
    joint_update_follows_its_equations("qmix", true);
    joint_update_follows_its_equations("vdn", true);
}

#[test]
fn a_shared_q_network_tells_the_agents_apart_by_their_index() {
    // the same observation for every agent: their greedy choices may differ, and each is the
    // argmax of the shared network on that observation with the agent's own one-hot index
    let cfg = tiny("kind = \"qmix\"\nshare_params = \"actor\"\n");
    let algo = warm_trainer(&cfg).algo;
    let q = qnets(&algo, "q");
    let l = algo.layout.clone();
    // one network for the group, reading the agent's index after its observation
    assert_eq!(q.qs.len(), 1);
    assert_eq!(q.qs[0].widths()[0], l.obs_dims[0] + 3);
    let h = cfg.algo.hidden;
    let p = q.qs[0].flat_params();
    let o: Vec<f64> = (0..l.obs_dims[0])
        .map(|k| (k as f64 * 0.37).sin())
        .collect();
    let mut obs = Vec::new();
    for _ in 0..3 {
        obs.extend(&o);
    }
    let mut act = vec![0.0f32; l.total_act];
    algo.act(&obs, true, 0, &mut Pcg64::from_seed_u64(0), &mut act);
    let mut picks = Vec::new();
    for j in 0..3 {
        let mut x = o.clone();
        x.extend((0..3).map(|k| if k == j { 1.0 } else { 0.0 }));
        let want = argmax(&host_mlp(&p, &[l.obs_dims[0] + 3, h, h, l.act_dims[0]], &x));
        let got = &act[l.act_offsets[j]..l.act_offsets[j] + l.act_dims[j]];
        assert_eq!(got.iter().position(|&v| v == 1.0), Some(want), "agent {j}");
        picks.push(want);
    }
    eprintln!("greedy picks on one observation: {picks:?}");
}

#[test]
fn share_params_is_refused_where_it_cannot_apply() {
    let err = crate::common::resolve_err;
    let base = "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n[algo]\n";
    // a learner without a shared update: one line naming the key
    let e = err(&format!("{base}kind = \"ddpg\"\nshare_params = \"all\"\n"));
    assert!(e.contains("algo.share_params") && e.contains("ddpg"), "{e}");
    // not a value it takes
    let e = err(&format!("{base}kind = \"qmix\"\nshare_params = true\n"));
    assert!(e.contains("share_params") && e.contains("\"all\""), "{e}");
    // a team with no two interchangeable agents: nothing to share (simple's one agent)
    let e = err(
        "name = \"s\"\n[env]\nscenario = \"simple\"\n[algo]\nkind = \"qmix\"\nshare_params = \"all\"\n",
    );
    assert!(
        e.contains("algo.share_params") && e.contains("nothing to share"),
        "{e}"
    );
}

#[test]
fn qmix_joint_update_follows_its_equations() {
    joint_update_follows_its_equations("qmix", false);
}

#[test]
fn vdn_joint_update_sums_the_agents_qs() {
    joint_update_follows_its_equations("vdn", false);
}

#[test]
fn the_mixer_is_monotonic_in_every_agents_q() {
    let cfg = tiny("kind = \"qmix\"\n");
    let t = warm_trainer(&cfg);
    let mixer = qnets(&t.algo, "target_q").mixer.as_ref().unwrap();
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

/// The share of agents' choices, over 400 exploring acts at `steps` on a fixed observation,
/// that are the greedy one, and the last action taken.
pub fn greedy_share(algo: &Learners, steps: u64) -> (f64, Vec<f32>) {
    let l = &algo.layout;
    let obs = vec![0.5f64; l.total_obs];
    let mut g = vec![0.0f32; l.total_act];
    algo.act(&obs, true, 0, &mut Pcg64::from_seed_u64(0), &mut g);
    let mut out = g.clone();
    let mut rng = Pcg64::from_seed_u64(steps);
    let mut same = 0;
    for _ in 0..400 {
        algo.act(&obs, false, steps, &mut rng, &mut out);
        same += (0..l.n_agents())
            .filter(|&j| {
                let (a, d) = (l.act_offsets[j], l.act_dims[j]);
                out[a..a + d] == g[a..a + d]
            })
            .count();
    }
    (same as f64 / (400 * l.n_agents()) as f64, out)
}

#[test]
fn qmix_acts_epsilon_greedily_with_an_annealed_epsilon() {
    let cfg = tiny(
        "kind = \"qmix\"\n[algo.qmix]\nepsilon_start = 1.0\nepsilon_finish = 0.0\nepsilon_anneal_steps = 1000\n",
    );
    let algo = Learners::new(
        &cfg.algo,
        &resolved(&cfg).learners,
        warm_trainer(&cfg).algo.layout.clone(),
        &cfg.device.device(),
        &mut Pcg64::from_seed_u64(5),
    );
    let l = algo.layout.clone();
    let share = |algo: &Learners, steps: u64| greedy_share(algo, steps).0;
    let (start, half, end) = (share(&algo, 0), share(&algo, 500), share(&algo, 5000));
    // ε = 1: uniform over 5 moves (1/5 greedy by chance); ε = 0.5: 0.5 + 0.5/5; ε = 0: all
    assert!((start - 0.2).abs() < 0.05, "{start}");
    assert!((half - 0.6).abs() < 0.05, "{half}");
    assert_eq!(end, 1.0);
    // every action is a one-hot
    let out = greedy_share(&algo, 5000).1;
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
    let online = qnets(&t.algo, "q");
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

#[test]
fn a_checkpoint_resumes_only_under_its_own_sharing() {
    use crate::common::{TempDir, resume, stderr, train_smoke_for};
    let runs = TempDir::new("share-resume");
    let r = runs.path().to_str().unwrap();
    let set = [
        "--name",
        "s",
        "--set",
        "algo.kind=\"qmix\"",
        "--set",
        "algo.share_params=\"all\"",
    ];
    train_smoke_for(r, "20", &set);
    let dir = runs.path().join("s");
    let cfg = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(cfg.contains("share_params = \"all\""), "{cfg}");
    std::fs::write(
        dir.join("config.toml"),
        cfg.replace("share_params = \"all\"", "share_params = false"),
    )
    .unwrap();
    let o = resume(&dir, Some("40"));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("algo.share_params = all in the checkpoint, false here"),
        "{}",
        stderr(&o)
    );
    std::fs::write(dir.join("config.toml"), cfg).unwrap();
    let o = resume(&dir, Some("40"));
    assert!(o.status.success(), "{}", stderr(&o));
}
