//! The scenario registry: one file per scenario, one line each below.
//!
//! A scenario's file defines its parameters (the `[env.<name>]` table) and implements
//! [`ScenarioParams`] for them: defaults, checks, constructor, MPE constructor arguments,
//! metric labels and team colours. The `registry!` line makes it a `ScenarioKind`, a field of
//! `[env]` ([`EnvConfig`]), and something config, conformance, report and render can ask for.
//! Adding a scenario is its file plus its line.

pub mod collect_treasure;
pub mod simple;
pub mod simple_adversary;
pub mod simple_crypto;
pub mod simple_formation;
pub mod simple_line;
pub mod simple_push;
pub mod simple_reference;
pub mod simple_speaker_listener;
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
            /// A PettingZoo parallel env stepped from Python (`[env.python]`): made and stepped
            /// by the Python package, never by the CLI.
            Python,
            /// An environment of the user's own Rust program (`[env.rust]`): made by that
            /// program's maker ([`crate::run::own::OwnEnv`]), never by the CLI.
            Rust,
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
            /// The Python env of `scenario = "python"`.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub python: Option<PythonEnvConfig>,
            /// The Rust env of `scenario = "rust"`.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub rust: Option<RustEnvConfig>,
        }

        impl ScenarioKind {
            /// Every registered scenario, in registry order.
            pub const ALL: &'static [ScenarioKind] = &[$(ScenarioKind::$kind,)*];

            /// Its name in configs, summaries and traces.
            pub fn name(self) -> &'static str {
                match self {
                    $(ScenarioKind::$kind => <$params as ScenarioParams>::NAME,)*
                    ScenarioKind::Python => "python",
                    ScenarioKind::Rust => "rust",
                }
            }

            /// The scenario called `name` (an mpe2 module's version suffix, `_v3`, allowed).
            pub fn from_name(name: &str) -> Option<Self> {
                let name = match name.rsplit_once("_v") {
                    Some((base, v)) if !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit()) => {
                        base
                    }
                    _ => name,
                };
                Self::ALL.iter().copied().find(|k| k.name() == name)
            }

            /// How tables and figures call its metric column `column`.
            pub fn metric_label(self, column: &str) -> String {
                match self {
                    $(ScenarioKind::$kind => <$params as ScenarioParams>::metric_label(column),)*
                    ScenarioKind::Python | ScenarioKind::Rust => column.replace('_', " "),
                }
            }

            /// The colour a drawing gives its agents of `team`.
            pub fn team_colour(self, team: &str) -> [u8; 3] {
                match self {
                    $(ScenarioKind::$kind => <$params as ScenarioParams>::team_colour(team),)*
                    ScenarioKind::Python | ScenarioKind::Rust => [89, 89, 217],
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
                    ScenarioKind::Python | ScenarioKind::Rust => None,
                }
            }

            /// The scenario the Python package's module makes with `kwargs` (its constructor's
            /// arguments), `max_steps` long, on the module's physics (`PYTHON_PHYSICS`); `None`:
            /// the Python package has no module of it.
            pub fn from_python(
                self,
                kwargs: &serde_json::Value,
                max_steps: usize,
            ) -> Option<Result<Box<dyn Scenario>, (String, String)>> {
                match self {
                    $(ScenarioKind::$kind => {
                        let (integrator, action_sign) =
                            <$params as ScenarioParams>::PYTHON_PHYSICS;
                        let common = Common { integrator, action_sign, max_steps };
                        <$params as ScenarioParams>::from_python(kwargs).map(|p| {
                            p.and_then(|p| {
                                p.check()?;
                                Ok(p.build(&common))
                            })
                        })
                    })*
                    ScenarioKind::Python | ScenarioKind::Rust => None,
                }
            }
        }

        impl EnvConfig {
            /// The chosen scenario, built from its parameters (`Err` for a Python env, which
            /// only the Python package makes).
            pub fn scenario(&self) -> Result<Box<dyn Scenario>, String> {
                let c = self.common();
                match self.scenario {
                    $(ScenarioKind::$kind => Ok(self.$name.build(&c)),)*
                    ScenarioKind::Python => Err(PYTHON_ONLY.to_string()),
                    ScenarioKind::Rust => Err(RUST_ONLY.to_string()),
                }
            }

            /// The chosen scenario's first impossible parameter, as (dotted key, message).
            pub fn check_params(&self) -> Result<(), (String, String)> {
                match self.scenario {
                    $(ScenarioKind::$kind => self.$name.check().map_err(|(k, m)| {
                        (format!("env.{}.{k}", stringify!($name)), m)
                    }),)*
                    ScenarioKind::Rust => match &self.rust {
                        Some(r) => r.check(),
                        None => Err((
                            "env.rust".into(),
                            "missing: scenario = \"rust\" needs an [env.rust] table with the \
                             env's name = \"…\""
                                .into(),
                        )),
                    },
                    ScenarioKind::Python => match &self.python {
                        Some(p) => p.check(),
                        None => Err((
                            "env.python".into(),
                            "missing: scenario = \"python\" needs an [env.python] table with \
                             factory = \"module:function\""
                                .into(),
                        )),
                    },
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
    Simple => simple: simple::SimpleParams,
    SimplePush => simple_push: simple_push::PushParams,
    SimpleReference => simple_reference: simple_reference::ReferenceParams,
    SimpleSpeakerListener => simple_speaker_listener: simple_speaker_listener::SpeakerListenerParams,
    SimpleCrypto => simple_crypto: simple_crypto::CryptoParams,
    SimpleFormation => simple_formation: simple_formation::FormationParams,
    SimpleLine => simple_line: simple_line::LineParams,
    CollectTreasure => collect_treasure: collect_treasure::TreasureParams,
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

    /// A fresh environment seeded with `seed` (`Err` for a Python env).
    pub fn make(&self, seed: u64) -> Result<Env, String> {
        Ok(Env::new(self.scenario()?, self.max_steps, seed))
    }
}

/// Why the CLI cannot make a Python env.
pub const PYTHON_ONLY: &str = "scenario = \"python\" is a Python env: its runs are trained, \
     resumed and evaluated from Python (eamarl.train, eamarl.evaluate, or python -m eamarl)";

/// Why the CLI cannot make a Rust env of the user's own program.
pub const RUST_ONLY: &str = "scenario = \"rust\" is an environment of your own Rust program: \
     its runs are trained, resumed and evaluated from that program (eamarl::run::own::OwnEnv; \
     examples/own_env.rs)";

/// `[env.rust]`: an environment of the user's own Rust program, made by its
/// [`crate::run::own::OwnEnv`]. The run folder records the env's name and the parameters its maker
/// was given, so the program can make the same env to resume or evaluate the run (and an env of
/// another name is refused).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RustEnvConfig {
    /// The env's name, as its `OwnEnv` gives it.
    pub name: String,
    /// The parameters handed to its maker (free-form: the maker reads and checks them).
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub params: toml::Table,
}

impl RustEnvConfig {
    /// The first impossible value, as (dotted key, message).
    pub fn check(&self) -> Result<(), (String, String)> {
        if self.name.trim().is_empty() {
            return Err(("env.rust.name".into(), "is empty".into()));
        }
        Ok(())
    }
}

/// `[env.python]`: a PettingZoo parallel env stepped through Python callbacks. The Python
/// package fills it in from `eamarl.train(env_fn, …)`, so that the run folder says what it
/// trained on and a resume or an evaluation can make the env again.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PythonEnvConfig {
    /// The env's constructor as an import path, `module:attribute` (`mpe2.simple_spread_v3:parallel_env`).
    pub factory: String,
    /// Keyword arguments of the constructor.
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub kwargs: toml::Table,
    /// Agents the user declares interchangeable (by name): EA shuffles only within these.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub groups: Vec<Vec<String>>,
    /// Teams (name → agents), each of which may have its own learner (`[teams.<name>]`);
    /// empty: one team, `agents`.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub teams: std::collections::BTreeMap<String, Vec<String>>,
    /// Teams whose agents compete with each other (the players of a two-player game in the
    /// one default team, `agents`): PettingZoo does not say, so the user does. A team learner
    /// (QMIX, VDN), which trains a team on its summed reward, refuses them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub competitive: Vec<String>,
    /// The agents whose observation space is a multi-dimensional `Box` (an image, a grid), with
    /// its shape: eamarl flattens each such observation row-major (numpy's C order) into one row.
    /// The run that trained records them; an env made again for the run must give the same.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub obs_shapes: std::collections::BTreeMap<String, Vec<usize>>,
}

impl PythonEnvConfig {
    /// The one line that refuses to import a run's recorded constructor without the user's
    /// consent: a run folder is data, and importing `factory` and calling it with `kwargs` runs
    /// whatever code they name. `config` is the file that records them.
    pub fn untrusted(&self, config: &std::path::Path) -> String {
        let kwargs = serde_json::to_string(&self.kwargs).unwrap_or_default();
        format!(
            "{}: records its env as env.python.factory = {:?} with kwargs {kwargs}; eamarl \
             imports and calls a run's recorded code only with your consent: pass the env's \
             constructor (env_fn= in Python; --env {} on the command line, which must match) \
             or, if you trust who made this run, trust_env=True / --trust-env",
            config.display(),
            self.factory,
            self.factory
        )
    }

    /// The first impossible value, as (dotted key, message): the agents' names are checked
    /// where the env is made (only it knows them).
    pub fn check(&self) -> Result<(), (String, String)> {
        let ok = self
            .factory
            .split_once(':')
            .is_some_and(|(m, a)| !m.trim().is_empty() && !a.trim().is_empty());
        if !ok {
            return Err((
                "env.python.factory".into(),
                format!(
                    "{:?} is not an import path like \"module:function\"",
                    self.factory
                ),
            ));
        }
        for (k, g) in self.groups.iter().enumerate() {
            if g.is_empty() {
                return Err((format!("env.python.groups[{k}]"), "is empty".into()));
            }
        }
        Ok(())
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
            assert_eq!(env.scenario().unwrap().name(), k.name());
        }
        assert_eq!(
            ScenarioKind::from_name("simple_tag_v3"),
            Some(ScenarioKind::SimpleTag)
        );
        assert_eq!(
            ScenarioKind::from_name("simple_speaker_listener_v4"),
            Some(ScenarioKind::SimpleSpeakerListener)
        );
        assert_eq!(ScenarioKind::from_name("simple_football"), None);
    }

    #[test]
    fn the_python_modules_run_their_scenarios_physics() {
        use crate::env::world::Integrator;
        let world = |k: ScenarioKind, kw: serde_json::Value| {
            k.from_python(&kw, 25).unwrap().unwrap().make_world()
        };
        // mpe2's modules: mpe2's integrator and signs; UAV-MBS: the paper's (the original's)
        let kw = serde_json::json!({"N": 3, "local_ratio": 0.5, "max_cycles": 25});
        let spread = world(ScenarioKind::SimpleSpread, kw);
        assert_eq!(
            (spread.integrator, spread.action_sign),
            (Integrator::Mpe2, ActionSign::Mpe2)
        );
        let uav = world(ScenarioKind::UavMbs, serde_json::json!({"max_cycles": 25}));
        assert_eq!(
            (uav.integrator, uav.action_sign),
            (Integrator::Original, ActionSign::Original)
        );
    }
}
