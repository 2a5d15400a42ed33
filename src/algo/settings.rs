//! The `[algo]` table's settings (each number with its doc line) and one agent's learner as
//! the trainer is built from it. Pure data: the learners read it, [`crate::config`] checks it.

use serde::{Deserialize, Serialize};

use crate::data::augment::{Groups, PermutationMode};
use crate::data::per::PerConfig;

/// The learner kinds, with [`AlgoKind::ALL`] made from the same list (so it names every kind).
macro_rules! kinds {
    ($($(#[$doc:meta])* $kind:ident,)*) => {
        /// An agent's learner (the registry that builds each is [`AlgoKind::learner`]).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
        #[serde(rename_all = "lowercase")]
        pub enum AlgoKind {
            $($(#[$doc])* $kind,)*
        }

        impl AlgoKind {
            /// Every kind, in declaration order.
            pub const ALL: &'static [AlgoKind] = &[$(AlgoKind::$kind,)*];
        }
    };
}

kinds! {
    /// MADDPG: centralised critic Q_i(o_0..o_{N−1}, a_0..a_{N−1}).
    Maddpg,
    /// DDPG: MADDPG with a local critic Q_i(o_i, a_i).
    Ddpg,
    /// MATD3: twin centralised critics, target smoothing, delayed actor and targets.
    Matd3,
    /// MASAC: soft actor-critic, twin centralised critics, learned temperature.
    Masac,
    /// QMIX: per-agent Q-networks mixed monotonically on the state; one learner per team.
    Qmix,
    /// VDN: QMIX with the sum as its mixer.
    Vdn,
}

/// Which minibatch the E extra updates permute.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EaMinibatch {
    /// A freshly sampled minibatch per extra update (the paper's reading).
    Fresh,
    /// The agent's own minibatch of its ordinary update, re-permuted each time.
    Own,
}

crate::settings! {
    /// Experience Augmentation settings (`[algo.ea]`).
    pub struct EaConfig {
        /// E: extra updates per agent per interval on shuffled experience (0 = plain MADDPG).
        pub times: usize = 0,
        /// `per_sample` (each sample its own σ) or `per_batch`.
        pub permutation: PermutationMode = PermutationMode::PerSample,
        /// Allow σ = identity among the shuffles.
        pub include_identity: bool = false,
        /// `fresh` minibatches for the extra updates, or the agent's `own`.
        pub minibatch: EaMinibatch = EaMinibatch::Fresh,
        /// Override of the scenario's homogeneous groups (agent indices); must be homogeneous.
        pub groups: Option<Vec<Vec<usize>>> = None,
        /// Permute only the groups of the agent's own team (opponents stay in place).
        pub own_team: bool = false,
    }
}

crate::settings! {
    /// `[algo]`: the settings every learner kind reads (MADDPG's numbers as openai/maddpg and
    /// the paper set them: `mpe-spec.md` §7, `paper-spec.md` §2), the schedule, EA and PER,
    /// then each kind's own table.
    pub struct AlgoConfig {
        /// `maddpg` (centralised critic), `ddpg` (local critic), `matd3` (twin centralised
        /// critics), `masac` (soft actor-critic), `qmix` or `vdn` (a team's Q-networks, mixed).
        pub kind: AlgoKind = AlgoKind::Maddpg,
        /// Width of both hidden layers of every network (actors, critics, Q-networks).
        pub hidden: usize = 128,
        /// Adam learning rate (every network of the learner).
        pub lr: f64 = 1e-3,
        /// Discount γ.
        pub gamma: f64 = 0.95,
        /// Transitions per minibatch.
        pub batch_size: usize = 1024,
        /// Polyak factor: `target ← (1 − tau)·target + tau·online`.
        pub tau: f64 = 0.01,
        /// Gradient-norm clip (of each gradient tensor, or of all of a network's together:
        /// `grad_clip_mode`).
        pub grad_clip: f64 = 0.5,
        /// `per_tensor` (openai/maddpg's `clip_by_norm` of each gradient tensor) or `global`
        /// (one norm over all the gradients of one optimiser step, as torch's
        /// `clip_grad_norm_`: EPyMARL's `grad_norm_clip`, BenchMARL's `clip_grad_norm`).
        pub grad_clip_mode: ClipMode = ClipMode::PerTensor,
        /// How the target networks follow the online ones: `"polyak"` (after every update, by
        /// `tau`) or `{ every = N }` (a hard copy after every N-th update of the learner,
        /// EPyMARL's `target_update_interval_or_tau` > 1).
        pub target_update: TargetUpdate = TargetUpdate::Polyak,
        /// Every reward a minibatch brings into the targets is multiplied by this first.
        pub reward_scale: f64 = 1.0,
        /// `none`, or `running`: each learner standardises the (scaled) rewards of every
        /// minibatch it trains on, `(r − μ)/σ`, with running moments of the rewards of every
        /// minibatch it has sampled, this one included (EPyMARL's `standardise_rewards` with its
        /// `RunningMeanStd`); the targets read `y = r̃ + γ(1 − d)·Q'`.
        pub reward_norm: RewardNorm = RewardNorm::None,
        /// How agents act before the buffer is warm: `policy` (the untrained policy with its
        /// exploration, as openai/maddpg and the paper) or `uniform` (a uniform action: a
        /// one-hot of a uniform choice per discrete head, uniform in the bounds of a `Box`, as
        /// TD3's and SAC's `learning_starts`).
        pub warmup_actions: WarmupActions = WarmupActions::Policy,
        /// Coefficient of the mean squared actor logits.
        pub p_reg: f64 = 1e-3,
        /// Gumbel-softmax temperature.
        pub temperature: f64 = 1.0,
        /// σ of the Gaussian exploration noise of bounded (`Box`) actions, in units of half the
        /// action range (TD3's 0.1); the noisy action is clipped to the bounds. Soft actions
        /// explore by their Gumbel noise and ignore it.
        pub action_noise: f64 = 0.1,
        /// Adam epsilon (TensorFlow's 1e-8).
        pub adam_eps: f64 = 1e-8,
        /// Replay capacity (joint transitions).
        pub buffer_capacity: usize = 1_000_000,
        /// Transitions in the buffer before the first update (MADDPG: batch_size · 25).
        pub warmup: usize = 25_600,
        /// Environment steps between update rounds (the training interval τ).
        pub train_every: usize = 100,
        /// Ordinary updates per agent per interval.
        pub updates_per_interval: usize = 1,
        /// Do those updates all on one minibatch (the paper's 1x4) instead of fresh ones (1+1+1+1).
        pub repeat_minibatch: bool = false,
        /// Experience Augmentation: E extra updates on shuffled experience.
        pub ea: EaConfig = EaConfig::default(),
        /// Proportional prioritized replay.
        pub per: PerConfig = PerConfig::default(),
        /// `reference` (openai/maddpg: agent by agent, each with its soft target update) or
        /// `simultaneous` (every agent's update k from the same target networks, then all soft
        /// target updates, as BenchMARL and most PyTorch ports do).
        pub update_order: UpdateOrder = UpdateOrder::Reference,
        /// Retired: the stacked update (every agent's update of a slot as one, each role's
        /// networks stacked) was slower than agent by agent on both CPU devices and a third copy
        /// of MADDPG's update. `false`, which run folders written before hold, is accepted and no
        /// longer written; `true` is refused with one line ([`AlgoConfig::check`]).
        #[serde(skip_serializing_if = "std::ops::Not::not")]
        pub stacked: bool = false,
        /// MATD3's settings (used by agents whose learner is `matd3`).
        pub matd3: Matd3Config = Matd3Config::default(),
        /// MASAC's settings (`masac` learners).
        pub masac: MasacConfig = MasacConfig::default(),
        /// QMIX's and VDN's settings (`qmix`, `vdn` learners).
        pub qmix: QmixConfig = QmixConfig::default(),
        /// Parameter sharing within each homogeneous group of a team: `false`, `"actor"` or
        /// `"all"` (see [`ShareParams`]).
        pub share_params: ShareParams = ShareParams::No,
        /// The critic kind of the centralised learners (MADDPG, MATD3, MASAC): `mlp` (an MLP
        /// on the joint row) or `pic` (a permutation-invariant graph critic over the agents'
        /// nodes, `[algo.pic]`).
        pub critic: CriticKind = CriticKind::Mlp,
        /// One critic value per sample for a group sharing its networks (`share_params =
        /// "all"`): its members learn from one team reward, so one evaluation serves them all
        /// (no index read, no node marked as self) and the actor step replaces every member's
        /// action at once; false: each member's own Q (its index, or its node marked).
        pub team_critic: bool = false,
        /// PIC's settings (`critic = "pic"`).
        pub pic: PicConfig = PicConfig::default(),
        /// Decay every learning rate linearly to 0 over this many episodes (PIC's schedule;
        /// fixed in the run's config so that extending a run keeps it); unset: constant.
        #[serde(skip_serializing_if = "Option::is_none")]
        pub lr_decay_episodes: Option<usize> = None,
    }
}

/// The critic kind of the centralised learners.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CriticKind {
    /// An MLP on the columns of the joint row its agent reads.
    #[default]
    Mlp,
    /// PIC's graph critic (Liu et al. 2019): one node per agent, fully connected graph
    /// layers, pooled over the agents.
    Pic,
}

/// How PIC pools its nodes' features into one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pool {
    /// The elementwise maximum over the nodes (PIC's `gcn_max`).
    #[default]
    Max,
    /// The mean over the nodes (`gcn_mean`).
    Mean,
}

crate::settings! {
    /// PIC's settings (`[algo.pic]`), its code's defaults.
    pub struct PicConfig {
        /// Pooling over the agents' nodes: `max` or `mean`.
        pub pool: Pool = Pool::Max,
        /// Graph layers.
        pub layers: usize = 2,
        /// Width of every graph layer.
        pub width: usize = 128,
    }
}

impl PicConfig {
    /// The first impossible value, as (key under `algo.pic`, message).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if !(1..=8).contains(&self.layers) {
            return Err(("layers", format!("{} is outside 1..=8", self.layers)));
        }
        if !(1..=4096).contains(&self.width) {
            return Err(("width", format!("{} is outside 1..=4096", self.width)));
        }
        Ok(())
    }
}

/// Which networks the agents of a homogeneous group share (`share_params`): none (`false`,
/// every agent its own), the acting network (`"actor"`: a policy, or QMIX's agent Q-network),
/// or every network (`"all"`: the critics too). A shared network takes the agent's one-hot
/// index within its group after its own inputs, so that it can still tell the agents apart.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ShareParams {
    #[default]
    No,
    Actor,
    All,
}

impl ShareParams {
    /// Whether the acting network (policy, agent Q) is shared.
    pub fn actor(self) -> bool {
        self != ShareParams::No
    }

    /// The value as a config writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            ShareParams::No => "false",
            ShareParams::Actor => "actor",
            ShareParams::All => "all",
        }
    }
}

impl Serialize for ShareParams {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            ShareParams::No => s.serialize_bool(false),
            ShareParams::Actor => s.serialize_str("actor"),
            ShareParams::All => s.serialize_str("all"),
        }
    }
}

impl<'de> Deserialize<'de> for ShareParams {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Bool(bool),
            Str(String),
        }
        let bad = || {
            serde::de::Error::custom(
                "share_params is false, \"actor\" (the policy / agent Q-network) or \"all\" (every network)",
            )
        };
        match Raw::deserialize(d).map_err(|_| bad())? {
            Raw::Bool(false) => Ok(ShareParams::No),
            Raw::Str(s) if s == "actor" => Ok(ShareParams::Actor),
            Raw::Str(s) if s == "all" => Ok(ShareParams::All),
            _ => Err(bad()),
        }
    }
}

/// Which norm [`AlgoConfig::grad_clip`] bounds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipMode {
    /// Each gradient tensor's own norm.
    #[default]
    PerTensor,
    /// The norm of all of one optimiser step's gradients together.
    Global,
}

/// How the target networks follow the online ones.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetUpdate {
    /// `target ← (1 − tau)·target + tau·online` after every update.
    #[default]
    Polyak,
    /// `target ← online` after every N-th update of the learner.
    Every(u64),
}

/// Whether rewards are standardised before they enter the targets.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardNorm {
    #[default]
    None,
    /// By running moments of the minibatches' rewards.
    Running,
}

/// How agents act before the buffer is warm.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WarmupActions {
    /// The policy, exploring as it does after the warm-up.
    #[default]
    Policy,
    /// Uniform over each agent's action space.
    Uniform,
}

/// The order of the agents' updates within an interval (see [`crate::algo::schedule`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpdateOrder {
    #[default]
    Reference,
    Simultaneous,
}

impl AlgoConfig {
    /// The first impossible value of `[algo]` itself, as (dotted key, message) (its teams'
    /// settings are checked where the learners are built).
    pub fn check(&self) -> Result<(), (String, String)> {
        let a = self;
        let err = |key: &str, message: String| Err((key.to_string(), message));
        if a.hidden == 0 || a.hidden > 4096 {
            return err("algo.hidden", format!("{} is outside 1..=4096", a.hidden));
        }
        if !(a.lr > 0.0 && a.lr.is_finite()) {
            return err("algo.lr", format!("{} must be a positive number", a.lr));
        }
        if !(a.gamma > 0.0 && a.gamma <= 1.0) {
            return err("algo.gamma", format!("{} is outside (0, 1]", a.gamma));
        }
        if a.batch_size == 0 || a.batch_size > 1 << 20 {
            return err(
                "algo.batch_size",
                format!("{} is outside 1..=1048576", a.batch_size),
            );
        }
        if !(a.tau > 0.0 && a.tau <= 1.0) {
            return err("algo.tau", format!("{} is outside (0, 1]", a.tau));
        }
        if !(a.grad_clip > 0.0 && a.grad_clip.is_finite()) {
            return err(
                "algo.grad_clip",
                format!("{} must be a positive number", a.grad_clip),
            );
        }
        if a.target_update == TargetUpdate::Every(0) {
            return err(
                "algo.target_update",
                "every = 0: it must be at least 1".into(),
            );
        }
        if !(a.reward_scale > 0.0 && a.reward_scale.is_finite()) {
            return err(
                "algo.reward_scale",
                format!("{} must be a positive number", a.reward_scale),
            );
        }
        if !(a.p_reg >= 0.0 && a.p_reg.is_finite()) {
            return err(
                "algo.p_reg",
                format!("{} must be a non-negative number", a.p_reg),
            );
        }
        if !(a.temperature > 0.0 && a.temperature.is_finite()) {
            return err(
                "algo.temperature",
                format!("{} must be a positive number", a.temperature),
            );
        }
        if !(a.adam_eps > 0.0 && a.adam_eps.is_finite()) {
            return err(
                "algo.adam_eps",
                format!("{} must be a positive number", a.adam_eps),
            );
        }
        if a.buffer_capacity < a.batch_size {
            return err(
                "algo.buffer_capacity",
                format!(
                    "{} is smaller than algo.batch_size ({})",
                    a.buffer_capacity, a.batch_size
                ),
            );
        }
        if a.warmup > a.buffer_capacity {
            return err(
                "algo.warmup",
                format!(
                    "{} exceeds algo.buffer_capacity ({}): training would never start",
                    a.warmup, a.buffer_capacity
                ),
            );
        }
        if a.train_every == 0 {
            return err("algo.train_every", "must be at least 1".into());
        }
        if a.updates_per_interval > 1000 {
            return err(
                "algo.updates_per_interval",
                format!("{} is more than 1000", a.updates_per_interval),
            );
        }
        if a.stacked {
            return err(
                "algo.stacked",
                "the stacked update was retired (slower than the agent-by-agent update on both \
                 CPU devices, a third copy of MADDPG's update): remove the key; \
                 update_order = \"simultaneous\" with threads > 1 runs the agents' updates in \
                 parallel, share_params batches a group's"
                    .into(),
            );
        }
        if !(a.action_noise >= 0.0 && a.action_noise.is_finite()) {
            return err(
                "algo.action_noise",
                format!("{} must be a non-negative number", a.action_noise),
            );
        }
        if let Err((key, m)) = a.matd3.check() {
            return err(&format!("algo.matd3.{key}"), m);
        }
        if let Err((key, m)) = a.masac.check() {
            return err(&format!("algo.masac.{key}"), m);
        }
        if let Err((key, m)) = a.qmix.check() {
            return err(&format!("algo.qmix.{key}"), m);
        }
        if let Err((key, m)) = a.pic.check() {
            return err(&format!("algo.pic.{key}"), m);
        }
        if a.lr_decay_episodes == Some(0) {
            return err("algo.lr_decay_episodes", "must be at least 1".into());
        }
        Ok(())
    }
}

impl AlgoKind {
    /// What `[algo]` asks of this kind's learners that it cannot do, as (dotted key, message).
    pub fn check_with(self, a: &AlgoConfig) -> Result<(), (String, String)> {
        if let (AlgoKind::Matd3, TargetUpdate::Every(n)) = (self, a.target_update)
            && n % a.matd3.policy_delay as u64 != 0
        {
            let m = format!(
                "every = {n} is not a multiple of algo.matd3.policy_delay ({}): MATD3 moves its \
                 targets only after an update that stepped its actor",
                a.matd3.policy_delay
            );
            return Err(("algo.target_update".into(), m));
        }
        Ok(())
    }
}

crate::settings! {
    /// MATD3's settings (`[algo.matd3]`).
    pub struct Matd3Config {
        /// Critic updates per actor update (and per soft target update).
        pub policy_delay: usize = 2,
        /// σ of the Gaussian smoothing noise on the agent's own target logits.
        pub target_noise: f64 = 0.2,
        /// The smoothing noise is clipped to [−noise_clip, noise_clip].
        pub noise_clip: f64 = 0.5,
    }
}

impl Matd3Config {
    /// Whether an update after `step` earlier ones steps the actor and the targets: every
    /// `policy_delay`-th.
    pub fn due(&self, step: u64) -> bool {
        (step + 1) % self.policy_delay as u64 == 0
    }

    /// The first impossible value, as (key under `algo.matd3`, message).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if !(1..=1000).contains(&self.policy_delay) {
            return Err((
                "policy_delay",
                format!("{} is outside 1..=1000", self.policy_delay),
            ));
        }
        for (key, v) in [
            ("target_noise", self.target_noise),
            ("noise_clip", self.noise_clip),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err((key, format!("{v} must be a non-negative number")));
            }
        }
        Ok(())
    }
}

crate::settings! {
    /// MASAC's settings (`[algo.masac]`).
    pub struct MasacConfig {
        /// α at the start (log α is what Adam steps). 0.1, not SAC's 1: spread's rewards are
        /// O(1) per step, so α = 1 weighs the entropy bonus (up to ln 5 per step) like the whole
        /// reward, and Adam's steps of `lr` on log α take thousands of episodes to bring it down
        /// (measured: α = 0.43 after 5,000 episodes from 1, against 0.061 from 0.1, and a greedy
        /// return of −3.65 against −3.09).
        pub alpha_init: f64 = 0.1,
        /// A categorical head's target entropy as a fraction of its maximum ln|A| (a bounded
        /// head's is −dim(A)).
        pub entropy_fraction: f64 = 0.5,
        /// Adam learning rate of log α (unset: the learner's `lr`).
        #[serde(skip_serializing_if = "Option::is_none")]
        pub alpha_lr: Option<f64> = None,
    }
}

impl MasacConfig {
    /// The first impossible value, as (key under `algo.masac`, message).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if !(self.alpha_init > 0.0 && self.alpha_init.is_finite()) {
            let m = format!("{} must be a positive number", self.alpha_init);
            return Err(("alpha_init", m));
        }
        if let Some(lr) = self.alpha_lr
            && !(lr > 0.0 && lr.is_finite())
        {
            return Err(("alpha_lr", format!("{lr} must be a positive number")));
        }
        if !(0.0..1.0).contains(&self.entropy_fraction) {
            let m = format!("{} is outside [0, 1)", self.entropy_fraction);
            return Err(("entropy_fraction", m));
        }
        Ok(())
    }
}

crate::settings! {
    /// QMIX's and VDN's settings (`[algo.qmix]`).
    pub struct QmixConfig {
        /// ε of ε-greedy acting at the start of training.
        pub epsilon_start: f64 = 1.0,
        /// ε after the anneal, and from then on.
        pub epsilon_finish: f64 = 0.05,
        /// Environment steps over which ε falls linearly from start to finish.
        pub epsilon_anneal_steps: usize = 50_000,
        /// Where those steps count from: `start` (the run's first step, warm-up included, as
        /// EPyMARL's schedule reads `t_env`) or `warmup` (the first step after the warm-up).
        pub epsilon_from: EpsilonFrom = EpsilonFrom::Start,
        /// Width of the mixer's hidden layer (QMIX's `mixing_embed_dim`).
        pub mixing_embed: usize = 32,
        /// Width of the hypernetworks' hidden layer (`hypernet_embed`).
        pub hypernet_embed: usize = 64,
    }
}

/// Where ε's anneal counts its steps from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpsilonFrom {
    /// The run's first environment step.
    #[default]
    Start,
    /// The first step after the warm-up (`algo.warmup` transitions).
    Warmup,
}

impl QmixConfig {
    /// The first impossible value, as (key under `algo.qmix`, message).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        for (key, v) in [
            ("epsilon_start", self.epsilon_start),
            ("epsilon_finish", self.epsilon_finish),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err((key, format!("{v} is outside [0, 1]")));
            }
        }
        for (key, v) in [
            ("mixing_embed", self.mixing_embed),
            ("hypernet_embed", self.hypernet_embed),
        ] {
            if !(1..=4096).contains(&v) {
                return Err((key, format!("{v} is outside 1..=4096")));
            }
        }
        Ok(())
    }
}

/// One agent's learner, from `[algo]` and its team's section: the table the trainer is built
/// from (the update reads it as data).
#[derive(Clone, Debug, PartialEq)]
pub struct Learner {
    pub team: String,
    pub kind: AlgoKind,
    pub lr: f64,
    pub ea: EaConfig,
    pub per: PerConfig,
    /// The groups its shuffled updates permute: the scenario's (every σ over them is a valid
    /// transition, opponents included), or with `ea.own_team` only those of its own team.
    pub groups: Groups,
    /// Which networks the agents of each of `shared` share.
    pub share: ShareParams,
    /// The homogeneous groups of its team with two or more agents (the scenario's groups
    /// within the team): where `share` applies.
    pub shared: Vec<Vec<usize>>,
    /// Its team's agents (every other agent is an opponent).
    pub team_agents: Vec<usize>,
    /// The scenario's homogeneous groups, every agent in one (a graph critic's node kinds).
    pub homogeneous: Vec<Vec<usize>>,
}
