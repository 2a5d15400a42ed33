//! [`Learners`]: every agent's learner and what they share — acting, the update's one upload
//! (minibatch and random noise, staged in order), the other agents' offered next actions, soft
//! target updates, checkpoint files, and running a slot's updates one after another or as
//! parallel tasks.

use std::path::{Path, PathBuf};

use burn::tensor::{Device, Tensor};

use crate::algo::learner::{
    Acting, AgentLearner, NewAgent, NonFinite, Offer, Profile, Update, UpdateInputs, UpdateStats,
};
use crate::algo::settings::{AlgoConfig, Learner, RewardNorm, TargetUpdate};
use crate::data::buffer::{Layout, Minibatch};
use crate::nets::{Blocks, Noise, fill_noise, normal_noise, upload};
use crate::rng::Pcg64;

/// The staged updates of one slot of an interval ([`Learners::stage`], then
/// [`Learners::update_slot`]): one update of one agent under the reference order, update k of
/// every agent under the simultaneous order. Its buffers are kept from slot to slot.
#[derive(Default)]
pub struct Slot {
    staged: Vec<Staged>,
    /// One upload's host buffer per staged update.
    hosts: Vec<Vec<f32>>,
}

/// One staged update.
struct Staged {
    agent: usize,
    batch: usize,
    /// Reward (and done) columns: 1, or a shared group's agents.
    rew_cols: usize,
    /// Actor noise columns per sample.
    actor_cols: usize,
    /// Columns of the learner's extra noise per sample.
    extra: usize,
    want_td: bool,
    weighted: bool,
}

/// Every agent's learner, and what they share.
pub struct Learners {
    pub cfg: AlgoConfig,
    pub layout: Layout,
    /// Plain device (targets, acting).
    pub device: Device,
    /// Autodiff device (online networks).
    pub train_device: Device,
    /// The learners in order of their first agent: one per agent, or one for a whole team
    /// when its kind is a team learner (with per-agent learners only, learner i is agent i's).
    pub agents: Vec<Box<dyn AgentLearner>>,
    /// Per agent: the index of its learner in `agents`.
    pub owner: Vec<usize>,
    /// Per learner: the agents it learns for, in agent order (the first one updates).
    pub members: Vec<Vec<usize>>,
    /// Per learner: it learns from its agents' summed reward (a team learner), else from each
    /// agent's own (one agent, or a group sharing networks).
    pub joint: Vec<bool>,
    /// Per learner: its checkpoint files' prefix (`agent{i}`, a team learner `team_{name}`, a
    /// group sharing networks `group{i}`, i its first agent).
    prefixes: Vec<String>,
    /// Per learner: its Adam learning rate.
    pub lrs: Vec<f64>,
    /// Per learner: updates done (checkpointed: MATD3's policy delay counts them).
    pub steps: Vec<u64>,
    /// Per learner: the running moments of its minibatches' rewards (checkpointed; read under
    /// `reward_norm = "running"`).
    pub reward_moments: Vec<RewardMoments>,
    /// Time per phase of the updates, when measuring (`eamarl bench --profile`).
    pub profile: Option<Profile>,
    /// Run the agents' updates of a slot as parallel tasks on the current rayon pool
    /// (`threads > 1` under the simultaneous order): the same results as one after another.
    pub parallel: bool,
    /// Per learner: the one-thread pool its parallel task runs in (made on first use).
    task_pools: Vec<rayon::ThreadPool>,
}

impl Learners {
    /// Fresh learners for every agent, each drawing its networks from `rng` in agent order.
    pub fn new(
        cfg: &AlgoConfig,
        learners: &[Learner],
        layout: Layout,
        device: &Device,
        rng: &mut Pcg64,
    ) -> Self {
        let device = device.clone().inner();
        let train_device = device.clone().autodiff();
        let n = layout.n_agents();
        // a team learner takes every agent of its team; a learner sharing its networks every
        // agent of its homogeneous group (`share_params`); any other one agent
        let (mut owner, mut members, mut prefixes) = (vec![0; n], Vec::<Vec<usize>>::new(), vec![]);
        let mut joint = Vec::new();
        for i in 0..n {
            let l = &learners[i];
            let team = l.kind.capabilities().team;
            let group = |i: usize| {
                let l = &learners[i];
                let shares = !team && l.share.actor() && l.kind.capabilities().shares;
                shares
                    .then(|| l.shared.iter().position(|g| g.contains(&i)))
                    .flatten()
            };
            let joined = (0..i).find(|&j| {
                learners[j].team == l.team
                    && (team || group(i).is_some_and(|g| group(j) == Some(g)))
            });
            match joined {
                Some(j) => owner[i] = owner[j],
                None => {
                    owner[i] = members.len();
                    members.push(Vec::new());
                    joint.push(team);
                    prefixes.push(if team {
                        format!("team_{}", l.team)
                    } else if group(i).is_some() {
                        format!("group{i}")
                    } else {
                        format!("agent{i}")
                    });
                }
            }
            members[owner[i]].push(i);
        }
        let agents = members
            .iter()
            .map(|m| {
                let i = m[0];
                let new = NewAgent {
                    cfg,
                    members: m,
                    layout: &layout,
                    lr: learners[i].lr,
                    share: learners[i].share,
                    shared: &learners[i].shared,
                    team: &learners[i].team_agents,
                    groups: &learners[i].homogeneous,
                    device: &device,
                    train_device: &train_device,
                };
                learners[i].kind.learner(&new, rng)
            })
            .collect();
        let n_learners = members.len();
        let lrs = members.iter().map(|m| learners[m[0]].lr).collect();
        Self {
            cfg: cfg.clone(),
            layout,
            device,
            train_device,
            agents,
            owner,
            members,
            joint,
            prefixes,
            lrs,
            steps: vec![0; n_learners],
            reward_moments: vec![RewardMoments::default(); n_learners],
            profile: None,
            parallel: false,
            task_pools: Vec::new(),
        }
    }

    /// Agent i's learner.
    pub fn learner(&self, i: usize) -> &dyn AgentLearner {
        self.agents[self.owner[i]].as_ref()
    }

    /// Whether agent i runs updates: it is its learner's first agent (a team learner's other
    /// agents are trained by its one joint update).
    pub fn leads(&self, i: usize) -> bool {
        self.members[self.owner[i]][0] == i
    }

    /// The agents whose rewards agent i's updates learn from: `[i]`, a team learner's team
    /// (its minibatch reward is their sum), or a shared group (each agent's reward its own
    /// column: [`Learners::summed`] is false).
    pub fn rewarded(&self, i: usize) -> &[usize] {
        &self.members[self.owner[i]]
    }

    /// Whether agent i's learner learns from the summed reward of [`Learners::rewarded`].
    pub fn summed(&self, i: usize) -> bool {
        self.joint[self.owner[i]]
    }

    /// The loss columns of every agent's learner, each name once, in first-seen order.
    pub fn loss_names(&self) -> Vec<&'static str> {
        let mut out: Vec<&'static str> = Vec::new();
        for a in &self.agents {
            for n in a.loss_names() {
                if !out.contains(n) {
                    out.push(n);
                }
            }
        }
        out
    }

    /// Agent i's learner's Adam learning rate.
    pub fn lr(&self, i: usize) -> f64 {
        self.lrs[self.owner[i]]
    }

    /// When profiling, charge the time since the last mark to `phase` (`None`: start the clock).
    pub fn profile_mark(&self, phase: Option<&'static str>) {
        if let Some(p) = &self.profile {
            p.mark(phase, &self.device);
        }
    }

    /// Actions for every agent from the flat observation `obs`, written into `out` (the flat
    /// action vector): each agent's learner acts ([`AgentLearner::act`]: exploring with its own
    /// noise, drawn from `rng` in agent order, or greedy), after `env_steps` environment steps
    /// of training (an exploration schedule reads them).
    pub fn act(&self, obs: &[f64], greedy: bool, env_steps: u64, rng: &mut Pcg64, out: &mut [f32]) {
        let l = &self.layout;
        let mut how = Acting {
            greedy,
            rng,
            env_steps,
        };
        let mut parts = Vec::with_capacity(l.n_agents());
        for i in 0..l.n_agents() {
            let (oo, od) = (l.obs_offsets[i], l.obs_dims[i]);
            let o: Vec<f32> = obs[oo..oo + od].iter().map(|&x| x as f32).collect();
            let o = upload(o, 1, od, &self.device);
            let learner = &self.agents[self.owner[i]];
            parts.push(learner.act(i, o, &mut how));
        }
        let all = Tensor::cat(parts, 1).into_data();
        out.copy_from_slice(all.as_slice::<f32>().expect("f32 actions"));
    }

    /// One full update of agent `i` on `mb`: [`Learners::update_online`], then its soft target
    /// update.
    pub fn update(
        &mut self,
        i: usize,
        mb: &Minibatch,
        want_td: bool,
        rng: &mut Pcg64,
    ) -> Result<UpdateStats, NonFinite> {
        let stats = self.update_online(i, mb, want_td, rng)?;
        self.polyak(i);
        Ok(stats)
    }

    /// Agent i's target update after its learner's update: the soft one by `tau` (its learner
    /// decides whether it is due), or under `target_update = { every = N }` a copy (τ = 1)
    /// when the learner's updates are a multiple of N.
    pub fn polyak(&mut self, i: usize) {
        let o = self.owner[i];
        let tau = match self.cfg.target_update {
            TargetUpdate::Polyak => self.cfg.tau,
            TargetUpdate::Every(n) if self.steps[o] % n == 0 => 1.0,
            TargetUpdate::Every(_) => return,
        };
        self.profile_mark(None);
        self.agents[o].soft_update(tau);
        self.profile_mark(Some("polyak"));
    }

    /// The online steps of one update of agent `i` on `mb`, its target networks left as they
    /// are (the simultaneous update order averages them after every agent's step). Noise is
    /// drawn from `rng`: first the target actions' Gumbel noise (every agent's, even where the
    /// critic reads only some: the same stream whatever the critic), then the actor's, then
    /// the learner's extra noise. Non-empty `mb.weights` weight the critic loss (PER);
    /// `want_td` returns |δ| per sample.
    ///
    /// Host↔device traffic is one upload (the minibatch and its noise, as one buffer) and one
    /// read-back in the learner (losses, checks and |δ|), so a GPU syncs once per update. A
    /// non-finite loss, gradient norm or parameter is an `Err`, found before the target
    /// networks are touched; the online networks of an update that failed are not to be
    /// trained on (training stops).
    pub fn update_online(
        &mut self,
        i: usize,
        mb: &Minibatch,
        want_td: bool,
        rng: &mut Pcg64,
    ) -> Result<UpdateStats, NonFinite> {
        let mut slot = Slot::default();
        self.stage(&mut slot, i, mb, want_td, rng);
        self.update_slot(&mut slot, 1.0)
            .map(|mut s| s.remove(0))
            .map_err(|(_, e)| e)
    }

    /// Stage update `k` of agent `i` for [`Learners::update_slot`]: its minibatch and the
    /// noise the update draws from `rng` now (the noise of every agent's offered next action,
    /// then the actor's, then the learner's extra noise: see [`AgentLearner`]), so that the
    /// draws are in staging order whichever implementation runs the slot.
    pub fn stage(
        &mut self,
        slot: &mut Slot,
        i: usize,
        mb: &Minibatch,
        want_td: bool,
        rng: &mut Pcg64,
    ) {
        self.profile_mark(None);
        let l = &self.layout;
        let b = mb.batch;
        let ta = l.total_act;
        let noises = self.agents[self.owner[i]].noises();
        let (gc, extra) = (noises.actor_cols, noises.extra);
        if slot.hosts.len() == slot.staged.len() {
            slot.hosts.push(Vec::new());
        }
        // --- the one upload's host side: next observations, replay rows, rewards, 1 − done,
        // the noise, the PER weights, as blocks of one buffer
        let host = &mut slot.hosts[slot.staged.len()];
        host.clear();
        host.extend_from_slice(&mb.next_obs);
        host.extend_from_slice(&mb.critic_in);
        let (at, scale) = (host.len(), self.cfg.reward_scale as f32);
        host.extend(mb.rew.iter().map(|r| r * scale));
        if self.cfg.reward_norm == RewardNorm::Running {
            let m = &mut self.reward_moments[self.owner[i]];
            m.update(&host[at..]);
            host[at..].iter_mut().for_each(|r| *r = m.standardise(*r));
        }
        host.extend(mb.done.iter().map(|d| 1.0 - d));
        let noise_at = host.len();
        host.resize(noise_at + b * (ta + gc), 0.0);
        let mut kinds: Vec<Noise> = Vec::with_capacity(ta);
        for j in 0..l.n_agents() {
            let k = self.agents[self.owner[j]].noises().next;
            kinds.extend(std::iter::repeat_n(k, l.act_dims[j]));
        }
        let (next, actor) = host[noise_at..].split_at_mut(b * ta);
        fill_noise(rng, next, &kinds);
        fill_noise(rng, actor, &vec![noises.actor; gc]);
        if extra > 0 {
            let at = host.len();
            host.resize(at + b * extra, 0.0);
            normal_noise(rng, &mut host[at..]);
        }
        host.extend_from_slice(&mb.weights);
        slot.staged.push(Staged {
            agent: i,
            batch: b,
            rew_cols: mb.rew.len() / b,
            actor_cols: gc,
            extra,
            want_td,
            weighted: !mb.weights.is_empty(),
        });
        self.profile_mark(Some("upload"));
    }

    /// The online steps of every staged update of `slot`, their target networks left as they
    /// are: each learner's in staging order, or as parallel tasks ([`Learners::parallel`]),
    /// their learning rates times `lr_scale`. The slot is emptied. `Err` carries how many of
    /// the staged updates had succeeded and the first non-finite value met.
    pub fn update_slot(
        &mut self,
        slot: &mut Slot,
        lr_scale: f64,
    ) -> Result<Vec<UpdateStats>, (usize, NonFinite)> {
        let staged = std::mem::take(&mut slot.staged);
        // every agent's offered next action as the slot starts (cheap copies of its networks)
        let targets: Vec<Box<dyn Offer>> = (0..self.layout.n_agents())
            .map(|j| self.agents[self.owner[j]].offer(j))
            .collect();
        let shared = Shared {
            cfg: &self.cfg,
            layout: &self.layout,
            device: &self.device,
            targets: &targets,
            lr_scale,
        };
        let results: Vec<Result<UpdateStats, NonFinite>> =
            if self.parallel && staged.len() > 1 && self.profile.is_none() {
                // each agent's whole update a task of its own (its own tensors and graph), run
                // in a one-thread pool of its own: burn's CPU kernels split their work by the
                // current pool's threads (gemm's blocking among them at widths like 2048), so a
                // task must see one thread, as the one-thread run does, to give its numbers
                use rayon::prelude::*;
                let mut jobs: Vec<Option<(usize, &Staged, &[f32])>> = vec![None; self.agents.len()];
                for (n, s) in staged.iter().enumerate() {
                    jobs[self.owner[s.agent]] = Some((n, s, &slot.hosts[n][..]));
                }
                if self.task_pools.len() != self.agents.len() {
                    self.task_pools = (0..self.agents.len())
                        .map(|_| rayon::ThreadPoolBuilder::new().num_threads(1).build())
                        .collect::<Result<_, _>>()
                        .unwrap_or_else(|e| panic!("cannot start a one-thread pool: {e}"));
                }
                let mut done: Vec<(usize, Result<UpdateStats, NonFinite>)> = self
                    .agents
                    .par_iter_mut()
                    .zip(self.steps.par_iter_mut())
                    .zip(jobs.into_par_iter())
                    .zip(self.task_pools.par_iter())
                    .filter_map(|(((agent, step), job), pool)| {
                        let (n, s, host) = job?;
                        let run = || run_one(agent.as_mut(), step, &shared, s, host, None);
                        Some((n, pool.install(run)))
                    })
                    .collect();
                done.sort_by_key(|d| d.0);
                done.into_iter().map(|d| d.1).collect()
            } else {
                let prof = self.profile.as_ref();
                let mut out = Vec::with_capacity(staged.len());
                for (n, s) in staged.iter().enumerate() {
                    let agent = self.agents[self.owner[s.agent]].as_mut();
                    let step = &mut self.steps[self.owner[s.agent]];
                    let r = run_one(agent, step, &shared, s, &slot.hosts[n], prof);
                    let failed = r.is_err();
                    out.push(r);
                    if failed {
                        break; // training stops: the later updates are not run
                    }
                }
                out
            };
        let mut out = Vec::with_capacity(results.len());
        for r in results {
            out.push(r.map_err(|e| (out.len(), e))?);
        }
        Ok(out)
    }

    /// The files [`Learners::save`] writes, in order.
    pub fn file_names(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (a, prefix) in self.agents.iter().zip(&self.prefixes) {
            out.extend(a.records().into_iter().map(|(n, _)| file_name(prefix, n)));
        }
        out
    }

    /// Write every learner's records (networks, scalars, optimisers) as burnpack files into
    /// `dir` (`agent{i}_{actor,critic,…}.bpk`, `agent{i}_*_optim.bpk`; a team learner's
    /// `team_{name}_*.bpk`).
    pub fn save(&self, dir: &Path) -> Result<(), burn::store::RecordError> {
        for (a, prefix) in self.agents.iter().zip(&self.prefixes) {
            for (name, record) in a.records() {
                record.save_to(&dir.join(file_name(prefix, name)))?;
            }
        }
        Ok(())
    }

    /// Load what [`Learners::save`] wrote into the learners' own records (networks of the same
    /// shapes; optimisers as their learner built them, whatever their settings). The error
    /// names the file that failed.
    pub fn load(&mut self, dir: &Path) -> Result<(), (String, burn::store::RecordError)> {
        for (a, prefix) in self.agents.iter_mut().zip(&self.prefixes) {
            for (name, record) in a.records_mut() {
                let p: PathBuf = dir.join(file_name(prefix, name));
                record
                    .load_from(&p)
                    .map_err(|e| (p.display().to_string(), e))?;
            }
        }
        Ok(())
    }
}

/// The running moments of the rewards of a learner's minibatches, EPyMARL's `RunningMeanStd`
/// in f64 (mean 0, variance 1 and a count of 10⁻⁴ at the start): each minibatch's mean and
/// unbiased variance merged by Chan et al.'s parallel rule.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RewardMoments {
    pub mean: f64,
    pub var: f64,
    pub count: f64,
}

impl Default for RewardMoments {
    fn default() -> Self {
        Self {
            mean: 0.0,
            var: 1.0,
            count: 1e-4,
        }
    }
}

impl RewardMoments {
    /// Merge the rewards `r` of one minibatch.
    pub fn update(&mut self, r: &[f32]) {
        if r.is_empty() {
            return;
        }
        let n = r.len() as f64;
        let mean = r.iter().map(|&x| x as f64).sum::<f64>() / n;
        let ss: f64 = r.iter().map(|&x| (x as f64 - mean).powi(2)).sum();
        let var = if r.len() > 1 { ss / (n - 1.0) } else { 0.0 };
        let delta = mean - self.mean;
        let total = self.count + n;
        let m2 = self.var * self.count + var * n + delta * delta * self.count * n / total;
        self.mean += delta * n / total;
        self.var = m2 / total;
        self.count = total;
    }

    /// `(r − μ)/σ` (σ at least 10⁻⁸, so that rewards that never varied stay finite).
    pub fn standardise(&self, r: f32) -> f32 {
        ((r as f64 - self.mean) / self.var.sqrt().max(1e-8)) as f32
    }
}

/// What every update of a slot reads and no update changes.
struct Shared<'a> {
    cfg: &'a AlgoConfig,
    layout: &'a Layout,
    device: &'a Device,
    /// Every agent's offered next action as the slot started.
    targets: &'a [Box<dyn Offer>],
    lr_scale: f64,
}

/// One staged update of one agent: the upload, the agent's learner, its update count.
fn run_one(
    agent: &mut dyn AgentLearner,
    step: &mut u64,
    sh: &Shared<'_>,
    s: &Staged,
    host: &[f32],
    prof: Option<&Profile>,
) -> Result<UpdateStats, NonFinite> {
    if let Some(p) = prof {
        p.mark(None, sh.device);
    }
    let (i, b) = (s.agent, s.batch);
    let l = sh.layout;
    let (to, ta) = (l.total_obs, l.total_act);
    let mut up = Blocks::upload(host, sh.device);
    let inputs = UpdateInputs::cut(
        |k| up.take([b, k]),
        [to, l.critic_width(), s.rew_cols, ta, s.actor_cols, s.extra],
        s.weighted,
    );
    if let Some(p) = prof {
        p.mark(Some("upload"), sh.device);
    }
    let targets = (0..sh.targets.len())
        .map(|j| (j != i).then(|| &*sh.targets[j]))
        .collect();
    let u = Update {
        agent: i,
        cfg: sh.cfg,
        layout: l,
        device: sh.device,
        batch: b,
        step: *step,
        want_td: s.want_td,
        inputs,
        targets,
        prof,
        lr_scale: sh.lr_scale,
    };
    let out = agent.update(u);
    *step += 1;
    out
}

/// The checkpoint file of a learner's record `name` (`prefix`: `agent{i}` or `team_{name}`).
fn file_name(prefix: &str, name: &str) -> String {
    format!("{prefix}_{name}.bpk")
}
