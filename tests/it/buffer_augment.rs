//! Replay buffer, the shuffle trick's permutations and gather, and the PER sum tree.

use std::collections::HashMap;

use eamarl::config::RunConfig;
use eamarl::data::augment::{Groups, PermutationMode, sample_slots};
use eamarl::data::buffer::{Layout, Minibatch, ReplayBuffer};
use eamarl::data::per::{PerConfig, Prioritized, SumTree};
use eamarl::rng::Pcg64;

use crate::common::tiny;

/// Chi-square statistic of observed counts against a uniform expectation.
fn chi_square(counts: &[usize]) -> f64 {
    let total: usize = counts.iter().sum();
    let e = total as f64 / counts.len() as f64;
    counts.iter().map(|&c| (c as f64 - e).powi(2) / e).sum()
}

fn spread_layout() -> (Layout, eamarl::env::EnvSpec) {
    let env = tiny("").env.make(0).unwrap();
    (Layout::new(env.spec()), env.spec().clone())
}

/// Push transition number `t`: every value encodes t and its position.
fn push_numbered(buf: &mut ReplayBuffer, t: usize) {
    let l = buf.layout().clone();
    let obs: Vec<f64> = (0..l.total_obs).map(|k| (t * 1000 + k) as f64).collect();
    let next: Vec<f64> = (0..l.total_obs).map(|k| -((t * 1000 + k) as f64)).collect();
    let act: Vec<f32> = (0..l.total_act).map(|k| (t * 100 + k) as f32).collect();
    let rew: Vec<f64> = (0..l.n_agents()).map(|i| (t * 10 + i) as f64).collect();
    // per-agent terminations: agent i terminated in transition t when (t + i) % 3 == 0
    let done: Vec<bool> = (0..l.n_agents()).map(|i| (t + i) % 3 == 0).collect();
    buf.push(&obs, &act, &rew, &next, &done);
}

#[test]
fn buffer_wraps_around_and_keeps_the_newest() {
    let (l, _) = spread_layout();
    let mut buf = ReplayBuffer::new(l, 5);
    for t in 0..8 {
        push_numbered(&mut buf, t);
    }
    assert_eq!(buf.len(), 5);
    // slots 0..3 were overwritten by transitions 5, 6, 7; slots 3, 4 still hold 3, 4
    for (slot, t) in [(0, 5), (1, 6), (2, 7), (3, 3), (4, 4)] {
        let (obs, act, rew, next, done) = buf.row(slot);
        assert_eq!(obs[0], (t * 1000) as f32);
        assert_eq!(next[1], -((t * 1000 + 1) as f32));
        assert_eq!(act[2], (t * 100 + 2) as f32);
        assert_eq!(rew[1], (t * 10 + 1) as f32);
        let expected: Vec<f32> = (0..3)
            .map(|i| f32::from(u8::from((t + i) % 3 == 0)))
            .collect();
        assert_eq!(done, &expected[..]);
    }
}

#[test]
fn sampling_is_uniform_over_the_filled_part() {
    let (l, _) = spread_layout();
    let mut buf = ReplayBuffer::new(l, 20);
    for t in 0..10 {
        push_numbered(&mut buf, t);
    }
    let mut rng = Pcg64::from_seed_u64(9);
    let mut counts = [0usize; 10];
    let mut idx = Vec::new();
    for _ in 0..100 {
        buf.sample_indices(1000, &mut rng, &mut idx);
        for &k in &idx {
            counts[k] += 1; // panics if a never-filled slot were drawn
        }
    }
    // 9 degrees of freedom: P(χ² > 27.88) = 0.001
    assert!(chi_square(&counts) < 27.88, "{counts:?}");
}

#[test]
fn feasible_permutations_are_group_preserving_and_uniform() {
    let (_, spec) = spread_layout();
    let g = Groups::new(spec.groups.clone(), &spec).unwrap();
    assert_eq!(g.n_permutations(), 6);
    let all = g.enumerate();
    assert_eq!(all.len(), 6);
    assert_eq!(all[0], vec![0, 1, 2]);
    let mut rng = Pcg64::from_seed_u64(1);
    let mut counts: HashMap<Vec<usize>, usize> = HashMap::new();
    let mut s = vec![0; 3];
    for _ in 0..50_000 {
        g.sample(&mut rng, false, &mut s);
        *counts.entry(s.clone()).or_default() += 1;
    }
    assert!(!counts.contains_key(&vec![0, 1, 2]), "identity drawn");
    assert_eq!(counts.len(), 5);
    let c: Vec<usize> = counts.values().copied().collect();
    assert!(chi_square(&c) < 18.47, "{counts:?}"); // 4 dof, p = 0.001

    // world_comm: {leader}, {3 adversaries}, {2 prey} → 1!·3!·2! = 12
    let text = "name = \"w\"\n[env]\nscenario = \"simple_world_comm\"\n";
    let wc = RunConfig::from_toml(text, "w.toml")
        .unwrap()
        .env
        .make(0)
        .unwrap();
    let g = Groups::new(wc.spec().groups.clone(), wc.spec()).unwrap();
    assert_eq!(g.n_permutations(), 12);
    let mut counts: HashMap<Vec<usize>, usize> = HashMap::new();
    let mut s = vec![0; 6];
    for _ in 0..55_000 {
        g.sample(&mut rng, false, &mut s);
        for grp in g.groups() {
            for &j in grp {
                assert!(grp.contains(&s[j]), "σ={s:?} leaves group {grp:?}");
            }
        }
        *counts.entry(s.clone()).or_default() += 1;
    }
    assert_eq!(counts.len(), 11);
    let c: Vec<usize> = counts.values().copied().collect();
    assert!(chi_square(&c) < 29.59, "{counts:?}"); // 10 dof, p = 0.001
    // with the identity allowed, all 12 appear
    let mut seen = std::collections::HashSet::new();
    for _ in 0..5000 {
        g.sample(&mut rng, true, &mut s);
        seen.insert(s.clone());
    }
    assert_eq!(seen.len(), 12);
}

#[test]
fn inhomogeneous_or_broken_groups_are_rejected() {
    let text = "name = \"w\"\n[env]\nscenario = \"simple_world_comm\"\n";
    let wc = RunConfig::from_toml(text, "w.toml")
        .unwrap()
        .env
        .make(0)
        .unwrap();
    let spec = wc.spec();
    // the leader has 9 action entries, the others 5
    assert!(
        Groups::new(vec![vec![0, 1], vec![2, 3], vec![4, 5]], spec)
            .unwrap_err()
            .contains("not homogeneous")
    );
    // adversaries and prey see different observation lengths
    assert!(
        Groups::new(vec![vec![0], vec![1, 2, 3, 4], vec![5]], spec)
            .unwrap_err()
            .contains("not homogeneous")
    );
    assert!(
        Groups::new(vec![vec![0], vec![1, 2, 3]], spec)
            .unwrap_err()
            .contains("no group")
    );
    assert!(Groups::new(vec![vec![0, 0]], spec).is_err());
    let bad = format!("{text}[algo.ea]\ntimes = 3\ngroups = [[0, 1], [2, 3], [4, 5]]\n");
    let e = RunConfig::from_toml(&bad, "w.toml")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("w.toml: algo.ea.groups:"), "{e}");
}

#[test]
fn a_permuted_gather_equals_the_minibatch_built_by_hand() {
    let (l, spec) = spread_layout();
    let mut buf = ReplayBuffer::new(l.clone(), 50);
    for t in 0..50 {
        push_numbered(&mut buf, t);
    }
    let g = Groups::new(spec.groups.clone(), &spec).unwrap();
    let mut rng = Pcg64::from_seed_u64(4);
    let mut idx = Vec::new();
    buf.sample_indices(64, &mut rng, &mut idx);
    for mode in [PermutationMode::PerSample, PermutationMode::PerBatch] {
        let mut slots = Vec::new();
        sample_slots(&g, mode, false, idx.len(), &mut rng, &mut slots);
        for agent in 0..3 {
            let mut mb = Minibatch::default();
            buf.gather(agent, &idx, Some(&slots), &mut mb);
            let w = l.critic_width();
            for (b, &k) in idx.iter().enumerate() {
                let (obs, act, rew, next, done) = buf.row(k);
                let s = &slots[b * 3..b * 3 + 3];
                let mut want = Vec::new();
                for &a in s {
                    want.extend_from_slice(&obs[a * 18..(a + 1) * 18]);
                }
                for &a in s {
                    want.extend_from_slice(&act[a * 5..(a + 1) * 5]);
                }
                assert_eq!(&mb.critic_in[b * w..(b + 1) * w], &want[..]);
                let mut want_next = Vec::new();
                for &a in s {
                    want_next.extend_from_slice(&next[a * 18..(a + 1) * 18]);
                }
                assert_eq!(&mb.next_obs[b * 54..(b + 1) * 54], &want_next[..]);
                assert_eq!(mb.rew[b], rew[s[agent]]);
                assert_eq!(mb.done[b], done[s[agent]]);
            }
            if mode == PermutationMode::PerBatch {
                assert!(slots.chunks(3).all(|c| c == &slots[..3]));
            }
        }
    }
    // without slots the gather is the identity
    let mut mb = Minibatch::default();
    buf.gather(1, &idx, None, &mut mb);
    let (obs, _, rew, _, _) = buf.row(idx[0]);
    assert_eq!(&mb.critic_in[..54], obs);
    assert_eq!(mb.rew[0], rew[1]);
}

#[test]
fn sum_tree_totals_updates_and_proportional_sampling() {
    let mut t = SumTree::new(5);
    for (k, p) in [1.0, 2.0, 3.0, 4.0, 0.0].into_iter().enumerate() {
        t.set(k, p);
    }
    assert_eq!(t.total(), 10.0);
    t.set(1, 5.0);
    assert_eq!(t.total(), 13.0);
    assert_eq!(t.find(0.5), 0);
    assert_eq!(t.find(1.0), 1);
    assert_eq!(t.find(5.99), 1);
    assert_eq!(t.find(6.0), 2);
    assert_eq!(t.find(12.99), 3);
    // proportional frequencies through the stratified sampler
    let cfg = PerConfig {
        enabled: true,
        alpha: 1.0,
        ..Default::default()
    };
    let mut per = Prioritized::new(vec![cfg], 4);
    for k in 0..4 {
        per.on_push(k);
    }
    per.update(0, &[0, 1, 2, 3], &[1.0, 2.0, 3.0, 4.0]);
    let mut rng = Pcg64::from_seed_u64(8);
    let (mut idx, mut w) = (Vec::new(), Vec::new());
    let mut counts = [0usize; 4];
    for _ in 0..2000 {
        per.sample(0, 10, 4, 1.0, &mut rng, &mut idx, &mut w);
        for (&k, &wk) in idx.iter().zip(&w) {
            counts[k] += 1;
            assert!(wk > 0.0 && wk <= 1.0);
        }
        // with β = 1, w_k ∝ 1/P(k), normalised by the batch maximum (the least likely slot)
        let max_k = idx.iter().copied().min().unwrap();
        for (&k, &wk) in idx.iter().zip(&w) {
            let expect = (max_k as f64 + 1.0 + 1e-6) / (k as f64 + 1.0 + 1e-6);
            assert!(
                (wk as f64 - expect).abs() < 1e-5,
                "k={k} w={wk} expect {expect}"
            );
        }
    }
    let total: usize = counts.iter().sum();
    for (k, &c) in counts.iter().enumerate() {
        let expect = (k as f64 + 1.0) / 10.0;
        assert!(
            (c as f64 / total as f64 - expect).abs() < 0.01,
            "{counts:?}"
        );
    }
    // new transitions enter at the maximum priority seen so far
    per.on_push(0);
    assert!((per.tree(0).get(0) - (4.0 + 1e-6)).abs() < 1e-9);
}
