//! `eamarl report`: the results table of several runs, grouped by algorithm over seeds.
//!
//! A run's final value of a metric is the mean of its `metrics.csv` rows covering the last
//! `window` episodes; the table gives mean ± std of that over the runs of a group (runs named
//! `<group>-s<seed>`), and the wall seconds per 1000 episodes from `summary.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::Error;

/// One run's final-window values.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    pub run: PathBuf,
    pub group: String,
    pub metrics: Vec<(String, f64)>,
    pub s_per_1000: f64,
    pub episodes: usize,
}

/// An input that cannot be read is bad input (exit 2), like a malformed one.
fn io(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Usage(format!("{}: cannot read: {e}", path.display()))
}

fn bad(path: &Path, field: &str, msg: &str) -> Error {
    Error::Usage(format!("{}: {field}: {msg}", path.display()))
}

/// `spread-ea3-s2` → `spread-ea3`.
pub fn group_of(name: &str) -> String {
    match name.rsplit_once("-s") {
        Some((g, seed)) if !seed.is_empty() && seed.chars().all(|c| c.is_ascii_digit()) => {
            g.to_string()
        }
        _ => name.to_string(),
    }
}

/// Read one run folder; the window ends at episode `at` (default: the run's last row).
pub fn read_run(dir: &Path, window: usize, at: Option<usize>) -> Result<RunResult, Error> {
    let csv_path = dir.join("metrics.csv");
    let text = std::fs::read_to_string(&csv_path).map_err(|e| io(&csv_path, e))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| bad(&csv_path, "header", "empty file"))?
        .split(',')
        .collect();
    if header.len() < 4 || header[0] != "episode" {
        return Err(bad(&csv_path, "header", "not an eamarl metrics.csv"));
    }
    let metric_cols: Vec<usize> = (3..header.len())
        .filter(|&k| !header[k].ends_with("_loss"))
        .collect();
    let rows: Vec<Vec<f64>> = lines
        .enumerate()
        .map(|(i, l)| {
            l.split(',')
                .map(|x| {
                    if x.is_empty() {
                        Ok(f64::NAN)
                    } else {
                        x.parse::<f64>()
                    }
                })
                .collect::<Result<Vec<f64>, _>>()
                .map_err(|_| bad(&csv_path, &format!("row {}", i + 2), "not numbers"))
        })
        .collect::<Result<_, _>>()?;
    let rows: Vec<Vec<f64>> = rows
        .into_iter()
        .filter(|r| at.is_none_or(|a| r[0] <= a as f64))
        .collect();
    let last = rows
        .last()
        .ok_or_else(|| bad(&csv_path, "rows", "no rows up to that episode"))?;
    let end = last[0];
    let in_window: Vec<&Vec<f64>> = rows.iter().filter(|r| r[0] > end - window as f64).collect();
    let metrics = metric_cols
        .iter()
        .map(|&k| {
            let v = in_window.iter().map(|r| r[k]).sum::<f64>() / in_window.len() as f64;
            (header[k].to_string(), v)
        })
        .collect();
    let sp = dir.join("summary.json");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sp).map_err(|e| io(&sp, e))?)
            .map_err(|e| bad(&sp, "(file)", &e.to_string()))?;
    let s_per_1000 = summary["s_per_1000_episodes"]
        .as_f64()
        .ok_or_else(|| bad(&sp, "s_per_1000_episodes", "missing"))?;
    let name = dir
        .file_name()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    Ok(RunResult {
        run: dir.to_path_buf(),
        group: group_of(&name),
        metrics,
        s_per_1000,
        episodes: end as usize,
    })
}

/// Mean and sample (n − 1) standard deviation over runs.
fn mean_sample_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

/// A markdown table over `runs`, one row per group (sample std over seeds).
pub fn table(runs: &[RunResult], window: usize) -> String {
    let mut groups: BTreeMap<&str, Vec<&RunResult>> = BTreeMap::new();
    for r in runs {
        groups.entry(&r.group).or_default().push(r);
    }
    let Some(first) = runs.first() else {
        return String::new();
    };
    let names: Vec<&str> = first.metrics.iter().map(|m| m.0.as_str()).collect();
    let mut s = format!(
        "| run group | seeds | episodes | {} | s / 1000 episodes |\n",
        names.join(" | ")
    );
    s += &format!("|{}\n", " --- |".repeat(names.len() + 4));
    for (g, rs) in groups {
        let eps: Vec<String> = rs
            .iter()
            .map(|r| r.episodes.to_string())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        let mut row = format!("| {g} | {} | {} |", rs.len(), eps.join(", "));
        for k in 0..names.len() {
            let v: Vec<f64> = rs.iter().map(|r| r.metrics[k].1).collect();
            let (m, sd) = mean_sample_std(&v);
            row += &format!(" {m:.4} ± {sd:.4} |");
        }
        let t: Vec<f64> = rs.iter().map(|r| r.s_per_1000).collect();
        let (m, sd) = mean_sample_std(&t);
        row += &format!(" {m:.1} ± {sd:.1} |");
        s += &row;
        s.push('\n');
    }
    s + &format!(
        "\nWindow: the last {window} episodes up to the episode shown; mean ± sample std over seeds.\n"
    )
}
