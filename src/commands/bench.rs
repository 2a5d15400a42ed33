//! `eamarl bench`: simulator, acting, update and training speed of a config (or where an update
//! round's time goes, or what a checkpoint costs).

use super::print_report;
use crate::Error;
use crate::cli::BenchArgs;
use crate::config::{Flags, Source, resolve};
use crate::tools::bench::{self, BenchSizes};

pub fn run(a: BenchArgs) -> Result<(), Error> {
    let flags = Flags {
        device: a.device,
        threads: a.threads,
        ..Default::default()
    };
    let set = super::overrides(&a.set)?;
    let source = Source::File {
        path: &a.config,
        set: &set,
    };
    let run = resolve(source, &flags)?;
    run.cfg.device.open().map_err(Error::Usage)?;
    let threads = run.cfg.threads;
    crate::limit_matmul_threads(run.cfg.matmul_threads());
    if a.checkpoint {
        let costs = crate::on_worker(threads, || {
            [100_000, 1_000_000].map(|n| bench::checkpoint_cost(&run, n, a.repeats))
        })?;
        print_report(a.json, &costs, || costs.iter().map(|c| c.line()).collect());
        return Ok(());
    }
    let mut label = a.config.display().to_string();
    for kv in &a.set {
        label.push_str(&format!(" --set {kv}"));
    }
    if let Some(rounds) = a.profile {
        let report = crate::on_worker(threads, || bench::profile(&run, &label, rounds))??;
        print_report(a.json, &report, || report.table());
        return Ok(());
    }
    let sizes = if a.quick {
        BenchSizes::quick(a.repeats)
    } else {
        BenchSizes {
            repeats: a.repeats,
            ..Default::default()
        }
    };
    let report = crate::on_worker(threads, || bench::bench(&run, &label, &sizes))??;
    print_report(a.json, &report, || report.table());
    Ok(())
}
