//! UAV mobile base station (`uav_mbs`, `paper-spec.md` §3.2; this project's definition, since
//! the paper's code is private).
//!
//! N UAVs (size 0.05, not colliding, silent, sensitivity 5, max speed 1) fly over [−1, 1]² and
//! cover points of interest (PoIs) within `r_cov`. The PoIs are drawn at every reset from a
//! latent mixture of isotropic Gaussians and are in no observation: the UAVs must learn where
//! they tend to be. Each step, PoI k's covered-time count w_k grows when some UAV covers it;
//! Jain's fairness f = (Σ w)² / (L · Σ w²) rewards covering all PoIs alike, and the energy
//! e_i = 0.5 + 0.5 · min(‖v_i‖ / max_speed, 1) penalises flying. UAV i's reward is the shared
//! f_t · n_t / Σ_j e_j (n_t = PoIs covered now), minus 1 while it is outside [−1, 1]².

use serde::{Deserialize, Serialize};

use crate::env::scenario::{
    Agg, Common, Overlay, Scenario, ScenarioParams, check_counts, place_uniform, put_rel, put2,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

/// UAV radius.
const UAV_SIZE: f64 = 0.05;
/// Force scale of a UAV's action.
const UAV_ACCEL: f64 = 5.0;
/// Top speed of a UAV (at most 0.1 per step).
const UAV_MAX_SPEED: f64 = 1.0;
/// Energy of a hovering UAV; flying at top speed adds as much again.
const HOVER_ENERGY: f64 = 0.5;
/// PoIs are clipped to this box.
const POI_BOUND: f64 = 0.95;
/// Penalty per step for a UAV outside [−1, 1]².
const OUTSIDE_PENALTY: f64 = 1.0;

/// The scenario's parameters, exactly as `[env.uav_mbs]` in a config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UavParams {
    /// UAVs (N).
    pub n_uavs: usize,
    /// PoIs drawn at each reset (L).
    pub n_pois: usize,
    /// Centres of the latent Gaussian mixture (equal weights).
    pub centres: Vec<[f64; 2]>,
    /// Standard deviation of every mixture component.
    pub sigma: f64,
    /// Coverage radius.
    pub r_cov: f64,
}

impl Default for UavParams {
    fn default() -> Self {
        Self {
            n_uavs: 3,
            n_pois: 25,
            centres: vec![[-0.5, 0.5], [0.5, 0.4], [0.0, -0.5]],
            sigma: 0.15,
            r_cov: 0.3,
        }
    }
}

impl ScenarioParams for UavParams {
    const NAME: &'static str = "uav_mbs";

    fn check(&self) -> Result<(), (String, String)> {
        check_counts(&[
            ("n_uavs", self.n_uavs, 1..=16),
            ("n_pois", self.n_pois, 1..=10_000),
        ])?;
        if self.centres.is_empty() || self.centres.iter().flatten().any(|c| !c.is_finite()) {
            return Err((
                "centres".into(),
                "needs at least one centre of finite coordinates".into(),
            ));
        }
        if !(self.sigma >= 0.0 && self.sigma.is_finite()) {
            return Err((
                "sigma".into(),
                format!("{} must be a non-negative number", self.sigma),
            ));
        }
        if !(self.r_cov > 0.0 && self.r_cov.is_finite()) {
            return Err((
                "r_cov".into(),
                format!("{} must be a positive number", self.r_cov),
            ));
        }
        Ok(())
    }

    /// The paper's physics: the original MPE's integrator and action signs.
    const PYTHON_PHYSICS: (Integrator, ActionSign) = (Integrator::Original, ActionSign::Original);

    /// `eamarl.uav_mbs`'s arguments: `[env.uav_mbs]`'s keys (and `max_cycles`, the episode
    /// length, which is not a parameter).
    fn from_python(kwargs: &serde_json::Value) -> Option<Result<Self, (String, String)>> {
        let mut params = kwargs.clone();
        if let Some(m) = params.as_object_mut() {
            m.remove("max_cycles");
        }
        Some(serde_json::from_value(params).map_err(|e| ("kwargs".into(), e.to_string())))
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(UavMbs::new(
            self.clone(),
            c.max_steps,
            c.integrator,
            c.action_sign,
        ))
    }
}

/// The scenario with its per-episode state (PoIs, coverage counts, energy so far).
#[derive(Clone, Debug)]
pub struct UavMbs {
    pub params: UavParams,
    /// Steps per episode (T), for the `t/T` observation and the efficiency metric.
    pub max_steps: usize,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// PoI positions of this episode.
    pub pois: Vec<[f64; 2]>,
    /// w_k: steps in which PoI k was covered so far.
    pub covered_steps: Vec<f64>,
    /// Whether PoI k is covered now.
    pub covered_now: Vec<bool>,
    /// Σ over the episode's steps and UAVs of e_i.
    pub energy_sum: f64,
    /// Steps taken in this episode.
    pub t: usize,
}

impl UavMbs {
    pub fn new(
        params: UavParams,
        max_steps: usize,
        integrator: Integrator,
        action_sign: ActionSign,
    ) -> Self {
        let l = params.n_pois;
        Self {
            params,
            max_steps,
            integrator,
            action_sign,
            pois: vec![[0.0; 2]; l],
            covered_steps: vec![0.0; l],
            covered_now: vec![false; l],
            energy_sum: 0.0,
            t: 0,
        }
    }

    /// Jain's fairness of the covered-time counts (0 when nothing was covered yet).
    pub fn fairness(&self) -> f64 {
        let s: f64 = self.covered_steps.iter().sum();
        let s2: f64 = self.covered_steps.iter().map(|w| w * w).sum();
        if s2 == 0.0 {
            0.0
        } else {
            s * s / (self.params.n_pois as f64 * s2)
        }
    }

    /// PoIs covered now (n_t).
    pub fn n_covered(&self) -> usize {
        self.covered_now.iter().filter(|&&c| c).count()
    }

    /// e_i of UAV `i` in the current state.
    pub fn energy(world: &World, i: usize) -> f64 {
        let v = world.entities[i].vel;
        let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
        HOVER_ENERGY + (1.0 - HOVER_ENERGY) * (speed / UAV_MAX_SPEED).min(1.0)
    }

    /// Recompute which PoIs some UAV covers now.
    fn update_coverage(&mut self, world: &World) {
        let r = self.params.r_cov;
        for (k, p) in self.pois.iter().enumerate() {
            self.covered_now[k] = world.agent_bodies().iter().any(|u| {
                let d = [u.pos[0] - p[0], u.pos[1] - p[1]];
                (d[0] * d[0] + d[1] * d[1]).sqrt() <= r
            });
        }
    }

    /// The shared reward term f_t · n_t / Σ_j e_j.
    fn shared_reward(&self, world: &World) -> f64 {
        let e: f64 = (0..self.params.n_uavs)
            .map(|i| Self::energy(world, i))
            .sum();
        self.fairness() * self.n_covered() as f64 / e
    }
}

/// A standard normal draw (Box–Muller on two uniform doubles; 1 − u keeps the log finite).
fn normal(rng: &mut Pcg64) -> f64 {
    let u1 = 1.0 - rng.next_double();
    let u2 = rng.next_double();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl Scenario for UavMbs {
    fn name(&self) -> &'static str {
        "uav_mbs"
    }

    fn overlay(&self) -> Overlay {
        Overlay {
            points: self
                .pois
                .iter()
                .copied()
                .zip(self.covered_now.iter().copied())
                .collect(),
            agent_radius: Some(self.params.r_cov),
        }
    }

    fn make_world(&self) -> World {
        let agents = (0..self.params.n_uavs)
            .map(|i| {
                let uav = Entity {
                    collide: false,
                    accel: Some(UAV_ACCEL),
                    max_speed: Some(UAV_MAX_SPEED),
                    ..Entity::agent(format!("uav_{i}"), UAV_SIZE)
                };
                (uav, true)
            })
            .collect();
        World::new(agents, Vec::new(), 2, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        (0..self.params.n_uavs)
            .map(|i| format!("uav_{i}"))
            .collect()
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![(0..self.params.n_uavs).collect()]
    }

    /// UAVs uniform in [−1, 1]², then each PoI: a mixture component (uniform), then its x and
    /// y offsets (σ·N(0, 1)), clipped to [−0.95, 0.95]².
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        place_uniform(world, 0..self.params.n_uavs, -1.0, 1.0, rng);
        world.zero_motion();
        let (c, s) = (&self.params.centres, self.params.sigma);
        for p in self.pois.iter_mut() {
            let k = rng.below(c.len() as u64) as usize;
            let x = c[k][0] + s * normal(rng);
            let y = c[k][1] + s * normal(rng);
            *p = [
                x.clamp(-POI_BOUND, POI_BOUND),
                y.clamp(-POI_BOUND, POI_BOUND),
            ];
        }
        self.covered_steps.iter_mut().for_each(|w| *w = 0.0);
        self.covered_now.iter_mut().for_each(|c| *c = false);
        self.energy_sum = 0.0;
        self.t = 0;
    }

    /// Coverage counts and energy of the step just taken.
    fn on_step(&mut self, world: &mut World) {
        self.t += 1;
        self.update_coverage(world);
        for (w, &c) in self.covered_steps.iter_mut().zip(&self.covered_now) {
            *w += f64::from(u8::from(c));
        }
        self.energy_sum += (0..self.params.n_uavs)
            .map(|i| Self::energy(world, i))
            .sum::<f64>();
    }

    fn obs_dim(&self, _world: &World, _agent: usize) -> usize {
        2 + 2 + 2 * (self.params.n_uavs - 1) + 1
    }

    /// Own velocity, own position, the other UAVs relative to it, t/T. No PoI.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let mut rest = put2(out, me.vel);
        rest = put2(rest, me.pos);
        for (o, other) in world.agent_bodies().iter().enumerate() {
            if o != agent {
                rest = put_rel(rest, me.pos, other.pos);
            }
        }
        rest[0] = self.t as f64 / self.max_steps.max(1) as f64;
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let shared = self.shared_reward(world);
        for (i, r) in out.iter_mut().enumerate() {
            let p = world.entities[i].pos;
            let outside = p[0].abs() > 1.0 || p[1].abs() > 1.0;
            *r = shared - if outside { OUTSIDE_PENALTY } else { 0.0 };
        }
    }

    /// `[coverage n_t, fairness f_t, shared reward]`.
    fn benchmark(&self, world: &World, _agent: usize) -> Vec<f64> {
        vec![
            self.n_covered() as f64,
            self.fairness(),
            self.shared_reward(world),
        ]
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[
            ("coverage", Agg::Mean),
            ("fairness", Agg::Last),
            ("efficiency", Agg::Last),
            ("reward", Agg::Sum),
        ]
    }

    /// coverage: n_t; fairness: f_t (the episode keeps the last, f_T); efficiency:
    /// f_t · mean_k(w_k / T) / mean_{steps, UAVs}(e) so far (the episode keeps the last);
    /// reward: the mean over UAVs of r_i (summed over the episode: a UAV's return).
    fn step_metrics(&self, _world: &World, rewards: &[f64], out: &mut [f64]) {
        let l = self.params.n_pois as f64;
        let n = self.params.n_uavs as f64;
        let f = self.fairness();
        let mean_cover = self.covered_steps.iter().sum::<f64>() / l / self.max_steps.max(1) as f64;
        let mean_energy = self.energy_sum / (n * self.t.max(1) as f64);
        out[0] = self.n_covered() as f64;
        out[1] = f;
        out[2] = f * mean_cover / mean_energy;
        out[3] = rewards.iter().sum::<f64>() / rewards.len() as f64;
    }
}
