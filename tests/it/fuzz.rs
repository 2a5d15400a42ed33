//! Seeded fuzzing: mutated configs never panic and either run or name the file and key;
//! truncated or bit-flipped checkpoint files, buffer segments and golden traces are always
//! reported, never loaded.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use eamarl::config::RunConfig;
use eamarl::rng::Pcg64;
use eamarl::run::checkpoint;
use eamarl::run::train::{TrainOptions, Trainer};

use crate::common::{TempDir, resolved, root};

const VALUES: [&str; 24] = [
    "-1",
    "0",
    "1",
    "3",
    "1e400",
    "nan",
    "inf",
    "-inf",
    "\"x\"",
    "true",
    "[1, 2]",
    "{ a = 1 }",
    "99999999999999999999",
    "1.5",
    "18446744073709551615",
    "-0.0",
    "\"simple_world_comm\"",
    "\"\"",
    "1000000000",
    "[[0, 1], [2]]",
    "\"per_batch\"",
    "\"ddpg\"",
    "\"flex\"",
    "0.999",
];
const KEYS: [&str; 20] = [
    "times",
    "enabled",
    "n_agents",
    "num_good",
    "num_forests",
    "keep_checkpoints",
    "episodes",
    "save_buffer",
    "anneal_episodes",
    "groups",
    "reward",
    "kind",
    "hidden",
    "lr",
    "gamma",
    "buffer_capacity",
    "warmup",
    "max_steps",
    "local_ratio",
    "name",
];
const TABLES: [&str; 8] = [
    "[algo.ea]",
    "[algo.per]",
    "[env.simple_world_comm]",
    "[bogus]",
    "[train]",
    "[[algo]]",
    "[env.simple_spread]",
    "[env]",
];

fn pick<'a>(rng: &mut Pcg64, xs: &[&'a str]) -> &'a str {
    xs[rng.below(xs.len() as u64) as usize]
}

/// One to three random edits of `text`: delete/duplicate a line, replace a value, add a key
/// (known or not), rename a table, truncate, flip a bit.
fn mutate(text: &str, rng: &mut Pcg64) -> String {
    let mut s = text.to_string();
    for _ in 0..1 + rng.below(3) {
        let mut lines: Vec<String> = s.lines().map(String::from).collect();
        if lines.is_empty() {
            lines.push(String::new());
        }
        let k = rng.below(lines.len() as u64) as usize;
        match rng.below(8) {
            0 => {
                lines.remove(k);
            }
            1 => {
                if let Some((key, _)) = lines[k].split_once('=') {
                    lines[k] = format!("{key}= {}", pick(rng, &VALUES));
                }
            }
            2 => lines.insert(k, format!("zz{} = 1", rng.below(100))),
            3 => {
                let l = lines[k].clone();
                lines.insert(k, l);
            }
            4 => lines.insert(k, pick(rng, &TABLES).to_string()),
            5 => lines.insert(k, format!("{} = {}", pick(rng, &KEYS), pick(rng, &VALUES))),
            6 => {
                let mut cut = rng.below(s.len() as u64 + 1) as usize;
                while !s.is_char_boundary(cut) {
                    cut -= 1;
                }
                s.truncate(cut);
                continue;
            }
            _ => {
                let mut bytes = s.into_bytes();
                let i = rng.below(bytes.len().max(1) as u64) as usize;
                if let Some(b) = bytes.get_mut(i) {
                    *b ^= 1 << rng.below(8);
                }
                s = String::from_utf8_lossy(&bytes).to_string();
                continue;
            }
        }
        s = lines.join("\n") + "\n";
    }
    s
}

/// A config small enough to train an episode of in a test.
fn small(cfg: &RunConfig) -> bool {
    let a = &cfg.algo;
    a.buffer_capacity <= 100_000
        && a.hidden <= 256
        && a.batch_size <= 4096
        && cfg.env.max_steps <= 100
        && a.updates_per_interval + a.ea.times <= 8
        && cfg.threads <= 2
}

#[test]
fn thousands_of_mutated_configs_never_panic() {
    let base = std::fs::read_to_string(root().join("configs/smoke.toml")).unwrap();
    let mut rng = Pcg64::from_seed_u64(2024);
    let (mut rejected, mut accepted, mut trained) = (0, 0, 0);
    let runs = TempDir::new("fuzzrun");
    for case in 0..3000 {
        let text = mutate(&base, &mut rng);
        let parsed = catch_unwind(|| RunConfig::from_toml(&text, "fuzz.toml"));
        let parsed = parsed.unwrap_or_else(|_| panic!("case {case} panicked on:\n{text}"));
        match parsed {
            Err(e) => {
                rejected += 1;
                let line = e.to_string();
                assert!(line.starts_with("fuzz.toml: "), "case {case}: {line}");
                assert!(
                    !e.key.is_empty() && !line.contains('\n'),
                    "case {case}: {line:?}"
                );
            }
            Ok(mut cfg) => {
                accepted += 1;
                if trained < 40 && small(&cfg) {
                    // it runs: two episodes through the real training loop
                    cfg.train.episodes = 2;
                    cfg.name = format!("c{case}");
                    let opts = TrainOptions::new(runs.path());
                    let r = catch_unwind(AssertUnwindSafe(|| {
                        eamarl::on_worker(cfg.threads, || {
                            eamarl::run::train::train(&resolved(&cfg), &opts)
                        })
                    }));
                    let r =
                        r.unwrap_or_else(|_| panic!("case {case} panicked in training:\n{text}"));
                    match r.unwrap() {
                        Ok(s) => assert_eq!(s.episodes, 2),
                        // a mutated learning rate may diverge: that is a clean stop too
                        Err(eamarl::Error::Diverged(_)) => {}
                        Err(e) => panic!("case {case}: {e}\n{text}"),
                    }
                    trained += 1;
                }
            }
        }
    }
    eprintln!("mutated configs: {rejected} rejected, {accepted} accepted, {trained} trained");
    assert!(
        rejected > 1000 && accepted > 100 && trained >= 20,
        "{rejected} {accepted} {trained}"
    );
}

/// `good` truncated at a random length (`truncate`), else with one random bit flipped.
fn corrupt(good: &[u8], truncate: bool, rng: &mut Pcg64) -> Vec<u8> {
    let mut bad = good.to_vec();
    if truncate {
        bad.truncate(rng.below(good.len() as u64) as usize);
    } else {
        let i = rng.below(good.len() as u64) as usize;
        bad[i] ^= 1 << rng.below(8);
    }
    bad
}

/// Every file of a checkpoint folder and the segments it lists.
fn checkpoint_files(run: &Path) -> Vec<PathBuf> {
    let root = run.join("checkpoints");
    let (_, newest) = checkpoint::list(&root).remove(0);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&newest)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.extend(
        std::fs::read_dir(root.join("buffer"))
            .unwrap()
            .map(|e| e.unwrap().path()),
    );
    files.sort();
    files
}

/// Verify and restore the newest checkpoint of `run` into a fresh trainer.
fn load(cfg: &RunConfig, run: &Path) -> Result<(), String> {
    let root = run.join("checkpoints");
    let (_, newest) = checkpoint::list(&root).remove(0);
    let v = checkpoint::verify(&newest, &cfg.setup()).map_err(|e| e.to_string())?;
    Trainer::new(&resolved(cfg))
        .unwrap()
        .restore(&v, &root)
        .map_err(|e| e.to_string())
}

#[test]
fn every_truncation_or_bit_flip_of_a_checkpoint_is_reported() {
    let runs = TempDir::new("fuzzckpt");
    let mut cfg = RunConfig::load(&root().join("configs/smoke.toml")).unwrap();
    cfg.algo.per.enabled = true;
    cfg.train.episodes = 20;
    cfg.train.save_every = 10;
    let opts = TrainOptions::new(runs.path());
    eamarl::run::train::train(&resolved(&cfg), &opts).unwrap();
    let cfg = RunConfig::load(&runs.path().join("smoke/config.toml")).unwrap();
    let run = runs.path().join("smoke");
    load(&cfg, &run).expect("the intact checkpoint loads");
    let files = checkpoint_files(&run);
    assert!(files.len() >= 3 * 6 + 4, "{files:?}");
    let mut rng = Pcg64::from_seed_u64(77);
    let mut tried = 0;
    for f in &files {
        let good = std::fs::read(f).unwrap();
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        for k in 0..24 {
            std::fs::write(f, corrupt(&good, k % 3 == 0, &mut rng)).unwrap();
            let r = catch_unwind(AssertUnwindSafe(|| load(&cfg, &run)))
                .unwrap_or_else(|_| panic!("{name} mutation {k} panicked"));
            let e = r.expect_err(&format!("{name} mutation {k} loaded"));
            assert!(
                e.contains(&name) || name == "SHA256SUMS" || e.contains("SHA256SUMS"),
                "{name}: {e}"
            );
            tried += 1;
        }
        std::fs::write(f, &good).unwrap();
    }
    load(&cfg, &run).expect("restored files load again");
    eprintln!(
        "corrupted checkpoint files tried: {tried} over {} files",
        files.len()
    );
}

#[test]
fn every_truncation_or_bit_flip_of_a_golden_trace_is_reported() {
    let dir = TempDir::new("fuzzgold");
    let golden = root().join("tests/golden");
    let name = "simple_spread_v3_seed0.json";
    let good = std::fs::read(golden.join(name)).unwrap();
    std::fs::copy(golden.join("SHA256SUMS"), dir.path().join("SHA256SUMS")).unwrap();
    let f = dir.path().join(name);
    std::fs::write(&f, &good).unwrap();
    assert!(eamarl::tools::conformance::check_file(&f).unwrap().passed());
    let mut rng = Pcg64::from_seed_u64(5);
    for k in 0..300 {
        std::fs::write(&f, corrupt(&good, k % 4 == 0, &mut rng)).unwrap();
        let r = catch_unwind(|| eamarl::tools::conformance::check_file(&f))
            .unwrap_or_else(|_| panic!("mutation {k} panicked"));
        assert!(!r.is_ok_and(|rep| rep.passed()), "mutation {k} passed");
    }
    // without the checksum file, a changed number in the recorded steps still fails the replay
    std::fs::remove_file(dir.path().join("SHA256SUMS")).unwrap();
    let text = String::from_utf8(good).unwrap();
    let at = text.find("\"steps\"").expect("the trace records steps");
    let at = at
        + text[at..]
            .find("\"p_pos\"")
            .expect("steps record positions");
    let digit = at
        + text[at..]
            .find(|c: char| c.is_ascii_digit() && c != '0')
            .unwrap();
    let mut changed = text.into_bytes();
    changed[digit] = if changed[digit] == b'9' {
        b'8'
    } else {
        changed[digit] + 1
    };
    std::fs::write(&f, &changed).unwrap();
    assert!(!eamarl::tools::conformance::check_file(&f).unwrap().passed());
}
