//! Experiments at scale: grid expansion, sweeps that skip, resume and report failures, the
//! emitted Slurm / GNU parallel jobs, report statistics on hand-made runs, plots and renders.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use eamarl::tools::sweep::{Grid, Scale};

use crate::common::*;

/// Write an experiment file into `dir`; `runs` is where its runs go.
fn experiment(dir: &Path, runs: &Path, body: &str) -> std::path::PathBuf {
    let p = dir.join("exp.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"t\"\nruns = \"{}\"\nconfigs = [\"configs/smoke.toml\"]\n{body}",
            runs.display()
        ),
    )
    .unwrap();
    p
}

#[test]
fn grid_expands_configs_overrides_and_seeds_in_order() {
    let t = TempDir::new("grid");
    let runs = t.path().join("runs");
    let text = format!(
        "name = \"g\"\nruns = \"{}\"\nconfigs = [\"{r}/configs/smoke.toml\", \"{r}/configs/spread/maddpg.toml\"]\n\
         seeds = [4, 9, 2]\nepisodes = 30\n[set]\n\"train.log_every\" = 5\n\
         [grid]\n\"algo.ea.times\" = [0, 2]\n\"algo.ea.minibatch\" = [\"fresh\", \"own\"]\n",
        runs.display(),
        r = root().display()
    );
    let f = t.path().join("g.toml");
    std::fs::write(&f, &text).unwrap();
    let g = Grid::load(&f, Scale::default()).unwrap();
    // 3 seeds x 2 configs x (2 x 2) grid values, seed-major, grid keys in alphabetical order
    // (the last varying fastest)
    assert_eq!(g.cells.len(), 24);
    assert_eq!(g.cells[0].name, "smoke-minibatchfresh-times0-s4");
    assert_eq!(g.cells[1].name, "smoke-minibatchfresh-times2-s4");
    assert_eq!(g.cells[3].name, "smoke-minibatchown-times2-s4");
    assert_eq!(g.cells[4].name, "spread-maddpg-minibatchfresh-times0-s4");
    assert_eq!(g.cells[8].seed, 9);
    assert_eq!(g.cells[23].name, "spread-maddpg-minibatchown-times2-s2");
    assert!(g.cells.iter().all(|c| c.episodes == 30));
    // every cell's config carries the set and grid values
    let c = &g.cells[3];
    let cfg = eamarl::config::RunConfig::load_with(&c.config, &c.overrides).unwrap();
    assert_eq!(cfg.algo.ea.times, 2);
    assert_eq!(cfg.train.log_every, 5);
    assert_eq!(format!("{:?}", cfg.algo.ea.minibatch).to_lowercase(), "own");
    // scaled down: the first seeds, fewer episodes, another folder
    let s = Grid::load(
        &f,
        Scale {
            runs: Some(t.path().join("elsewhere")),
            episodes: Some(7),
            seeds: Some(1),
            device: None,
        },
    )
    .unwrap();
    assert_eq!(s.cells.len(), 8);
    assert!(s.cells.iter().all(|c| c.seed == 4 && c.episodes == 7));
    assert_eq!(
        s.dir(&s.cells[0]),
        t.path().join("elsewhere/smoke-minibatchfresh-times0-s4")
    );
    // seeds as a count
    let n = text.replace("seeds = [4, 9, 2]", "seeds = 5");
    std::fs::write(&f, n).unwrap();
    let g = Grid::load(&f, Scale::default()).unwrap();
    assert_eq!(
        g.cells
            .iter()
            .map(|c| c.seed)
            .collect::<std::collections::BTreeSet<_>>(),
        (1..=5).collect()
    );
    // bad experiment files name the file and the key, on one line, exit 2
    for (bad, needles) in [
        (
            text.replace("episodes = 30", "episodes = 30\nepsiodes = 3"),
            vec!["unknown field", "epsiodes"],
        ),
        (
            text.replace("seeds = [4, 9, 2]", "seeds = [4, 4]"),
            vec!["seeds", "twice"],
        ),
        (
            text.replace("\"algo.ea.times\" = [0, 2]", "\"algo.ea.tims\" = [0, 2]"),
            vec!["algo.ea", "tims"],
        ),
        (
            text.replace("\"algo.ea.times\" = [0, 2]", "\"algo.ea.times\" = []"),
            vec!["grid.algo.ea.times", "empty"],
        ),
        (
            text.replace("\"train.log_every\" = 5", "\"train.log_every\" = 0"),
            vec!["train.log_every"],
        ),
        (
            text.replace("spread/maddpg.toml", "smoke.toml"),
            vec!["two cells are both named smoke-minibatchfresh-times0-s4"],
        ),
    ] {
        std::fs::write(&f, &bad).unwrap();
        let o = eamarl(&["sweep", f.to_str().unwrap(), "--list"]);
        let mut n = needles.clone();
        n.push("g.toml");
        assert_clean_error(&o, &n);
    }
}

/// metrics.csv without its wall_s column (the only one that may differ between two runs).
fn rows_but_wall(dir: &Path) -> Vec<String> {
    csv_rows(&dir.join("metrics.csv"))
        .iter()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            c.remove(2);
            c.join(",")
        })
        .collect()
}

fn wait_for(what: &str, f: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn has_checkpoint(runs: &Path) -> bool {
    std::fs::read_dir(runs).is_ok_and(|d| {
        d.flatten()
            .any(|e| e.path().join("checkpoints/latest").exists())
    })
}

#[test]
fn sweep_skips_finished_resumes_interrupted_and_reports_failures() {
    let t = TempDir::new("sweep");
    let runs = t.path().join("runs");
    let f = experiment(
        t.path(),
        &runs,
        "seeds = 2\nepisodes = 300\n[grid]\n\"algo.ea.times\" = [0, 1]\n",
    );
    let fs = f.to_str().unwrap();
    // Ctrl-C (SIGINT to the sweep) while cells train: each checkpoints and stops, exit 130
    let child = Command::new(env!("CARGO_BIN_EXE_eamarl"))
        .args(["sweep", fs, "--jobs", "2", "--quiet"])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for("a checkpoint", || has_checkpoint(&runs));
    // a second look while they train: those cells are another process's, left alone
    let o = eamarl_ok(&["sweep", fs, "--list"]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("Busy"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the same command resumes"),
        "{}",
        stderr(&o)
    );
    let interrupted: Vec<String> = std::fs::read_dir(&runs)
        .unwrap()
        .flatten()
        .filter(|e| {
            std::fs::read_to_string(e.path().join("summary.json"))
                .is_ok_and(|s| s.contains("\"interrupted\""))
        })
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect();
    assert!(!interrupted.is_empty(), "no cell was interrupted");
    // the same command finishes what is left, resuming the interrupted cells
    let o = eamarl_ok(&["sweep", fs, "--quiet"]);
    let err = stderr(&o);
    for name in &interrupted {
        assert!(err.contains(&format!("resume   {name}")), "{err}");
    }
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(out.contains("0 failed, 0 interrupted"), "{out}");
    // each resumed cell is the run it would have been without the interruption
    for name in &interrupted {
        let (times, seed) = (&name[11..12], &name[14..]);
        let fresh = t.path().join("fresh");
        eamarl_ok(&[
            "train",
            "--config",
            "configs/smoke.toml",
            "--set",
            &format!("algo.ea.times={times}"),
            "--seed",
            seed,
            "--episodes",
            "300",
            "--runs",
            fresh.to_str().unwrap(),
            "--name",
            name,
            "--quiet",
        ]);
        assert_eq!(
            rows_but_wall(&runs.join(name)),
            rows_but_wall(&fresh.join(name)),
            "{name}"
        );
    }
    // again: every run finished, nothing trains, nothing changes
    let before = std::fs::read(runs.join("smoke-times1-s2/metrics.csv")).unwrap();
    let o = eamarl_ok(&["sweep", fs, "--quiet"]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("0 trained, 4 already finished"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert_eq!(
        std::fs::read(runs.join("smoke-times1-s2/metrics.csv")).unwrap(),
        before
    );

    // a cell that diverges is reported with its error line; the others still train
    let f2 = t.path().join("bad.toml");
    std::fs::write(
        &f2,
        format!(
            "name = \"bad\"\nruns = \"{}\"\nconfigs = [\"configs/smoke.toml\"]\nseeds = 1\nepisodes = 40\n[grid]\n\"algo.lr\" = [0.01, 1e6]\n",
            t.path().join("bad").display()
        ),
    )
    .unwrap();
    let o = eamarl(&["sweep", f2.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        out.contains("1 trained, 0 already finished, 1 failed"),
        "{out}"
    );
    assert!(
        out.contains("failed smoke-lr1000000.0-s1: ") && out.contains("non-finite"),
        "{out}"
    );
    assert!(t.path().join("bad/smoke-lr0.01-s1/summary.json").is_file());
    // not retried: reported again from its summary
    let o = eamarl(&["sweep", f2.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("0 trained, 1 already finished, 1 failed"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn emitted_slurm_array_and_parallel_job_list_run_the_cells() {
    let t = TempDir::new("emit");
    let runs = t.path().join("runs");
    let f = experiment(
        t.path(),
        &runs,
        "seeds = 2\nepisodes = 20\n[grid]\n\"algo.ea.times\" = [0, 1]\n",
    );
    let fs = f.to_str().unwrap();
    let o = eamarl_ok(&[
        "sweep",
        fs,
        "--emit",
        "slurm",
        "--mem",
        "2G",
        "--time",
        "01:00:00",
        "--max-parallel",
        "3",
    ]);
    let script = String::from_utf8_lossy(&o.stdout).to_string();
    for needle in [
        "#SBATCH --array=0-3%3",
        "#SBATCH --mem=2G",
        "#SBATCH --time=01:00:00",
        "#SBATCH --cpus-per-task=1",
        "--cell \"$SLURM_ARRAY_TASK_ID\"",
    ] {
        assert!(script.contains(needle), "{needle}: {script}");
    }
    let sp = t.path().join("job.sh");
    std::fs::write(&sp, &script).unwrap();
    let syntax = Command::new("bash").arg("-n").arg(&sp).status().unwrap();
    assert!(syntax.success());
    // the array task body, as Slurm runs it, for one task id
    let o = Command::new("bash")
        .arg(&sp)
        .env("SLURM_ARRAY_TASK_ID", "2")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(runs.join("smoke-times0-s2/summary.json").is_file());

    // the GNU parallel job list: one line per cell; run with parallel where installed
    let jobs = t.path().join("jobs.txt");
    eamarl_ok(&[
        "sweep",
        fs,
        "--emit",
        "parallel",
        "--out",
        jobs.to_str().unwrap(),
    ]);
    let lines = std::fs::read_to_string(&jobs).unwrap();
    assert_eq!(lines.lines().count(), 4, "{lines}");
    // an existing --out file (it may be the user's) is replaced only with --force
    let precious = t.path().join("precious.txt");
    std::fs::write(&precious, "mine\n").unwrap();
    let pr = precious.to_str().unwrap();
    let o = eamarl(&["sweep", fs, "--emit", "slurm", "--out", pr]);
    assert_clean_error(&o, &["precious.txt", "exists", "--force"]);
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "mine\n");
    eamarl_ok(&["sweep", fs, "--emit", "slurm", "--out", pr, "--force"]);
    assert!(
        std::fs::read_to_string(&precious)
            .unwrap()
            .contains("#SBATCH")
    );
    let has_parallel = Command::new("parallel")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let o = if has_parallel {
        Command::new("parallel")
            .args([
                "--will-cite",
                "-j",
                "2",
                "--halt",
                "now,fail=1",
                "--arg-file",
            ])
            .arg(&jobs)
            .output()
            .unwrap()
    } else {
        eprintln!("GNU parallel not installed: running the job list with bash");
        Command::new("bash").arg(&jobs).output().unwrap()
    };
    assert!(o.status.success(), "{}", stderr(&o));
    for n in [
        "smoke-times0-s1",
        "smoke-times1-s1",
        "smoke-times0-s2",
        "smoke-times1-s2",
    ] {
        assert!(runs.join(n).join("summary.json").is_file(), "{n}");
    }
    // task 2 was finished by the Slurm body: its job was a skip
    assert!(
        String::from_utf8_lossy(&o.stdout)
            .contains("smoke-times0-s2: finished (20 episodes), skipped")
    );
    // a grid cell that does not exist
    let o = eamarl(&["sweep", fs, "--cell", "4"]);
    assert_clean_error(&o, &["--cell 4", "0..4"]);
}

/// A run folder written by hand: the smoke config with `lr`, a metrics.csv of reward rows.
fn hand_run(dir: &Path, lr: f64, rows: &[(u32, f64, f64)]) {
    std::fs::create_dir_all(dir).unwrap();
    let mut cfg = eamarl::config::RunConfig::load(&root().join("configs/smoke.toml")).unwrap();
    cfg.algo.lr = lr;
    std::fs::write(dir.join("config.toml"), cfg.to_toml()).unwrap();
    let mut csv =
        String::from("episode,step,wall_s,distance,collision,reward,critic_loss,actor_loss\n");
    for &(e, wall, r) in rows {
        csv += &format!("{e},{},{wall},0.5,1.0,{r},,\n", e * 25);
    }
    std::fs::write(dir.join("metrics.csv"), csv).unwrap();
    let last = rows.last().unwrap();
    std::fs::write(
        dir.join("summary.json"),
        format!(
            "{{\"status\": \"finished\", \"episodes\": {}, \"s_per_1000_episodes\": {}}}",
            last.0,
            1000.0 * last.1 / last.0 as f64
        ),
    )
    .unwrap();
}

#[test]
fn report_statistics_on_hand_made_runs() {
    let t = TempDir::new("stats");
    // group A (lr 0.01): three seeds whose last 25% (episodes 31..40) average 1, 2 and 3;
    // its curve first reaches B's final value 0.5 at episode 20
    let mut dirs = vec![];
    for (k, fin) in [1.0, 2.0, 3.0].iter().enumerate() {
        let d = t.path().join(format!("alpha-s{}", k + 1));
        hand_run(
            &d,
            0.01,
            &[
                (10, 1.0, -1.0),
                (20, 2.0, 0.6),
                (30, 3.0, 0.7),
                (40, 4.0, *fin),
            ],
        );
        dirs.push(d);
    }
    // group B (lr 0.02, names that do not say so): final values 0.4 and 0.6
    for (k, fin) in [0.4, 0.6].iter().enumerate() {
        let d = t.path().join(format!("base{k}"));
        hand_run(
            &d,
            0.02,
            &[
                (10, 2.0, -2.0),
                (20, 4.0, -1.0),
                (30, 6.0, 0.0),
                (40, 8.0, *fin),
            ],
        );
        dirs.push(d);
    }
    let mut args: Vec<String> = vec!["report".into()];
    args.extend(dirs.iter().map(|d| d.display().to_string()));
    args.extend([
        "--baseline".into(),
        "base0".into(),
        "--smooth".into(),
        "1".into(),
    ]);
    let csv = t.path().join("r.csv");
    args.extend(["--csv".into(), csv.display().to_string()]);
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = eamarl_ok(&a);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    // mean 2, sample std 1, t(0.975, 2) = 4.302653: 2 ± 4.302653 / √3 = [-0.4841, 4.4841]
    let row = out
        .lines()
        .find(|l| l.starts_with("| alpha |"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(row.contains("| 3 | 40 |"), "{row}");
    assert!(row.contains("2.0000 ± 1.0000 | [-0.4841, 4.4841]"), "{row}");
    assert!(row.contains("| 100.0 ± 0.0 |"), "{row}");
    // B: mean 0.5, std 0.1414, t(0.975, 1) = 12.7062: 0.5 ± 1.2706
    let row = out
        .lines()
        .find(|l| l.starts_with("| base0 |"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(row.contains("0.5000 ± 0.1414 | [-0.7706, 1.7706]"), "{row}");
    // time to B's final reward (0.5): A at episode 20 (wall 2 s), B at 40 (8 s)
    assert!(out.contains("| alpha | 20 | 2 | 0.50 | 0.25 |"), "{out}");
    assert!(out.contains("| base0 | 40 | 8 | 1.00 | 1.00 |"), "{out}");
    let c = std::fs::read_to_string(&csv).unwrap();
    assert!(
        c.lines()
            .next()
            .unwrap()
            .starts_with("group,scenario,seeds,episodes,metric,mean,std,ci95_low")
    );
    let reward = c
        .lines()
        .find(|l| l.starts_with("alpha,") && l.contains(",40,reward,"))
        .unwrap();
    assert!(reward.contains(",3,40,reward,2,1,"), "{reward}");
    // an explicit window: the last 20 episodes (rows 30 and 40): (0.7 + 2) / 2 = 1.35 mean
    let mut w = a.clone();
    w.truncate(1 + dirs.len());
    w.extend(["--window", "20"]);
    let out = String::from_utf8_lossy(&eamarl_ok(&w).stdout).to_string();
    assert!(
        out.contains("| alpha | 3 | 40 | 0.5000 ± 0.0000 |"),
        "{out}"
    );
    assert!(out.contains("1.3500 ± 0.5000"), "{out}");
    // bootstrap: seeded (same numbers twice), inside the seeds' range
    w.extend(["--ci", "bootstrap"]);
    let b1 = String::from_utf8_lossy(&eamarl_ok(&w).stdout).to_string();
    let b2 = String::from_utf8_lossy(&eamarl_ok(&w).stdout).to_string();
    assert_eq!(b1, b2);
    let row = b1.lines().find(|l| l.starts_with("| alpha |")).unwrap();
    let ci: Vec<f64> = row
        .split("1.3500 ± 0.5000 | [")
        .nth(1)
        .unwrap()
        .split(']')
        .next()
        .unwrap()
        .split(", ")
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(
        ci[0] >= 0.85 - 1e-9 && ci[1] <= 1.85 + 1e-9 && ci[0] < 1.35 && ci[1] > 1.35,
        "{ci:?}"
    );
    // a baseline that is not there
    let mut nb = a.clone();
    nb.truncate(1 + dirs.len());
    nb.extend(["--baseline", "gamma"]);
    assert_clean_error(&eamarl(&nb), &["--baseline gamma", "alpha, base0"]);
}

/// Width and height of a PNG (its IHDR chunk).
fn png_size(p: &Path) -> (u32, u32) {
    let b = std::fs::read(p).unwrap();
    assert_eq!(&b[1..4], b"PNG", "{}", p.display());
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn plot_and_render_write_nontrivial_images() {
    let t = TempDir::new("plot");
    let r = t.path().to_str().unwrap();
    for seed in ["1", "2", "3"] {
        for (group, times) in [("sm", "0"), ("ea", "1")] {
            train_smoke_for(
                r,
                "60",
                &[
                    "--name",
                    &format!("{group}-s{seed}"),
                    "--seed",
                    seed,
                    "--set",
                    &format!("algo.ea.times={times}"),
                ],
            );
        }
    }
    let tp = t.path();
    let runs: Vec<String> = ["sm", "ea"]
        .iter()
        .flat_map(|g| (1..=3).map(move |s| tp.join(format!("{g}-s{s}")).display().to_string()))
        .collect();
    let png = t.path().join("curves.png");
    let mut args = vec![
        "plot".to_string(),
        "--out".into(),
        png.display().to_string(),
    ];
    args.extend(runs.iter().cloned());
    // a path that is not a run is skipped, and not counted among the runs drawn
    let stray = t.path().join("notes.txt");
    std::fs::write(&stray, "the user's notes").unwrap();
    args.push(stray.display().to_string());
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = eamarl_ok(&a);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("2 groups, 6 runs)"), "{out}");
    // 2 panels (episodes, wall) of 640 wide; 3 metric rows of 380 under a 66-pixel head
    assert_eq!(png_size(&png), (1280, 66 + 3 * 380));
    assert!(std::fs::metadata(&png).unwrap().len() > 30_000);
    // an existing figure is not replaced without --force
    let before = std::fs::read(&png).unwrap();
    assert_clean_error(&eamarl(&a), &["curves.png", "--force"]);
    assert_eq!(std::fs::read(&png).unwrap(), before);
    // SVG, one metric against episodes: two groups' bands and lines
    let svg = t.path().join("reward.svg");
    let mut s = vec![
        "plot",
        "--out",
        svg.to_str().unwrap(),
        "--metric",
        "reward",
        "--x",
        "episodes",
    ];
    s.extend(runs.iter().map(String::as_str));
    eamarl_ok(&s);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg") && text.contains("episodes") && text.contains("sm (3 seeds)"));
    assert!(text.matches("<polygon").count() >= 2, "bands");
    assert!(text.matches("<polyline").count() >= 2, "lines");
    let mut bad = vec!["plot", "--out", "x.svg", "--metric", "rewrd"];
    bad.extend(runs.iter().map(String::as_str));
    assert_clean_error(&eamarl(&bad), &["--metric rewrd", "reward"]);

    // a GIF of 2 evaluation episodes: 2 x (25 steps + the initial state) frames
    let gif = t.path().join("ep.gif");
    let frames = t.path().join("frames");
    let sm1 = t.path().join("sm-s1");
    eamarl_ok(&[
        "render",
        "--run",
        sm1.to_str().unwrap(),
        "--episodes",
        "2",
        "--out",
        gif.to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
        "--size",
        "240",
    ]);
    let g = std::fs::read(&gif).unwrap();
    assert_eq!(&g[..6], b"GIF89a");
    assert_eq!(
        (
            u16::from_le_bytes([g[6], g[7]]),
            u16::from_le_bytes([g[8], g[9]])
        ),
        (240, 240)
    );
    let gce = g.windows(3).filter(|w| w == &[0x21, 0xF9, 0x04]).count();
    assert_eq!(gce, 52, "frames in the GIF");
    let pngs: Vec<_> = std::fs::read_dir(&frames).unwrap().flatten().collect();
    assert_eq!(pngs.len(), 52);
    let f0 = frames.join("frame_001_000.png");
    assert_eq!(png_size(&f0), (240, 240));
    // the first and the last state differ (the agents moved)
    assert_ne!(
        std::fs::read(&f0).unwrap(),
        std::fs::read(frames.join("frame_001_025.png")).unwrap()
    );
    // a non-empty frames folder or an existing GIF is refused without --force
    assert_clean_error(
        &eamarl(&[
            "render",
            "--run",
            sm1.to_str().unwrap(),
            "--frames",
            frames.to_str().unwrap(),
        ]),
        &["not empty", "--force"],
    );
    // with --force it writes its frames there and leaves a file of the user's alone; an
    // existing GIF without --force is refused untouched
    std::fs::write(frames.join("notes.txt"), "mine").unwrap();
    eamarl_ok(&[
        "render",
        "--run",
        sm1.to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
        "--force",
        "--size",
        "240",
    ]);
    assert_eq!(
        std::fs::read_to_string(frames.join("notes.txt")).unwrap(),
        "mine"
    );
    assert_eq!(std::fs::read_dir(&frames).unwrap().count(), 53);
    let gif_before = std::fs::read(&gif).unwrap();
    assert_clean_error(
        &eamarl(&[
            "render",
            "--run",
            sm1.to_str().unwrap(),
            "--out",
            gif.to_str().unwrap(),
        ]),
        &["ep.gif", "--force"],
    );
    assert_eq!(std::fs::read(&gif).unwrap(), gif_before);
    // the same drawing for a baseline on UAV-MBS (PoIs and coverage radii), no run needed
    let ugif = t.path().join("uav.gif");
    let o = eamarl_ok(&[
        "render",
        "--config",
        "configs/uav/maddpg.toml",
        "--policy",
        "random",
        "--out",
        ugif.to_str().unwrap(),
        "--size",
        "200",
    ]);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    let uav = eamarl::config::RunConfig::load(&root().join("configs/uav/maddpg.toml")).unwrap();
    assert!(
        out.contains(&format!("({} frames, 200x200)", uav.env.max_steps + 1)),
        "{out}"
    );
    assert!(std::fs::metadata(&ugif).unwrap().len() > 5_000);
}

/// A cell another process takes after the sweep looked (a second sweep on the same grid) is
/// left to it and reported busy, not trained or counted as done.
#[test]
fn a_cell_taken_after_the_scan_is_left_busy() {
    let t = TempDir::new("sweep-busy");
    let runs = t.path().join("runs");
    let f = experiment(t.path(), &runs, "seeds = 2\nepisodes = 150\n");
    let child = Command::new(env!("CARGO_BIN_EXE_eamarl"))
        .args(["sweep", f.to_str().unwrap(), "--jobs", "1"])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // while the first cell trains, "another process" takes the second: its folder and lock
    wait_for("the first cell", || {
        runs.join("smoke-s1").join("metrics.csv").exists()
    });
    let second = runs.join("smoke-s2");
    std::fs::create_dir_all(&second).unwrap();
    let lock = std::fs::File::create(second.join(".lock")).unwrap();
    lock.lock().unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("busy     smoke-s2"), "{err}");
    assert!(!err.contains("done     smoke-s2"), "{err}");
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        out.contains("1 trained, 0 already finished, 0 failed, 0 interrupted, 1 left to"),
        "{out}"
    );
    assert!(
        !second.join("metrics.csv").exists(),
        "the sweep trained a busy cell"
    );
    drop(lock);
}
