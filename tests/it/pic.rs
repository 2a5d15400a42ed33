//! PIC, the permutation-invariant critic (`critic = "pic"`), and the team critic
//! (`team_critic`): a group update against its equations recomputed on the host, Q's
//! invariance to the order of interchangeable agents, resume and threads bit for bit, the
//! refusals, and PIC's many-agent spread.

use burn::nn::Linear;
use burn::tensor::Tensor;
use eamarl::algo::Learners;
use eamarl::algo::critic::Critic;
use eamarl::algo::pic::{PicCritics, PicNet};
use eamarl::data::buffer::Minibatch;
use eamarl::nets::{gumbel_noise, upload};
use eamarl::rng::Pcg64;

use crate::common::{TempDir, metrics_without_wall, resolve_err, resume, tiny, train_smoke_named};
use crate::learner::{host_mlp, host_softmax, net, record, warm_trainer};
use crate::shared_params::indexed;

/// A layer's weight (`[in, out]`, row-major) and bias.
fn layer(l: &Linear) -> (Vec<f64>, Vec<f64>, usize, usize) {
    let [fi, fo] = l.weight.dims();
    let f = |t: Tensor<1>| -> Vec<f64> {
        let v: Vec<f32> = t.into_data().try_to_vec().unwrap();
        v.into_iter().map(f64::from).collect()
    };
    let w = f(l.weight.val().reshape([fi * fo]));
    let b = l.bias.as_ref().map_or(vec![0.0; fo], |b| f(b.val()));
    (w, b, fi, fo)
}

fn affine(x: &[f64], (w, b, fi, fo): &(Vec<f64>, Vec<f64>, usize, usize)) -> Vec<f64> {
    (0..*fo)
        .map(|o| b[o] + (0..*fi).map(|i| x[i] * w[i * fo + o]).sum::<f64>())
        .collect()
}

/// PIC's Q on the host, from its module doc's equations: the nodes' features (observation,
/// action, self flag, as the critic lays them out), max pooling over every node (one team).
fn host_pic(net: &PicNet, nodes: &[Vec<f64>]) -> f64 {
    let n = nodes.len() as f64;
    let relu = |v: f64| v.max(0.0);
    let mut h = nodes.to_vec();
    for (w, u) in net.neighbours.iter().zip(&net.own) {
        let (w, u) = (layer(w), layer(u));
        let f: Vec<Vec<f64>> = h.iter().map(|x| affine(x, &w)).collect();
        let own: Vec<Vec<f64>> = h.iter().map(|x| affine(x, &u)).collect();
        let width = w.3;
        h = (0..h.len())
            .map(|i| {
                (0..width)
                    .map(|c| {
                        let others: f64 = (0..h.len()).filter(|&j| j != i).map(|j| f[j][c]).sum();
                        (relu(others / n) + relu(own[i][c])) / n
                    })
                    .collect()
            })
            .collect();
    }
    let width = h[0].len();
    let pooled: Vec<f64> = (0..width)
        .map(|c| h.iter().map(|x| x[c]).fold(f64::NEG_INFINITY, f64::max))
        .collect();
    affine(&pooled, &layer(&net.head))[0]
}

/// One group update of spread's three agents sharing their networks with PIC's critic (or,
/// `mlp`, the team MLP critic), `team` one critic value for the group, recomputed on the host:
/// every member's target action, y_k = r_k + γ(1 − d_k)·Q'(o', a'), the critic's loss over the
/// m·b rows, the actor's loss through the stepped critic (a team critic: every member's fresh
/// action at once; else member k's in its own slot, node k marked), |δ| per sample.
fn group_update_follows_its_equations(critic: &str, team: bool) {
    let mut cfg = tiny(&format!(
        "share_params = \"all\"\ncritic = \"{critic}\"\nteam_critic = {team}\n"
    ));
    cfg.algo.batch_size = 8;
    let mut t = warm_trainer(&cfg);
    assert_eq!(t.algo.agents.len(), 1, "one learner for the group");
    let l = t.algo.layout.clone();
    let (m, to, ta, w) = (3, l.total_obs, l.total_act, l.critic_width());
    let (h, ad, od) = (cfg.algo.hidden, l.act_dims[0], l.obs_dims[0]);
    let mut idx = Vec::new();
    t.buffer
        .sample_indices(8, &mut Pcg64::from_seed_u64(4), &mut idx);
    let mut mb = Minibatch::default();
    t.buffer.gather_each(&[0, 1, 2], &idx, None, &mut mb);
    let p = |algo: &Learners, name: &str| net(algo, 0, name).flat_params();
    let (actor, target_actor) = (p(&t.algo, "actor"), p(&t.algo, "target_actor"));
    // the critics as they are before the update (the target) and after it (the actor's)
    let pic_net = |algo: &Learners, name: &str| {
        (critic == "pic").then(|| record::<PicCritics>(algo, 0, name).nets[0].clone())
    };
    let target_pic = pic_net(&t.algo, "target_critic");
    let target_mlp = (critic == "mlp").then(|| p(&t.algo, "target_critic"));
    let before_pic = pic_net(&t.algo, "critic");
    let before_mlp = (critic == "mlp").then(|| p(&t.algo, "critic"));
    let rng = Pcg64::from_seed_u64(11);
    let stats = t.algo.update(0, &mb, true, &mut rng.clone()).unwrap();
    let after_pic = pic_net(&t.algo, "critic");
    let after_mlp = (critic == "mlp").then(|| p(&t.algo, "critic"));

    let b = mb.batch;
    let mut host_rng = rng.clone();
    let mut g_target = vec![0.0f32; b * ta];
    gumbel_noise(&mut host_rng, &mut g_target);
    let mut g_actor = vec![0.0f32; b * m * ad];
    gumbel_noise(&mut host_rng, &mut g_actor);
    let f = |v: &[f32]| -> Vec<f64> { v.iter().map(|&x| x as f64).collect() };
    let mu = |params: &[f32], k: usize, o: &[f64]| {
        host_mlp(params, &[od + m, h, h, ad], &indexed(o, k, m))
    };
    // Q of the joint row `x` (`obs | act`): PIC on its nodes (member k's flagged unless team),
    // or the team MLP on the row
    let q = |which: usize, x: &[f64], k: usize| -> f64 {
        match critic {
            "pic" => {
                let pic = [&target_pic, &before_pic, &after_pic][which]
                    .as_ref()
                    .unwrap();
                let nodes: Vec<Vec<f64>> = (0..m)
                    .map(|j| {
                        let (oo, ao) = (l.obs_offsets[j], to + l.act_offsets[j]);
                        let mut node = x[oo..oo + od].to_vec();
                        node.extend(&x[ao..ao + ad]);
                        if !team {
                            node.push(if j == k { 1.0 } else { 0.0 });
                        }
                        node
                    })
                    .collect();
                host_pic(pic, &nodes)
            }
            _ => {
                let mlp = [&target_mlp, &before_mlp, &after_mlp][which]
                    .as_ref()
                    .unwrap();
                host_mlp(mlp, &[w, h, h, 1], x)[0]
            }
        }
    };
    let (mut critic_loss, mut actor_q, mut p_reg) = (0.0, 0.0, 0.0);
    for row in 0..b {
        let next = f(&mb.next_obs[row * to..(row + 1) * to]);
        let mut q_in = next.clone();
        for j in 0..m {
            let (oo, ao) = (l.obs_offsets[j], l.act_offsets[j]);
            let logits = mu(&target_actor, j, &next[oo..oo + od]);
            let z: Vec<f64> = (0..ad)
                .map(|c| logits[c] + g_target[row * ta + ao + c] as f64)
                .collect();
            q_in.extend(host_softmax(&z));
        }
        let x = f(&mb.critic_in[row * w..(row + 1) * w]);
        // every member's fresh action
        let mut fresh = Vec::new();
        for k in 0..m {
            let (oo, _) = (l.obs_offsets[k], l.act_offsets[k]);
            let logits = mu(&actor, k, &x[oo..oo + od]);
            p_reg += logits.iter().map(|v| v * v).sum::<f64>() / (m * b * ad) as f64;
            let z: Vec<f64> = (0..ad)
                .map(|c| logits[c] + g_actor[row * m * ad + k * ad + c] as f64)
                .collect();
            fresh.push(host_softmax(&z));
        }
        let mut all_fresh = x.clone();
        for (k, a) in fresh.iter().enumerate() {
            let ao = to + l.act_offsets[k];
            all_fresh[ao..ao + ad].copy_from_slice(a);
        }
        let mut worst = 0.0f64;
        for k in 0..m {
            let (r, d) = (mb.rew[row * m + k] as f64, mb.done[row * m + k] as f64);
            let y = r + cfg.algo.gamma * (1.0 - d) * q(0, &q_in, k);
            let td = q(1, &x, k) - y;
            worst = worst.max(td.abs());
            critic_loss += td * td / (m * b) as f64;
            if team {
                actor_q += q(2, &all_fresh, k) / (m * b) as f64;
            } else {
                let mut xa = x.clone();
                let ao = to + l.act_offsets[k];
                xa[ao..ao + ad].copy_from_slice(&fresh[k]);
                actor_q += q(2, &xa, k) / (m * b) as f64;
            }
        }
        assert!(
            (worst - stats.td_abs[row] as f64).abs() < 1e-4 * (1.0 + worst),
            "{critic} team {team}: td {row}"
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
        "{critic} team {team}: {critic_loss} vs {got_c}"
    );
    assert!(
        close(actor_loss, got_a),
        "{critic} team {team}: {actor_loss} vs {got_a}"
    );
}

#[test]
fn a_pic_group_update_follows_its_equations() {
    group_update_follows_its_equations("pic", true);
    group_update_follows_its_equations("pic", false);
}

#[test]
fn a_team_mlp_critic_update_follows_its_equations() {
    group_update_follows_its_equations("mlp", true);
}

/// The joint rows `x` (`[b, obs | act]`) with agents `a` and `c` swapped (their observation
/// and action blocks).
fn swapped(x: &[f32], b: usize, l: &eamarl::data::buffer::Layout, a: usize, c: usize) -> Vec<f32> {
    let w = l.critic_width();
    let mut out = x.to_vec();
    for r in 0..b {
        let row = &x[r * w..(r + 1) * w];
        let dst = &mut out[r * w..(r + 1) * w];
        for (from, to) in [(a, c), (c, a)] {
            let (of, ot, od) = (l.obs_offsets[from], l.obs_offsets[to], l.obs_dims[from]);
            dst[ot..ot + od].copy_from_slice(&row[of..of + od]);
            let (af, at, ad) = (
                l.total_obs + l.act_offsets[from],
                l.total_obs + l.act_offsets[to],
                l.act_dims[from],
            );
            dst[at..at + ad].copy_from_slice(&row[af..af + ad]);
        }
    }
    out
}

/// Q of every member on rows `x`, on the host.
fn q_of(c: &PicCritics, x: &[f32], b: usize, w: usize) -> Vec<f32> {
    let dev = eamarl::config::DeviceKind::Ndarray.device().autodiff();
    let x = Tensor::from_inner(upload(x.to_vec(), b, w, &dev.clone().inner()));
    c.replay(&x).inner().into_data().try_to_vec().unwrap()
}

#[test]
fn pic_is_invariant_to_the_order_of_interchangeable_agents() {
    // a member's Q_k (its node marked) does not change when two other agents swap places, and
    // its Q follows it when it swaps with one; a team critic's Q does not change at all. Not
    // bit for bit: the neighbours' sum adds the same values in another order
    let close = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= 1e-6 * (1.0 + x.abs()))
    };
    for pool in ["max", "mean"] {
        let cfg = tiny(&format!(
            "share_params = \"all\"\ncritic = \"pic\"\n[algo.pic]\npool = \"{pool}\"\n"
        ));
        let t = warm_trainer(&cfg);
        let l = t.algo.layout.clone();
        let (b, w) = (16, l.critic_width());
        let mut rng = Pcg64::from_seed_u64(9);
        let x: Vec<f32> = (0..b * w).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        let pic: &PicCritics = record(&t.algo, 0, "critic");
        let q = q_of(pic, &x, b, w);
        let q12 = q_of(pic, &swapped(&x, b, &l, 1, 2), b, w);
        let block = |q: &[f32], k: usize| q[k * b..(k + 1) * b].to_vec();
        assert!(
            close(&block(&q, 0), &block(&q12, 0)),
            "{pool}: Q_0 with 1 ↔ 2"
        );
        assert!(
            close(&block(&q, 1), &block(&q12, 2)),
            "{pool}: Q_1 follows agent 1"
        );
        assert_ne!(
            block(&q, 0),
            block(&q, 1),
            "{pool}: the marked node matters"
        );
        let q01 = q_of(pic, &swapped(&x, b, &l, 0, 1), b, w);
        assert!(
            !close(&block(&q, 0), &block(&q01, 0)),
            "{pool}: Q_0 with 0 ↔ 1"
        );

        let cfg = tiny(&format!(
            "share_params = \"all\"\ncritic = \"pic\"\nteam_critic = true\n[algo.pic]\npool = \"{pool}\"\n"
        ));
        let t = warm_trainer(&cfg);
        let team: &PicCritics = record(&t.algo, 0, "critic");
        let q = q_of(team, &x, b, w);
        for (a, c) in [(0, 1), (1, 2), (0, 2)] {
            assert!(
                close(&q, &q_of(team, &swapped(&x, b, &l, a, c), b, w)),
                "{pool}: team {a} ↔ {c}"
            );
        }
        assert!(
            close(&block(&q, 0), &block(&q, 2)),
            "one value for the group"
        );
    }
}

#[test]
fn pic_on_teams_and_groups_is_invariant_within_each_group() {
    // world_comm: a leader, three followers, two prey; a prey's PIC critic has the predators'
    // nodes as its opponents' set and every group's embedding: swapping two followers leaves
    // its Q as it is, swapping itself with the other prey does not
    let text = "name = \"w\"\nseed = 2\n[env]\nscenario = \"simple_world_comm\"\n[algo]\nhidden = 16\n\
                batch_size = 32\nbuffer_capacity = 1000\nwarmup = 100\ntrain_every = 25\ncritic = \"pic\"\n\
                [train]\nepisodes = 8\nlog_every = 4\nsave_every = 4\n";
    let cfg = eamarl::config::RunConfig::from_toml(text, "w.toml").unwrap();
    let t = warm_trainer(&cfg);
    let l = t.algo.layout.clone();
    let (b, w) = (8, l.critic_width());
    let mut rng = Pcg64::from_seed_u64(5);
    let x: Vec<f32> = (0..b * w).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
    let close = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= 1e-6 * (1.0 + x.abs()))
    };
    // learner of agent 4 (a prey): its own Q, its node marked
    let k = t.algo.owner[4];
    let prey: &PicCritics = record(&t.algo, k, "critic");
    assert!(prey.nets[0].embedding.is_some(), "three groups: embeddings");
    let q = q_of(prey, &x, b, w);
    assert!(
        close(&q, &q_of(prey, &swapped(&x, b, &l, 1, 2), b, w)),
        "followers 1 ↔ 2"
    );
    assert!(
        close(&q, &q_of(prey, &swapped(&x, b, &l, 2, 3), b, w)),
        "followers 2 ↔ 3"
    );
    // its own node is marked: trading places with the other prey is another state
    assert!(
        !close(&q, &q_of(prey, &swapped(&x, b, &l, 4, 5), b, w)),
        "prey 4 ↔ 5"
    );
}

#[test]
fn pic_runs_resume_and_run_on_two_threads_as_they_run_straight() {
    let runs = TempDir::new("pic");
    let r = runs.path().to_str().unwrap();
    let sets = [
        "algo.critic=\"pic\"",
        "algo.share_params=\"all\"",
        "algo.ea.times=1",
        "algo.lr_decay_episodes=40",
        "train.save_every=20",
    ];
    let pic = |name: &str, episodes: &str, extra: &[&str]| {
        train_smoke_named(r, name, episodes, &sets, extra);
    };
    let metrics = |name: &str| metrics_without_wall(&runs.path().join(name));
    pic("straight", "40", &[]);
    pic("halves", "20", &[]);
    let o = resume(&runs.path().join("halves"), Some("40"));
    assert!(o.status.success(), "{}", crate::common::stderr(&o));
    assert_eq!(metrics("straight"), metrics("halves"), "resumed");
    assert_eq!(metrics("straight").len(), 5, "a header and four rows");
    // per-agent PIC critics (unshared) under the simultaneous order: T = 1 and T = 2
    let per_agent = |name: &str, threads: &str| {
        let sets = ["algo.critic=\"pic\"", "algo.update_order=\"simultaneous\""];
        train_smoke_named(r, name, "30", &sets, &["--threads", threads]);
    };
    per_agent("t1", "1");
    per_agent("t2", "2");
    assert_eq!(metrics("t1"), metrics("t2"), "two threads");
}

#[test]
fn critic_kinds_are_refused_where_they_cannot_apply() {
    let base = "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n[algo]\n";
    for (algo, key, needle) in [
        (
            "kind = \"ddpg\"\ncritic = \"pic\"",
            "algo.critic",
            "ddpg is given no centralised critic",
        ),
        (
            "kind = \"qmix\"\ncritic = \"pic\"",
            "algo.critic",
            "qmix is given no centralised critic",
        ),
        (
            "team_critic = true",
            "algo.team_critic",
            "share_params = \"all\"",
        ),
        ("critic = \"gnn\"", "algo.critic", "unknown variant"),
        ("[algo.pic]\nlayers = 0", "algo.pic.layers", "outside 1..=8"),
        (
            "lr_decay_episodes = 0",
            "algo.lr_decay_episodes",
            "at least 1",
        ),
    ] {
        let e = resolve_err(&format!("{base}{algo}\n"));
        assert!(e.contains(key) && e.contains(needle), "{algo}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

#[test]
fn the_many_agent_spread_is_pics_world() {
    // spawn range, landmark spacing, the team reward, no comm columns: PIC's simple_spread_n15
    let cfg =
        eamarl::config::RunConfig::load(&crate::common::root().join("configs/many/n15_pic.toml"))
            .unwrap();
    let run = cfg.resolve("n15_pic.toml").unwrap();
    // velocity, position, the nearest 6 landmarks, the nearest 5 agents: 4 + 12 + 10
    assert_eq!(run.spec.obs_dims, vec![26; 15]);
    let mut env = run.make_env(7).unwrap();
    let mut rng = Pcg64::from_seed_u64(1);
    for episode in 0..3 {
        let obs = env.reset(Some(episode)).unwrap().to_vec();
        // every agent's own position within the spawn range; the landmarks it sees at least
        // 0.675 apart (two of them, relative to the agent: their difference is absolute)
        for i in 0..15 {
            let o = &obs[i * 26..(i + 1) * 26];
            assert!(o[2].abs() <= 2.2 && o[3].abs() <= 2.2, "{o:?}");
            for (a, c) in [(0, 1), (1, 2), (0, 5)] {
                let (la, lc) = (&o[4 + 2 * a..6 + 2 * a], &o[4 + 2 * c..6 + 2 * c]);
                let d = ((la[0] - lc[0]).powi(2) + (la[1] - lc[1]).powi(2)).sqrt();
                assert!(d >= 0.675 - 1e-9, "landmarks {a}, {c}: {d}");
            }
            // nearest first
            let dist = |k: usize| (o[4 + 2 * k].powi(2) + o[5 + 2 * k].powi(2)).sqrt();
            assert!((0..5).all(|k| dist(k) <= dist(k + 1)));
        }
        let actions: Vec<f32> = (0..15 * 5).map(|_| rng.uniform(0.0, 1.0) as f32).collect();
        let out = env.step(&actions).unwrap();
        // one team reward for every agent
        assert!(out.rewards.iter().all(|&r| r == out.rewards[0]));
        assert!(out.rewards[0] < 0.0);
    }
}
