//! `eamarl report`: the results table of run groups (and `--csv`).

use super::{refuse_existing, write_output};
use crate::Error;
use crate::cli::ReportArgs;
use crate::tools::report::{self, ReportOptions, Window};

pub fn run(a: ReportArgs) -> Result<(), Error> {
    let window = match a.window {
        Some(n) => Window::Episodes(n),
        None => Window::Fraction(a.window_frac),
    };
    if let Some(path) = &a.csv {
        refuse_existing(path, a.force)?;
    }
    let dirs = a.runs.dirs()?;
    let groups = report::group(report::read_runs(&dirs, a.runs.curves())?);
    let opts = ReportOptions {
        window,
        at: a.at,
        ci: a.ci,
        baseline: a.baseline,
        metric: a.metric,
        minimize: a.minimize,
        smooth: a.smooth,
    };
    let r = report::report(&groups, &opts)?;
    print!("{}", r.markdown());
    if a.runs.eval {
        println!(
            "\nValues: each run's eval.csv (evaluation episodes with exploration off, every \
             train.eval_every training episodes), not its training episodes."
        );
    }
    if let Some(path) = &a.csv {
        write_output(path, &r.csv())?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
