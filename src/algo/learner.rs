//! The learner seam: what a learner is ([`AgentLearner`]: one agent's, or a team's), what an
//! update hands it ([`Update`]) and gives back ([`UpdateStats`]: named losses), what it offers
//! other agents' critics ([`Offer`]: its next action), what it saves ([`Saved`]: any module,
//! scalar or optimiser by name), and what every update shares (its one upload's blocks, the
//! non-finite guard, the profile, Adam as openai/maddpg).

use std::path::Path;

use burn::grad_clipping::GradientClippingConfig;
use burn::module::{Module, Param, ParamId};
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::store::RecordError;
use burn::tensor::{Device, Tensor, TensorData};

use crate::algo::critic::CriticInput;
use crate::algo::settings::AlgoConfig;
use crate::data::buffer::Layout;
use crate::env::ActionHead;
use crate::nets::{Mlp, Noise, head_action};
use crate::rng::Pcg64;

/// What a learner's constructor gets: the shapes of the agent it learns for (a team learner:
/// its team's first agent, the others' in `layout`) and its learner settings.
pub struct NewAgent<'a> {
    pub cfg: &'a AlgoConfig,
    /// The agent (a team learner: its team's first agent).
    pub agent: usize,
    /// Every agent it learns for, in agent order: `[agent]`, or the team's agents.
    pub members: &'a [usize],
    pub layout: &'a Layout,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// The columns its critic reads.
    pub critic_width: usize,
    /// Adam learning rate of its learner.
    pub lr: f64,
    /// Which networks the agents of each of `shared` share (`share_params`).
    pub share: crate::algo::settings::ShareParams,
    /// Its team's homogeneous groups of two or more agents.
    pub shared: &'a [Vec<usize>],
    /// Plain device (targets, acting).
    pub device: &'a Device,
    /// Autodiff device (online networks).
    pub train_device: &'a Device,
}

/// A learning rule: one agent's (MADDPG, MATD3, MASAC) or a team's (QMIX: one joint update
/// for all the team's agents), with its networks, optimisers, noise, acting and update.
///
/// The noise of an update is drawn at staging, in this order, from the run's RNG: the noise
/// of every agent's offered next action, row by row ([`AgentLearner::next_noise`] of each
/// agent's learner gives its columns' kind), then the updated learner's actor noise
/// ([`AgentLearner::actor_noise`]), then its extra noise ([`AgentLearner::draw_noise`]).
pub trait AgentLearner: Send {
    /// The losses [`AgentLearner::update`] reports, in column order (`metrics.csv`).
    fn loss_names(&self) -> &'static [&'static str];

    /// Noise columns per sample its update needs besides the offered next actions' and the
    /// actor's (MATD3: its target smoothing noise); drawn by [`AgentLearner::draw_noise`].
    fn extra_noise(&self, _act_dim: usize) -> usize {
        0
    }

    /// Fill `out` with the extra noise, from `rng`, after the actor's noise.
    fn draw_noise(&self, _rng: &mut Pcg64, _out: &mut [f32]) {}

    /// The noise agent `agent`'s offered next action reads ([`Offer::next_action`]), one value
    /// per action column: Gumbel unless the learner samples otherwise.
    fn next_noise(&self, _agent: usize) -> Noise {
        Noise::Gumbel
    }

    /// The noise of its actor step's fresh action, one value per action column.
    fn actor_noise(&self) -> Noise {
        Noise::Gumbel
    }

    /// Columns of actor noise per sample for an agent of `act_dim` action columns: one
    /// action's, or each of a shared group's agents' (their fresh actions in one step).
    fn actor_cols(&self, act_dim: usize) -> usize {
        act_dim
    }

    /// Before acting: the environment steps trained so far, for an exploration schedule
    /// (QMIX's ε anneal).
    fn at_env_step(&mut self, _steps: u64) {}

    /// Agent `agent`'s action (one of the agents it learns for) for one observation row `obs`
    /// (`[1, obs_dim]`, plain device) as a `[1, act_dim]` tensor: exploring with the
    /// learner's own noise, drawn from `rng`, or greedy (exploration off: what evaluation acts
    /// with).
    fn act(
        &self,
        agent: usize,
        obs: Tensor<2>,
        head: &ActionHead,
        greedy: bool,
        rng: &mut Pcg64,
        cfg: &AlgoConfig,
    ) -> Tensor<2>;

    /// The next action agent `agent` offers the other agents' critics (MADDPG: its target
    /// actor's; MASAC: a sample of its current policy; QMIX: its target Q's greedy action), as
    /// an owned snapshot that the slot's updates read while this learner is updated.
    fn offer(&self, agent: usize) -> Box<dyn Offer>;

    /// The online steps of one update (its target networks stay as they are).
    fn update(
        &mut self,
        u: Update<'_>,
        prof: &mut Option<Profile>,
    ) -> Result<UpdateStats, NonFinite>;

    /// The soft target update that follows an update (a learner with delayed targets applies
    /// it only after the updates that earned it).
    fn soft_update(&mut self, tau: f64);

    /// Everything it saves in a checkpoint, by name, in file order: its modules (networks,
    /// mixers, scalars such as log α; online first, then targets), then its optimisers. A
    /// checkpoint loads into these same objects, so optimisers resume as the learner built
    /// them.
    fn records(&self) -> Vec<(&'static str, &dyn Saved)>;
    fn records_mut(&mut self) -> Vec<(&'static str, &mut dyn Saved)>;

    /// After its records were loaded: refresh what is derived from them (the acting copy).
    fn loaded(&mut self);

    /// Its Adam learning rate.
    fn lr(&self) -> f64;

    /// Every matrix product of one of its updates, forward and backward, as `(m, k, n)` for
    /// `[m, k] × [k, n]`: what `eamarl bench --profile` prices as the floor of an update round.
    /// `None` (the default): its update is not modelled.
    fn products(&self, _of: &ProductsOf<'_>) -> Option<Vec<Product>> {
        None
    }

    /// The learner as `Any`, for fast paths written for one learner type (the stacked update
    /// downcasts to MADDPG's).
    fn as_any(&self) -> &dyn std::any::Any;
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;
}

/// A matrix product `[m, k] × [k, n]` as `(m, k, n)`.
pub type Product = (usize, usize, usize);

/// What [`AgentLearner::products`] reads: the minibatch size, the layout and the updating
/// agent's critic input.
pub struct ProductsOf<'a> {
    pub batch: usize,
    pub layout: &'a Layout,
    pub input: &'a CriticInput,
}

/// The forward products of a network of layer widths `widths` on `rows` rows.
pub fn forward_products(rows: usize, widths: &[usize]) -> Vec<Product> {
    widths.windows(2).map(|w| (rows, w[0], w[1])).collect()
}

/// Its backward products: the weight gradients `X^T·dY` (with `weights`) and the input
/// gradients `dY·W^T` of layer `from` on (layer 0's only where its input takes a gradient).
pub fn backward_products(
    rows: usize,
    widths: &[usize],
    weights: bool,
    from: usize,
) -> Vec<Product> {
    let mut v = Vec::new();
    for (k, w) in widths.windows(2).enumerate() {
        if weights {
            v.push((w[0], rows, w[1]));
        }
        if k >= from {
            v.push((rows, w[1], w[0]));
        }
    }
    v
}

/// The products of one MADDPG critic of layer widths `critic` on `rows` rows in an update: its
/// target's forward, its forward and gradients (weights, hidden inputs), and as the frozen
/// critic of the actor step its forward and its input gradients down to the actions.
pub fn critic_products(rows: usize, critic: &[usize]) -> Vec<Product> {
    let mut p = forward_products(rows, critic);
    p.extend(forward_products(rows, critic));
    p.extend(backward_products(rows, critic, true, 1));
    p.extend(forward_products(rows, critic));
    p.extend(backward_products(rows, critic, false, 0));
    p
}

/// One update of agent `agent`, as [`Learners`](crate::algo::Learners) hands it to the agent's learner.
pub struct Update<'a> {
    pub agent: usize,
    pub cfg: &'a AlgoConfig,
    pub layout: &'a Layout,
    /// The columns the agent's critic reads.
    pub input: &'a CriticInput,
    pub device: &'a Device,
    pub batch: usize,
    /// Updates this agent did before this one (MATD3's policy delay counts them).
    pub step: u64,
    /// Return |δ| per sample (PER priorities).
    pub want_td: bool,
    pub inputs: UpdateInputs<2>,
    /// The next action every other agent offers ([`AgentLearner::offer`]; `None` at
    /// `agent`: the learner computes its own).
    pub targets: Vec<Option<&'a dyn Offer>>,
}

impl Update<'_> {
    /// Agent j's next observations `o'_j` (`[batch, obs_dim_j]`).
    pub fn next_obs(&self, j: usize) -> Tensor<2> {
        let (l, b) = (self.layout, self.batch);
        let (o, d) = (l.obs_offsets[j], l.obs_dims[j]);
        self.inputs.next.clone().slice([0..b, o..o + d])
    }

    /// The noise drawn for agent j's next action (its columns of the noise block).
    pub fn next_noise(&self, j: usize) -> Tensor<2> {
        let (l, b) = (self.layout, self.batch);
        let (a, k) = (l.act_offsets[j], l.act_dims[j]);
        self.inputs.noise.clone().slice([0..b, a..a + k])
    }

    /// The next action agent j (not the updated agent) offers, from the update's noise.
    pub fn offered(&self, j: usize) -> Tensor<2> {
        let offer = self.targets[j].expect("the updated agent computes its own next action");
        offer.next_action(
            self.next_obs(j),
            self.next_noise(j),
            &self.layout.act_heads[j],
            self.cfg,
        )
    }

    /// Agent j's target action `a'_j = softmax(μ'_j(o'_j) + g'_j)` per action segment, from
    /// the update's Gumbel noise (`tanh μ'_j(o'_j)` for a bounded head): the next action j
    /// offers, or for the updated agent its target actor `own`'s, with `smooth` extra noise
    /// (MATD3): added to the logits of a soft head, to the action of a bounded one (clipped
    /// back to [−1, 1], as TD3).
    pub fn target_action(&self, j: usize, own: &Mlp, smooth: Option<Tensor<2>>) -> Tensor<2> {
        if j != self.agent {
            return self.offered(j);
        }
        let logits = own.forward(self.next_obs(j));
        let head = &self.layout.act_heads[j];
        smoothed_action(
            logits,
            self.next_noise(j),
            smooth,
            head,
            self.cfg.temperature,
        )
    }
}

/// A target action from its actor's `logits` and Gumbel noise, with MATD3's `smooth` noise
/// when given: added to the logits of a soft head, to the action of a bounded one (clipped
/// back to [−1, 1], as TD3).
pub(crate) fn smoothed_action(
    logits: Tensor<2>,
    gumbel: Tensor<2>,
    smooth: Option<Tensor<2>>,
    head: &ActionHead,
    temperature: f64,
) -> Tensor<2> {
    match (smooth, head) {
        (Some(s), ActionHead::Tanh) => head_action(logits, gumbel, temperature, head)
            .add(s)
            .clamp(-1.0, 1.0),
        (Some(s), ActionHead::Soft(_) | ActionHead::Hard(_)) => {
            head_action(logits.add(s), gumbel, temperature, head)
        }
        (None, _) => head_action(logits, gumbel, temperature, head),
    }
}

/// The next action an agent offers other agents' critics, as a snapshot of the networks it
/// reads (cheap: parameters are shared, not copied).
pub trait Offer: Send + Sync {
    /// The action for next-observation rows `obs` (`[batch, obs_dim]`, plain device) with the
    /// noise drawn for it (`[batch, act_dim]`, of the kind [`AgentLearner::next_noise`] gives).
    fn next_action(
        &self,
        obs: Tensor<2>,
        noise: Tensor<2>,
        head: &ActionHead,
        cfg: &AlgoConfig,
    ) -> Tensor<2>;
}

/// A deterministic target actor offers `softmax(μ'(o') + g)` per segment (`tanh μ'(o')` for
/// a bounded head): MADDPG's target actions.
impl Offer for Mlp {
    fn next_action(
        &self,
        obs: Tensor<2>,
        noise: Tensor<2>,
        head: &ActionHead,
        cfg: &AlgoConfig,
    ) -> Tensor<2> {
        head_action(self.forward(obs), noise, cfg.temperature, head)
    }
}

/// Something a learner saves in a checkpoint and loads back in place (a module, a scalar, an
/// optimiser): one burnpack file each.
pub trait Saved: Send {
    fn save_to(&self, path: &Path) -> Result<(), RecordError>;
    /// Load into this object as built (an optimiser keeps its settings; a module its device).
    fn load_from(&mut self, path: &Path) -> Result<(), RecordError>;
    /// Every parameter value in order (none for an optimiser), for comparisons.
    fn flat_params(&self) -> Vec<f32>;
    fn as_any(&self) -> &dyn std::any::Any;
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;
}

/// [`Saved`] for modules: `saved_module!(Mlp, Scalar)`.
#[macro_export]
macro_rules! saved_module {
    ($($t:ty),*) => {$(
        impl $crate::algo::learner::Saved for $t {
            fn save_to(&self, path: &std::path::Path) -> Result<(), burn::store::RecordError> {
                burn::module::Module::save_file(self.clone(), path)
            }
            fn load_from(
                &mut self,
                path: &std::path::Path,
            ) -> Result<(), burn::store::RecordError> {
                *self = burn::module::Module::try_load_file(self.clone(), path)?;
                Ok(())
            }
            fn flat_params(&self) -> Vec<f32> {
                $crate::algo::learner::flat_module(self)
            }
            fn as_any(&self) -> &dyn std::any::Any {
                self
            }
            fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
                self
            }
        }
    )*};
}

saved_module!(Mlp, Scalar);

impl Saved for ModuleOptimizer {
    fn save_to(&self, path: &Path) -> Result<(), RecordError> {
        self.save(path)
    }
    fn load_from(&mut self, path: &Path) -> Result<(), RecordError> {
        *self = self.clone().load(path)?;
        Ok(())
    }
    fn flat_params(&self) -> Vec<f32> {
        Vec::new()
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

/// A learner's [`AgentLearner::records`] and `records_mut` from one list of
/// `"checkpoint name" => field`, in file order.
#[macro_export]
macro_rules! records {
    ($($name:literal => $field:ident),* $(,)?) => {
        fn records(&self) -> Vec<(&'static str, &dyn $crate::algo::learner::Saved)> {
            vec![$(($name, &self.$field)),*]
        }
        fn records_mut(
            &mut self,
        ) -> Vec<(&'static str, &mut dyn $crate::algo::learner::Saved)> {
            vec![$(($name, &mut self.$field)),*]
        }
    };
}

/// A learner's `as_any` and `as_any_mut` (for fast paths and tests that know its type).
#[macro_export]
macro_rules! learner_as_any {
    () => {
        fn as_any(&self) -> &dyn std::any::Any {
            self
        }
        fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
            self
        }
    };
}

/// Every float parameter of `m`, in visiting order, flattened.
pub fn flat_module<M: Module>(m: &M) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let v = param
                .val()
                .into_data()
                .try_to_vec::<f32>()
                .expect("f32 params");
            self.0.extend(v);
        }
    }
    let mut c = Collect(Vec::new());
    m.visit(&mut c);
    c.0
}

/// One learned scalar (MASAC's log α) as a module, so that Adam steps it and a checkpoint
/// saves it like any network.
#[derive(Module, Debug)]
pub struct Scalar {
    pub value: Param<Tensor<1>>,
}

impl Scalar {
    pub fn new(v: f64, device: &Device) -> Self {
        let t = Tensor::from_data(TensorData::new(vec![v as f32], [1]), device);
        // a fixed id, not burn's unseeded one, so the same seed gives the same checkpoint bytes;
        // unique where ids must be: a scalar is its own module with its own optimiser
        Self {
            value: crate::nets::with_id(
                Param::from_tensor(t),
                ParamId::from(0x5343_414c_4152_0001),
            ),
        }
    }

    /// The value as a `[1]` tensor (on the module's device, with its gradient).
    pub fn get(&self) -> Tensor<1> {
        self.value.val()
    }

    /// The value on the host.
    pub fn host(&self) -> f32 {
        self.value.val().into_data().as_slice::<f32>().expect("f32")[0]
    }
}

/// Losses of one update, by name, and |δ| when asked for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// The losses this update computed (a delayed step leaves some out), in column order.
    pub losses: Vec<(&'static str, f32)>,
    /// |Q_i(o, a) − y| per sample, when asked for (PER priorities).
    pub td_abs: Vec<f32>,
}

impl UpdateStats {
    /// The loss called `name`, if this update computed it.
    pub fn loss(&self, name: &str) -> Option<f32> {
        self.losses.iter().find(|(n, _)| *n == name).map(|l| l.1)
    }
}

/// A non-finite value met during an update: training must stop before it spreads.
#[derive(Clone, Debug, PartialEq)]
pub struct NonFinite {
    pub agent: usize,
    /// `critic loss`, `critic gradient norm`, `critic parameters`, or the actor's.
    pub quantity: &'static str,
    pub value: f32,
}

/// `Err` naming `quantity` when `value` is NaN or infinite.
pub fn finite(agent: usize, quantity: &'static str, value: f32) -> Result<f32, NonFinite> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(NonFinite {
            agent,
            quantity,
            value,
        })
    }
}

/// Wall time per phase of the updates (`eamarl bench --profile`): the device is synchronised at
/// every phase boundary, so a GPU's queued work is charged to the phase that queued it (which
/// makes a profiled update slower than an unprofiled one there; not on the CPU devices).
#[derive(Clone, Debug, Default)]
pub struct Profile {
    /// Phase name and total seconds, in the order phases first ran.
    pub phases: Vec<(&'static str, f64)>,
    last: Option<std::time::Instant>,
}

impl Profile {
    /// Charge the time since the last mark to `phase` (`None`: start the clock).
    pub fn mark(&mut self, phase: Option<&'static str>, device: &Device) {
        let _ = device.sync();
        let now = std::time::Instant::now();
        if let (Some(p), Some(last)) = (phase, self.last) {
            let dt = (now - last).as_secs_f64();
            match self.phases.iter_mut().find(|(n, _)| *n == p) {
                Some((_, t)) => *t += dt,
                None => self.phases.push((p, dt)),
            }
        }
        self.last = Some(now);
    }
}

/// [`Profile::mark`] when profiling.
pub fn mark(prof: &mut Option<Profile>, phase: Option<&'static str>, device: &Device) {
    if let Some(p) = prof {
        p.mark(phase, device);
    }
}

/// An update's inputs, cut from its one upload in the order both updates write them: next
/// observations, critic input rows (on the autodiff device), rewards, 1 − done, the target
/// actors' Gumbel noise, the actor's, the learner's extra noise where it draws any, and the PER
/// weights where there are any. `block(k)` takes the next block of k columns (`[b, k]` agent by
/// agent, `[m, b, k]` stacked).
pub struct UpdateInputs<const D: usize> {
    pub next: Tensor<D>,
    pub x: Tensor<D>,
    pub rew: Tensor<D>,
    pub not_done: Tensor<D>,
    pub noise: Tensor<D>,
    pub g: Tensor<D>,
    pub extra: Option<Tensor<D>>,
    pub w: Option<Tensor<D>>,
}

impl<const D: usize> UpdateInputs<D> {
    /// The column counts: all observations, the critic input, rewards (1, or a shared
    /// group's agents), all actions, the actor noise, the extra noise (0: none).
    pub fn cut(
        mut block: impl FnMut(usize) -> Tensor<D>,
        [to, width, r, ta, ad, extra]: [usize; 6],
        weighted: bool,
    ) -> Self {
        Self {
            next: block(to),
            x: Tensor::from_inner(block(width)),
            rew: block(r),
            not_done: block(r),
            noise: block(ta),
            g: block(ad),
            extra: (extra > 0).then(|| block(extra)),
            w: weighted.then(|| block(1)),
        }
    }
}

/// Adam with TensorFlow's epsilon and per-tensor gradient-norm clipping, as openai/maddpg.
pub fn adam(cfg: &AlgoConfig) -> ModuleOptimizer {
    AdamConfig::new()
        .with_epsilon(cfg.adam_eps as f32)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(cfg.grad_clip as f32)))
        .init()
}
