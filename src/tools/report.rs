//! `eamarl report`: the paper's tables from run folders.
//!
//! Runs are grouped by their config (everything that shapes learning: the seed, the name, the
//! device, the thread count and the `[train]` bookkeeping are not part of it). A run's final
//! value of a metric is the mean of its `metrics.csv` rows in the final window (the last 25% of
//! its episodes unless told otherwise); a group reports over its seeds the mean, the sample
//! standard deviation and a 95% confidence interval of that (Student t, or a percentile
//! bootstrap), and wall seconds per 1000 episodes. Time-to-target: the episodes and wall
//! seconds a group's mean curve needs to first reach the final value of a baseline group.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::Error;
use crate::config::{RunConfig, TrainConfig};
use crate::rng::Pcg64;
use crate::run::metrics::{mean_sample_std, quantile};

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

/// The final window of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window {
    /// The last fraction of the run's episodes (the paper: the last 20,000 of 80,000 = 0.25).
    Fraction(f64),
    /// The last N episodes.
    Episodes(usize),
}

impl Window {
    pub fn episodes(&self, end: f64) -> f64 {
        match *self {
            Window::Fraction(f) => f * end,
            Window::Episodes(n) => n as f64,
        }
    }

    pub fn describe(&self) -> String {
        match *self {
            Window::Fraction(f) => format!("the last {:.0}% of each run's episodes", f * 100.0),
            Window::Episodes(n) => format!("the last {n} episodes of each run"),
        }
    }
}

/// How the 95% interval over seeds is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CiMethod {
    /// mean ± t(0.975, n − 1) · s / √n.
    T,
    /// Percentile bootstrap of the mean over seeds (10,000 resamples, seeded).
    Bootstrap,
}

/// The 95% confidence interval of the mean of `v` (None with fewer than 2 values).
pub fn ci95(v: &[f64], method: CiMethod, rng: &mut Pcg64) -> Option<(f64, f64)> {
    if v.len() < 2 {
        return None;
    }
    let (m, s) = mean_sample_std(v);
    match method {
        CiMethod::T => {
            let t = StudentsT::new(0.0, 1.0, (v.len() - 1) as f64)
                .expect("n − 1 ≥ 1 degrees of freedom")
                .inverse_cdf(0.975);
            let h = t * s / (v.len() as f64).sqrt();
            Some((m - h, m + h))
        }
        CiMethod::Bootstrap => {
            const B: usize = 10_000;
            let n = v.len();
            let means: Vec<f64> = (0..B)
                .map(|_| (0..n).map(|_| v[rng.below(n as u64) as usize]).sum::<f64>() / n as f64)
                .collect();
            // numpy's default percentile rule at both ends (linear between order statistics)
            Some((quantile(&means, 0.025), quantile(&means, 0.975)))
        }
    }
}

/// A metric's name as the table shows it: the scenario's label for it (the registry's), or the
/// column's name for a scenario this eamarl does not know.
pub fn display_name(scenario: &str, column: &str) -> String {
    match crate::config::ScenarioKind::from_name(scenario) {
        Some(k) => k.metric_label(column),
        None => column.replace('_', " "),
    }
}

/// One group's statistics of one metric.
#[derive(Clone, Debug, PartialEq)]
pub struct Stat {
    pub metric: String,
    pub mean: f64,
    pub std: f64,
    pub ci: Option<(f64, f64)>,
}

/// One group's row of the results table.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupRow {
    pub label: String,
    pub scenario: String,
    pub seeds: usize,
    pub episodes: Vec<usize>,
    pub unfinished: usize,
    pub stats: Vec<Stat>,
    pub s_per_1000: (f64, f64),
}

/// Time-to-target of one group.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeToTarget {
    pub label: String,
    /// Episode and mean wall seconds where the smoothed mean curve first reaches the target,
    /// or None and the best smoothed value.
    pub reached: Option<(f64, f64)>,
    pub best: f64,
}

/// What `eamarl report` computes.
#[derive(Clone, Debug)]
pub struct Report {
    pub window: Window,
    pub ci: CiMethod,
    pub rows: Vec<GroupRow>,
    /// Baseline label, metric, target value and each group's time to it.
    pub target: Option<(String, String, f64, Vec<TimeToTarget>)>,
    pub smooth: usize,
}

/// Options of a report.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    pub window: Window,
    pub at: Option<usize>,
    pub ci: CiMethod,
    /// Baseline group for time-to-target (label, or the one label ending in `-<it>`).
    pub baseline: Option<String>,
    /// Metric of the target (higher is better unless `minimize`).
    pub metric: String,
    pub minimize: bool,
    /// Episodes of the trailing moving average the mean curve is smoothed with.
    pub smooth: usize,
}

/// The group a `--baseline` names: its label, or the single label that ends in `-<name>`.
pub fn find_group<'a>(groups: &'a [Group], name: &str) -> Result<Option<&'a Group>, Error> {
    if let Some(g) = groups.iter().find(|g| g.label == name) {
        return Ok(Some(g));
    }
    let m: Vec<&Group> = groups
        .iter()
        .filter(|g| g.label.ends_with(&format!("-{name}")))
        .collect();
    match m.len() {
        0 => Ok(None),
        1 => Ok(Some(m[0])),
        _ => Err(Error::Usage(format!(
            "--baseline {name}: several groups match ({}); name one",
            m.iter()
                .map(|g| g.label.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))),
    }
}

/// Trailing moving average of `y` (at episodes `x`) over `w` episodes.
pub fn smooth(x: &[f64], y: &[f64], w: usize) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let v: Vec<f64> = (0..=i)
                .filter(|&j| x[j] > x[i] - w.max(1) as f64)
                .map(|j| y[j])
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        })
        .collect()
}

/// The report of `groups`.
pub fn report(groups: &[Group], o: &ReportOptions) -> Result<Report, Error> {
    let mut rng = Pcg64::from_seed_u64(0);
    let at = o.at.map(|a| a as f64);
    let mut rows = vec![];
    for g in groups {
        let first = &g.runs[0];
        let mut stats = vec![];
        for (m, name) in first.columns.iter().enumerate() {
            let v: Vec<f64> = g
                .runs
                .iter()
                .map(|r| r.final_value(m, &o.window, at))
                .collect::<Option<Vec<f64>>>()
                .ok_or_else(|| {
                    Error::Usage(format!(
                        "{}: no rows up to episode {}",
                        g.label,
                        o.at.unwrap_or_default()
                    ))
                })?;
            let (mean, std) = mean_sample_std(&v);
            stats.push(Stat {
                metric: name.clone(),
                mean,
                std,
                ci: ci95(&v, o.ci, &mut rng),
            });
        }
        let t: Vec<f64> = g.runs.iter().map(|r| r.s_per_1000).collect();
        let eps: BTreeSet<usize> = g
            .runs
            .iter()
            .map(|r| {
                let last = r
                    .episode
                    .iter()
                    .rev()
                    .find(|&&e| at.is_none_or(|a| e <= a))
                    .copied()
                    .unwrap_or(0.0);
                last as usize
            })
            .collect();
        rows.push(GroupRow {
            label: g.label.clone(),
            scenario: first.scenario.clone(),
            seeds: g.runs.len(),
            episodes: eps.into_iter().collect(),
            unfinished: g.runs.iter().filter(|r| r.status != "finished").count(),
            stats,
            s_per_1000: mean_sample_std(&t),
        });
    }
    let mut target = None;
    let baseline = o.baseline.clone().unwrap_or_else(|| "maddpg".into());
    if let Some(b) = find_group(groups, &baseline)? {
        if let Some(mb) = b.runs[0].column(&o.metric) {
            let brow = rows
                .iter()
                .find(|r| r.label == b.label)
                .expect("a row per group");
            let goal = brow.stats[mb].mean;
            let mut ttt = vec![];
            for g in groups {
                let Some(m) = g.runs[0].column(&o.metric) else {
                    continue;
                };
                if g.runs[0].scenario != b.runs[0].scenario {
                    continue;
                }
                let (eps, vals, walls) = g.aligned(m);
                let mean: Vec<f64> = vals.iter().map(|v| mean_sample_std(v).0).collect();
                let s = smooth(&eps, &mean, o.smooth);
                let better = |x: f64| if o.minimize { x <= goal } else { x >= goal };
                let reached = (0..eps.len())
                    .filter(|&i| at.is_none_or(|a| eps[i] <= a))
                    .find(|&i| better(s[i]))
                    .map(|i| (eps[i], mean_sample_std(&walls[i]).0));
                let best = s.iter().copied().fold(
                    if o.minimize {
                        f64::INFINITY
                    } else {
                        f64::NEG_INFINITY
                    },
                    |a, x| if o.minimize { a.min(x) } else { a.max(x) },
                );
                ttt.push(TimeToTarget {
                    label: g.label.clone(),
                    reached,
                    best,
                });
            }
            target = Some((b.label.clone(), o.metric.clone(), goal, ttt));
        } else if o.baseline.is_some() {
            return Err(Error::Usage(format!(
                "--metric {}: the baseline {} has no such column ({})",
                o.metric,
                b.label,
                b.runs[0].columns.join(", ")
            )));
        }
    } else if o.baseline.is_some() {
        return Err(Error::Usage(format!(
            "--baseline {baseline}: no group is called that ({})",
            groups
                .iter()
                .map(|g| g.label.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(Report {
        window: o.window,
        ci: o.ci,
        rows,
        target,
        smooth: o.smooth,
    })
}

fn fmt_ci(ci: Option<(f64, f64)>) -> String {
    ci.map_or("—".into(), |(a, b)| format!("[{a:.4}, {b:.4}]"))
}

impl Report {
    /// Markdown: one table per scenario, then the time-to-target table.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let scenarios: Vec<&str> =
            self.rows
                .iter()
                .map(|r| r.scenario.as_str())
                .fold(vec![], |mut v, x| {
                    if !v.contains(&x) {
                        v.push(x);
                    }
                    v
                });
        for sc in scenarios {
            let rows: Vec<&GroupRow> = self.rows.iter().filter(|r| r.scenario == sc).collect();
            let names: Vec<String> = rows[0]
                .stats
                .iter()
                .map(|st| display_name(sc, &st.metric))
                .collect();
            s += &format!("### {sc}\n\n| run group | seeds | episodes |");
            for n in &names {
                s += &format!(" {n} | {n} 95% CI |");
            }
            s += " s / 1000 episodes |\n|";
            s += &" --- |".repeat(2 * names.len() + 4);
            s.push('\n');
            for r in rows {
                let eps: Vec<String> = r.episodes.iter().map(|e| e.to_string()).collect();
                let unfinished = if r.unfinished > 0 {
                    format!(" ({} unfinished)", r.unfinished)
                } else {
                    String::new()
                };
                s += &format!(
                    "| {} | {}{unfinished} | {} |",
                    r.label,
                    r.seeds,
                    eps.join(", ")
                );
                for st in &r.stats {
                    s += &format!(" {:.4} ± {:.4} | {} |", st.mean, st.std, fmt_ci(st.ci));
                }
                s += &format!(" {:.1} ± {:.1} |\n", r.s_per_1000.0, r.s_per_1000.1);
            }
            s.push('\n');
        }
        s += &format!(
            "Final window: {}; mean ± sample std over seeds; 95% CI of the mean over seeds ({}).\n",
            self.window.describe(),
            match self.ci {
                CiMethod::T => "Student t",
                CiMethod::Bootstrap => "percentile bootstrap, 10,000 resamples",
            }
        );
        if let Some((b, metric, goal, ttt)) = &self.target {
            let base = ttt.iter().find(|t| t.label == *b).and_then(|t| t.reached);
            s += &format!(
                "\n### Time to the final {metric} of {b} ({goal:.4})\n\n| run group | episodes | wall s | episodes / {b}'s | wall / {b}'s |\n| --- | --- | --- | --- | --- |\n"
            );
            for t in ttt {
                match (t.reached, base) {
                    (Some((e, w)), Some((be, bw))) => {
                        s += &format!(
                            "| {} | {e:.0} | {w:.0} | {:.2} | {:.2} |\n",
                            t.label,
                            e / be,
                            w / bw
                        )
                    }
                    (Some((e, w)), None) => {
                        s += &format!("| {} | {e:.0} | {w:.0} | — | — |\n", t.label)
                    }
                    (None, _) => {
                        s += &format!(
                            "| {} | not reached (best {:.4}) | — | — | — |\n",
                            t.label, t.best
                        )
                    }
                }
            }
            s += &format!(
                "\nThe mean curve over seeds, smoothed by a trailing {}-episode average, first at or {} the target; wall s: the mean over seeds at that row.\n",
                self.smooth, "past"
            );
        }
        s
    }

    /// CSV: one line per group and metric.
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "group,scenario,seeds,episodes,metric,mean,std,ci95_low,ci95_high,ci_method,window,s_per_1000,target_metric,target,episodes_to_target,wall_s_to_target\n",
        );
        for r in &self.rows {
            let ttt = self.target.as_ref().and_then(|(_, m, goal, t)| {
                t.iter()
                    .find(|x| x.label == r.label)
                    .map(|x| (m.clone(), *goal, x.reached))
            });
            for st in &r.stats {
                let (lo, hi) = st.ci.map_or((String::new(), String::new()), |(a, b)| {
                    (a.to_string(), b.to_string())
                });
                let (tm, tv, te, tw) = match &ttt {
                    Some((m, g, Some((e, w)))) => {
                        (m.clone(), g.to_string(), e.to_string(), w.to_string())
                    }
                    Some((m, g, None)) => (m.clone(), g.to_string(), String::new(), String::new()),
                    None => Default::default(),
                };
                s += &format!(
                    "{},{},{},{},{},{},{},{lo},{hi},{},{},{},{tm},{tv},{te},{tw}\n",
                    r.label,
                    r.scenario,
                    r.seeds,
                    r.episodes
                        .iter()
                        .map(|e| e.to_string())
                        .collect::<Vec<_>>()
                        .join(" "),
                    st.metric,
                    st.mean,
                    st.std,
                    match self.ci {
                        CiMethod::T => "t",
                        CiMethod::Bootstrap => "bootstrap",
                    },
                    match self.window {
                        Window::Fraction(f) => format!("last {f} of episodes"),
                        Window::Episodes(n) => format!("last {n} episodes"),
                    },
                    r.s_per_1000.0
                );
            }
        }
        s
    }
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
