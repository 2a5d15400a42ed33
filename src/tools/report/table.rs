//! The report of grouped runs: each group's row (every metric's mean, spread and 95% interval
//! over seeds, wall time) and time to a baseline's final reward, as Markdown and CSV.

use std::collections::BTreeSet;

use crate::Error;
use crate::rng::Pcg64;
use crate::run::metrics::mean_sample_std;
use crate::tools::report::runs::Group;
use crate::tools::report::stats::{CiMethod, Window, ci95, smooth};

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
