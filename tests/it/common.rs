//! Helpers shared by the tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use eamarl::config::RunConfig;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh empty folder under the system temp dir, removed when dropped.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> Self {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let p = std::env::temp_dir().join(format!(
            "eamarl-test-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::SeqCst)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A small config: spread with tiny networks and a tiny buffer.
pub fn tiny(extra_algo: &str) -> RunConfig {
    let text = format!(
        "name = \"tiny\"\nseed = 3\n[env]\nscenario = \"simple_spread\"\n[algo]\nhidden = 16\nbatch_size = 32\n\
         buffer_capacity = 1000\nwarmup = 100\ntrain_every = 25\n{extra_algo}\n[train]\nepisodes = 12\nlog_every = 4\nsave_every = 6\n"
    );
    RunConfig::from_toml(&text, "tiny.toml").unwrap()
}

pub fn eamarl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_eamarl"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("the binary runs")
}

/// Run the binary; it must succeed.
pub fn eamarl_ok(args: &[&str]) -> Output {
    let o = eamarl(args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    o
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// The process failed with exit code 2 and one clear line on stderr containing `needles`.
pub fn assert_clean_error(o: &Output, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    assert_eq!(e.trim().lines().count(), 1, "not one line: {e}");
    for n in needles {
        assert!(e.contains(n), "{e:?} lacks {n:?}");
    }
}

pub fn csv_rows(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(String::from)
        .collect()
}

/// Train the smoke config for 20 episodes into `runs`, with extra flags; it must succeed.
pub fn train_smoke(runs: &str, extra: &[&str]) {
    train_smoke_for(runs, "20", extra);
}

/// Train the smoke config for `episodes` episodes into `runs`, with extra flags; it must
/// succeed.
pub fn train_smoke_for(runs: &str, episodes: &str, extra: &[&str]) {
    let mut args = vec![
        "train",
        "--config",
        "configs/smoke.toml",
        "--runs",
        runs,
        "--episodes",
        episodes,
        "--quiet",
    ];
    args.extend_from_slice(extra);
    eamarl_ok(&args);
}

/// The error of resolving the config `text` (it must be refused), as its one line.
pub fn resolve_err(text: &str) -> String {
    RunConfig::from_toml(text, "s.toml")
        .and_then(|c| c.resolve("s.toml").map(|_| ()))
        .unwrap_err()
        .to_string()
}

/// `cfg` resolved as a run (it must be valid).
pub fn resolved(cfg: &RunConfig) -> eamarl::config::Resolved {
    cfg.clone()
        .resolve("test config")
        .unwrap_or_else(|e| panic!("{e}"))
}

/// `eamarl train --resume DIR [--episodes N] --quiet`.
pub fn resume(dir: &Path, episodes: Option<&str>) -> Output {
    let d = dir.to_str().unwrap();
    let mut args = vec!["train", "--resume", d, "--quiet"];
    if let Some(n) = episodes {
        args.extend(["--episodes", n]);
    }
    eamarl(&args)
}

/// Rewrite the checkpoint `ckpt`'s `state.json` through `edit`, and its manifest line with it,
/// as someone crafting a folder would (so the checksums pass and the content is what is tested).
pub fn reseal(ckpt: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let p = ckpt.join("state.json");
    let mut state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut state);
    let text = serde_json::to_string_pretty(&state).unwrap();
    std::fs::write(&p, &text).unwrap();
    let sums = ckpt.join("SHA256SUMS");
    let lines: String = std::fs::read_to_string(&sums)
        .unwrap()
        .lines()
        .map(|l| {
            if l.ends_with("  state.json") {
                format!(
                    "{}  state.json\n",
                    eamarl::run::checkpoint::sha256_hex(text.as_bytes())
                )
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(&sums, lines).unwrap();
}

/// [`train_smoke_for`] of run `name`, with `--set` for each of `sets` and `extra` flags after.
pub fn train_smoke_named(runs: &str, name: &str, episodes: &str, sets: &[&str], extra: &[&str]) {
    let mut flags = vec!["--name", name];
    for s in sets {
        flags.extend(["--set", s]);
    }
    flags.extend_from_slice(extra);
    train_smoke_for(runs, episodes, &flags);
}

/// A run's metrics.csv rows without the `wall_s` column (the one a rerun may change).
pub fn metrics_without_wall(dir: &Path) -> Vec<String> {
    csv_rows(&dir.join("metrics.csv"))
        .iter()
        .map(|row| {
            let c: Vec<&str> = row.split(',').collect();
            [&c[..2], &c[3..]].concat().join(",")
        })
        .collect()
}
