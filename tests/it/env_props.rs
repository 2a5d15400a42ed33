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
    };
    SimpleSpread::new(&p, Integrator::Original, ActionSign::Original)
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
