//! `eamarl plot`: learning curves of run groups as PNG or SVG.

use super::refuse_existing;
use crate::Error;
use crate::cli::PlotArgs;

pub fn run(a: PlotArgs) -> Result<(), Error> {
    refuse_existing(&a.out, a.force)?;
    let dirs = a.runs.dirs()?;
    let groups =
        crate::tools::report::group(crate::tools::report::read_runs(&dirs, a.runs.curves())?);
    let opts = crate::tools::plot::PlotOptions {
        metrics: a.metric,
        x: a.x,
        band: a.band,
        title: a.title,
        evaluation: a.runs.eval,
        panel: (a.panel_width, a.panel_height),
    };
    let (w, h) = crate::tools::plot::plot(&groups, &opts, &a.out)?;
    println!(
        "wrote {} ({w}x{h}, {} groups, {} runs)",
        a.out.display(),
        groups.len(),
        // the runs drawn, not the paths given (what is not a run was skipped)
        groups.iter().map(|g| g.runs.len()).sum::<usize>()
    );
    Ok(())
}
