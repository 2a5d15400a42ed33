//! Learning algorithms behind one seam.
//!
//! A learner ([`AgentLearner`]) owns the networks and optimisers of the agents it learns for —
//! one agent, a homogeneous group sharing its networks (the unshared learner is the group of
//! one), or a team (QMIX) — and does one update on a minibatch, returning *named* losses.
//! [`Learners`] holds every learner and does what all of them share: acting, the update's one
//! upload (minibatch and random noise), the other agents' offered next actions, soft target
//! updates, checkpoints. Which learner an agent gets is its team's `kind`, looked up in
//! [`AlgoKind::learner`](settings::AlgoKind::learner) (the registry: one line per algorithm). The loop, the schedule, EA
//! and PER never know which learner they feed: the shuffle lives in sampling, the extra
//! updates in the schedule.
//!
//! ```text
//! algo/registry.rs    the registry (AlgoKind::learner) and each kind's capabilities
//! algo/learners.rs    Learners: acting, staging, the slot's updates, checkpoint files
//! algo/learner.rs     the seam: AgentLearner, Update, Offer, Noises, UpdateStats, Profile
//! algo/saved.rs       what a learner saves (Saved, records!), Scalar, Adam as openai/maddpg
//! algo/group.rs       a group of m ≥ 1 agents: its stacked rows, its indices, its Actor
//! algo/critic.rs      the Critic a centralised learner is given; which columns it reads
//! algo/mlp_critic.rs  the MLP critic (one per member, or one shared reading the index)
//! algo/pic.rs         PIC: the permutation-invariant graph critic over the agents' nodes
//! algo/maddpg.rs      MADDPG, DDPG and MATD3: one update for a group
//! algo/masac.rs       MASAC: one soft actor-critic update for a group, learned α
//! algo/qmix.rs        QMIX and VDN: a team's Q-networks and mixer, one joint update
//! algo/steps.rs       steps several learners share (a critic's step, Adam, the read-back)
//! algo/settings.rs    the [algo] table's settings, and one agent's Learner
//! algo/schedule.rs    intervals, EA-times, update orders
//! ```

pub mod critic;
pub mod group;
pub mod learner;
pub mod learners;
pub mod maddpg;
pub mod masac;
pub mod mlp_critic;
pub mod pic;
pub mod qmix;
pub mod registry;
pub mod saved;
pub mod schedule;
pub mod settings;
pub mod steps;

pub use learner::{
    Acting, AgentLearner, NewAgent, Noises, NonFinite, Offer, Product, Profile, Update,
    UpdateInputs, UpdateStats,
};
pub use learners::{Learners, Slot};
pub use registry::{Capabilities, check_capabilities, check_capabilities_with, is_learner_column};
pub use saved::{Saved, Scalar, adam};
