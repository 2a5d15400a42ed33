//! Parameter sharing for MADDPG and MATD3 (`share_params`): one group update against its
//! equations recomputed on the host, MATD3's delay, the refusals, and what a shared run does
//! end to end.

use eamarl::algo::Learners;
use eamarl::algo::mlp_critic::Critics;
use eamarl::data::buffer::Minibatch;
use eamarl::nets::{gumbel_noise, normal_noise};
use eamarl::rng::Pcg64;

use crate::common::tiny;
use crate::learner::{host_mlp, host_softmax, net, record, warm_trainer};

/// `x` with the one-hot of `k` among `m` appended (a shared network's input).
pub fn indexed(x: &[f64], k: usize, m: usize) -> Vec<f64> {
    let mut v = x.to_vec();
    v.extend((0..m).map(|c| if c == k { 1.0 } else { 0.0 }));
    v
}

/// The parameters of learner 0's critics `name` ("all": one, "actor": one per agent),
/// flattened, or none where it has no such record (MADDPG's critic 2).
fn critic_params(algo: &Learners, name: &str) -> Vec<Vec<f32>> {
    let has = algo.agents[0].records().iter().any(|(n, _)| *n == name);
    if !has {
        return Vec::new();
    }
    let c: &Critics = record(algo, 0, name);
    c.nets.iter().map(|n| n.flat_params()).collect()
}

/// One update of spread's three agents, `kind` MADDPG or MATD3 (its actor due every update:
/// `policy_delay = 1`), sharing `share` ("all": actor and critic; "actor": the actor, each
/// agent its own critic) against the host's recomputation from the networks' parameters and
/// the same noise.
fn group_update_follows_its_equations(kind: &str, share: &str) {
    let mut cfg = tiny(&format!(
        "kind = \"{kind}\"\nshare_params = \"{share}\"\nmatd3.policy_delay = 1\n"
    ));
    cfg.algo.batch_size = 8;
    let td3 = kind == "matd3";
    let mut t = warm_trainer(&cfg);
    assert_eq!(t.algo.agents.len(), 1, "one learner for the group");
    assert!(t.algo.leads(0) && !t.algo.leads(1) && !t.algo.leads(2));
    assert_eq!(t.schedule.updates_per_agent(1), 0, "the group updates once");
    let l = t.algo.layout.clone();
    let (m, to, ta, w) = (3, l.total_obs, l.total_act, l.critic_width());
    let (h, ad, od) = (cfg.algo.hidden, l.act_dims[0], l.obs_dims[0]);
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(8, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather_each(&[0, 1, 2], &idx, None, &mut mb);
    for (row, &k) in idx.iter().enumerate() {
        let (_, _, rew, _, done) = t.buffer.row(k);
        assert_eq!(
            &mb.rew[row * 3..row * 3 + 3],
            rew,
            "each agent's own reward"
        );
        assert_eq!(&mb.done[row * 3..row * 3 + 3], done);
    }
    let all = share == "all";
    assert_eq!(
        critic_params(&t.algo, "critic").len(),
        if all { 1 } else { 3 }
    );
    assert_eq!(!critic_params(&t.algo, "critic2").is_empty(), td3);
    let cw = if all { w + m } else { w };
    let p = |algo: &Learners, name: &str| net(algo, 0, name).flat_params();
    let (actor, target_actor) = (p(&t.algo, "actor"), p(&t.algo, "target_actor"));
    let critics = critic_params(&t.algo, "critic");
    let target_critics = critic_params(&t.algo, "target_critic");
    // MATD3's critics 2 (MADDPG: none, and the minimum below is Q' itself)
    let critics2 = critic_params(&t.algo, "critic2");
    let target_critics2 = critic_params(&t.algo, "target_critic2");
    let rng = Pcg64::from_seed_u64(11);
    let stats = t.algo.update(0, &mb, true, &mut rng.clone()).unwrap();
    let critics_after = critic_params(&t.algo, "critic");
    assert_ne!(critics, critics_after, "the critic stepped");
    assert_ne!(actor, p(&t.algo, "actor"), "the actor stepped");
    if td3 {
        let c2 = critic_params(&t.algo, "critic2");
        assert_ne!(critics2, c2, "critics 2 stepped");
        let moved = critic_params(&t.algo, "target_critic2");
        assert_ne!(target_critics2, moved, "due: targets 2 moved");
    }

    let b = mb.batch;
    let mut host_rng = rng.clone();
    let mut g_target = vec![0.0f32; b * ta];
    gumbel_noise(&mut host_rng, &mut g_target);
    let mut g_actor = vec![0.0f32; b * m * ad];
    gumbel_noise(&mut host_rng, &mut g_actor);
    let mut eps = vec![0.0f32; if td3 { b * m * ad } else { 0 }];
    normal_noise(&mut host_rng, &mut eps);
    let s3 = &cfg.algo.matd3;
    let f = |v: &[f32]| -> Vec<f64> { v.iter().map(|&x| x as f64).collect() };
    // agent k's critic input with its index ("all"), through the shared or its own critic
    let q = |nets: &[Vec<f32>], k: usize, x: &[f64]| {
        if all {
            host_mlp(&nets[0], &[cw, h, h, 1], &indexed(x, k, m))[0]
        } else {
            host_mlp(&nets[k], &[cw, h, h, 1], x)[0]
        }
    };
    let mu = |params: &[f32], k: usize, o: &[f64]| {
        host_mlp(params, &[od + m, h, h, ad], &indexed(o, k, m))
    };
    let (mut critic_loss, mut critic2_loss, mut actor_q, mut p_reg) = (0.0, 0.0, 0.0, 0.0);
    for row in 0..b {
        let next = f(&mb.next_obs[row * to..(row + 1) * to]);
        // critic k's target input: every agent's target action, agent k's own smoothed (MATD3)
        let q_in = |k: usize| {
            let mut q_in = next.clone();
            for j in 0..3 {
                let (oo, ao) = (l.obs_offsets[j], l.act_offsets[j]);
                let logits = mu(&target_actor, j, &next[oo..oo + od]);
                let z: Vec<f64> = (0..ad)
                    .map(|c| {
                        let smooth = if td3 && j == k {
                            let e = eps[row * m * ad + k * ad + c] as f64 * s3.target_noise;
                            e.clamp(-s3.noise_clip, s3.noise_clip)
                        } else {
                            0.0
                        };
                        logits[c] + smooth + g_target[row * ta + ao + c] as f64
                    })
                    .collect();
                q_in.extend(host_softmax(&z));
            }
            q_in
        };
        let x = f(&mb.critic_in[row * w..(row + 1) * w]);
        let mut worst = 0.0f64;
        for k in 0..3 {
            let (r, d) = (mb.rew[row * 3 + k] as f64, mb.done[row * 3 + k] as f64);
            let q_in = q_in(k);
            let mut q_next = q(&target_critics, k, &q_in);
            if td3 {
                q_next = q_next.min(q(&target_critics2, k, &q_in));
            }
            let y = r + cfg.algo.gamma * (1.0 - d) * q_next;
            let td = q(&critics, k, &x) - y;
            worst = worst.max(td.abs());
            critic_loss += td * td / (m * b) as f64;
            if td3 {
                critic2_loss += (q(&critics2, k, &x) - y).powi(2) / (m * b) as f64;
            }
            // agent k's fresh action in its own slot, through the stepped critic (1)
            let (oo, ao) = (l.obs_offsets[k], l.act_offsets[k]);
            let logits = mu(&actor, k, &x[oo..oo + od]);
            p_reg += logits.iter().map(|v| v * v).sum::<f64>() / (m * b * ad) as f64;
            let z: Vec<f64> = (0..ad)
                .map(|c| logits[c] + g_actor[row * m * ad + k * ad + c] as f64)
                .collect();
            let mut xa = x.clone();
            xa[to + ao..to + ao + ad].copy_from_slice(&host_softmax(&z));
            actor_q += q(&critics_after, k, &xa) / (m * b) as f64;
        }
        // PER's priority of the sample: the largest |δ| of its three rows (critic 1's)
        assert!(
            (worst - stats.td_abs[row] as f64).abs() < 1e-4 * (1.0 + worst),
            "td {row}"
        );
    }
    let actor_loss = -actor_q + cfg.algo.p_reg * p_reg;
    let close = |a: f64, b: f32| (a - b as f64).abs() <= 1e-4 * (1.0 + a.abs());
    let got = |c: &str| stats.loss(c).unwrap();
    let (got_c, got_a) = (got("critic_loss"), got("actor_loss"));
    assert!(
        close(critic_loss, got_c),
        "{kind} {share}: {critic_loss} vs {got_c}"
    );
    assert!(
        close(actor_loss, got_a),
        "{kind} {share}: {actor_loss} vs {got_a}"
    );
    if td3 {
        let got_c2 = got("critic2_loss");
        assert!(
            close(critic2_loss, got_c2),
            "{share}: {critic2_loss} vs {got_c2}"
        );
    } else {
        assert!(stats.loss("critic2_loss").is_none());
    }
}

#[test]
fn a_shared_group_update_follows_its_equations() {
    group_update_follows_its_equations("maddpg", "all");
    group_update_follows_its_equations("maddpg", "actor");
}

#[test]
fn a_shared_matd3_group_update_follows_its_equations() {
    group_update_follows_its_equations("matd3", "all");
    group_update_follows_its_equations("matd3", "actor");
}

/// MATD3's delay counts the group's updates: with `policy_delay = 2` the first leaves the
/// actor and every target where they were, the second steps and moves them.
#[test]
fn a_shared_matd3_group_delays_its_actor_and_targets() {
    let mut cfg = tiny("kind = \"matd3\"\nshare_params = \"all\"\n");
    cfg.algo.batch_size = 8;
    assert_eq!(cfg.algo.matd3.policy_delay, 2);
    let mut t = warm_trainer(&cfg);
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(8, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather_each(&[0, 1, 2], &idx, None, &mut mb);
    let snapshot = |t: &eamarl::run::train::Trainer| {
        (
            net(&t.algo, 0, "actor").flat_params(),
            net(&t.algo, 0, "target_actor").flat_params(),
            critic_params(&t.algo, "target_critic"),
            critic_params(&t.algo, "target_critic2"),
            critic_params(&t.algo, "critic"),
        )
    };
    // two updates in a row: one of them is due (whatever the warm-up did), the other not
    let mut rng = Pcg64::from_seed_u64(11);
    let mut due = Vec::new();
    for _ in 0..2 {
        let before = snapshot(&t);
        let stats = t.algo.update(0, &mb, false, &mut rng).unwrap();
        let after = snapshot(&t);
        assert!(stats.loss("critic2_loss").is_some());
        assert_ne!(before.4, after.4, "the critic stepped");
        let stepped = stats.loss("actor_loss").is_some();
        if stepped {
            assert!(
                before.0 != after.0
                    && before.1 != after.1
                    && before.2 != after.2
                    && before.3 != after.3,
                "the actor and every target moved"
            );
        } else {
            assert_eq!(
                (&before.0, &before.1, &before.2, &before.3),
                (&after.0, &after.1, &after.2, &after.3),
                "no actor step and no target update"
            );
        }
        due.push(stepped);
    }
    due.sort();
    assert_eq!(due, [false, true], "one of two updates is due");
}

#[test]
fn sharing_is_refused_where_it_cannot_apply() {
    let err = crate::common::resolve_err;
    let base = "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n[algo]\n";
    // DDPG's critics read the agent's own columns only: no shared update (yet)
    let e = err(&format!("{base}kind = \"ddpg\"\nshare_params = \"all\"\n"));
    assert!(e.contains("algo.share_params") && e.contains("ddpg"), "{e}");
    let e = err(&format!(
        "{base}share_params = \"all\"\nupdate_order = \"simultaneous\"\nstacked = true\n"
    ));
    assert!(e.contains("algo.stacked"), "{e}");
}

/// UAV-MBS's UAVs (one homogeneous group, bounded actions) share MADDPG's, MATD3's and
/// MASAC's networks end to end: training writes the group's checkpoint files (MATD3 and MASAC
/// with their second critic, MASAC its α) and `eval --run` reloads the shared policy.
#[test]
fn uav_trains_shared_maddpg_matd3_and_masac_and_evaluates_them() {
    let runs = crate::common::TempDir::new("uav-shared");
    let r = runs.path().to_str().unwrap();
    for kind in ["maddpg", "matd3", "masac"] {
        crate::common::eamarl_ok(&[
            "train",
            "--config",
            "configs/uav/maddpg.toml",
            "--runs",
            r,
            "--name",
            kind,
            "--episodes",
            "60",
            "--set",
            &format!("algo.kind=\"{kind}\""),
            "--set",
            "algo.share_params=\"all\"",
            "--set",
            "algo.warmup=500",
            "--set",
            "train.log_every=20",
            "--quiet",
        ]);
        let ckpt = runs.path().join(kind).join("checkpoints/ep0000060");
        let mut files: Vec<String> = std::fs::read_dir(&ckpt)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.ends_with(".bpk"))
            .collect();
        files.sort();
        assert!(files.iter().all(|f| f.starts_with("group0_")), "{files:?}");
        let has = |f: &str| files.contains(&f.to_string());
        assert_eq!(has("group0_critic2.bpk"), kind != "maddpg");
        assert_eq!(has("group0_log_alpha.bpk"), kind == "masac");
        let run = runs.path().join(kind);
        let o = crate::common::eamarl_ok(&[
            "eval",
            "--run",
            run.to_str().unwrap(),
            "--episodes",
            "3",
            "--greedy",
        ]);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            out.contains("coverage") && out.contains("60 training episodes"),
            "{out}"
        );
    }
}
