//! Devices: checkpoints move between backends (train on one, evaluate and resume on another),
//! and a device that is not compiled in is a one-line error naming the cargo feature.

use crate::common::*;

/// Eval metrics (name, mean) of a run's latest checkpoint on `device`.
fn eval_on(run: &str, device: &str) -> Vec<(String, f64)> {
    let o = eamarl_ok(&[
        "eval",
        "--run",
        run,
        "--episodes",
        "3",
        "--device",
        device,
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m["name"].as_str().unwrap().to_string(),
                m["mean"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// Same metric names, and means within `rel` of each other (relative to the larger, at least 1).
fn assert_close(a: &[(String, f64)], b: &[(String, f64)], rel: f64) {
    assert_eq!(a.len(), b.len());
    for ((na, va), (nb, vb)) in a.iter().zip(b) {
        assert_eq!(na, nb);
        let scale = va.abs().max(vb.abs()).max(1.0);
        assert!((va - vb).abs() <= rel * scale, "{na}: {va} vs {vb}");
    }
}

#[test]
fn checkpoints_move_between_devices_for_eval_and_resume() {
    let t = TempDir::new("device-portable");
    let runs = t.path().to_str().unwrap();
    for (name, device) in [("on-flex", "flex"), ("on-ndarray", "ndarray")] {
        train_smoke_for(runs, "40", &["--device", device, "--name", name]);
    }
    for (name, trained_on, other) in [
        ("on-flex", "flex", "ndarray"),
        ("on-ndarray", "ndarray", "flex"),
    ] {
        let run = t.path().join(name);
        let run = run.to_str().unwrap();
        let here = eval_on(run, trained_on);
        let there = eval_on(run, other);
        assert_close(&here, &there, 1e-3);
        // resume on the other device: it continues from the checkpoint and records the device
        eamarl_ok(&[
            "train",
            "--resume",
            run,
            "--episodes",
            "60",
            "--device",
            other,
            "--quiet",
        ]);
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(t.path().join(name).join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["episodes"], 60, "{summary}");
        assert_eq!(summary["device"], other, "{summary}");
        assert_eq!(
            csv_rows(&t.path().join(name).join("metrics.csv")).len(),
            1 + 6
        );
    }
}

#[test]
fn a_device_that_is_not_compiled_in_names_its_cargo_feature() {
    let t = TempDir::new("device-missing");
    let runs = t.path().to_str().unwrap();
    let mut missing = vec![];
    if cfg!(not(feature = "wgpu")) {
        missing.push(("wgpu", "--features wgpu"));
    }
    if cfg!(not(feature = "cuda")) {
        missing.push(("cuda:1", "--features cuda"));
    }
    for (device, feature) in missing {
        let train = eamarl(&[
            "train",
            "--config",
            "configs/smoke.toml",
            "--runs",
            runs,
            "--episodes",
            "2",
            "--device",
            device,
        ]);
        assert_clean_error(&train, &[device, feature]);
        let bench = eamarl(&[
            "bench",
            "--config",
            "configs/smoke.toml",
            "--device",
            device,
        ]);
        assert_clean_error(&bench, &[device, feature]);
        let sweep = eamarl(&[
            "sweep",
            "configs/experiments/smoke.toml",
            "--runs",
            runs,
            "--device",
            device,
        ]);
        assert_clean_error(&sweep, &["smoke.toml", device, feature]);
        // nothing was started
        assert!(std::fs::read_dir(t.path()).unwrap().next().is_none());
    }
    let bad = eamarl(&["train", "--config", "configs/smoke.toml", "--device", "gpu"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        stderr(&bad).contains("ndarray, flex, wgpu, cuda, cuda:N"),
        "{}",
        stderr(&bad)
    );
    // a config's device is checked when the config is read, naming the file and the key
    std::fs::write(
        t.path().join("bad.toml"),
        std::fs::read_to_string(root().join("configs/smoke.toml"))
            .unwrap()
            .replace("device = \"ndarray\"", "device = \"tpu\""),
    )
    .unwrap();
    let cfg = t.path().join("bad.toml");
    let o = eamarl(&["train", "--config", cfg.to_str().unwrap(), "--runs", runs]);
    assert_clean_error(&o, &["bad.toml", "device", "tpu"]);
}
