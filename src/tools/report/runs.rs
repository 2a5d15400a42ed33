//! Run folders read for a report (`config.toml`, the curves' CSV, `summary.json`) and grouped
//! by their config: the seeds of one experiment row.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::Error;
use crate::config::{RunConfig, TrainConfig};
use crate::tools::report::stats::Window;

/// An input that cannot be read is bad input (exit 2), like a malformed one.
pub(super) fn io(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Usage(format!("{}: cannot read: {e}", path.display()))
}

pub(super) fn bad(path: &Path, field: &str, msg: &str) -> Error {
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

/// One run's learning curve: the metric columns of its metrics.csv against episodes and wall
/// seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct RunData {
    pub dir: PathBuf,
    pub name: String,
    /// The scenario (`simple_spread`, …): runs of different scenarios go in different tables.
    pub scenario: String,
    /// The config without what does not shape learning: equal keys, one group.
    pub key: String,
    /// Metric columns (losses left out).
    pub columns: Vec<String>,
    pub episode: Vec<f64>,
    pub wall_s: Vec<f64>,
    /// `values[m][row]`.
    pub values: Vec<Vec<f64>>,
    /// From summary.json when the run finished, else from the last row.
    pub s_per_1000: f64,
    /// `finished`, `diverged`, `interrupted`, or `running` (no summary yet).
    pub status: String,
}

impl RunData {
    pub fn last_episode(&self) -> f64 {
        self.episode.last().copied().unwrap_or(0.0)
    }

    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// The mean of metric `m` over the rows with episode in `(end − window, end]`, where `end`
    /// is the last row at or before `at`.
    pub fn final_value(&self, m: usize, window: &Window, at: Option<f64>) -> Option<f64> {
        let rows: Vec<usize> = (0..self.episode.len())
            .filter(|&r| at.is_none_or(|a| self.episode[r] <= a))
            .collect();
        let end = self.episode[*rows.last()?];
        let w = window.episodes(end);
        let v: Vec<f64> = rows
            .iter()
            .filter(|&&r| self.episode[r] > end - w)
            .map(|&r| self.values[m][r])
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
}

/// The group key of a config: its learning-relevant settings as TOML.
fn group_key(cfg: &RunConfig) -> String {
    let mut c = cfg.clone();
    c.name = String::new();
    c.seed = 0;
    c.device = crate::config::DeviceKind::Ndarray;
    c.threads = 1;
    c.train = TrainConfig::default();
    c.to_toml()
}

/// Which curves of a run to read: its training episodes (`metrics.csv`, what the paper's tables
/// use) or its evaluation episodes (`eval.csv`, `[train] eval_every`: exploration off).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Curves {
    #[default]
    Training,
    Evaluation,
}

impl Curves {
    /// The run folder's file of these curves.
    pub fn file(self) -> &'static str {
        match self {
            Curves::Training => "metrics.csv",
            Curves::Evaluation => crate::run::evaluation::EVAL_CSV,
        }
    }

    /// Whether `column` of the file is a value to report (not a loss, not a spread).
    fn is_value(self, column: &str) -> bool {
        match self {
            Curves::Training => !crate::algo::is_learner_column(column),
            Curves::Evaluation => !column.ends_with("_std"),
        }
    }
}

/// Read one run folder (config.toml, the curves' CSV and, if there, summary.json); None for
/// a run that has no row yet (just started, or no `eval.csv`: it does not evaluate).
pub fn read_run(dir: &Path, curves: Curves) -> Result<Option<RunData>, Error> {
    let cfg = RunConfig::load(&dir.join("config.toml"))?;
    let csv_path = dir.join(curves.file());
    if curves == Curves::Evaluation && !csv_path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&csv_path).map_err(|e| io(&csv_path, e))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| bad(&csv_path, "header", "empty file"))?
        .split(',')
        .collect();
    if header.len() < 4 || header[0] != "episode" || header[2] != "wall_s" {
        return Err(bad(
            &csv_path,
            "header",
            &format!("not an eamarl {}", curves.file()),
        ));
    }
    let metric_cols: Vec<usize> = (3..header.len())
        .filter(|&k| curves.is_value(header[k]))
        .collect();
    let mut episode = vec![];
    let mut wall_s = vec![];
    let mut values = vec![vec![]; metric_cols.len()];
    for (i, l) in lines.enumerate() {
        let row = l
            .split(',')
            .map(|x| {
                if x.is_empty() {
                    Ok(f64::NAN)
                } else {
                    x.parse::<f64>()
                }
            })
            .collect::<Result<Vec<f64>, _>>()
            .ok()
            .filter(|r| r.len() == header.len())
            .ok_or_else(|| bad(&csv_path, &format!("row {}", i + 2), "not a row of numbers"))?;
        episode.push(row[0]);
        wall_s.push(row[2]);
        for (m, &k) in metric_cols.iter().enumerate() {
            values[m].push(row[k]);
        }
    }
    if episode.is_empty() {
        return Ok(None);
    }
    let sp = dir.join("summary.json");
    let (status, s_per_1000) = match std::fs::read_to_string(&sp) {
        Ok(t) => {
            let v: serde_json::Value =
                serde_json::from_str(&t).map_err(|e| bad(&sp, "(file)", &e.to_string()))?;
            let s = v["s_per_1000_episodes"]
                .as_f64()
                .ok_or_else(|| bad(&sp, "s_per_1000_episodes", "missing"))?;
            let status = v["status"].as_str().unwrap_or("finished").to_string();
            (status, s)
        }
        Err(_) => {
            let (e, w) = (episode[episode.len() - 1], wall_s[wall_s.len() - 1]);
            ("running".to_string(), 1000.0 * w / e.max(1.0))
        }
    };
    Ok(Some(RunData {
        dir: dir.to_path_buf(),
        name: dir
            .file_name()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default(),
        scenario: cfg.env.scenario.name().to_string(),
        key: group_key(&cfg),
        columns: metric_cols.iter().map(|&k| header[k].to_string()).collect(),
        episode,
        wall_s,
        values,
        s_per_1000,
        status,
    }))
}

/// Runs of one config over seeds.
#[derive(Clone, Debug)]
pub struct Group {
    pub label: String,
    pub runs: Vec<RunData>,
}

impl Group {
    /// The episodes every run of the group logged, in order.
    pub fn common_episodes(&self) -> Vec<f64> {
        let mut common: Option<BTreeSet<u64>> = None;
        for r in &self.runs {
            let s: BTreeSet<u64> = r.episode.iter().map(|&e| e as u64).collect();
            common = Some(match common {
                None => s,
                Some(c) => c.intersection(&s).copied().collect(),
            });
        }
        common
            .unwrap_or_default()
            .into_iter()
            .map(|e| e as f64)
            .collect()
    }

    /// Per common episode: each run's value of metric `m` (`out[row][run]`) and wall seconds.
    pub fn aligned(&self, m: usize) -> (Vec<f64>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let eps = self.common_episodes();
        let mut vals = vec![];
        let mut walls = vec![];
        for &e in &eps {
            let mut v = vec![];
            let mut w = vec![];
            for r in &self.runs {
                let row = r
                    .episode
                    .iter()
                    .position(|&x| x == e)
                    .expect("a common episode is in every run");
                v.push(r.values[m][row]);
                w.push(r.wall_s[row]);
            }
            vals.push(v);
            walls.push(w);
        }
        (eps, vals, walls)
    }
}

/// Group runs by config, in the order they first appear. Runs of one config but different
/// names take the first one's name; two configs with one name get `#2`, `#3`.
pub fn group(runs: Vec<RunData>) -> Vec<Group> {
    let mut groups: Vec<(String, Group)> = vec![];
    for r in runs {
        match groups.iter_mut().find(|(k, _)| *k == r.key) {
            Some((_, g)) => g.runs.push(r),
            None => {
                let base = group_of(&r.name);
                let mut label = base.clone();
                let mut n = 1;
                while groups.iter().any(|(_, g)| g.label == label) {
                    n += 1;
                    label = format!("{base}#{n}");
                }
                groups.push((
                    r.key.clone(),
                    Group {
                        label,
                        runs: vec![r],
                    },
                ));
            }
        }
    }
    groups.into_iter().map(|(_, g)| g).collect()
}

/// The run folders of `args` (skipping, with a line on stderr, what is not a run), their
/// `curves` read.
pub fn read_runs(args: &[PathBuf], curves: Curves) -> Result<Vec<RunData>, Error> {
    let (dirs, skipped): (Vec<&PathBuf>, Vec<&PathBuf>) =
        args.iter().partition(|r| crate::run::rundir::is_run(r));
    if dirs.is_empty() {
        return Err(Error::Usage(format!(
            "no run folders among the arguments ({} is not a run)",
            skipped
                .first()
                .map_or("nothing".into(), |p| p.display().to_string())
        )));
    }
    for r in &skipped {
        eprintln!("skipping {}: not a run folder", r.display());
    }
    // a run that has just started (a sweep in progress) has no row yet: not an error
    let mut runs = vec![];
    for d in dirs {
        match read_run(d, curves)? {
            Some(r) => runs.push(r),
            None => eprintln!("skipping {}: no {} row yet", d.display(), curves.file()),
        }
    }
    if runs.is_empty() {
        return Err(Error::Usage(format!(
            "no run among the arguments has a {} row yet{}",
            curves.file(),
            if curves == Curves::Evaluation {
                " (runs evaluate while training with train.eval_every = K)"
            } else {
                ""
            }
        )));
    }
    Ok(runs)
}
