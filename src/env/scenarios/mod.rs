//! The scenario registry: one file per scenario, one line each below.
//!
//! A scenario's file defines its parameters (the `[env.<name>]` table) and implements
//! [`ScenarioParams`] for them: defaults, checks, constructor, MPE constructor arguments,
//! metric labels and team colours. The `registry!` line makes it a `ScenarioKind`, a field of
//! `[env]` ([`EnvConfig`]), and something config, conformance, report and render can ask for.
//! Adding a scenario is its file plus its line.

pub mod simple_adversary;
pub mod simple_spread;
pub mod simple_tag;
pub mod simple_world_comm;
pub mod uav_mbs;

use serde::{Deserialize, Serialize};

use super::Env;
use super::scenario::{Common, MpeArgs, Scenario, ScenarioParams};
use super::world::{ActionSign, Integrator};

macro_rules! registry {
    ($($kind:ident => $name:ident: $params:ty,)*) => {
        /// Every scenario (`[env] scenario = "…"`).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
        #[serde(rename_all = "snake_case")]
        pub enum ScenarioKind {
            $($kind,)*
        }

        /// `[env]`: the scenario, the physics options, and each scenario's parameters
        /// (`[env.<scenario>]`; only the chosen scenario's are used).
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct EnvConfig {
            /// Which scenario.
            pub scenario: ScenarioKind,
            /// `original` (paper) or `mpe2`.
            #[serde(default = "default_integrator")]
            pub integrator: Integrator,
            /// `original` (paper) or `mpe2`.
            #[serde(default = "default_sign")]
            pub action_sign: ActionSign,
            /// Steps per episode.
            #[serde(default = "default_max_steps")]
            pub max_steps: usize,
            $(
                #[serde(default)]
                pub $name: $params,
            )*
        }

        impl ScenarioKind {
            /// Every registered scenario, in registry order.
            pub const ALL: &'static [ScenarioKind] = &[$(ScenarioKind::$kind,)*];

            /// Its name in configs, summaries and traces.
            pub fn name(self) -> &'static str {
                match self {
                    $(ScenarioKind::$kind => <$params as ScenarioParams>::NAME,)*
                }
            }

            /// The scenario called `name` (an mpe2 module's `_v3` suffix allowed).
            pub fn from_name(name: &str) -> Option<Self> {
                let name = name.trim_end_matches("_v3");
                Self::ALL.iter().copied().find(|k| k.name() == name)
            }

            /// How tables and figures call its metric column `column`.
            pub fn metric_label(self, column: &str) -> String {
                match self {
                    $(ScenarioKind::$kind => <$params as ScenarioParams>::metric_label(column),)*
                }
            }

            /// The colour a drawing gives its agents of `team`.
            pub fn team_colour(self, team: &str) -> [u8; 3] {
                match self {
                    $(ScenarioKind::$kind => <$params as ScenarioParams>::team_colour(team),)*
                }
            }

            /// The scenario an MPE / mpe2 environment made with `args` is (`None`: not an MPE
            /// scenario).
            pub fn from_mpe(
                self,
                args: &MpeArgs<'_>,
                common: &Common,
            ) -> Option<Result<Box<dyn Scenario>, (String, String)>> {
                match self {
                    $(ScenarioKind::$kind => <$params as ScenarioParams>::from_mpe(args)
                        .map(|p| p.map(|p| p.build(common))),)*
                }
            }
        }

        impl EnvConfig {
            /// The chosen scenario, built from its parameters.
            pub fn scenario(&self) -> Box<dyn Scenario> {
                let c = self.common();
                match self.scenario {
                    $(ScenarioKind::$kind => self.$name.build(&c),)*
                }
            }

            /// The chosen scenario's first impossible parameter, as (dotted key, message).
            pub fn check_params(&self) -> Result<(), (String, String)> {
                match self.scenario {
                    $(ScenarioKind::$kind => self.$name.check().map_err(|(k, m)| {
                        (format!("env.{}.{k}", stringify!($name)), m)
                    }),)*
                }
            }
        }
    };
}

registry! {
    SimpleSpread => simple_spread: simple_spread::SpreadParams,
    SimpleWorldComm => simple_world_comm: simple_world_comm::WorldCommParams,
    UavMbs => uav_mbs: uav_mbs::UavParams,
    SimpleTag => simple_tag: simple_tag::TagParams,
    SimpleAdversary => simple_adversary: simple_adversary::AdversaryParams,
}

impl EnvConfig {
    /// What every scenario is built with besides its parameters.
    pub fn common(&self) -> Common {
        Common {
            integrator: self.integrator,
            action_sign: self.action_sign,
            max_steps: self.max_steps,
        }
    }

    /// A fresh environment seeded with `seed`.
    pub fn make(&self, seed: u64) -> Env {
        Env::new(self.scenario(), self.max_steps, seed)
    }
}

fn default_integrator() -> Integrator {
    Integrator::Original
}
fn default_sign() -> ActionSign {
    ActionSign::Original
}
fn default_max_steps() -> usize {
    25
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scenario_is_named_as_its_config_key_and_builds() {
        for &k in ScenarioKind::ALL {
            let serde_name = toml::Value::try_from(k).unwrap();
            assert_eq!(serde_name.as_str(), Some(k.name()));
            assert_eq!(ScenarioKind::from_name(k.name()), Some(k));
            let env: EnvConfig = toml::from_str(&format!("scenario = \"{}\"", k.name())).unwrap();
            assert_eq!(env.check_params(), Ok(()));
            assert_eq!(env.scenario().name(), k.name());
        }
        assert_eq!(
            ScenarioKind::from_name("simple_tag_v3"),
            Some(ScenarioKind::SimpleTag)
        );
        assert_eq!(ScenarioKind::from_name("simple_push"), None);
    }
}
