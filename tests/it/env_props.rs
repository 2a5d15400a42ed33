//! Environment properties: determinism, and the two properties the shuffle trick relies on
//! (`paper-spec.md` §1.2), checked on the simulator itself over many random states.

use eamarl::data::augment::Groups;
use eamarl::env::Env;
use eamarl::env::scenario::Scenario;
use eamarl::env::scenarios::simple_spread::{SimpleSpread, SpreadParams, SpreadReward};
use eamarl::env::world::{ActionSign, Integrator};
use eamarl::rng::Pcg64;

use crate::common::tiny;

#[test]
fn identically_seeded_envs_agree_exactly() {
    let cfg = tiny("");
    let (mut a, mut b) = (cfg.env.make(11).unwrap(), cfg.env.make(11).unwrap());
    let mut rng = Pcg64::from_seed_u64(5);
    let mut act = vec![0.0f32; a.spec().total_act()];
    for _ in 0..300 {
        act.iter_mut().for_each(|x| *x = rng.next_f32());
        let (ra, ta) = {
            let o = a.step(&act);
            (o.rewards.to_vec(), o.truncated)
        };
        let o = b.step(&act);
        assert_eq!(ra, o.rewards);
        assert_eq!(a.observations(), o.observations);
        if ta {
            a.reset(None);
            b.reset(None);
        }
    }
    let mut c = cfg.env.make(12).unwrap();
    assert_ne!(c.reset(Some(12)).to_vec(), a.reset(Some(11)).to_vec());
}

fn spread(n: usize, reward: SpreadReward) -> SimpleSpread {
    let p = SpreadParams {
        n_agents: n,
        reward,
        local_ratio: 0.5,
        benchmark_self: true,
        ..SpreadParams::default()
    };
    SimpleSpread::new(&p, Integrator::Original, ActionSign::Original)
}

#[test]
fn terminate_on_success_ends_a_covered_episode_unless_it_is_truncated() {
    let p = SpreadParams {
        terminate_on_success: true,
        ..SpreadParams::default()
    };
    let mut env = Env::new(
        Box::new(SimpleSpread::new(&p, Integrator::Mpe2, ActionSign::Mpe2)),
        3,
        0,
    );
    let still = vec![0.0f32; env.spec().total_act()];
    let cover = |env: &mut Env, covered: bool| {
        for i in 0..3 {
            let l = env.world.entities[3 + i].pos;
            env.world.entities[i].pos = [l[0] + if covered { 0.05 } else { 0.5 }, l[1]];
            env.world.entities[i].vel = [0.0; 2];
        }
    };
    cover(&mut env, false);
    assert!(!env.step(&still).ended());
    cover(&mut env, true);
    let out = env.step(&still);
    assert!(out.terminated.iter().all(|&t| t) && !out.truncated);
    // at max_steps the same state is a truncation, as mpe2 decides
    env.reset(Some(1));
    for _ in 0..2 {
        env.step(&still);
    }
    cover(&mut env, true);
    let out = env.step(&still);
    assert!(out.truncated && out.terminated.iter().all(|&t| !t));
    // without the option nothing terminates
    let mut plain = Env::new(Box::new(spread(3, SpreadReward::Mpe2)), 25, 0);
    cover(&mut plain, true);
    assert!(!plain.step(&still).ended());
}

#[test]
fn neighbour_limited_observations_are_the_nearest_zero_padded() {
    let p = SpreadParams {
        n_agents: 3,
        num_agent_neighbors: Some(3),
        num_landmark_neighbors: Some(1),
        ..SpreadParams::default()
    };
    let env = Env::new(
        Box::new(SimpleSpread::new(&p, Integrator::Mpe2, ActionSign::Mpe2)),
        25,
        4,
    );
    // vel, pos, 1 landmark, 3 agent slots (2 others + 1 padded), 3 comm slots
    assert_eq!(env.spec().obs_dims, vec![4 + 2 + 2 * 3 + 2 * 3; 3]);
    let w = &env.world;
    let o = env.obs(0);
    let me = w.entities[0].pos;
    let nearest_l = (3..6)
        .min_by(|&a, &b| w.dist(a, 0).total_cmp(&w.dist(b, 0)))
        .unwrap();
    assert_eq!(
        o[4..6],
        [
            w.entities[nearest_l].pos[0] - me[0],
            w.entities[nearest_l].pos[1] - me[1]
        ]
    );
    let (near, far) = if w.dist(1, 0) <= w.dist(2, 0) {
        (1, 2)
    } else {
        (2, 1)
    };
    assert_eq!(
        o[6..8],
        [
            w.entities[near].pos[0] - me[0],
            w.entities[near].pos[1] - me[1]
        ]
    );
    assert_eq!(
        o[8..10],
        [
            w.entities[far].pos[0] - me[0],
            w.entities[far].pos[1] - me[1]
        ]
    );
    assert_eq!(o[10..], [0.0; 8]);
}

/// Random crowded state: agents in a small box so collisions are common.
fn random_state(env: &mut Env, rng: &mut Pcg64) {
    let n = env.world.n_agents();
    for (k, e) in env.world.entities.iter_mut().enumerate() {
        let r = if k < n { 0.4 } else { 1.0 };
        e.pos = [rng.uniform(-r, r), rng.uniform(-r, r)];
        if e.movable {
            e.vel = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
        }
    }
}

/// Move agent σ(j)'s body into slot j.
fn permute_agents(env: &mut Env, sigma: &[usize]) {
    let old: Vec<_> = env.world.entities[..sigma.len()].to_vec();
    for (j, &s) in sigma.iter().enumerate() {
        let name = env.world.entities[j].name.clone();
        env.world.entities[j] = old[s].clone();
        env.world.entities[j].name = name;
    }
}

#[test]
fn permuting_group_mates_permutes_rewards_and_reorders_observations() {
    let mut rng = Pcg64::from_seed_u64(2024);
    for reward in [
        SpreadReward::Original,
        SpreadReward::Mpe2,
        SpreadReward::Paper,
    ] {
        for n in [3usize, 4] {
            let sc = spread(n, reward);
            let mut env = Env::new(Box::new(sc.clone()), 25, 1);
            let groups = Groups::new(sc.groups(), env.spec()).unwrap();
            let perms = groups.enumerate();
            let mut collisions_seen = 0;
            for _ in 0..300 {
                random_state(&mut env, &mut rng);
                env.observe();
                let obs0: Vec<Vec<f64>> = (0..n).map(|i| env.obs(i).to_vec()).collect();
                let mut r0 = vec![0.0; n];
                sc.rewards(&env.world, &mut r0);
                collisions_seen += usize::from(
                    (0..n).any(|i| (0..n).any(|j| i != j && env.world.is_collision(i, j))),
                );
                let saved = env.world.entities.clone();
                for sigma in &perms {
                    permute_agents(&mut env, sigma);
                    env.observe();
                    let mut r1 = vec![0.0; n];
                    sc.rewards(&env.world, &mut r1);
                    for j in 0..n {
                        let (got, want) = (r1[j], r0[sigma[j]]);
                        // the original's shared sum adds the same terms in another order
                        let tol = if reward == SpreadReward::Original {
                            1e-12
                        } else {
                            0.0
                        };
                        assert!(
                            (got - want).abs() <= tol,
                            "{reward:?} σ={sigma:?} slot {j}: {got} vs {want}"
                        );
                        let (a, b) = (env.obs(j), &obs0[sigma[j]]);
                        // own velocity, position and landmarks: identical
                        assert_eq!(&a[..2 + 2 + 2 * n], &b[..2 + 2 + 2 * n]);
                        // other agents' relative positions: the same blocks, possibly reordered
                        let blocks = |o: &[f64]| {
                            let mut v: Vec<[u64; 2]> = o[4 + 2 * n..4 + 4 * n - 2]
                                .chunks(2)
                                .map(|c| [c[0].to_bits(), c[1].to_bits()])
                                .collect();
                            v.sort();
                            v
                        };
                        assert_eq!(blocks(a), blocks(b), "{reward:?} σ={sigma:?} slot {j}");
                        assert_eq!(&a[4 + 4 * n - 2..], &b[4 + 4 * n - 2..]);
                    }
                    env.world.entities = saved.clone();
                }
            }
            assert!(
                collisions_seen > 30,
                "the random states should exercise collisions"
            );
        }
    }
}
