//! `eamarl report`: the paper's tables from run folders.
//!
//! Runs are grouped by their config (everything that shapes learning: the seed, the name, the
//! device, the thread count and the `[train]` bookkeeping are not part of it). A run's final
//! value of a metric is the mean of its `metrics.csv` rows in the final window (the last 25% of
//! its episodes unless told otherwise); a group reports over its seeds the mean, the sample
//! standard deviation and a 95% confidence interval of that (Student t, or a percentile
//! bootstrap), and wall seconds per 1000 episodes. Time-to-target: the episodes and wall
//! seconds a group's mean curve needs to first reach the final value of a baseline group.
//!
//! ```text
//! report/runs.rs   run folders read (config, curves, summary) and grouped by config
//! report/stats.rs  the final window, 95% intervals, smoothing
//! report/table.rs  the report: each group's row, time to target, as Markdown and CSV
//! ```

mod runs;
mod stats;
mod table;

pub use runs::{Curves, Group, RunData, group, group_of, read_run, read_runs};
pub use stats::{CiMethod, Window, ci95, smooth};
pub use table::{
    GroupRow, Report, ReportOptions, Stat, TimeToTarget, display_name, find_group, report,
};
