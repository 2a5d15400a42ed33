//! Experiment configuration: TOML files → [`RunConfig`] → one validated [`Resolved`] run.
//!
//! Precedence: CLI flags > `--set` > file > defaults, applied by [`resolve`], the one place a
//! run's configuration is validated and its environment spec and per-agent learner table are
//! built; train, eval, render, bench and sweep borrow what it returns. Unknown keys, wrong types
//! and impossible values are errors that name the file and the key.
//!
//! ```text
//! config/tables.rs     RunConfig and its tables ([train], [teams.<team>]), the error type
//! config/parse.rs      TOML text → RunConfig, errors located at their key and line
//! config/overrides.rs  --set (dotted keys) and the command-line Flags on top of a file
//! config/resolve.rs    resolve: one validated run (spec, learners, the env's maker)
//! config/checks.rs     each agent's learner from [algo] and its team's table, checked
//! config/setup.rs      what a checkpoint must agree with (env and network shapes)
//! ```

mod checks;
mod overrides;
mod parse;
mod resolve;
mod setup;
mod tables;

pub use crate::algo::settings::{
    AlgoConfig, AlgoKind, EaConfig, EaMinibatch, Learner, Matd3Config, ShareParams, UpdateOrder,
};
pub use crate::data::per::PerConfig;
pub use crate::device::DeviceKind;
pub use crate::env::scenarios::{EnvConfig, PythonEnvConfig, ScenarioKind};
pub use overrides::{Flags, parse_override};
pub use resolve::{EnvMaker, MakeEnv, Resolved, Source, resolve, resolve_with};
pub use setup::Setup;
pub use tables::{ConfigError, RunConfig, TeamConfig, TrainConfig, check_name, run_dir};
