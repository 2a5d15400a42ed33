//! `eamarl eval`: a run's checkpoint (or a baseline policy) on evaluation episodes.

use super::print_report;
use crate::Error;
use crate::cli::EvalArgs;

pub fn run(a: EvalArgs) -> Result<(), Error> {
    let run = a.who.resolve()?;
    crate::limit_matmul_threads(a.threads);
    let report = crate::on_worker(a.threads, || {
        crate::tools::eval::eval(&run, a.who.run.as_deref(), &a.who.episodes(a.episodes))
    })??;
    print_report(a.json, &report, || report.table());
    Ok(())
}
