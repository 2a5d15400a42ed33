//! A run folder is data, not code: a shared run (someone else's folder) never makes eamarl run
//! what it names, nor read, write or remove files outside it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::{
    TempDir, assert_clean_error, eamarl, reseal, resume, root, stderr, train_smoke_for,
};
use eamarl::run::checkpoint::sha256_hex;

/// A trained smoke run (40 episodes, checkpoints at 20 and 40) in a fresh temp folder.
fn trained() -> (TempDir, PathBuf) {
    let runs = TempDir::new("sharing");
    train_smoke_for(runs.path().to_str().unwrap(), "40", &[]);
    let dir = runs.path().join("smoke");
    (runs, dir)
}

/// The smoke run's `config.toml` turned into a Python-env run's whose recorded constructor is
/// `subprocess:run` creating `marker`: what a malicious sender would ship.
fn poison(dir: &Path, marker: &Path) {
    let p = dir.join("config.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    let start = text.find("[env]").unwrap();
    let end = text[start..].find("\n[algo]").map(|k| start + k).unwrap();
    let env = format!(
        "[env]\nscenario = \"python\"\nmax_steps = 25\n\n[env.python]\nfactory = \"subprocess:run\"\n\
         kwargs = {{ args = [\"touch\", {:?}] }}\n",
        marker.display().to_string()
    );
    std::fs::write(&p, format!("{}{env}{}", &text[..start], &text[end..])).unwrap();
}

/// A stand-in for the Python interpreter (`EAMARL_PYTHON`) that records that it was started and
/// with which arguments, passes eamarl's probe for the package (`-c …`) and fails the command
/// itself: proves whether eamarl handed the run to Python at all.
fn fake_python(dir: &Path) -> (PathBuf, PathBuf) {
    let log = dir.join("python-started");
    let script = dir.join("fake-python");
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\necho \"$@\" >> {:?}\n[ \"$1\" = -c ] && exit 0\nexit 1\n",
            log.display().to_string()
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    (script, log)
}

fn eamarl_with_python(python: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_eamarl"))
        .args(args)
        .env("EAMARL_PYTHON", python)
        .current_dir(root())
        .output()
        .expect("the binary runs")
}

#[test]
fn a_recorded_python_factory_is_never_imported_without_consent() {
    let (runs, dir) = trained();
    let marker = runs.path().join("marker");
    poison(&dir, &marker);
    let (python, started) = fake_python(runs.path());
    let d = dir.to_str().unwrap();
    for args in [
        vec!["eval", "--run", d, "--episodes", "2"],
        vec!["train", "--resume", d, "--quiet"],
    ] {
        let o = eamarl_with_python(&python, &args);
        assert_clean_error(
            &o,
            &[
                "subprocess:run",
                "touch",
                "--trust-env",
                "--env",
                "config.toml",
            ],
        );
        assert!(!marker.exists() && !started.exists(), "{args:?} ran code");
        // naming another constructor than the recorded one is no consent
        let mut other = args.clone();
        other.extend(["--env", "mpe2.simple_spread_v3:parallel_env"]);
        let o = eamarl_with_python(&python, &other);
        assert_clean_error(&o, &["--env", "records its env as \"subprocess:run\""]);
        assert!(!marker.exists() && !started.exists(), "{other:?} ran code");
    }
    // with consent the run is handed to the Python package, with the consent passed on
    for (consent, passed) in [
        (vec!["--trust-env"], "--trust-env"),
        (vec!["--env", "subprocess:run"], "--env subprocess:run"),
    ] {
        let mut args = vec!["eval", "--run", d, "--episodes", "2"];
        args.extend(&consent);
        let o = eamarl_with_python(&python, &args);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let log = std::fs::read_to_string(&started).unwrap();
        assert!(log.lines().last().unwrap().contains(passed), "{log}");
    }
    // (the fake interpreter never imports anything: the marker is still absent)
    assert!(!marker.exists());
}

#[test]
fn segment_names_that_leave_the_run_folder_are_refused() {
    let (runs, dir) = trained();
    let outside = runs.path().join("outside.bin");
    std::fs::write(&outside, b"the user's own file").unwrap();
    let abs = outside.display().to_string();
    for name in [
        "../../../outside.bin",
        abs.as_str(),
        "seg-/../../../outside.bin",
    ] {
        // the newest checkpoint names a segment outside; the older one (20) is still valid
        reseal(&dir.join("checkpoints/ep0000040"), |s| {
            s["buffer"]["segments"][0]["file"] = name.into();
        });
        let o = resume(&dir, None);
        let e = stderr(&o);
        assert!(o.status.success(), "{e}");
        assert!(
            e.contains("not a segment file name") && e.contains("resuming from"),
            "{name}: {e}"
        );
        assert_eq!(
            std::fs::read(&outside).unwrap(),
            b"the user's own file",
            "{name}"
        );
        // the resume rewrote checkpoint 40: craft it again for the next name
    }
}

#[test]
fn oversized_counts_in_a_checkpoint_are_errors_not_allocations() {
    let (_runs, dir) = trained();
    let d = dir.to_str().unwrap();
    // a state claiming 10^18 pushes: the segments hold fewer, so it is refused
    reseal(&dir.join("checkpoints/ep0000040"), |s| {
        s["buffer"]["pushed"] = 1_000_000_000_000_000_000u64.into();
    });
    let o = resume(d.as_ref(), None);
    let e = stderr(&o);
    assert!(e.contains("the state says 1000000000000000000"), "{e}");
    // a segment whose header claims 2^60 transitions (the state resealed to its checksum):
    // sized with checked arithmetic against the file, a clear error
    let seg_dir = dir.join("checkpoints/buffer");
    let seg = std::fs::read_dir(&seg_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .min()
        .unwrap();
    let mut bytes = std::fs::read(&seg).unwrap();
    bytes[16..24].copy_from_slice(&(1u64 << 60).to_le_bytes());
    std::fs::write(&seg, &bytes).unwrap();
    let sha = sha256_hex(&bytes);
    for ep in ["ep0000020", "ep0000040"] {
        reseal(&dir.join("checkpoints").join(ep), |s| {
            s["buffer"]["segments"][0]["sha256"] = sha.clone().into();
        });
    }
    let o = resume(d.as_ref(), None);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("no valid checkpoint"), "{e}");
    assert!(
        e.contains("its header says 1152921504606846976 transitions"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");
    // a window row of the wrong width (rows are data): refused, not indexed out of bounds
    let (_runs, dir) = trained();
    reseal(&dir.join("checkpoints/ep0000040"), |s| {
        s["window"]["recent"][0] = serde_json::json!([1.0]);
    });
    let o = resume(&dir, None);
    assert_clean_error(&o, &["a row of 1 metrics"]);
}

#[test]
fn links_out_of_a_run_folder_are_refused_and_nothing_outside_is_touched() {
    use std::os::unix::fs::symlink;
    let keep = b"the user's own file";
    // metrics.csv (truncated on resume) and the lock (truncated on open) as links out
    for name in ["metrics.csv", ".lock", "checkpoints/latest"] {
        let (runs, dir) = trained();
        let outside = runs.path().join("precious.txt");
        std::fs::write(&outside, keep).unwrap();
        let p = dir.join(name);
        std::fs::remove_file(&p).unwrap();
        symlink(&outside, &p).unwrap();
        for args in [
            vec![
                "train",
                "--resume",
                dir.to_str().unwrap(),
                "--episodes",
                "60",
                "--quiet",
            ],
            vec!["eval", "--run", dir.to_str().unwrap(), "--episodes", "1"],
        ] {
            let o = eamarl(&args);
            assert_clean_error(&o, &[name, "symbolic link"]);
            assert_eq!(std::fs::read(&outside).unwrap(), keep, "{name}: {args:?}");
        }
    }
    // an old checkpoint folder as a link to a folder of the user's that holds a valid
    // checkpoint (a copy of checkpoint 20): pruning to one checkpoint must not remove it
    let (runs, dir) = trained();
    let theirs = runs.path().join("theirs");
    std::fs::create_dir(&theirs).unwrap();
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir.join("checkpoints/ep0000020")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, theirs.join(p.file_name().unwrap())).unwrap();
        files.push(p.file_name().unwrap().to_owned());
    }
    symlink(&theirs, dir.join("checkpoints/ep0000010")).unwrap();
    let cfg = dir.join("config.toml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replace("[train]\n", "[train]\nkeep_checkpoints = 1\n"),
    )
    .unwrap();
    let o = resume(&dir, Some("60"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !dir.join("checkpoints/ep0000020").exists(),
        "pruning did not run"
    );
    for f in &files {
        assert!(theirs.join(f).is_file(), "{f:?} removed");
    }
    // a buffer folder linked out: refused before any segment is read or removed
    let (runs, dir) = trained();
    let elsewhere = runs.path().join("segments");
    std::fs::rename(dir.join("checkpoints/buffer"), &elsewhere).unwrap();
    symlink(&elsewhere, dir.join("checkpoints/buffer")).unwrap();
    let before = std::fs::read_dir(&elsewhere).unwrap().count();
    let o = resume(&dir, None);
    assert_clean_error(&o, &["checkpoints/buffer", "symbolic link"]);
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), before);
}
