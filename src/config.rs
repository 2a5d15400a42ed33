//! Experiment configuration: TOML files → [`RunConfig`] → one validated [`Resolved`] run.
//!
//! Precedence: CLI flags > `--set` > file > defaults, applied by [`resolve`], the one place a
//! run's configuration is validated and its environment spec and per-agent learner table are
//! built; train, eval, render, bench and sweep borrow what it returns. Unknown keys, wrong types
//! and impossible values are errors that name the file and the key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::algo::settings::{
    AlgoConfig, AlgoKind, EaConfig, EaMinibatch, Learner, Matd3Config, ShareParams, UpdateOrder,
};
use crate::data::augment::Groups;
pub use crate::data::per::PerConfig;
pub use crate::env::scenarios::{EnvConfig, PythonEnvConfig, ScenarioKind};
use crate::env::{EnvError, EnvSpec, Environment};
use std::sync::Arc;

/// A configuration problem: which file, which key, what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {key}: {message}")]
pub struct ConfigError {
    pub file: String,
    pub key: String,
    pub message: String,
}

pub use crate::device::DeviceKind;

/// One team's learner: what differs from `[algo]` (`[teams.<team>]`; unset keys take
/// `[algo]`'s, and a `[teams.<team>.ea]` or `.per` table replaces `[algo.ea]` / `[algo.per]`
/// whole).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeamConfig {
    /// `maddpg`, `ddpg`, `matd3`, `masac`, `qmix` or `vdn`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<AlgoKind>,
    /// Adam learning rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lr: Option<f64>,
    /// Experience Augmentation for this team's agents.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ea: Option<EaConfig>,
    /// Prioritized replay for this team's agents.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per: Option<PerConfig>,
    /// Parameter sharing within this team's homogeneous groups.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub share_params: Option<ShareParams>,
}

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

/// The command-line flags that override a config (`None`: keep the config's).
#[derive(Clone, Debug, Default)]
pub struct Flags {
    pub seed: Option<u64>,
    pub episodes: Option<usize>,
    pub device: Option<DeviceKind>,
    pub name: Option<String>,
    pub threads: Option<usize>,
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
    let Flags {
        seed,
        episodes,
        device,
        name,
        threads,
    } = flags.clone();
    cfg.seed = seed.unwrap_or(cfg.seed);
    cfg.train.episodes = episodes.unwrap_or(cfg.train.episodes);
    cfg.device = device.unwrap_or(cfg.device);
    cfg.name = name.unwrap_or(cfg.name);
    cfg.threads = threads.unwrap_or(cfg.threads);
    if new_run {
        cfg.fix_anneal();
    }
    let given = [
        (seed.is_some(), "--seed"),
        (episodes.is_some(), "--episodes"),
        (device.is_some(), "--device"),
        (flags.name.is_some(), "--name"),
        (threads.is_some(), "--threads"),
    ];
    let flagged: Vec<&str> = given.iter().filter(|g| g.0).map(|g| g.1).collect();
    let source = if flagged.is_empty() {
        file
    } else {
        format!("{file} with {}", flagged.join(" "))
    };
    cfg.resolve_with(&source, maker)
}

crate::settings! {
    
    pub struct TrainConfig {
        /// Training episodes.
        pub episodes: usize = 20_000,
        /// Episodes per metrics.csv row.
        pub log_every: usize = 1000,
        /// Episodes between checkpoints (one more is written at the end).
        pub save_every: usize = 5000,
        /// Keep the newest K valid checkpoints (unset: all).
        pub keep_checkpoints: Option<usize> = None,
        /// Persist the replay buffer with each checkpoint (incrementally), so `--resume` continues
        /// exactly; false: resume refills the buffer by warm-up.
        pub save_buffer: bool = true,
        /// Evaluate every K training episodes, and at the end: `eval_episodes` episodes with
        /// exploration off on an env of their own, one `eval.csv` row each; 0: no evaluation.
        pub eval_every: usize = 0,
        /// Episodes per evaluation (the same episodes every time: those of `eval_seed`).
        pub eval_episodes: usize = 10,
        /// Evaluate with exploration off (softmax mode, tanh without noise); false: sampled
        /// actions, from the evaluation seed's own noise stream.
        pub eval_greedy: bool = true,
        /// Seed of the evaluation episodes (`eamarl eval --seed`); unset: the run's seed + 1000.
        pub eval_seed: Option<u64> = None,
        /// Write TensorBoard event files (`runs/<name>/events.out.tfevents.eamarl`): every
        /// metrics.csv and eval.csv column as a scalar, the episode as the step.
        pub tensorboard: bool = false,
    }
}

/// Everything a run needs: the TOML file's tables (`[env]`, `[algo]`, `[train]`, `[eval]`,
/// `[teams.<team>]`) as typed settings, every key with its default (docs/configs.md lists
/// them all).
///
/// # Example
///
/// ```
/// use eamarl::config::RunConfig;
///
/// let text = "name = \"spread-ea3\"\n[env]\nscenario = \"simple_spread\"\n[algo.ea]\ntimes = 3\n";
/// let cfg = RunConfig::from_toml(text, "ea3.toml")?;
/// assert_eq!((cfg.algo.kind.name().as_str(), cfg.algo.ea.times), ("maddpg", 3));
/// assert_eq!(cfg.algo.batch_size, 1024); // the paper's settings are the defaults
/// // the file a run folder keeps: every key written out, read back the same
/// assert_eq!(RunConfig::from_toml(&cfg.to_toml(), "config.toml")?, cfg);
///
/// // bad input is one line naming the file and the key
/// let bad = |algo: &str| {
///     let text = format!("name = \"x\"\n[env]\nscenario = \"simple_spread\"\n[algo]\n{algo}\n");
///     RunConfig::from_toml(&text, "x.toml").unwrap_err().to_string()
/// };
/// assert!(bad("batchsize = 64").starts_with("x.toml: algo.batchsize: line 5: unknown field"));
/// assert_eq!(bad("gamma = 1.5"), "x.toml: algo.gamma: 1.5 is outside (0, 1]");
/// # Ok::<(), eamarl::config::ConfigError>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Run name: outputs go to `runs/<name>/`.
    pub name: String,
    /// Master seed: environment resets, network init, noise and sampling derive from it.
    #[serde(default)]
    pub seed: u64,
    /// `ndarray` or `flex`.
    #[serde(default = "default_device")]
    pub device: DeviceKind,
    /// Compute threads for the networks (1 is fastest on 2 cores at these sizes).
    #[serde(default = "default_threads")]
    pub threads: usize,
    pub env: EnvConfig,
    #[serde(default)]
    pub algo: AlgoConfig,
    #[serde(default)]
    pub train: TrainConfig,
    /// Per-team learners (`[teams.predators]`, …); teams without a section use `[algo]`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub teams: BTreeMap<String, TeamConfig>,
}

fn default_threads() -> usize {
    1
}

fn default_device() -> DeviceKind {
    DeviceKind::Ndarray
}

/// Line (1-based) of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..char_floor(text, offset)].matches('\n').count() + 1
}

/// The largest char boundary of `text` at or before `offset`.
fn char_floor(text: &str, offset: usize) -> usize {
    let mut o = offset.min(text.len());
    while !text.is_char_boundary(o) {
        o -= 1;
    }
    o
}

/// The dotted key a TOML parse error points at, reconstructed from the source text.
fn key_at(text: &str, offset: usize) -> String {
    let mut table = String::new();
    let upto = &text[..char_floor(text, offset)];
    for line in upto.lines() {
        let l = line.trim();
        if l.starts_with('[') && l.ends_with(']') {
            table = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
        }
    }
    let line_start = upto.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    let key = line.split('=').next().unwrap_or("").trim();
    let key = if key.starts_with('[') || line.find('=').is_none() {
        ""
    } else {
        key
    };
    match (table.is_empty(), key.is_empty()) {
        (true, true) => "(top level)".to_string(),
        (true, false) => key.to_string(),
        (false, true) => table,
        (false, false) => format!("{table}.{key}"),
    }
}

impl RunConfig {
    /// Parse TOML text (types and unknown keys checked, values not yet); `file` names the
    /// source in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ConfigError> {
        let cfg: RunConfig = toml::from_str(text).map_err(|e| {
            let (key, line) = match e.span() {
                Some(span) => (key_at(text, span.start), line_of(text, span.start)),
                None => ("(top level)".to_string(), 0),
            };
            let msg = e.message().replace('\n', " ");
            ConfigError {
                file: file.to_string(),
                key,
                message: if line > 0 {
                    format!("line {line}: {msg}")
                } else {
                    msg
                },
            }
        })?;
        Ok(cfg)
    }

    /// [`RunConfig::parse`], then the checks a run makes ([`RunConfig::resolve`]): a complete
    /// file, valid as it stands.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        Ok(Self::parse(text, file)?.resolve(file)?.cfg)
    }

    /// Read a config file (parsed, not yet validated: see [`resolve`]).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.display().to_string(),
            key: "(file)".into(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Read a config file and apply `overrides` (dotted key, TOML value) on top of it, as if
    /// the file had said so; errors name the file and the key (`file with --set k=v: k: …`).
    pub fn load_with(
        path: &Path,
        overrides: &[(String, toml::Value)],
    ) -> Result<Self, ConfigError> {
        if overrides.is_empty() {
            return Self::load(path);
        }
        let file = path.display().to_string();
        Self::with_overrides(read_table(path)?, &file, overrides)
    }

    /// A new run's configuration on a Python env (what `eamarl.train` trains): the config file
    /// `base` (or the defaults) with `name`, its `[env]` replaced by `env`, then `overrides`
    /// (dotted key, TOML value) applied; errors name `base` (or `source`) and the key.
    pub fn for_python_env(
        base: Option<&Path>,
        source: &str,
        name: &str,
        env: &EnvConfig,
        overrides: &[(String, toml::Value)],
    ) -> Result<Self, ConfigError> {
        let file = base.map_or_else(|| source.to_string(), |p| p.display().to_string());
        let mut table = match base {
            Some(path) => read_table(path)?,
            None => toml::Table::new(),
        };
        table.insert("name".into(), toml::Value::String(name.to_string()));
        let env = toml::Value::try_from(env).map_err(|e| ConfigError {
            file: file.clone(),
            key: "env".into(),
            message: e.to_string(),
        })?;
        table.insert("env".into(), env);
        Self::with_overrides(table, &file, overrides)
    }

    /// `table` (read from `file`) with `overrides` (dotted key, TOML value) applied, parsed;
    /// errors name `file`, with the overrides, and the key.
    fn with_overrides(
        mut table: toml::Table,
        file: &str,
        overrides: &[(String, toml::Value)],
    ) -> Result<Self, ConfigError> {
        let mut source = file.to_string();
        for (key, value) in overrides {
            set_dotted(&mut table, key, value.clone()).map_err(|message| ConfigError {
                file: file.to_string(),
                key: key.clone(),
                message,
            })?;
            source += &format!(" with {key} = {value}");
        }
        let text = toml::to_string(&table).expect("a TOML table always serialises");
        Self::parse(&text, &source)
    }

    /// Whether the agents' updates of a slot run as parallel tasks: `threads > 1` under the
    /// simultaneous order (the reference order updates agents one after another, so there its
    /// threads are burn's intra-op threads).
    pub fn parallel_agents(&self) -> bool {
        self.threads > 1 && self.algo.update_order == UpdateOrder::Simultaneous
    }

    /// Threads of ndarray's matrix products: one per task when the agents run in parallel
    /// (not a pool beside ours), the run's threads otherwise.
    pub fn matmul_threads(&self) -> usize {
        if self.parallel_agents() {
            1
        } else {
            self.threads
        }
    }

    /// The config as a TOML file. A Python env's `[env]` holds only what applies to it (no
    /// built-in scenario's table, no particle-world option).
    pub fn to_toml(&self) -> String {
        let own = match self.env.scenario {
            ScenarioKind::Python => "python",
            ScenarioKind::Rust => "rust",
            _ => return toml::to_string_pretty(self).expect("a RunConfig always serialises"),
        };
        let mut v = toml::Value::try_from(self).expect("a RunConfig always serialises");
        if let Some(env) = v.get_mut("env").and_then(|e| e.as_table_mut()) {
            env.retain(|k, v| {
                k == own || !(v.is_table() || k == "integrator" || k == "action_sign")
            });
        }
        toml::to_string_pretty(&v).expect("a TOML value always serialises")
    }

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
        crate::algo::check_capabilities(&spec, &learners).map_err(at)?;
        Ok(Resolved {
            spec,
            learners,
            maker,
            cfg: self,
        })
    }

    /// Build and check every agent's learner; errors name `file` and the key.
    fn learners_of(&self, spec: &EnvSpec, file: &str) -> Result<Vec<Learner>, ConfigError> {
        let err = |key: String, message: String| ConfigError {
            file: file.to_string(),
            key,
            message,
        };
        for name in self.teams.keys() {
            if !spec.teams.iter().any(|(t, _)| t == name) {
                let known: Vec<&str> = spec.teams.iter().map(|(t, _)| t.as_str()).collect();
                return Err(err(
                    format!("teams.{name}"),
                    format!("{} has the teams {}", spec.scenario, known.join(", ")),
                ));
            }
        }
        let a = &self.algo;
        let mut out: Vec<Option<Learner>> = vec![None; spec.n_agents()];
        for (team, members) in &spec.teams {
            let t = self.teams.get(team).cloned().unwrap_or_default();
            let (ea_key, per_key, lr_key) = if self.teams.contains_key(team) {
                (
                    if t.ea.is_some() {
                        format!("teams.{team}.ea")
                    } else {
                        "algo.ea".into()
                    },
                    if t.per.is_some() {
                        format!("teams.{team}.per")
                    } else {
                        "algo.per".into()
                    },
                    if t.lr.is_some() {
                        format!("teams.{team}.lr")
                    } else {
                        "algo.lr".into()
                    },
                )
            } else {
                ("algo.ea".into(), "algo.per".into(), "algo.lr".into())
            };
            let lr = t.lr.unwrap_or(a.lr);
            if !(lr > 0.0 && lr.is_finite()) {
                return Err(err(lr_key, format!("{lr} must be a positive number")));
            }
            let ea = t.ea.unwrap_or_else(|| a.ea.clone());
            if a.updates_per_interval == 0 && ea.times == 0 {
                return Err(err(
                    "algo.updates_per_interval".into(),
                    format!("0 ordinary and 0 EA updates: team {team} would not train"),
                ));
            }
            if ea.times > 1000 {
                return Err(err(
                    format!("{ea_key}.times"),
                    format!("{} is more than 1000", ea.times),
                ));
            }
            let mut groups = ea.groups.clone().unwrap_or_else(|| spec.groups.clone());
            if ea.own_team {
                // groups outside the team stay fixed: split them into singletons
                groups = groups
                    .into_iter()
                    .flat_map(|g| {
                        if g.iter().all(|m| members.contains(m)) {
                            vec![g]
                        } else {
                            g.into_iter().map(|m| vec![m]).collect()
                        }
                    })
                    .collect();
            }
            let groups =
                Groups::new(groups, spec).map_err(|m| err(format!("{ea_key}.groups"), m))?;
            if ea.times > 0 && !ea.include_identity && groups.n_permutations() < 2 {
                let hint = if self.env.scenario == ScenarioKind::Python {
                    "; EA shuffles only agents declared interchangeable: name them with \
                     groups=[[...]] (env.python.groups)"
                } else {
                    ""
                };
                return Err(err(
                    format!("{ea_key}.groups"),
                    format!(
                        "no group has two members: there is no permutation to augment with{hint}"
                    ),
                ));
            }
            let per = t.per.unwrap_or_else(|| a.per.clone());
            if let Err((key, m)) = per.check() {
                return Err(err(format!("{per_key}.{key}"), m));
            }
            let share = t.share_params.unwrap_or(a.share_params);
            let shared: Vec<Vec<usize>> = spec
                .groups
                .iter()
                .map(|g| {
                    g.iter()
                        .copied()
                        .filter(|m| members.contains(m))
                        .collect::<Vec<_>>()
                })
                .filter(|g| g.len() > 1)
                .collect();
            if share.actor() && shared.is_empty() {
                let key = if t.share_params.is_some() {
                    format!("teams.{team}.share_params")
                } else {
                    "algo.share_params".into()
                };
                return Err(err(
                    key,
                    format!(
                        "team {team} has no group of two or more interchangeable agents: there is nothing to share"
                    ),
                ));
            }
            for &m in members {
                out[m] = Some(Learner {
                    team: team.clone(),
                    kind: t.kind.unwrap_or(a.kind),
                    lr,
                    ea: ea.clone(),
                    per: per.clone(),
                    groups: groups.clone(),
                    share,
                    shared: shared.clone(),
                });
            }
        }
        Ok(out
            .into_iter()
            .map(|l| l.expect("EnvSpec::check: the teams cover every agent"))
            .collect())
    }

    /// Fix PER's β schedule (`anneal_episodes`) of `[algo.per]` and of every team's `per` at
    /// the current `train.episodes`, where unset: a new run does this once, so extending it
    /// later keeps the schedule.
    pub fn fix_anneal(&mut self) {
        let e = self.train.episodes;
        let fix = |p: &mut PerConfig| {
            p.anneal_episodes.get_or_insert(e);
        };
        fix(&mut self.algo.per);
        for t in self.teams.values_mut() {
            if let Some(p) = t.per.as_mut() {
                fix(p);
            }
        }
    }

    /// What a checkpoint must agree with to be loaded into this config: the environment
    /// (scenario, sizes, rewards, physics options) and the networks' shapes, as dotted keys,
    /// with the defaults of this config's scenario beside them.
    pub fn setup(&self) -> Setup {
        let mut keys = env_setup(&self.env);
        // an option a later version added is absent from the checkpoints an earlier one
        // wrote: there it had its default's behaviour
        let defaults = toml::from_str::<EnvConfig>(&format!(
            "scenario = {}",
            toml::Value::try_from(self.env.scenario).expect("scenario serialises")
        ))
        .map(|d| env_setup(&d))
        .unwrap_or_default();
        let out = &mut keys;
        out.insert(
            "algo.kind".into(),
            format!("{:?}", self.algo.kind).to_lowercase(),
        );
        out.insert("algo.hidden".into(), self.algo.hidden.to_string());
        // which networks exist (a checkpoint before sharing was an option had none shared)
        out.insert(
            "algo.share_params".into(),
            self.algo.share_params.as_str().into(),
        );
        for (team, t) in &self.teams {
            if let Some(k) = t.kind {
                out.insert(
                    format!("teams.{team}.kind"),
                    format!("{k:?}").to_lowercase(),
                );
            }
            if let Some(s) = t.share_params {
                out.insert(format!("teams.{team}.share_params"), s.as_str().into());
            }
        }
        let mut defaults = defaults;
        defaults.insert("algo.share_params".into(), ShareParams::No.as_str().into());
        Setup { keys, defaults }
    }
}

/// What a checkpoint must agree with ([`RunConfig::setup`]): `keys`, as a checkpoint stores
/// them, and `defaults`, the value a key has had where a checkpoint lacks it (an option added
/// after the checkpoint was written).
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    pub keys: BTreeMap<String, String>,
    pub defaults: BTreeMap<String, String>,
}

/// `[env]` as dotted keys: the physics options and the chosen scenario's parameters.
fn env_setup(env: &EnvConfig) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut table = toml::Value::try_from(env).expect("env config serialises");
    // only the chosen scenario's parameters matter
    let chosen = toml::Value::try_from(env.scenario).expect("scenario serialises");
    if let (toml::Value::Table(t), Some(chosen)) = (&mut table, chosen.as_str()) {
        t.retain(|k, v| !v.is_table() || k == chosen);
    }
    flatten("env", &table, &mut out);
    out
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                flatten(&format!("{prefix}.{k}"), v, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// The replay buffer of `capacity` transitions must fit in this machine's memory.
fn check_buffer_memory(spec: &EnvSpec, capacity: usize) -> Result<(), (String, String)> {
    let row_bytes = 4 * (2 * spec.total_obs() + spec.total_act() + 2 * spec.n_agents());
    let need = capacity as u128 * row_bytes as u128;
    let limit = memory_bytes();
    if need > limit as u128 {
        return Err((
            "algo.buffer_capacity".into(),
            format!(
                "{capacity} transitions need {:.1} GB for the replay buffer; this machine has {:.1} GB",
                need as f64 / 1e9,
                limit as f64 / 1e9
            ),
        ));
    }
    Ok(())
}

impl TrainConfig {
    /// The first impossible value, as (dotted key, message).
    pub fn check(&self) -> Result<(), (String, String)> {
        let t = self;
        for (key, v) in [
            ("episodes", t.episodes),
            ("log_every", t.log_every),
            ("save_every", t.save_every),
        ] {
            if v == 0 {
                return Err((format!("train.{key}"), "must be at least 1".into()));
            }
        }
        if t.eval_every > 0 && t.eval_episodes == 0 {
            return Err((
                "train.eval_episodes".into(),
                "must be at least 1 when train.eval_every is on".into(),
            ));
        }
        if t.keep_checkpoints == Some(0) {
            return Err((
                "train.keep_checkpoints".into(),
                "must be at least 1 (leave it unset to keep all)".into(),
            ));
        }
        Ok(())
    }
}

/// This machine's memory (MemTotal), or 2^40 bytes where it cannot be read.
fn memory_bytes() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(1 << 40, |kb| kb * 1024)
}

/// The TOML table of the file `path`; errors name it (key `(file)`).
fn read_table(path: &Path) -> Result<toml::Table, ConfigError> {
    let bad = |message: String| ConfigError {
        file: path.display().to_string(),
        key: "(file)".into(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    toml::from_str(&text).map_err(|e| bad(e.message().replace('\n', " ")))
}

/// Set `key` (dotted: `algo.ea.times`) in `table`, creating the tables on its way.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.trim().is_empty()) {
        return Err("not a dotted key (like algo.ea.times)".into());
    }
    let (last, path) = parts.split_last().expect("split gives at least one part");
    let mut t = table;
    for (i, p) in path.iter().enumerate() {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("{} is a value, not a table", parts[..=i].join(".")))?;
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// A `KEY=VALUE` of the command line: the value is TOML (`3`, `0.01`, `true`, `"fresh"`),
/// and a bare word that is not TOML is taken as a string (`minibatch=fresh`).
pub fn parse_override(s: &str) -> Result<(String, toml::Value), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: expected KEY=VALUE (like algo.ea.times=3)"))?;
    let (k, v) = (k.trim(), v.trim());
    if k.is_empty() {
        return Err(format!("{s:?}: empty key"));
    }
    let value = toml::from_str::<toml::Table>(&format!("v = {v}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(v.to_string()));
    Ok((k.to_string(), value))
}

/// A run name must be one plain path component.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.trim().is_empty()
        || name == "."
        || name == ".."
        || name.contains(['/', '\\', '\0'])
        || name.starts_with('-')
    {
        return Err(format!(
            "{name:?} is not a valid run name (one folder name: no `/`, `\\`, `.` or `..`)"
        ));
    }
    Ok(())
}

/// Where a run's outputs live.
pub fn run_dir(runs_root: &Path, name: &str) -> PathBuf {
    runs_root.join(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = "name = \"t\"\n[env]\nscenario = \"simple_spread\"\n";

    #[test]
    fn defaults_fill_a_minimal_file() {
        let c = RunConfig::from_toml(MIN, "x.toml").unwrap();
        assert_eq!(c.algo.batch_size, 1024);
        assert_eq!(c.env.simple_spread.n_agents, 3);
    }

    #[test]
    fn wrong_type_names_the_key() {
        let text = format!("{MIN}[algo]\nlr = \"fast\"\n");
        let e = RunConfig::from_toml(&text, "x.toml").unwrap_err();
        assert_eq!(e.key, "algo.lr", "{e}");
        assert!(e.to_string().starts_with("x.toml: algo.lr: line 5"), "{e}");
    }

    #[test]
    fn resolved_config_round_trips() {
        let c = RunConfig::from_toml(MIN, "x.toml").unwrap();
        let back = RunConfig::from_toml(&c.to_toml(), "y.toml").unwrap();
        assert_eq!(c, back);
    }
}
