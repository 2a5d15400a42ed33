//! The particle world: the only physics engine, shared by every scenario.
//!
//! Exactly `mpe-spec.md` §1: f64 state, the reference order of floating-point operations,
//! numpy-exact softplus contact forces, both integrators and both continuous-action sign
//! conventions.

use crate::env::npexp::{Dot, Exp};
use serde::{Deserialize, Serialize};

/// Integration time step.
pub const DT: f64 = 0.1;
/// Velocity damping: `v ← v · (1 − DAMPING)`.
pub const DAMPING: f64 = 0.25;
/// Contact spring constant.
pub const CONTACT_FORCE: f64 = 100.0;
/// Softplus margin `k` of the contact force.
pub const CONTACT_MARGIN: f64 = 1e-3;
/// Force scale when an agent sets no `accel`.
pub const DEFAULT_SENSITIVITY: f64 = 5.0;

/// Order of the integration sub-steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// openai MPE: damp → force → clamp → move.
    Original,
    /// MPE2 / PettingZoo ≥ 1.23: move (old velocity) → damp → force → clamp.
    Mpe2,
}

/// Sign convention of a continuous (soft) movement action `[a0, a1, a2, a3, a4]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ActionSign {
    /// openai MPE: `u = (a1 − a2, a3 − a4)`.
    Original,
    /// MPE2 / PettingZoo ≥ 1.24.3: `u = (a2 − a1, a4 − a3)`.
    Mpe2,
}

/// A body in the world: an agent or a landmark.
#[derive(Clone, Debug, PartialEq)]
pub struct Entity {
    pub name: String,
    /// Radius.
    pub size: f64,
    pub movable: bool,
    pub collide: bool,
    pub mass: f64,
    pub max_speed: Option<f64>,
    /// Force scale of the action (`None` = [`DEFAULT_SENSITIVITY`]).
    pub accel: Option<f64>,
    pub pos: [f64; 2],
    pub vel: [f64; 2],
}

impl Entity {
    /// An immovable landmark with the MPE defaults.
    pub fn landmark(name: impl Into<String>, size: f64, collide: bool) -> Self {
        Self {
            name: name.into(),
            size,
            movable: false,
            collide,
            mass: 1.0,
            max_speed: None,
            accel: None,
            pos: [0.0; 2],
            vel: [0.0; 2],
        }
    }

    /// A movable agent body with the MPE defaults.
    pub fn agent(name: impl Into<String>, size: f64) -> Self {
        Self {
            movable: true,
            collide: true,
            ..Self::landmark(name, size, true)
        }
    }
}

/// Per-agent controls and communication.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentComm {
    pub silent: bool,
    /// Communication state `c` (length `dim_c`).
    pub c: Vec<f64>,
    /// Physical action force (after sensitivity), set by [`World::set_action`].
    pub u: [f64; 2],
    /// Communication action, set by [`World::set_action`].
    pub ac: Vec<f64>,
}

/// A scalar an action vector can be made of. The reference MADDPG feeds float32 actions, so
/// `a_i − a_j` happens in float32 and is widened afterwards (`mpe-spec.md` §1.4).
pub trait ActionScalar: Copy {
    /// `a − b` in the scalar's own precision, widened to f64.
    fn diff(a: Self, b: Self) -> f64;
    fn widen(self) -> f64;
}

impl ActionScalar for f64 {
    #[inline]
    fn diff(a: Self, b: Self) -> f64 {
        a - b
    }
    #[inline]
    fn widen(self) -> f64 {
        self
    }
}

impl ActionScalar for f32 {
    #[inline]
    fn diff(a: Self, b: Self) -> f64 {
        (a - b) as f64
    }
    #[inline]
    fn widen(self) -> f64 {
        self as f64
    }
}

/// The particle world. Entities are the agents (in world order) followed by the landmarks.
#[derive(Clone, Debug)]
pub struct World {
    pub entities: Vec<Entity>,
    pub agents: Vec<AgentComm>,
    pub dim_c: usize,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// The `exp` of the boundary penalty ([`Exp::Libm`] unless an env says otherwise: see
    /// `env::npexp`).
    pub exp: Exp,
    /// How `np.linalg.norm` sums (simple_formation's, simple_line's and collect_treasure's
    /// distances): [`Dot::Fused`] unless an env says otherwise.
    pub dot: Dot,
    /// Scratch: the force on each entity during a step (`None` = no force).
    force: Vec<Option<[f64; 2]>>,
}

/// `‖d‖` as the reference computes it: square x, square y, add, square root.
#[inline]
pub fn norm(d: [f64; 2]) -> f64 {
    (d[0] * d[0] + d[1] * d[1]).sqrt()
}

/// `a − b`, componentwise.
#[inline]
pub fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// `numpy.logaddexp(0, x)` evaluated as numpy does.
#[inline]
pub fn softplus(x: f64) -> f64 {
    if x == 0.0 {
        std::f64::consts::LN_2
    } else if x < 0.0 {
        0.0 + x.exp().ln_1p()
    } else {
        x + (-x).exp().ln_1p()
    }
}

impl World {
    /// A world of `agents.len()` agents followed by `landmarks`.
    pub fn new(
        agents: Vec<(Entity, bool)>,
        landmarks: Vec<Entity>,
        dim_c: usize,
        integrator: Integrator,
        action_sign: ActionSign,
    ) -> Self {
        let comm = agents
            .iter()
            .map(|(_, silent)| AgentComm {
                silent: *silent,
                c: vec![0.0; dim_c],
                u: [0.0; 2],
                ac: vec![0.0; dim_c],
            })
            .collect();
        let mut entities: Vec<Entity> = agents.into_iter().map(|(e, _)| e).collect();
        entities.extend(landmarks);
        let n = entities.len();
        Self {
            entities,
            agents: comm,
            dim_c,
            exp: Exp::Libm,
            dot: Dot::Fused,
            integrator,
            action_sign,
            force: vec![None; n],
        }
    }

    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }

    /// The agent bodies.
    pub fn agent_bodies(&self) -> &[Entity] {
        &self.entities[..self.agents.len()]
    }

    /// The landmarks, in `world.landmarks` order.
    pub fn landmarks(&self) -> &[Entity] {
        &self.entities[self.agents.len()..]
    }

    /// Movement entries of an agent's action vector (5 if movable, else 0).
    pub fn move_dim(&self, agent: usize) -> usize {
        if self.entities[agent].movable { 5 } else { 0 }
    }

    /// The soft-categorical segments of an agent's action vector (`mpe-spec.md` §7.3):
    /// movement `[5]` when movable, then comm `[dim_c]` when not silent (world_comm's
    /// leader: `[5, 4]`).
    pub fn action_segments(&self, agent: usize) -> Vec<usize> {
        let comm = if self.agents[agent].silent {
            0
        } else {
            self.dim_c
        };
        [self.move_dim(agent), comm]
            .into_iter()
            .filter(|&d| d > 0)
            .collect()
    }

    /// Length of an agent's action vector: movement entries plus comm entries when not silent.
    pub fn action_dim(&self, agent: usize) -> usize {
        self.move_dim(agent)
            + if self.agents[agent].silent {
                0
            } else {
                self.dim_c
            }
    }

    /// Map a soft action vector to `u` (force, sensitivity applied) and the comm action
    /// (`mpe-spec.md` §2.1–§2.2, continuous path).
    pub fn set_action<S: ActionScalar>(&mut self, agent: usize, a: &[S]) {
        let body = &self.entities[agent];
        let mut u = [0.0; 2];
        let mut rest = a;
        if body.movable {
            let (dx, dy) = match self.action_sign {
                ActionSign::Original => (S::diff(a[1], a[2]), S::diff(a[3], a[4])),
                ActionSign::Mpe2 => (S::diff(a[2], a[1]), S::diff(a[4], a[3])),
            };
            let s = body.accel.unwrap_or(DEFAULT_SENSITIVITY);
            u = [(0.0 + dx) * s, (0.0 + dy) * s];
            rest = &a[5..];
        }
        let comm = &mut self.agents[agent];
        comm.u = u;
        if comm.silent {
            comm.ac.iter_mut().for_each(|x| *x = 0.0);
        } else {
            for (dst, src) in comm.ac.iter_mut().zip(rest) {
                *dst = src.widen();
            }
        }
    }

    /// One world step (`mpe-spec.md` §1.3).
    pub fn step(&mut self) {
        let n_agents = self.agents.len();
        let n = self.entities.len();
        // 2. action forces
        for (i, f) in self.force.iter_mut().enumerate() {
            *f = if i < n_agents && self.entities[i].movable {
                let u = self.agents[i].u;
                Some([u[0] + 0.0, u[1] + 0.0])
            } else {
                None
            };
        }
        // 3. contact forces, unordered pairs in lexicographic order
        for a in 0..n {
            if !self.entities[a].collide {
                continue;
            }
            for b in (a + 1)..n {
                let (ea, eb) = (&self.entities[a], &self.entities[b]);
                if !eb.collide {
                    continue;
                }
                let d = sub(ea.pos, eb.pos);
                let dist = norm(d);
                let dist_min = ea.size + eb.size;
                let pen = softplus(-(dist - dist_min) / CONTACT_MARGIN) * CONTACT_MARGIN;
                let f = [
                    CONTACT_FORCE * d[0] / dist * pen,
                    CONTACT_FORCE * d[1] / dist * pen,
                ];
                if ea.movable {
                    let old = self.force[a].unwrap_or([0.0; 2]);
                    self.force[a] = Some([f[0] + old[0], f[1] + old[1]]);
                }
                if eb.movable {
                    let old = self.force[b].unwrap_or([0.0; 2]);
                    self.force[b] = Some([-f[0] + old[0], -f[1] + old[1]]);
                }
            }
        }
        // 4. integrate
        let mpe2 = self.integrator == Integrator::Mpe2;
        for (e, force) in self.entities.iter_mut().zip(&self.force) {
            if !e.movable {
                continue;
            }
            if mpe2 {
                e.pos = [e.pos[0] + e.vel[0] * DT, e.pos[1] + e.vel[1] * DT];
            }
            e.vel = [e.vel[0] * (1.0 - DAMPING), e.vel[1] * (1.0 - DAMPING)];
            if let Some(f) = force {
                e.vel = [
                    e.vel[0] + (f[0] / e.mass) * DT,
                    e.vel[1] + (f[1] / e.mass) * DT,
                ];
            }
            if let Some(max) = e.max_speed {
                let s = norm(e.vel);
                if s > max {
                    let s = norm(e.vel);
                    e.vel = [e.vel[0] / s * max, e.vel[1] / s * max];
                }
            }
            if !mpe2 {
                e.pos = [e.pos[0] + e.vel[0] * DT, e.pos[1] + e.vel[1] * DT];
            }
        }
        // 5. communication state
        for comm in &mut self.agents {
            if comm.silent {
                comm.c.iter_mut().for_each(|x| *x = 0.0);
            } else {
                for (c, a) in comm.c.iter_mut().zip(&comm.ac) {
                    *c = a + 0.0;
                }
            }
        }
    }

    /// `‖pos1 − pos2‖ < size1 + size2` (strict).
    #[inline]
    pub fn is_collision(&self, a: usize, b: usize) -> bool {
        let (ea, eb) = (&self.entities[a], &self.entities[b]);
        norm(sub(ea.pos, eb.pos)) < ea.size + eb.size
    }

    /// Distance between two entities.
    #[inline]
    pub fn dist(&self, a: usize, b: usize) -> f64 {
        norm(sub(self.entities[a].pos, self.entities[b].pos))
    }

    /// Put every entity at rest with zero communication.
    pub fn zero_motion(&mut self) {
        for e in &mut self.entities {
            e.vel = [0.0; 2];
        }
        for comm in &mut self.agents {
            comm.c.iter_mut().for_each(|x| *x = 0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softplus_matches_its_branches() {
        assert_eq!(softplus(0.0), std::f64::consts::LN_2);
        assert_eq!(softplus(-800.0), 0.0);
        assert_eq!(softplus(800.0), 800.0);
        assert!((softplus(1.0) - (1.0f64.exp() + 1.0).ln()).abs() < 1e-15);
    }

    #[test]
    fn f32_actions_subtract_in_f32() {
        let a = [0.0f32, 0.1, 0.3, 0.0, 0.0];
        let want = ((0.1f32 - 0.3f32) as f64 + 0.0) * 5.0;
        let mut w = World::new(
            vec![(Entity::agent("a", 0.1), true)],
            vec![],
            2,
            Integrator::Original,
            ActionSign::Original,
        );
        w.set_action(0, &a);
        assert_eq!(w.agents[0].u[0], want);
    }
}
