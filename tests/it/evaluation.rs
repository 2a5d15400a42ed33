//! Evaluation while training (`[train] eval_every`): greedy episodes every K on an env of their
//! own, `eval.csv`, exact resume, and `report --eval` / `plot --eval`.

use std::path::Path;

use crate::common::{
    TempDir, assert_clean_error, eamarl, eamarl_ok, resume, stderr, train_smoke_for,
};

/// The rows of a CSV without its `wall_s` column (the only one a rerun may change).
fn without_wall(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .lines()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            c.remove(2);
            c.join(",")
        })
        .collect()
}

const EVAL: [&str; 6] = [
    "--set",
    "train.eval_every=10",
    "--set",
    "train.eval_episodes=3",
    "--set",
    "train.eval_seed=5",
];

/// Train the smoke config for `episodes` as run `name` under `runs`, evaluating ([`EVAL`]).
fn train_evaluating(runs: &str, name: &str, episodes: &str) {
    let mut args = vec!["--name", name];
    args.extend(EVAL);
    train_smoke_for(runs, episodes, &args);
}

#[test]
fn training_metrics_are_the_same_with_evaluation_on_or_off() {
    let runs = TempDir::new("eval-onoff");
    let r = runs.path().to_str().unwrap();
    train_smoke_for(r, "40", &["--name", "off"]);
    train_evaluating(r, "on", "40");
    let (off, on) = (runs.path().join("off"), runs.path().join("on"));
    assert_eq!(
        without_wall(&off.join("metrics.csv")),
        without_wall(&on.join("metrics.csv"))
    );
    assert!(!off.join("eval.csv").exists());
    let rows = without_wall(&on.join("eval.csv"));
    assert_eq!(
        rows[0],
        "episode,step,distance,collision,reward,distance_std,collision_std,reward_std"
    );
    let episodes: Vec<&str> = rows[1..]
        .iter()
        .map(|r| r.split(',').next().unwrap())
        .collect();
    assert_eq!(episodes, ["10", "20", "30", "40"]);
    // the same M episodes every time: before any update (episode 10: warm-up is 256 steps)
    // and after, the greedy policy's numbers differ
    assert_ne!(
        rows[1].split_once(',').unwrap().1,
        rows[4].split_once(',').unwrap().1
    );
}

#[test]
fn an_evaluation_row_is_eamarl_eval_of_that_checkpoint() {
    let runs = TempDir::new("eval-row");
    let r = runs.path().to_str().unwrap();
    train_evaluating(r, "ev", "40");
    let dir = runs.path().join("ev");
    let csv = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    // checkpoints are at 20 and 40 (save_every = 20)
    for (episode, greedy) in [("20", true), ("40", true)] {
        let row: Vec<&str> = csv
            .lines()
            .find(|l| l.starts_with(&format!("{episode},")))
            .unwrap()
            .split(',')
            .collect();
        let mut a = vec![
            "eval",
            "--run",
            dir.to_str().unwrap(),
            "--checkpoint",
            episode,
            "--episodes",
            "3",
            "--seed",
            "5",
            "--json",
        ];
        if greedy {
            a.push("--greedy");
        }
        let o = eamarl_ok(&a);
        let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for m in report["metrics"].as_array().unwrap() {
            let name = m["name"].as_str().unwrap();
            let k = header.iter().position(|h| *h == name).unwrap();
            let s = header
                .iter()
                .position(|h| *h == format!("{name}_std"))
                .unwrap();
            assert_eq!(
                row[k],
                format!("{:.6}", m["mean"].as_f64().unwrap()),
                "{name}"
            );
            assert_eq!(
                row[s],
                format!("{:.6}", m["std"].as_f64().unwrap()),
                "{name}"
            );
        }
    }
}

#[test]
fn a_resumed_run_continues_eval_csv_exactly() {
    let runs = TempDir::new("eval-resume");
    let r = runs.path().to_str().unwrap();
    train_evaluating(r, "whole", "40");
    // the same run stopped at 20, with an evaluation row written after its last checkpoint
    // (a kill between the two), then resumed to 40
    train_evaluating(r, "part", "20");
    let dir = runs.path().join("part");
    let mut text = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
    text += "30,750,9.0,1,1,1,0,0,0\n";
    std::fs::write(dir.join("eval.csv"), text).unwrap();
    let o = resume(&dir, Some("40"));
    assert!(o.status.success(), "{}", stderr(&o));
    let whole = runs.path().join("whole");
    assert_eq!(
        without_wall(&dir.join("eval.csv")),
        without_wall(&whole.join("eval.csv"))
    );
    assert_eq!(
        without_wall(&dir.join("metrics.csv")),
        without_wall(&whole.join("metrics.csv"))
    );
    // an eval.csv shorter than its checkpoint says (edited): refused, naming it
    std::fs::write(dir.join("eval.csv"), "episode\n").unwrap();
    let o = resume(&dir, Some("60"));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("eval.csv"), "{}", stderr(&o));
}

#[test]
fn bad_evaluation_settings_are_one_line_errors() {
    let runs = TempDir::new("eval-bad");
    let r = runs.path().to_str().unwrap();
    for (sets, needles) in [
        (
            ["train.eval_every=5", "train.eval_episodes=0"],
            ["train.eval_episodes", "at least 1"],
        ),
        (
            ["train.eval_every=-1", "train.eval_seed=3"],
            ["train.eval_every", "-1"],
        ),
    ] {
        let o = eamarl(&[
            "train",
            "--config",
            "configs/smoke.toml",
            "--runs",
            r,
            "--set",
            sets[0],
            "--set",
            sets[1],
            "--quiet",
        ]);
        assert_clean_error(&o, &needles);
    }
}

/// A hand-made run folder: the smoke config, a training metrics.csv of reward `train` and an
/// eval.csv of reward `eval` at episodes 10..=40.
fn hand_run(dir: &Path, seed: u64, train: [f64; 4], eval: [f64; 4]) {
    std::fs::create_dir_all(dir).unwrap();
    let mut cfg =
        eamarl::config::RunConfig::load(&crate::common::root().join("configs/smoke.toml")).unwrap();
    cfg.seed = seed;
    std::fs::write(dir.join("config.toml"), cfg.to_toml()).unwrap();
    std::fs::write(
        dir.join("run.json"),
        "{\"eamarl_run\": 1, \"created_by\": \"test\"}",
    )
    .unwrap();
    let mut m =
        String::from("episode,step,wall_s,distance,collision,reward,critic_loss,actor_loss\n");
    let mut e = String::from(
        "episode,step,wall_s,distance,collision,reward,distance_std,collision_std,reward_std\n",
    );
    for k in 0..4 {
        let ep = 10 * (k + 1);
        m += &format!("{ep},{},{}.0,0.5,1.0,{},,\n", ep * 25, k + 1, train[k]);
        e += &format!(
            "{ep},{},{}.0,0.4,0.0,{},0.1,0.0,0.5\n",
            ep * 25,
            k + 1,
            eval[k]
        );
    }
    std::fs::write(dir.join("metrics.csv"), m).unwrap();
    std::fs::write(dir.join("eval.csv"), e).unwrap();
}

#[test]
fn report_and_plot_read_evaluation_curves() {
    let t = TempDir::new("eval-report");
    let a = t.path().join("g-s1");
    let b = t.path().join("g-s2");
    hand_run(&a, 1, [-9.0, -8.0, -7.0, -6.0], [-5.0, -4.0, -3.0, -2.0]);
    hand_run(&b, 2, [-9.0, -8.0, -7.0, -4.0], [-5.0, -4.0, -3.0, -1.0]);
    let (da, db) = (a.to_str().unwrap(), b.to_str().unwrap());
    let row = |args: &[&str]| {
        let o = eamarl_ok(args);
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        (
            out.lines()
                .find(|l| l.starts_with("| g |"))
                .unwrap_or_else(|| panic!("{out}"))
                .to_string(),
            out,
        )
    };
    // last 10 episodes: training rewards −6 and −4 (mean −5), evaluation −2 and −1 (−1.5)
    let (train, _) = row(&["report", da, db, "--window", "10"]);
    assert!(train.contains("-5.0000 ± 1.4142"), "{train}");
    let (eval, out) = row(&["report", da, db, "--window", "10", "--eval"]);
    assert!(eval.contains("-1.5000 ± 0.7071"), "{eval}");
    assert!(out.contains("eval.csv"), "{out}");
    // the _std columns are spreads, not metrics of their own
    assert!(!out.contains("reward_std"), "{out}");
    let png = t.path().join("eval.png");
    eamarl_ok(&["plot", da, db, "--eval", "--out", png.to_str().unwrap()]);
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    // a run that did not evaluate: skipped with a line, and an error when none did
    std::fs::remove_file(b.join("eval.csv")).unwrap();
    let o = eamarl_ok(&["report", da, db, "--window", "10", "--eval"]);
    assert!(stderr(&o).contains("no eval.csv row yet"), "{}", stderr(&o));
    std::fs::remove_file(a.join("eval.csv")).unwrap();
    let o = eamarl(&["report", da, db, "--eval"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    let last = e.trim().lines().last().unwrap();
    assert!(
        last.contains("eval.csv") && last.contains("train.eval_every"),
        "{e}"
    );
}
