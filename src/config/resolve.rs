//! [`resolve`]: file → `--set` → flags → one validated run, with what is built from it once
//! (the environment's spec and maker, every agent's learner).

use std::path::Path;
use std::sync::Arc;

use crate::algo::settings::Learner;
use crate::config::checks::check_buffer_memory;
use crate::config::overrides::Flags;
use crate::config::tables::{ConfigError, RunConfig, check_name};
use crate::env::scenarios::{EnvConfig, ScenarioKind};
use crate::env::{EnvError, EnvSpec, Environment};

/// A run's configuration, validated, with what is built from it once: the environment's spec,
/// what makes the environment, and every agent's learner. Made by [`resolve`] (or
/// [`RunConfig::resolve`]); train, eval, render, bench and sweep borrow it.
#[derive(Clone, Debug)]
pub struct Resolved {
    pub cfg: RunConfig,
    pub spec: EnvSpec,
    /// One learner per agent, in agent order.
    pub learners: Vec<Learner>,
    /// Makes the run's environment.
    pub maker: EnvMaker,
}

impl Resolved {
    /// A fresh environment of this run, reset with `seed`.
    /// Held to the episode-length rule ([`crate::env::Ruled`]).
    pub fn make_env(&self, seed: u64) -> Result<Box<dyn Environment>, crate::Error> {
        let env = (self.maker.0)(seed).map_err(|e| crate::Error::Env(e.0))?;
        Ok(Box::new(crate::env::Ruled::new(env)))
    }
}

/// What makes a run's environment, reset with a seed: the built-in scenarios' own
/// ([`EnvMaker::builtin`]), or the Python package's for a Python env.
#[derive(Clone)]
pub struct EnvMaker(pub Arc<MakeEnv>);

/// The function behind an [`EnvMaker`]: a seed in, a reset environment out.
pub type MakeEnv = dyn Fn(u64) -> Result<Box<dyn Environment>, EnvError> + Send + Sync;

impl EnvMaker {
    /// The built-in scenario of `env`.
    pub fn builtin(env: &EnvConfig) -> Self {
        let env = env.clone();
        Self(Arc::new(move |seed| {
            env.make(seed)
                .map(|e| Box::new(e) as Box<dyn Environment>)
                .map_err(EnvError)
        }))
    }
}

impl std::fmt::Debug for EnvMaker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("EnvMaker")
    }
}

/// Where a run's configuration comes from.
#[derive(Clone, Copy)]
pub enum Source<'a> {
    /// A config file and `--set` overrides (dotted key, TOML value): a new run.
    File {
        path: &'a Path,
        set: &'a [(String, toml::Value)],
    },
    /// An existing run folder's `config.toml`: the run goes on, under the folder's name.
    Run(&'a Path),
}

/// file → `--set` → flags → one validated run: the only place a run's configuration is put
/// together. A new run (`Source::File`) fixes PER's β schedule at its episodes
/// ([`RunConfig::fix_anneal`]); a resumed one keeps its folder's config as it was written.
///
/// # Example
///
/// `eamarl train --config configs/spread/ea3.toml --set algo.share_params="all" --episodes 500`:
///
/// ```
/// use eamarl::config::{Flags, Source, resolve};
///
/// let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/spread/ea3.toml"));
/// let set = [("algo.share_params".to_string(), toml::Value::from("all"))];
/// let flags = Flags { episodes: Some(500), ..Flags::default() };
/// let run = resolve(Source::File { path, set: &set }, &flags)?;
/// assert_eq!((run.cfg.name.as_str(), run.cfg.train.episodes), ("spread-ea3", 500));
/// assert_eq!(run.spec.groups, vec![vec![0, 1, 2]]); // spread's three agents: one EA group
/// assert_eq!(run.learners.len(), 3); // a learner per agent (sharing makes them one group's)
/// # Ok::<(), eamarl::config::ConfigError>(())
/// ```
pub fn resolve(source: Source<'_>, flags: &Flags) -> Result<Resolved, ConfigError> {
    resolve_with(source, flags, None)
}

/// [`resolve`] with the maker of a Python env (the Python package's; `None`: a built-in
/// scenario, and a Python env's config is refused).
pub fn resolve_with(
    source: Source<'_>,
    flags: &Flags,
    maker: Option<EnvMaker>,
) -> Result<Resolved, ConfigError> {
    let (mut cfg, file, new_run) = match source {
        Source::File { path, set } => (
            RunConfig::load_with(path, set)?,
            path.display().to_string(),
            true,
        ),
        Source::Run(dir) => {
            let path = dir.join("config.toml");
            let mut cfg = RunConfig::load(&path)?;
            // the folder is the run, whatever name its config carries
            if let Some(name) = dir.file_name() {
                cfg.name = name.to_string_lossy().to_string();
            }
            (cfg, path.display().to_string(), false)
        }
    };
    let flagged = flags.apply(&mut cfg);
    if new_run {
        cfg.fix_anneal();
    }
    let source = if flagged.is_empty() {
        file
    } else {
        format!("{file} with {}", flagged.join(" "))
    };
    cfg.resolve_with(&source, maker)
}

impl RunConfig {
    /// Check every value that could make the run impossible or meaningless, and build what
    /// the run is made from: its environment spec and every agent's learner. Errors name
    /// `file` (the config's source) and the key.
    pub fn resolve(self, file: &str) -> Result<Resolved, ConfigError> {
        self.resolve_with(file, None)
    }

    /// [`RunConfig::resolve`] with the maker of a Python env (see [`resolve_with`]).
    pub fn resolve_with(
        self,
        file: &str,
        maker: Option<EnvMaker>,
    ) -> Result<Resolved, ConfigError> {
        let at = |(key, message): (String, String)| ConfigError {
            file: file.to_string(),
            key,
            message,
        };
        check_name(&self.name).map_err(|m| at(("name".into(), m)))?;
        if self.threads == 0 || self.threads > 256 {
            let m = format!("{} is outside 1..=256", self.threads);
            return Err(at(("threads".into(), m)));
        }
        let e = &self.env;
        if e.max_steps == 0 || e.max_steps > 1_000_000 {
            let m = format!("{} is outside 1..=1000000", e.max_steps);
            return Err(at(("env.max_steps".into(), m)));
        }
        e.check_params().map_err(at)?;
        self.algo.check().map_err(at)?;
        self.train.check().map_err(at)?;
        // a Python env or a Rust program's own: made only by the maker its program gives
        let (external, key) = match e.scenario {
            ScenarioKind::Python => (Some(crate::env::scenarios::PYTHON_ONLY), "env.python"),
            ScenarioKind::Rust => (Some(crate::env::scenarios::RUST_ONLY), "env.rust"),
            _ => (None, "env"),
        };
        let maker = match (maker, external) {
            (Some(m), Some(_)) => m,
            (_, Some(why)) => return Err(at(("env.scenario".into(), why.into()))),
            (_, None) => EnvMaker::builtin(e),
        };
        let spec = (maker.0)(0)
            .map_err(|m| at((key.into(), m.0)))?
            .spec()
            .clone();
        spec.check().map_err(|m| at((key.into(), m)))?;
        check_buffer_memory(&spec, self.algo.buffer_capacity).map_err(at)?;
        // every agent's learner ([algo], or its team's section): EA, PER, lr
        let learners = self.learners_of(&spec, file)?;
        crate::algo::check_capabilities(&self.algo, &spec, &learners).map_err(at)?;
        Ok(Resolved {
            spec,
            learners,
            maker,
            cfg: self,
        })
    }
}
