//! The registry: which learner each kind is ([`AlgoKind::learner`], one line per algorithm)
//! and what it supports ([`AlgoKind::capabilities`], beside it), checked once by capability
//! when a config is resolved ([`check_capabilities`]), never by name.

use crate::algo::learner::{AgentLearner, NewAgent};
use crate::algo::maddpg::Maddpg;
use crate::algo::masac::Masac;
use crate::algo::mlp_critic::Critics;
use crate::algo::pic::PicCritics;
use crate::algo::qmix::QmixTeam;
use crate::algo::settings::{AlgoConfig, AlgoKind, CriticKind, Learner, ShareParams};
use crate::env::{ActionHead, EnvSpec};
use crate::rng::Pcg64;

/// `$e` with `$c` the critic type of `[algo] critic` (the critic kinds' registry: a new kind
/// is its module and one line here).
macro_rules! critic {
    ($a:expr, $c:ident => $e:expr) => {
        match $a.cfg.critic {
            CriticKind::Mlp => {
                type $c = Critics;
                $e
            }
            CriticKind::Pic => {
                type $c = PicCritics;
                $e
            }
        }
    };
}

impl AlgoKind {
    /// The registry: a fresh learner of this kind for the agents `a.members` (one agent, a
    /// group sharing its networks, or a team), its networks drawn from `rng`. Adding an
    /// algorithm is its file plus one line here (and its name in [`AlgoKind`]).
    pub fn learner(self, a: &NewAgent<'_>, rng: &mut Pcg64) -> Box<dyn AgentLearner> {
        match self {
            AlgoKind::Maddpg => critic!(a, C => Box::new(Maddpg::<C>::new(a, true, false, rng))),
            AlgoKind::Ddpg => Box::new(Maddpg::<Critics>::new(a, false, false, rng)),
            AlgoKind::Matd3 => critic!(a, C => Box::new(Maddpg::<C>::new(a, true, true, rng))),
            AlgoKind::Masac => critic!(a, C => Box::new(Masac::<C>::new(a, rng))),
            AlgoKind::Qmix => Box::new(QmixTeam::new(a, true, rng)),
            AlgoKind::Vdn => Box::new(QmixTeam::new(a, false, rng)),
        }
    }

    /// What this kind supports: declared here, next to its registry line, and checked once by
    /// capability (never by name) when a config is resolved ([`check_capabilities`]).
    pub fn capabilities(self) -> Capabilities {
        let all = Capabilities {
            centralised: true,
            gives_td: true,
            soft_heads: true,
            tanh_heads: true,
            segments: true,
            team: false,
            shares: false,
            critics: true,
        };
        match self {
            AlgoKind::Maddpg => Capabilities {
                shares: true,
                ..all
            },
            AlgoKind::Ddpg => Capabilities {
                centralised: false,
                critics: false,
                ..all
            },
            AlgoKind::Matd3 => Capabilities {
                shares: true,
                ..all
            },
            AlgoKind::Masac => Capabilities {
                segments: false,
                shares: true,
                ..all
            },
            AlgoKind::Qmix | AlgoKind::Vdn => Capabilities {
                centralised: false,
                critics: false,
                tanh_heads: false,
                segments: false,
                team: true,
                shares: true,
                ..all
            },
        }
    }

    /// Whether this kind's critics read every agent's observation and action (centralised) or
    /// only the agent's own (local: DDPG).
    pub fn centralised(self) -> bool {
        self.capabilities().centralised
    }

    /// The kind as configs name it (`kind = "maddpg"`).
    pub fn name(self) -> String {
        toml::Value::try_from(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_else(|| format!("{self:?}"))
    }
}

/// Whether `column` of metrics.csv is a learner's (a loss, or MASAC's α), not a scenario
/// metric: what `report` and `plot` leave out of the values they compare.
pub fn is_learner_column(column: &str) -> bool {
    column.ends_with("_loss") || column == crate::algo::masac::ALPHA.column
}

/// What a learner kind supports ([`AlgoKind::capabilities`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capabilities {
    /// Its critics read every agent's observations and actions (else the agent's own only).
    pub centralised: bool,
    /// It returns |δ| per sample when asked, for PER's priorities (`per.enabled`).
    pub gives_td: bool,
    /// It acts with soft (categorical) heads: MPE's soft actions, Discrete envs.
    pub soft_heads: bool,
    /// It acts with bounded tanh heads: Box envs.
    pub tanh_heads: bool,
    /// Its categorical heads may have several segments (world_comm's leader, MultiDiscrete);
    /// else one categorical per agent.
    pub segments: bool,
    /// One learner for all the agents of a team (one joint update), not one per agent.
    pub team: bool,
    /// It shares networks within a homogeneous group (`share_params`).
    pub shares: bool,
    /// It is given a centralised critic of any kind (`critic`, `team_critic`).
    pub critics: bool,
}

/// The first setting some agent's learner asks for that its kind does not support, as (dotted
/// key, message): each learner's capabilities against the env's action heads and teams, PER
/// parameter sharing and the critic.
pub fn check_capabilities(
    a: &AlgoConfig,
    spec: &EnvSpec,
    learners: &[Learner],
) -> Result<(), (String, String)> {
    check_capabilities_with(|k| k.capabilities(), a, spec, learners)
}

/// [`check_capabilities`] with the capabilities `caps` gives each kind (tests declare others).
pub fn check_capabilities_with(
    caps: impl Fn(AlgoKind) -> Capabilities,
    a: &AlgoConfig,
    spec: &EnvSpec,
    learners: &[Learner],
) -> Result<(), (String, String)> {
    let several = learners.iter().any(|l| l.team != learners[0].team);
    let key = |l: &Learner, k: &str| {
        if several {
            format!("teams.{}.{k}", l.team)
        } else {
            format!("algo.{k}")
        }
    };
    for (i, (l, head)) in learners.iter().zip(&spec.act_heads).enumerate() {
        let c = caps(l.kind);
        let kind = l.kind.name();
        let team = spec.teams.iter().position(|(t, _)| *t == l.team);
        if c.team && team.is_some_and(|k| !spec.cooperative[k]) {
            let m = format!(
                "{kind} trains team {} on its summed reward, but its agents compete \
                 (env.python.competitive): give them per-agent learners (maddpg, masac, …)",
                l.team
            );
            return Err((key(l, "kind"), m));
        }
        let (ok, what) = match head {
            ActionHead::Soft(_) | ActionHead::Hard(_) => (c.soft_heads, "soft (categorical)"),
            ActionHead::Tanh => (c.tanh_heads, "bounded (tanh)"),
        };
        if !ok {
            let m = format!("{kind} cannot act with agent {i}'s {what} action");
            return Err((key(l, "kind"), m));
        }
        if let ActionHead::Soft(s) | ActionHead::Hard(s) = head
            && s.len() > 1
            && !c.segments
        {
            let m = format!(
                "{kind} acts with one categorical per agent; agent {i}'s action has {} segments",
                s.len()
            );
            return Err((key(l, "kind"), m));
        }
        if l.per.enabled && !c.gives_td {
            let m = format!("{kind} gives no |δ| per sample, which PER's priorities need");
            return Err((key(l, "per.enabled"), m));
        }
        if l.share.actor() && !c.shares {
            let m = format!(
                "{kind} has no shared-parameter update yet ({} asks for one): leave it false",
                l.share.as_str()
            );
            return Err((key(l, "share_params"), m));
        }
        if (a.critic != CriticKind::Mlp || a.team_critic) && !c.critics {
            let (k, what) = if a.team_critic {
                ("algo.team_critic", "a team critic")
            } else {
                ("algo.critic", "a critic kind")
            };
            let m = format!("{kind} is given no centralised critic, so not {what}: leave it out");
            return Err((k.into(), m));
        }
        if a.team_critic && c.critics && l.share != ShareParams::All {
            let m = format!(
                "one critic value for a group is a critic its agents share: set share_params = \"all\" (team {} has {})",
                l.team,
                l.share.as_str()
            );
            return Err(("algo.team_critic".into(), m));
        }
    }
    Ok(())
}
