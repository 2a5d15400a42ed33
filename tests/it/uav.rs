//! The UAV mobile base station scenario (`paper-spec.md` §3.2): rewards and metrics by hand on
//! hand-made states, the symmetry EA relies on, invisible PoIs, and a run with baselines.

use eamarl::env::scenario::Scenario;
use eamarl::env::scenarios::uav_mbs::{UavMbs, UavParams};
use eamarl::env::world::{ActionSign, Integrator, World};
use eamarl::rng::Pcg64;

use crate::common::{TempDir, eamarl, stderr};

/// 3 UAVs, 4 PoIs at the corners of a small square far from the origin.
fn scenario() -> (UavMbs, World) {
    let params = UavParams {
        n_pois: 4,
        ..Default::default()
    };
    let mut s = UavMbs::new(params, 25, Integrator::Original, ActionSign::Original);
    let mut w = s.make_world();
    s.reset(&mut w, &mut Pcg64::from_seed_u64(1));
    s.pois = vec![[0.5, 0.5], [0.5, -0.5], [-0.5, 0.5], [-0.5, -0.5]];
    (s, w)
}

fn place(w: &mut World, pos: [[f64; 2]; 3], vel: [[f64; 2]; 3]) {
    for i in 0..3 {
        w.entities[i].pos = pos[i];
        w.entities[i].vel = vel[i];
    }
}

/// One step's (rewards, metrics) after placing the UAVs.
fn step(s: &mut UavMbs, w: &mut World) -> (Vec<f64>, Vec<f64>) {
    s.on_step(w);
    let mut r = vec![0.0; 3];
    s.rewards(w, &mut r);
    let mut m = vec![0.0; 4];
    s.step_metrics(w, &r, &mut m);
    (r, m)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn rewards_and_metrics_match_the_definitions_by_hand() {
    // none covered: no fairness, no reward, energy of three hovering UAVs
    let (mut s, mut w) = scenario();
    place(
        &mut w,
        [[0.0, 0.0], [0.0, 0.05], [0.05, 0.0]],
        [[0.0; 2]; 3],
    );
    let (r, m) = step(&mut s, &mut w);
    assert_eq!(r, vec![0.0; 3]);
    assert_eq!(m, vec![0.0, 0.0, 0.0, 0.0]);

    // one covered: w = [1, 0, 0, 0], f = 1/4, n = 1, Σe = 1.5 → shared 1/6
    let (mut s, mut w) = scenario();
    place(&mut w, [[0.5, 0.45], [0.0, 0.0], [0.0, 0.1]], [[0.0; 2]; 3]);
    let (r, m) = step(&mut s, &mut w);
    assert!(r.iter().all(|&x| close(x, 0.25 / 1.5)), "{r:?}");
    assert!(close(m[0], 1.0) && close(m[1], 0.25), "{m:?}");
    // efficiency f · mean_k(w_k / T) / mean e = 0.25 · (1/4 / 25) / 0.5
    assert!(close(m[2], 0.25 * (0.25 / 25.0) / 0.5), "{m:?}");
    assert!(close(m[3], 0.25 / 1.5));

    // all covered, UAV 0 at top speed (e = 1) and UAV 2 outside the box (−1 for it alone):
    // f = 1, n = 4, Σe = 1 + 0.5 + 0.5 = 2 → shared 2
    let (mut s, mut w) = scenario();
    place(
        &mut w,
        [[0.5, 0.25], [-0.5, 0.0], [1.05, 0.0]],
        [[0.6, 0.8], [0.0; 2], [0.0; 2]],
    );
    s.pois = vec![[0.5, 0.5], [-0.5, 0.25], [-0.5, -0.25], [0.9, 0.1]];
    let (r, m) = step(&mut s, &mut w);
    assert!(
        close(r[0], 2.0) && close(r[1], 2.0) && close(r[2], 1.0),
        "{r:?}"
    );
    assert!(close(m[0], 4.0) && close(m[1], 1.0), "{m:?}");
    assert!(close(m[3], 5.0 / 3.0));
    // a second step with only PoI 0 covered: w = [2, 1, 1, 1], f = 25 / (4 · 7)
    place(&mut w, [[0.5, 0.5], [0.0, 0.0], [0.0, 0.1]], [[0.0; 2]; 3]);
    let (r, m) = step(&mut s, &mut w);
    let f = 25.0 / 28.0;
    assert!(close(m[1], f) && close(r[0], f * 1.0 / 1.5), "{m:?} {r:?}");
    // efficiency: mean_k(w_k/T) = 5/4/25, mean e over 2 steps · 3 UAVs = (2 + 1.5) / 6
    assert!(close(m[2], f * (5.0 / 4.0 / 25.0) / (3.5 / 6.0)), "{m:?}");
}

#[test]
fn permuting_uavs_permutes_observations_and_keeps_the_shared_reward() {
    let mut rng = Pcg64::from_seed_u64(9);
    let perms = [
        [0, 1, 2],
        [1, 0, 2],
        [2, 1, 0],
        [1, 2, 0],
        [2, 0, 1],
        [0, 2, 1],
    ];
    for case in 0..300 {
        let (mut a, mut wa) = scenario();
        let (mut b, mut wb) = scenario();
        let pois: Vec<[f64; 2]> = (0..4)
            .map(|_| [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)])
            .collect();
        a.pois = pois.clone();
        b.pois = pois;
        let pos: Vec<[f64; 2]> = (0..3)
            .map(|_| [rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2)])
            .collect();
        let vel: Vec<[f64; 2]> = (0..3)
            .map(|_| [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)])
            .collect();
        let p = perms[case % 6];
        for i in 0..3 {
            wa.entities[i].pos = pos[i];
            wa.entities[i].vel = vel[i];
            // slot i of b holds UAV p[i] of a
            wb.entities[i].pos = pos[p[i]];
            wb.entities[i].vel = vel[p[i]];
        }
        let (ra, ma) = step(&mut a, &mut wa);
        let (rb, mb) = step(&mut b, &mut wb);
        // equal up to the order of floating-point sums over UAVs
        let near = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(a, b)| (a - b).abs() < 1e-12);
        assert!(near(&ma, &mb), "metrics are symmetric: {ma:?} {mb:?}");
        let d = a.obs_dim(&wa, 0);
        let (mut oa, mut ob) = (vec![0.0; d], vec![0.0; d]);
        for i in 0..3 {
            assert!(
                (rb[i] - ra[p[i]]).abs() < 1e-12,
                "case {case}: rewards follow the UAV"
            );
            a.observation(&wa, p[i], &mut oa);
            b.observation(&wb, i, &mut ob);
            // own velocity, position, t/T equal; the others' relative positions are the same
            // set (in the order of the other slots)
            assert_eq!(oa[..4], ob[..4]);
            assert_eq!(oa[d - 1], ob[d - 1]);
            let mut others_a: Vec<[f64; 2]> =
                oa[4..d - 1].chunks(2).map(|c| [c[0], c[1]]).collect();
            let mut others_b: Vec<[f64; 2]> =
                ob[4..d - 1].chunks(2).map(|c| [c[0], c[1]]).collect();
            others_a.sort_by(|x, y| x.partial_cmp(y).unwrap());
            others_b.sort_by(|x, y| x.partial_cmp(y).unwrap());
            assert_eq!(others_a, others_b);
        }
        // the shared part is the same for every UAV inside the box
        let inside: Vec<f64> = (0..3)
            .filter(|&i| pos[i].iter().all(|c| c.abs() <= 1.0))
            .map(|i| ra[i])
            .collect();
        assert!(inside.windows(2).all(|w| w[0] == w[1]));
    }
}

#[test]
fn pois_are_in_no_observation() {
    let (mut s, mut w) = scenario();
    place(
        &mut w,
        [[0.1, 0.2], [0.3, -0.4], [-0.5, 0.6]],
        [[0.1, 0.0]; 3],
    );
    s.on_step(&mut w);
    let d = s.obs_dim(&w, 0);
    assert_eq!(d, 9, "paper-spec: 9 values for N = 3");
    let obs = |s: &UavMbs| {
        (0..3)
            .flat_map(|i| {
                let mut o = vec![0.0; d];
                s.observation(&w, i, &mut o);
                o
            })
            .collect::<Vec<f64>>()
    };
    let before = obs(&s);
    s.pois = vec![[0.9, 0.9]; 4];
    assert_eq!(before, obs(&s));
    // and the reset draws PoIs from the mixture inside [−0.95, 0.95]²
    let mut s = UavMbs::new(
        UavParams::default(),
        25,
        Integrator::Original,
        ActionSign::Original,
    );
    let mut w = s.make_world();
    let mut rng = Pcg64::from_seed_u64(3);
    for _ in 0..50 {
        s.reset(&mut w, &mut rng);
        assert_eq!(s.pois.len(), 25);
        assert!(s.pois.iter().flatten().all(|c| c.abs() <= 0.95));
    }
}

#[test]
fn a_uav_run_trains_and_evaluates_next_to_baselines() {
    let runs = TempDir::new("uav");
    let base =
        std::fs::read_to_string(crate::common::root().join("configs/uav/maddpg.toml")).unwrap();
    let text = base.replace("lr = 0.01", "lr = 0.01\nhidden = 16\nbatch_size = 32\nbuffer_capacity = 2000\nwarmup = 100\ntrain_every = 25")
        .replace("episodes = 20000", "episodes = 12\nlog_every = 4\nsave_every = 6");
    let cfg = runs.path().join("uav.toml");
    std::fs::write(&cfg, text).unwrap();
    let r = runs.path().to_str().unwrap();
    let o = eamarl(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--runs",
        r,
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let run = runs.path().join("uav-maddpg");
    let header = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(
        header.starts_with("episode,step,wall_s,coverage,fairness,efficiency,reward,"),
        "{header}"
    );
    let mut reports = Vec::new();
    for policy in ["trained", "random", "still"] {
        let o = eamarl(&[
            "eval",
            "--run",
            run.to_str().unwrap(),
            "--policy",
            policy,
            "--episodes",
            "20",
            "--json",
        ]);
        assert!(o.status.success(), "{policy}: {}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["policy"], policy);
        reports.push(v);
    }
    assert_ne!(reports[1]["metrics"], reports[2]["metrics"]);
    // a baseline needs no run: a config will do
    let o = eamarl(&[
        "eval",
        "--config",
        "configs/uav/maddpg.toml",
        "--policy",
        "random",
        "--episodes",
        "5",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = eamarl(&[
        "eval",
        "--config",
        "configs/uav/maddpg.toml",
        "--episodes",
        "5",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}
