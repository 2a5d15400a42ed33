//! One file per CLI command: flags → resolved config → library call → print. Each returns the
//! library's [`Error`], which `main` turns into one line on stderr and an exit code.

mod bench;
mod conformance;
mod eval;
mod plot;
mod render;
mod report;
mod sweep;
mod train;

use std::path::Path;

use crate::Error;
use crate::cli::Command;

/// Run one parsed command (its episodes scaled down under
/// [`crate::cli::EXAMPLE_EPISODES`], as the manual's tested examples run).
pub fn run(command: Command) -> Result<(), Error> {
    match command.with_example_budget() {
        Command::Train(a) => train::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Render(a) => render::run(a),
        Command::Conformance(a) => conformance::run(a),
        Command::Report(a) => report::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Bench(a) => bench::run(a),
    }
}

/// Whether `dir` holds a run on a Python env (`scenario = "python"`): the CLI cannot make its
/// env, the Python package can.
fn python_env_run(dir: &Path) -> bool {
    crate::config::RunConfig::load(&dir.join("config.toml"))
        .is_ok_and(|c| c.env.scenario == crate::config::ScenarioKind::Python)
}

/// The flags that hand the user's consent on to `python -m eamarl` for the Python-env run in
/// `dir`, or the one line that refuses without it (nothing is imported, nothing started):
/// `--env` must name the constructor the run records, or `--trust-env` accepts whatever it is.
fn consent_args(dir: &Path, consent: &crate::cli::EnvConsent) -> Result<Vec<String>, Error> {
    let path = dir.join("config.toml");
    let cfg = crate::config::RunConfig::load(&path)?;
    let recorded = cfg
        .env
        .python
        .as_ref()
        .ok_or_else(|| Error::Usage(format!("{}: env.python: missing", path.display())))?;
    match &consent.env {
        Some(env) if *env == recorded.factory => Ok(vec!["--env".into(), env.clone()]),
        Some(env) => Err(Error::Usage(format!(
            "--env {env}: {} records its env as {:?}; nothing was imported",
            path.display(),
            recorded.factory
        ))),
        None if consent.trust_env => Ok(vec!["--trust-env".into()]),
        None => Err(Error::Usage(recorded.untrusted(&path))),
    }
}

/// Hand a command on a Python-env run to the Python package: `python -m eamarl ARGS` with the
/// interpreter `EAMARL_PYTHON` names (default `python3`), its output and exit code passed on.
/// While it runs this process ignores Ctrl-C, which the child handles (a checkpoint first).
fn delegate_to_python(args: &[String]) -> Result<(), Error> {
    let python = std::env::var("EAMARL_PYTHON").unwrap_or_else(|_| "python3".into());
    let missing = |why: String| {
        Error::Usage(format!(
            "{python}: {why}; a run on a Python env is evaluated and resumed by the eamarl Python \
             package (pip install ./python) in the Python EAMARL_PYTHON names"
        ))
    };
    let probe = std::process::Command::new(&python)
        .args([
            "-c",
            "import importlib.util, sys; sys.exit(importlib.util.find_spec('eamarl') is None)",
        ])
        .status()
        .map_err(|e| missing(format!("cannot start it ({e})")))?;
    if !probe.success() {
        return Err(missing("has no eamarl package".into()));
    }
    let mut child = std::process::Command::new(&python)
        .args(["-m", "eamarl"])
        .args(args)
        .spawn()
        .map_err(|e| missing(format!("cannot start it ({e})")))?;
    // SAFETY: sets one signal's disposition; the child already has its own.
    let before = unsafe { libc::signal(libc::SIGINT, libc::SIG_IGN) };
    let status = child.wait();
    // SAFETY: restores what was there.
    unsafe {
        libc::signal(libc::SIGINT, before);
    }
    let status = status.map_err(|e| Error::Usage(format!("{python}: {e}")))?;
    match status.code() {
        Some(0) => Ok(()),
        Some(code) => Err(Error::Exited(code)),
        None => Err(Error::Exited(1)),
    }
}

/// Print `report` as pretty JSON (`--json`) or as its `table`.
fn print_report(json: bool, report: &impl serde::Serialize, table: impl FnOnce() -> String) {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(report).expect("reports serialise")
        );
    } else {
        print!("{}", table());
    }
}

/// An output file that exists is replaced only with `--force` (it may be the user's).
fn refuse_existing(path: &Path, force: bool) -> Result<(), Error> {
    if path.exists() && !force {
        return Err(Error::Usage(format!(
            "{}: exists; pass --force to replace it",
            path.display()
        )));
    }
    Ok(())
}

/// Write `text` to the output file `path` (already checked by [`refuse_existing`]).
fn write_output(path: &Path, text: &str) -> Result<(), Error> {
    std::fs::write(path, text).map_err(|e| Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// The `--set KEY=VALUE` flags of `train` and `bench`, parsed.
fn overrides(set: &[String]) -> Result<Vec<(String, toml::Value)>, Error> {
    set.iter()
        .map(|s| crate::config::parse_override(s))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|m| Error::Usage(format!("--set {m}")))
}
