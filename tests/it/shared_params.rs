//! Parameter sharing for MADDPG (`share_params`): one group update against its equations
//! recomputed on the host, the refusals, and what a shared run does end to end.

use eamarl::algo::shared::SharedMaddpg;
use eamarl::data::buffer::Minibatch;
use eamarl::nets::gumbel_noise;
use eamarl::rng::Pcg64;

use crate::common::tiny;
use crate::learner::{host_mlp, host_softmax, warm_trainer};

/// `x` with the one-hot of `k` among `m` appended.
fn indexed(x: &[f64], k: usize, m: usize) -> Vec<f64> {
    let mut v = x.to_vec();
    v.extend((0..m).map(|c| if c == k { 1.0 } else { 0.0 }));
    v
}

/// One update of spread's three agents sharing `share` ("all": actor and critic; "actor":
/// the actor, each agent its own critic) against the host's recomputation from the networks'
/// parameters and the same noise.
fn group_update_follows_its_equations(share: &str) {
    let mut cfg = tiny(&format!("share_params = \"{share}\"\n"));
    cfg.algo.batch_size = 8;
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
    let s: &SharedMaddpg = t.algo.agents[0].as_any().downcast_ref().unwrap();
    let all = share == "all";
    assert_eq!(s.critics.nets.len(), if all { 1 } else { 3 });
    let cw = if all { w + m } else { w };
    let p = |n: &eamarl::nets::Mlp| n.flat_params();
    let (actor, target_actor) = (p(&s.actor), p(&s.target_actor));
    let critics: Vec<Vec<f32>> = s.critics.nets.iter().map(p).collect();
    let target_critics: Vec<Vec<f32>> = s.target_critics.nets.iter().map(p).collect();
    let rng = Pcg64::from_seed_u64(11);
    let stats = t.algo.update(0, &mb, true, &mut rng.clone()).unwrap();
    let s: &SharedMaddpg = t.algo.agents[0].as_any().downcast_ref().unwrap();
    let critics_after: Vec<Vec<f32>> = s.critics.nets.iter().map(p).collect();
    assert_ne!(critics, critics_after, "the critic stepped");
    assert_ne!(actor, p(&s.actor), "the actor stepped");

    let b = mb.batch;
    let mut host_rng = rng.clone();
    let mut g_target = vec![0.0f32; b * ta];
    gumbel_noise(&mut host_rng, &mut g_target);
    let mut g_actor = vec![0.0f32; b * m * ad];
    gumbel_noise(&mut host_rng, &mut g_actor);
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
    let (mut critic_loss, mut actor_q, mut p_reg) = (0.0, 0.0, 0.0);
    for row in 0..b {
        let next = f(&mb.next_obs[row * to..(row + 1) * to]);
        let mut q_in = next.clone();
        for j in 0..3 {
            let (oo, ao) = (l.obs_offsets[j], l.act_offsets[j]);
            let logits = mu(&target_actor, j, &next[oo..oo + od]);
            let z: Vec<f64> = (0..ad)
                .map(|c| logits[c] + g_target[row * ta + ao + c] as f64)
                .collect();
            q_in.extend(host_softmax(&z));
        }
        let x = f(&mb.critic_in[row * w..(row + 1) * w]);
        let mut worst = 0.0f64;
        for k in 0..3 {
            let (r, d) = (mb.rew[row * 3 + k] as f64, mb.done[row * 3 + k] as f64);
            let y = r + cfg.algo.gamma * (1.0 - d) * q(&target_critics, k, &q_in);
            let td = q(&critics, k, &x) - y;
            worst = worst.max(td.abs());
            critic_loss += td * td / (m * b) as f64;
            // agent k's fresh action in its own slot, through the stepped critic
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
        // PER's priority of the sample: the largest |δ| of its three rows
        assert!(
            (worst - stats.td_abs[row] as f64).abs() < 1e-4 * (1.0 + worst),
            "td {row}"
        );
    }
    let actor_loss = -actor_q + cfg.algo.p_reg * p_reg;
    let close = |a: f64, b: f32| (a - b as f64).abs() <= 1e-4 * (1.0 + a.abs());
    let (got_c, got_a) = (
        stats.loss("critic_loss").unwrap(),
        stats.loss("actor_loss").unwrap(),
    );
    assert!(
        close(critic_loss, got_c),
        "{share}: {critic_loss} vs {got_c}"
    );
    assert!(close(actor_loss, got_a), "{share}: {actor_loss} vs {got_a}");
}

#[test]
fn a_shared_group_update_follows_its_equations() {
    group_update_follows_its_equations("all");
    group_update_follows_its_equations("actor");
}

#[test]
fn sharing_is_refused_where_it_cannot_apply() {
    let err = crate::common::resolve_err;
    let base = "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n[algo]\n";
    for kind in ["matd3", "masac", "ddpg"] {
        let e = err(&format!(
            "{base}kind = \"{kind}\"\nshare_params = \"all\"\n"
        ));
        assert!(e.contains("algo.share_params") && e.contains(kind), "{e}");
    }
    let e = err(&format!(
        "{base}share_params = \"all\"\nupdate_order = \"simultaneous\"\nstacked = true\n"
    ));
    assert!(e.contains("algo.stacked"), "{e}");
}
