//! A Rust program's own environment (`eamarl::run::own`): it trains, resumes exactly and
//! evaluates with nothing posing as another env, and each rule of `Environment` it breaks is
//! one line naming it.

use std::path::Path;

use eamarl::config::{Flags, Source};
use eamarl::env::scenario::Agg;
use eamarl::env::{ActionHead, EnvError, EnvSpec, Environment, StepOutput, offsets};
use eamarl::rng::Pcg64;
use eamarl::run::own::OwnEnv;
use eamarl::run::train::{TrainOptions, train};
use eamarl::tools::eval::{Episodes, Policy, eval};

use crate::common::{TempDir, eamarl};

/// Which rule the test env breaks.
#[derive(Clone, Copy, PartialEq)]
enum Flaw {
    None,
    NeverTruncates,
    TeamsMissAnAgent,
    NoMetrics,
    /// Its unseeded resets draw from a source of their own (a process-wide counter, as
    /// `thread_rng` would be), not from its reset RNG.
    OwnRandomness,
    /// `reset(Some(seed))` does not re-seed.
    IgnoresSeed,
}

/// Two agents on a line, each stepping toward a target drawn at reset.
struct Line {
    spec: EnvSpec,
    flaw: Flaw,
    pos: [f64; 2],
    target: f64,
    obs: Vec<f64>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    metric: Vec<f64>,
    rng: Pcg64,
    t: usize,
}

fn line(flaw: Flaw, params: &toml::Table, seed: u64) -> Result<Box<dyn Environment>, EnvError> {
    let max_steps = params
        .get("max_steps")
        .and_then(|v| v.as_integer())
        .unwrap_or(10) as usize;
    let spec = EnvSpec {
        scenario: "line".into(),
        agent_names: vec!["a_0".into(), "a_1".into()],
        obs_dims: vec![2, 2],
        act_dims: vec![1, 1],
        act_heads: vec![ActionHead::Tanh; 2],
        obs_offsets: offsets(&[2, 2]),
        act_offsets: offsets(&[1, 1]),
        groups: vec![vec![0, 1]],
        teams: if flaw == Flaw::TeamsMissAnAgent {
            vec![("walkers".into(), vec![0])]
        } else {
            vec![("walkers".into(), vec![0, 1])]
        },
        cooperative: vec![true],
        metrics: if flaw == Flaw::NoMetrics {
            vec![]
        } else {
            vec![("distance", Agg::Mean)]
        },
        max_steps,
    };
    let mut env = Line {
        spec,
        flaw,
        pos: [0.0; 2],
        target: 0.0,
        obs: vec![0.0; 4],
        rewards: vec![0.0; 2],
        terminated: vec![false; 2],
        metric: vec![0.0],
        rng: Pcg64::from_seed_u64(seed),
        t: 0,
    };
    env.reset(Some(seed))?;
    Ok(Box::new(env))
}

impl Line {
    fn observe(&mut self) {
        for i in 0..2 {
            self.obs[2 * i] = self.pos[i];
            self.obs[2 * i + 1] = self.target - self.pos[i];
        }
    }
}

impl Environment for Line {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<&[f64], EnvError> {
        if let Some(s) = seed
            && !(self.flaw == Flaw::IgnoresSeed && self.t > 0)
        {
            self.rng = Pcg64::from_seed_u64(s);
        }
        if self.flaw == Flaw::IgnoresSeed {
            self.t = 1; // later seeded resets are ignored
        }
        self.pos = [self.rng.uniform(-1.0, 1.0), self.rng.uniform(-1.0, 1.0)];
        self.target = self.rng.uniform(-1.0, 1.0);
        if self.flaw == Flaw::OwnRandomness && seed.is_none() {
            static ELSEWHERE: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
            let k = ELSEWHERE.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            self.target += k as f64 * 1e-3;
        }
        if self.flaw != Flaw::IgnoresSeed {
            self.t = 0;
        }
        self.observe();
        Ok(&self.obs)
    }
    fn step(&mut self, actions: &[f32]) -> Result<StepOutput<'_>, EnvError> {
        for i in 0..2 {
            self.pos[i] += 0.2 * actions[i] as f64;
        }
        let d = ((self.pos[0] - self.target).abs() + (self.pos[1] - self.target).abs()) / 2.0;
        self.rewards = vec![-d; 2];
        self.metric[0] = d;
        self.t += 1;
        self.observe();
        Ok(StepOutput {
            observations: &self.obs,
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated: self.flaw != Flaw::NeverTruncates && self.t >= self.spec.max_steps,
        })
    }
    fn observations(&self) -> &[f64] {
        &self.obs
    }
    fn step_metrics(&mut self) -> &[f64] {
        &self.metric
    }
    fn rng(&self) -> &Pcg64 {
        &self.rng
    }
    fn set_rng(&mut self, rng: Pcg64) {
        self.rng = rng;
    }
}

fn own(flaw: Flaw) -> OwnEnv {
    OwnEnv::new("line", move |p, seed| line(flaw, p, seed))
}

const CONFIG: &str = "name = \"own\"\nseed = 4\n[env]\nscenario = \"rust\"\nmax_steps = 10\n\
    [env.rust]\nname = \"line\"\n[env.rust.params]\nmax_steps = 10\n[algo]\nhidden = 16\n\
    batch_size = 32\nbuffer_capacity = 1000\nwarmup = 40\ntrain_every = 10\n[algo.ea]\ntimes = 1\n\
    [train]\nepisodes = 12\nlog_every = 2\nsave_every = 6\neval_every = 4\neval_episodes = 2\n";

fn write_config(dir: &Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("own.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn without_wall(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            c.remove(2);
            c.join(",") + "\n"
        })
        .collect()
}

#[test]
fn an_own_rust_env_trains_resumes_exactly_and_evaluates() {
    let t = TempDir::new("own");
    let cfg = write_config(t.path(), CONFIG);
    let env = own(Flaw::None);
    let named = |name: &str, episodes| Flags {
        name: Some(name.into()),
        episodes,
        ..Flags::default()
    };
    let file = |flags: &Flags| {
        env.resolve(
            Source::File {
                path: &cfg,
                set: &[],
            },
            flags,
        )
    };
    let whole = file(&named("whole", None)).unwrap();
    let s = train(&whole, &TrainOptions::new(t.path())).unwrap();
    assert_eq!((s.status.as_str(), s.episodes), ("finished", 12));
    assert!(s.update_rounds > 0);
    // the run folder records the env as it is: scenario "rust", its name and params, nothing
    // of a particle world or a Python env
    let recorded = std::fs::read_to_string(t.path().join("whole/config.toml")).unwrap();
    let v: toml::Table = recorded.parse().unwrap();
    let e = v["env"].as_table().unwrap();
    assert_eq!(e["scenario"].as_str(), Some("rust"));
    assert_eq!(e["rust"]["name"].as_str(), Some("line"));
    assert_eq!(e["rust"]["params"]["max_steps"].as_integer(), Some(10));
    assert!(
        !e.contains_key("python")
            && !e.contains_key("simple_spread")
            && !e.contains_key("integrator"),
        "{recorded}"
    );
    // stopped at 6 and resumed: the same run (metrics and evaluations)
    let half = file(&named("halves", Some(6))).unwrap();
    train(&half, &TrainOptions::new(t.path())).unwrap();
    let dir = t.path().join("halves");
    let more = Flags {
        episodes: Some(12),
        ..Flags::default()
    };
    let rest = env.resolve(Source::Run(&dir), &more).unwrap();
    let resume = TrainOptions {
        resume: true,
        ..TrainOptions::new(t.path())
    };
    train(&rest, &resume).unwrap();
    assert_eq!(
        without_wall(&t.path().join("whole/metrics.csv")),
        without_wall(&dir.join("metrics.csv"))
    );
    // eval.csv too, but for the evaluation the shorter run made at its end (episode 6)
    let evals = |p: &Path| -> Vec<String> {
        without_wall(p)
            .lines()
            .filter(|l| !l.starts_with("6,"))
            .map(String::from)
            .collect()
    };
    let halves_eval = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
    assert!(
        halves_eval.lines().any(|l| l.starts_with("6,")),
        "{halves_eval}"
    );
    assert_eq!(
        evals(&t.path().join("whole/eval.csv")),
        evals(&dir.join("eval.csv"))
    );
    // evaluated from its folder
    let again = env
        .resolve(Source::Run(&t.path().join("whole")), &Flags::default())
        .unwrap();
    let r = eval(
        &again,
        Some(&t.path().join("whole")),
        &Episodes {
            policy: Policy::Trained,
            checkpoint: "latest".into(),
            episodes: 3,
            seed: 0,
            greedy: true,
        },
    )
    .unwrap();
    assert_eq!((r.trained_episodes, r.episodes), (12, 3));
    assert!(
        r.metrics
            .iter()
            .any(|m| m.name == "distance" && m.mean.is_finite())
    );
    // another env's name is refused, and so is the CLI, in one line each
    let other = OwnEnv::new("walk", |p, s| line(Flaw::None, p, s));
    let e = other
        .resolve(Source::Run(&t.path().join("whole")), &Flags::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains(
            "whole/config.toml: env.rust.name: \"line\" is the run's env; the env given is \"walk\""
        ),
        "{e}"
    );
    for args in [
        vec!["train", "--config", cfg.to_str().unwrap(), "--quiet"],
        vec!["eval", "--run", t.path().join("whole").to_str().unwrap()],
    ] {
        let out = eamarl(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(
            err.trim().lines().count() == 1
                && err.contains("env.scenario")
                && err.contains("an environment of your own Rust program"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn each_broken_rule_of_an_own_env_is_one_line_naming_it() {
    let t = TempDir::new("own-rules");
    let cfg = write_config(t.path(), CONFIG);
    let resolve = |flaw| {
        own(flaw)
            .resolve(
                Source::File {
                    path: &cfg,
                    set: &[],
                },
                &Flags::default(),
            )
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    assert_eq!(resolve(Flaw::None), Ok(()));
    for (flaw, want) in [
        (
            Flaw::TeamsMissAnAgent,
            "env.rust: line: spec.teams hold agent 1 0 times",
        ),
        (Flaw::NoMetrics, "env.rust: line: spec.metrics is empty"),
        (
            Flaw::OwnRandomness,
            "env.rust: line: two envs from the same reset RNG state",
        ),
        (
            Flaw::IgnoresSeed,
            "env.rust: line: two envs reset with the same seed",
        ),
    ] {
        let e = resolve(flaw).unwrap_err();
        assert!(
            e.starts_with(cfg.to_str().unwrap()) && e.contains(want),
            "{e}"
        );
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    // an episode the env never truncates stops the run at spec.max_steps
    let run = own(Flaw::NeverTruncates)
        .resolve(
            Source::File {
                path: &cfg,
                set: &[],
            },
            &Flags::default(),
        )
        .unwrap();
    let e = train(&run, &TrainOptions::new(t.path()))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line: step 10 of an episode ended nothing")
            && e.contains("spec.max_steps = 10"),
        "{e}"
    );
    // the config's episode length and the env's must agree
    let cfg2 = write_config(
        t.path(),
        &CONFIG.replace("max_steps = 10\n[env.rust]", "max_steps = 25\n[env.rust]"),
    );
    let e = own(Flaw::None)
        .resolve(
            Source::File {
                path: &cfg2,
                set: &[],
            },
            &Flags::default(),
        )
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("env.max_steps: 25, but the env's spec.max_steps is 10"),
        "{e}"
    );
    // a config that is not scenario = "rust"
    let cfg3 = write_config(
        t.path(),
        "name = \"s\"\n[env]\nscenario = \"simple_spread\"\n",
    );
    let e = own(Flaw::None)
        .resolve(
            Source::File {
                path: &cfg3,
                set: &[],
            },
            &Flags::default(),
        )
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("env.scenario: is \"simple_spread\""), "{e}");
}
