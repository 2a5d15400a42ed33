//! Runs that lose nothing: run folders that never delete a user's files, a lock, exact resume
//! after SIGKILL at random points and after Ctrl-C, checkpoint fall-back and pruning, the
//! NaN guard.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use eamarl::rng::Pcg64;
use eamarl::run::checkpoint;
use eamarl::run::rundir::RunDir;

use crate::common::{
    TempDir, assert_clean_error, eamarl, eamarl_ok, reseal, resolved, resume, root, stderr,
    train_smoke, train_smoke_for,
};
use crate::learner::all_params;

/// The smoke config with `extra` appended to its `[algo]` table and `train` replaced: small
/// checkpoints every 3 episodes and a buffer that wraps (25 pushes per episode into 400 slots).
fn resume_config(dir: &Path, file: &str, algo_extra: &str, episodes: usize) -> PathBuf {
    let base = std::fs::read_to_string(root().join("configs/smoke.toml")).unwrap();
    resume_config_of(&base, dir, file, algo_extra, episodes)
}

/// [`resume_config`] on the paper's world with communication (6 agents in two teams) instead
/// of spread; `algo_extra` may add `[teams.…]` tables.
fn world_resume_config(dir: &Path, file: &str, algo_extra: &str, episodes: usize) -> PathBuf {
    let base = std::fs::read_to_string(root().join("configs/smoke.toml")).unwrap();
    let spread =
        "scenario = \"simple_spread\"\n\n[env.simple_spread]\nn_agents = 3\nreward = \"paper\"\n";
    assert!(
        base.contains(spread),
        "the smoke config's env section changed"
    );
    let world = "scenario = \"simple_world_comm\"\n\n[env.simple_world_comm]\nnum_forests = 1\ncatch_reward = 10.0\n";
    resume_config_of(
        &base.replace(spread, world),
        dir,
        file,
        algo_extra,
        episodes,
    )
}

fn resume_config_of(
    base: &str,
    dir: &Path,
    file: &str,
    algo_extra: &str,
    episodes: usize,
) -> PathBuf {
    let (head, _) = base.split_once("[train]").unwrap();
    // the smoke config's last table before [train] is [algo]: `algo_extra` lands there
    let text = head
        .replace("buffer_capacity = 2000", "buffer_capacity = 400")
        .replace("warmup = 256", "warmup = 100")
        + algo_extra
        + &format!("\n[train]\nepisodes = {episodes}\nlog_every = 2\nsave_every = 3\n");
    let p = dir.join(file);
    std::fs::write(&p, text).unwrap();
    p
}

/// metrics.csv without the wall-clock column.
fn metrics_without_wall(run: &Path) -> Vec<String> {
    std::fs::read_to_string(run.join("metrics.csv"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut cols: Vec<&str> = l.split(',').collect();
            cols.remove(2);
            cols.join(",")
        })
        .collect()
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_eamarl"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// Wait for `child` up to `limit`; `None` if it is still running then.
fn wait_for(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return Some(s);
        }
        if t.elapsed() > limit {
            return None;
        }
        std::thread::sleep(Duration::from_millis(3));
    }
}

/// The final networks of a run (every parameter of its newest checkpoint), and the networks
/// after one more update round from there, which depends on the optimisers' state (Adam's
/// moments and step count), the learners' update counters and the RNG streams. (burnpack files
/// hold parameter ids that differ from process to process, so the files' bytes cannot be
/// compared.)
fn final_state(run: &Path) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let cfg = eamarl::config::RunConfig::load(&run.join("config.toml")).unwrap();
    let root = run.join("checkpoints");
    let dir = checkpoint::resolve(&root, "latest").unwrap();
    let v = checkpoint::verify(&dir, &cfg.setup()).unwrap();
    let mut t = eamarl::run::train::Trainer::new(&resolved(&cfg)).unwrap();
    t.restore(&v, &root).unwrap();
    let at_end = all_params(&t.algo);
    t.update_round().unwrap();
    (at_end, all_params(&t.algo))
}

/// The episode each `train --resume` said it resumed from (`resuming from … (episode N)`).
fn resumed_from(stderr: &str) -> Option<usize> {
    let (_, rest) = stderr.split_once("resuming from ")?;
    let (_, rest) = rest.split_once("(episode ")?;
    rest.split(')').next()?.parse().ok()
}

/// Train `cfg` uninterrupted as `full`, and as `cut`: first to half its episodes (a finished
/// run that is then extended), then resumed with SIGKILL at random moments until done. The two
/// metrics.csv must agree in every column but wall_s, and their final networks and optimiser
/// states bit for bit; the resumes must have started from checkpoints (episode > 0), not over.
/// Returns the number of kills.
fn killed_and_resumed_equals_uninterrupted(cfg: &Path, seed: u64) -> usize {
    let runs = TempDir::new("kill");
    let r = runs.path().to_str().unwrap();
    let c = cfg.to_str().unwrap();
    eamarl_ok(&[
        "train", "--config", c, "--runs", r, "--name", "full", "--quiet",
    ]);
    let total = eamarl::config::RunConfig::load(cfg).unwrap().train.episodes;
    let half = (total / 2).to_string();
    let t0 = Instant::now();
    let cut = runs.path().join("cut");
    let cut_s = cut.to_str().unwrap().to_string();
    eamarl_ok(&[
        "train",
        "--config",
        c,
        "--runs",
        r,
        "--name",
        "cut",
        "--quiet",
        "--episodes",
        &half,
    ]);
    let total_s = total.to_string();
    let mut rng = Pcg64::from_seed_u64(seed);
    let mut kills = 0;
    let mut resumes = Vec::new();
    loop {
        // a kill that landed after the run had finished (its summary written) ends the loop
        let summary = std::fs::read_to_string(cut.join("summary.json")).unwrap_or_default();
        let done = serde_json::from_str::<serde_json::Value>(&summary).is_ok_and(|v| {
            v["status"] == "finished" && v["episodes"].as_u64() == Some(total as u64)
        });
        if done && kills > 0 {
            break;
        }
        let args = vec![
            "train",
            "--resume",
            &cut_s,
            "--quiet",
            "--episodes",
            &total_s,
        ];
        let mut child = spawn(&args);
        // random points: anywhere in a run, checkpoint writes included
        let limit = Duration::from_millis(20 + rng.below(300));
        match wait_for(
            &mut child,
            if kills < 12 {
                limit
            } else {
                Duration::from_secs(600)
            },
        ) {
            Some(status) => {
                let mut err = String::new();
                use std::io::Read;
                child
                    .stderr
                    .take()
                    .unwrap()
                    .read_to_string(&mut err)
                    .unwrap();
                assert!(status.success(), "{args:?}: {err}");
                resumes.extend(resumed_from(&err));
                break;
            }
            None => {
                child.kill().unwrap();
                child.wait().unwrap();
                let mut err = String::new();
                use std::io::Read;
                let _ = child.stderr.take().unwrap().read_to_string(&mut err);
                resumes.extend(resumed_from(&err));
                kills += 1;
            }
        }
    }
    assert_eq!(
        metrics_without_wall(&runs.path().join("full")),
        metrics_without_wall(&cut),
        "{} after {kills} kills ({:.1} s)",
        cfg.display(),
        t0.elapsed().as_secs_f64()
    );
    let (full, resumed) = (final_state(&runs.path().join("full")), final_state(&cut));
    assert!(
        full.0 == resumed.0,
        "{}: final networks differ",
        cfg.display()
    );
    assert!(
        full.1 == resumed.1,
        "{}: optimiser states differ",
        cfg.display()
    );
    let half: usize = half.parse().unwrap();
    assert_eq!(
        resumes.first(),
        Some(&half),
        "{}: {resumes:?}",
        cfg.display()
    );
    assert!(resumes.iter().all(|&e| e >= half), "{resumes:?}");
    eprintln!("{}: {kills} kills, resumed runs equal", cfg.display());
    kills
}

#[test]
fn sigkill_at_random_points_then_resume_reproduces_the_run() {
    let dir = TempDir::new("killcfg");
    let mut total = 0;
    for (k, (file, extra)) in [
        ("maddpg.toml", ""),
        ("ea.toml", "[algo.ea]\ntimes = 2\n"),
        (
            "per.toml",
            "[algo.per]\nenabled = true\nanneal_episodes = 120\n",
        ),
        ("matd3.toml", "[algo.ea]\ntimes = 1\n"),
        ("masac.toml", "[algo.ea]\ntimes = 1\n"),
        // MATD3 with one actor and two critics shared by spread's three agents, EA + PER
        (
            "matd3_shared.toml",
            "[algo.ea]\ntimes = 1\n[algo.per]\nenabled = true\nanneal_episodes = 120\n",
        ),
        // MASAC with one policy, twin critics and α shared by spread's three agents, EA
        ("masac_shared.toml", "[algo.ea]\ntimes = 1\n"),
        // MADDPG with one actor and one critic shared by spread's three agents, EA + PER
        (
            "shared.toml",
            "share_params = \"all\"\n[algo.ea]\ntimes = 1\n[algo.per]\nenabled = true\nanneal_episodes = 120\n",
        ),
        // QMIX with one agent Q-network shared by spread's three agents (one-hot indices)
        ("qmix.toml", "[algo.ea]\ntimes = 1\n[algo.qmix]\nepsilon_anneal_steps = 1000\n"),
        ("world.toml", "[teams.prey.ea]\ntimes = 2\n"),
        // QMIX prey (one team learner, α-free but ε-annealed) against MADDPG predators
        (
            "world_qmix.toml",
            "[algo.qmix]\nepsilon_anneal_steps = 1000\n[teams.prey]\nkind = \"qmix\"\n[teams.prey.ea]\ntimes = 1\n[teams.prey.per]\nenabled = true\nanneal_episodes = 120\n",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let cfg = match file {
            "world.toml" | "world_qmix.toml" => world_resume_config(dir.path(), file, extra, 60),
            "matd3.toml" | "masac.toml" | "qmix.toml" | "matd3_shared.toml"
            | "masac_shared.toml" => {
                let kind = file.trim_end_matches(".toml").trim_end_matches("_shared");
                let shared = kind == "qmix" || file.contains("_shared");
                let share = if shared { "\nshare_params = \"all\"" } else { "" };
                let base = std::fs::read_to_string(root().join("configs/smoke.toml")).unwrap();
                let base =
                    base.replace("kind = \"maddpg\"", &format!("kind = \"{kind}\"{share}"));
                resume_config_of(&base, dir.path(), file, extra, 120)
            }
            _ => resume_config(dir.path(), file, extra, 120),
        };
        total += killed_and_resumed_equals_uninterrupted(&cfg, 40 + k as u64);
    }
    assert!(
        total >= 6,
        "only {total} kills landed: the runs finished too fast to test"
    );
}

/// A process killed after renaming its last checkpoint into place but before pointing `latest`
/// at it (and before its summary) leaves `latest` naming the checkpoint before: the resume that
/// finishes the run points it at the checkpoint it resumed from, which eval then reads.
#[test]
fn a_resume_points_latest_at_the_checkpoint_it_resumed_from() {
    let dir = TempDir::new("latest");
    let cfg = resume_config(dir.path(), "c.toml", "", 30);
    let (c, r) = (cfg.to_str().unwrap(), dir.path().to_str().unwrap());
    eamarl_ok(&[
        "train", "--config", c, "--runs", r, "--name", "run", "--quiet",
    ]);
    let run = dir.path().join("run");
    let root = run.join("checkpoints");
    let all = checkpoint::list(&root);
    let name = |p: &Path| p.file_name().unwrap().to_str().unwrap().to_string();
    let (newest, older) = (name(&all[0].1), name(&all[1].1));
    std::fs::write(root.join("latest"), &older).unwrap();
    std::fs::remove_file(run.join("summary.json")).unwrap();
    let run_s = run.to_str().unwrap();
    eamarl_ok(&["train", "--resume", run_s, "--quiet"]);
    assert_eq!(name(&checkpoint::resolve(&root, "latest").unwrap()), newest);
    let o = eamarl_ok(&["eval", "--run", run_s, "--episodes", "1", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["checkpoint"], newest.as_str(), "{v}");
}

#[test]
fn ctrl_c_checkpoints_and_says_how_to_resume() {
    let dir = TempDir::new("sigint");
    let cfg = resume_config(dir.path(), "c.toml", "", 120);
    let c = cfg.to_str().unwrap();
    let r = dir.path().to_str().unwrap();
    eamarl_ok(&[
        "train", "--config", c, "--runs", r, "--name", "full", "--quiet",
    ]);
    let run = dir.path().join("int");
    let mut child = spawn(&[
        "train", "--config", c, "--runs", r, "--name", "int", "--quiet",
    ]);
    // wait until training is under way, then SIGINT between two checkpoints
    let t = Instant::now();
    while checkpoint::list(&run.join("checkpoints")).is_empty() && t.elapsed().as_secs() < 60 {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(20));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted at episode") && err.contains("--resume"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "interrupted");
    eamarl_ok(&["train", "--resume", run.to_str().unwrap(), "--quiet"]);
    assert_eq!(
        metrics_without_wall(&dir.path().join("full")),
        metrics_without_wall(&run)
    );
}

#[test]
fn a_second_trainer_of_the_same_run_is_refused_and_a_crash_leaves_no_stale_lock() {
    let dir = TempDir::new("lock");
    let cfg = resume_config(dir.path(), "c.toml", "", 4000);
    let c = cfg.to_str().unwrap();
    let r = dir.path().to_str().unwrap();
    let run = dir.path().join("busy");
    let mut child = spawn(&[
        "train", "--config", c, "--runs", r, "--name", "busy", "--quiet",
    ]);
    let t = Instant::now();
    while !run.join("config.toml").exists() && t.elapsed().as_secs() < 60 {
        std::thread::sleep(Duration::from_millis(5));
    }
    let o = eamarl(&["train", "--resume", run.to_str().unwrap(), "--quiet"]);
    assert_clean_error(&o, &["busy", "being trained by another process"]);
    let o = eamarl(&[
        "train", "--config", c, "--runs", r, "--name", "busy", "--force", "--quiet",
    ]);
    assert_clean_error(&o, &["being trained by another process"]);
    child.kill().unwrap();
    child.wait().unwrap();
    // the lock died with the process: resume (to a few more episodes) works
    let o = eamarl(&[
        "train",
        "--resume",
        run.to_str().unwrap(),
        "--episodes",
        "6",
        "--quiet",
    ]);
    assert!(
        o.status.success() || stderr(&o).contains("already trained"),
        "{}",
        stderr(&o)
    );
    // in one process: the lock is held as long as the RunDir lives
    let held = RunDir::open(&run).unwrap();
    assert!(RunDir::open(&run).is_err());
    drop(held);
    // free again — after at most a moment: a process another test spawns at the wrong instant
    // holds a copy of this process's descriptors (the lock's too) from its fork to its exec
    let t = Instant::now();
    while RunDir::open(&run).is_err() && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(RunDir::open(&run).is_ok(), "the lock outlived its RunDir");
}

/// Every path below `dir`, relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    fn walk(base: &Path, d: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            out.push(p.strip_prefix(base).unwrap().display().to_string());
            if p.is_dir() {
                walk(base, &p, out);
            }
        }
    }
    walk(dir, dir, &mut out);
    out.sort();
    out
}

#[test]
fn nothing_eamarl_did_not_make_is_ever_deleted() {
    let runs = TempDir::new("safe");
    let r = runs.path().to_str().unwrap();
    // a folder of results with a README (like runs/reference), and a source-like tree
    let results = runs.path().join("reference");
    std::fs::create_dir_all(results.join("spread-maddpg-s1")).unwrap();
    std::fs::write(results.join("README.md"), "tables\n").unwrap();
    std::fs::write(results.join("spread-maddpg-s1/metrics.csv"), "episode\n").unwrap();
    let src = runs.path().join("src");
    std::fs::create_dir_all(&src).unwrap();
    std::fs::write(src.join("main.rs"), "fn main() {}\n").unwrap();
    std::fs::write(runs.path().join("file"), "x").unwrap();
    let before = tree(runs.path());
    for name in ["reference", "src", "file"] {
        for force in [false, true] {
            let mut args = vec![
                "train",
                "--config",
                "configs/smoke.toml",
                "--runs",
                r,
                "--name",
                name,
                "--quiet",
            ];
            if force {
                args.push("--force");
            }
            assert_clean_error(&eamarl(&args), &[name, "not an eamarl run", "refusing"]);
        }
    }
    for bad in ["..", ".", "a/b", "", "../x"] {
        let o = eamarl(&[
            "train",
            "--config",
            "configs/smoke.toml",
            "--runs",
            r,
            "--name",
            bad,
            "--quiet",
        ]);
        assert_clean_error(&o, &["name"]);
    }
    let o = eamarl(&["train", "--resume", src.to_str().unwrap(), "--quiet"]);
    assert_clean_error(&o, &["not an eamarl run"]);
    assert_eq!(before, tree(runs.path()), "a user's file was touched");

    // --force replaces a real run: eamarl's files go, the user's notes stay
    train_smoke(r, &[]);
    let run = runs.path().join("smoke");
    std::fs::write(run.join("notes.txt"), "keep me").unwrap();
    std::fs::write(run.join("checkpoints/ep0000020/mine.txt"), "mine").unwrap();
    train_smoke_for(r, "10", &["--force"]);
    assert_eq!(
        std::fs::read_to_string(run.join("notes.txt")).unwrap(),
        "keep me"
    );
    assert!(run.join("checkpoints/ep0000020/mine.txt").exists());
    assert!(
        !run.join("checkpoints/ep0000020/state.json").exists(),
        "old checkpoint files stay"
    );
    assert!(run.join("checkpoints/ep0000010/state.json").exists());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["episodes"], 10);
}

#[test]
fn keep_checkpoints_prunes_old_ones_but_never_the_newest_valid() {
    let dir = TempDir::new("keep");
    let cfg = resume_config(dir.path(), "k.toml", "", 12);
    let text = std::fs::read_to_string(&cfg).unwrap() + "keep_checkpoints = 2\n";
    std::fs::write(&cfg, text).unwrap();
    let r = dir.path().to_str().unwrap();
    eamarl_ok(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--runs",
        r,
        "--name",
        "k",
        "--quiet",
    ]);
    let root = dir.path().join("k/checkpoints");
    let eps: Vec<usize> = checkpoint::list(&root)
        .into_iter()
        .map(|(e, _)| e)
        .collect();
    assert_eq!(eps, vec![12, 9]);
    // every segment on disk is listed by a remaining checkpoint, and they suffice to resume
    let setup = eamarl::config::RunConfig::load(&dir.path().join("k/config.toml"))
        .unwrap()
        .setup();
    let listed: Vec<String> = checkpoint::list(&root)
        .iter()
        .flat_map(|(_, p)| {
            checkpoint::verify(p, &setup)
                .unwrap()
                .state
                .buffer
                .unwrap()
                .segments
        })
        .map(|s| s.file)
        .collect();
    for e in std::fs::read_dir(root.join("buffer")).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        assert!(listed.contains(&name), "{name} kept but unused");
    }
    // a corrupt newest checkpoint: keep = 1 keeps it (for inspection) and the newest valid one
    let run = RunDir::open(&dir.path().join("k")).unwrap();
    let f = root.join("ep0000012/state.json");
    let mut bytes = std::fs::read(&f).unwrap();
    bytes[10] ^= 1;
    std::fs::write(&f, bytes).unwrap();
    let removed = run.prune(Some(1), &setup).unwrap();
    assert!(
        removed.iter().all(|p| !p.ends_with("ep0000009")),
        "{removed:?}"
    );
    let eps: Vec<usize> = checkpoint::list(&root)
        .into_iter()
        .map(|(e, _)| e)
        .collect();
    assert_eq!(eps, vec![12, 9]);
    drop(run);
    // resume falls back to the valid one, saying so, and extends the run
    let o = eamarl_ok(&[
        "train",
        "--resume",
        dir.path().join("k").to_str().unwrap(),
        "--episodes",
        "15",
        "--quiet",
    ]);
    let e = stderr(&o);
    assert!(
        e.contains("skipping checkpoint") && e.contains("ep0000012") && e.contains("ep0000009"),
        "{e}"
    );
}

#[test]
fn extending_a_run_keeps_per_beta_schedule_and_a_corrupt_segment_falls_back() {
    let dir = TempDir::new("fallback");
    let cfg = resume_config(dir.path(), "f.toml", "[algo.per]\nenabled = true\n", 12);
    let c = cfg.to_str().unwrap();
    let r = dir.path().to_str().unwrap();
    // trained to 9 episodes: β anneals over those 9, fixed in the run's config
    eamarl_ok(&[
        "train",
        "--config",
        c,
        "--runs",
        r,
        "--name",
        "cut",
        "--episodes",
        "9",
        "--quiet",
    ]);
    let cut = dir.path().join("cut");
    let cut_cfg = std::fs::read_to_string(cut.join("config.toml")).unwrap();
    assert!(cut_cfg.contains("anneal_episodes = 9"), "{cut_cfg}");
    // the newest buffer segment (the one only ep0000009 lists) is truncated
    let seg_dir = cut.join("checkpoints/buffer");
    let mut segs: Vec<PathBuf> = std::fs::read_dir(&seg_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    segs.sort();
    let newest = segs.last().unwrap();
    let mut bytes = std::fs::read(newest).unwrap();
    bytes.truncate(bytes.len() - 7);
    std::fs::write(newest, bytes).unwrap();
    // extended to 12: resumes from ep0000006, saying why, keeps β annealed over 9 (then 1)
    let o = eamarl_ok(&[
        "train",
        "--resume",
        cut.to_str().unwrap(),
        "--episodes",
        "12",
        "--quiet",
    ]);
    let e = stderr(&o);
    assert!(
        e.contains("checksum mismatch") && e.contains("ep0000006"),
        "{e}"
    );
    // ... which is exactly a run told to anneal over 9 and trained to 12 in one go
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("enabled = true", "enabled = true\nanneal_episodes = 9");
    std::fs::write(&cfg, text).unwrap();
    eamarl_ok(&[
        "train", "--config", c, "--runs", r, "--name", "one_go", "--quiet",
    ]);
    assert_eq!(
        metrics_without_wall(&dir.path().join("one_go")),
        metrics_without_wall(&cut)
    );
    // while annealing over 12 gives another run (β is used: the rule is visible)
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("anneal_episodes = 9", "anneal_episodes = 12");
    std::fs::write(&cfg, text).unwrap();
    let o = eamarl(&[
        "train", "--config", c, "--runs", r, "--name", "over12b", "--quiet",
    ]);
    assert!(o.status.success());
    assert_ne!(
        metrics_without_wall(&dir.path().join("over12b")),
        metrics_without_wall(&cut)
    );
}

#[test]
fn a_diverging_run_stops_with_exit_3_and_keeps_the_last_good_checkpoint() {
    let dir = TempDir::new("nan");
    let cfg = resume_config(dir.path(), "nan.toml", "lr = 1e6\n", 200);
    let r = dir.path().to_str().unwrap();
    let o = eamarl(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--runs",
        r,
        "--name",
        "nan",
        "--quiet",
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    assert!(
        e.contains("non-finite") && e.contains("of agent") && e.contains("at update"),
        "{e}"
    );
    let run = dir.path().join("nan");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "diverged");
    assert!(summary["error"].as_str().unwrap().contains("non-finite"));
    let failed_in: usize = e
        .split("episode ")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // no checkpoint and no metrics row at or after the failing episode, no NaN anywhere
    let setup = eamarl::config::RunConfig::load(&run.join("config.toml"))
        .unwrap()
        .setup();
    for (ep, p) in checkpoint::list(&run.join("checkpoints")) {
        assert!(
            ep < failed_in,
            "checkpoint {ep} after the failure in {failed_in}"
        );
        checkpoint::verify(&p, &setup).unwrap();
    }
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(
        !csv.to_lowercase().contains("nan") && !csv.contains("inf"),
        "{csv}"
    );
    for row in csv.lines().skip(1) {
        let ep: usize = row.split(',').next().unwrap().parse().unwrap();
        assert!(ep < failed_in);
    }
}

#[test]
fn resume_never_discards_a_run_it_cannot_resume() {
    let runs = TempDir::new("noresume");
    let r = runs.path().to_str().unwrap();
    train_smoke(r, &[]);
    let run = runs.path().join("smoke");
    let before = std::fs::read(run.join("metrics.csv")).unwrap();
    // every checkpoint corrupt: refused, nothing touched
    for (_, p) in checkpoint::list(&run.join("checkpoints")) {
        std::fs::write(p.join("state.json"), "{}").unwrap();
    }
    let o = eamarl(&[
        "train",
        "--resume",
        run.to_str().unwrap(),
        "--episodes",
        "30",
        "--quiet",
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("skipping checkpoint") && e.contains("nothing was changed"),
        "{e}"
    );
    assert!(!e.contains("panicked"));
    assert_eq!(std::fs::read(run.join("metrics.csv")).unwrap(), before);
    // a finished run whose checkpoints were deleted (like the committed reference runs)
    std::fs::remove_dir_all(run.join("checkpoints")).unwrap();
    let o = eamarl(&[
        "train",
        "--resume",
        run.to_str().unwrap(),
        "--episodes",
        "30",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no valid checkpoint"), "{}", stderr(&o));
    assert_eq!(std::fs::read(run.join("metrics.csv")).unwrap(), before);
}

#[test]
fn pruning_and_segment_cleanup_leave_files_eamarl_did_not_write() {
    let runs = TempDir::new("prune-user");
    let r = runs.path().to_str().unwrap();
    train_smoke_for(r, "40", &[]);
    let root = runs.path().join("smoke/checkpoints");
    let mine = [
        root.join("ep0000020/mine.txt"),
        root.join("mine.txt"),
        root.join("buffer/mine.txt"),
    ];
    for f in &mine {
        std::fs::write(f, "mine").unwrap();
    }
    // an orphan segment eamarl wrote (listed by no checkpoint) is cleaned up
    let orphan = root.join("buffer/seg-000000099999-000000100000.bin");
    std::fs::write(&orphan, "x").unwrap();
    let setup = eamarl::config::RunConfig::load(&runs.path().join("smoke/config.toml"))
        .unwrap()
        .setup();
    let run = RunDir::open(&runs.path().join("smoke")).unwrap();
    let removed = run.prune(Some(1), &setup).unwrap();
    assert!(removed.contains(&root.join("ep0000020")), "{removed:?}");
    assert!(!orphan.exists());
    // the pruned checkpoint's files are gone, its folder stays because of the user's file
    assert!(!root.join("ep0000020/state.json").exists());
    assert!(!root.join("ep0000020/SHA256SUMS").exists());
    for f in &mine {
        assert_eq!(
            std::fs::read_to_string(f).unwrap(),
            "mine",
            "{}",
            f.display()
        );
    }
    checkpoint::verify(&root.join("ep0000040"), &setup).unwrap();
}

#[test]
fn replacing_a_checkpoint_of_the_same_episode_keeps_the_users_files() {
    // a resume that fell back to an older checkpoint writes the newer episodes again: the old
    // folder of that name is eamarl's and replaced, but not a file of the user's inside it
    let cfg = crate::common::tiny("");
    let mut t = eamarl::run::train::Trainer::new(&resolved(&cfg)).unwrap();
    let dir = TempDir::new("replace");
    let first = t
        .checkpoint(dir.path(), 1.0, 0, Default::default())
        .unwrap();
    let again = t
        .checkpoint(dir.path(), 2.0, 0, Default::default())
        .unwrap();
    assert_eq!(first, again);
    let v = checkpoint::verify(&again, &cfg.setup()).unwrap();
    assert_eq!(
        v.state.wall_s, 2.0,
        "the newer checkpoint replaced the older"
    );
    std::fs::write(again.join("mine.txt"), "mine").unwrap();
    let e = t
        .checkpoint(dir.path(), 3.0, 0, Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains(&again.display().to_string()), "{e}");
    assert_eq!(
        std::fs::read_to_string(again.join("mine.txt")).unwrap(),
        "mine"
    );
}

/// A checkpoint written before an option existed lacks its key: it resumes under the option's
/// default (the behaviour it was trained with) and is refused, naming the key, under another
/// value. (Stop 26 added `terminate_on_success` and the protocol grid's older checkpoints
/// stopped resuming.)
#[test]
fn a_checkpoint_older_than_an_option_resumes_under_its_default() {
    let runs = TempDir::new("older");
    train_smoke_for(runs.path().to_str().unwrap(), "20", &[]);
    let dir = runs.path().join("smoke");
    let key = "env.simple_spread.terminate_on_success";
    for (_, ckpt) in checkpoint::list(&dir.join("checkpoints")) {
        reseal(&ckpt, |s| {
            let setup = s["setup"].as_object_mut().unwrap();
            assert!(setup.remove(key).is_some(), "{key} not in {setup:?}");
        });
    }
    let o = resume(&dir, Some("30"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(resumed_from(&stderr(&o)), Some(20), "{}", stderr(&o));
    // the same kind of checkpoint under the option's other value
    let cfg = eamarl::config::RunConfig::load(&dir.join("config.toml")).unwrap();
    let mut other = cfg.clone();
    other.env.simple_spread.terminate_on_success = true;
    let ckpt = checkpoint::resolve(&dir.join("checkpoints"), "latest").unwrap();
    reseal(&ckpt, |s| {
        s["setup"].as_object_mut().unwrap().remove(key);
    });
    assert!(checkpoint::verify(&ckpt, &cfg.setup()).is_ok());
    let e = checkpoint::verify(&ckpt, &other.setup())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(&format!(
            "{key} = (unset: false) in the checkpoint, true here"
        )),
        "{e}"
    );
}
