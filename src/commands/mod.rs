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

/// Run one parsed command.
pub fn run(command: Command) -> Result<(), Error> {
    match command {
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
