//! The binary end to end: train → eval, resume, conformance, and every bad-input error.

use crate::common::{
    TempDir, assert_clean_error, csv_rows, eamarl, root, stderr, train_smoke, train_smoke_for,
};

#[test]
fn smoke_config_trains_evaluates_and_resumes() {
    let runs = TempDir::new("cli");
    let r = runs.path().to_str().unwrap();
    train_smoke(r, &[]);
    let dir = runs.path().join("smoke");
    for f in [
        "config.toml",
        "metrics.csv",
        "summary.json",
        "checkpoints/latest",
        "checkpoints/ep0000020/state.json",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let rows = csv_rows(&dir.join("metrics.csv"));
    assert_eq!(
        rows[0],
        "episode,step,wall_s,distance,collision,reward,critic_loss,actor_loss"
    );
    assert_eq!(rows.len(), 3);
    // a second run of the same name is refused
    let o = eamarl(&[
        "train",
        "--config",
        "configs/smoke.toml",
        "--runs",
        r,
        "--quiet",
    ]);
    assert_clean_error(&o, &["exists", "--resume"]);
    // a row written after the last checkpoint (a crash between the two) is not kept twice
    let mut text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    text += "30,750,1.0,0.5,75.0,-3.0,0.1,0.2\n";
    std::fs::write(dir.join("metrics.csv"), text).unwrap();
    // resume to 40 episodes: counters continue, rows are appended
    let o = eamarl(&[
        "train",
        "--resume",
        dir.to_str().unwrap(),
        "--episodes",
        "40",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = csv_rows(&dir.join("metrics.csv"));
    assert_eq!(rows.len(), 5, "{rows:?}");
    assert!(
        rows[3].starts_with("30,750,") && !rows[3].starts_with("30,750,1.0,"),
        "{rows:?}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["episodes"], 40);
    assert_eq!(summary["steps"], 1000);
    // the summary names its final window (the smoke config logs every 10 episodes)
    let window = summary["final_window_is"].as_str().unwrap();
    assert!(
        window.starts_with("the last 10 episodes (train.log_every = 10)"),
        "{window}"
    );
    // eval, table and JSON; the same seed gives the same numbers
    let o = eamarl(&["eval", "--run", dir.to_str().unwrap(), "--episodes", "4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        table.contains("ep0000040") && table.contains("distance") && table.contains("collision"),
        "{table}"
    );
    let d = dir.to_str().unwrap();
    let eval20 = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--run",
            d,
            "--episodes",
            "4",
            "--checkpoint",
            "20",
            "--json",
        ];
        args.extend_from_slice(extra);
        eamarl(&args)
    };
    let (j1, j2) = (eval20(&[]), eval20(&[]));
    assert_eq!(j1.stdout, j2.stdout);
    let v: serde_json::Value = serde_json::from_slice(&j1.stdout).unwrap();
    assert_eq!(v["trained_episodes"], 20);
    assert!(
        v["metrics"][1]["mean"].as_f64().unwrap() >= 75.0,
        "self-collisions count: ≥ N·T"
    );
    let greedy = eval20(&["--greedy"]);
    assert_ne!(greedy.stdout, j1.stdout);
    // the checkpoint folder's own name, as checkpoints/ lists it, is the same checkpoint
    let by_name = eamarl(&[
        "eval",
        "--run",
        d,
        "--episodes",
        "4",
        "--checkpoint",
        "ep0000020",
        "--json",
    ]);
    assert!(by_name.status.success(), "{}", stderr(&by_name));
    assert_eq!(by_name.stdout, j1.stdout);
    for bad in ["ep20", "ep00000020", "episode20", "ep000002x"] {
        let o = eamarl(&["eval", "--run", d, "--checkpoint", bad]);
        assert_clean_error(&o, &[bad, "epNNNNNNN"]);
    }
    // a checkpoint that does not exist
    let o = eamarl(&["eval", "--run", dir.to_str().unwrap(), "--checkpoint", "7"]);
    assert_clean_error(&o, &["ep0000007", "no such checkpoint"]);
}

#[test]
fn corrupt_and_foreign_checkpoints_are_clear_errors() {
    let runs = TempDir::new("cli");
    let r = runs.path().to_str().unwrap();
    train_smoke(r, &[]);
    let dir = runs.path().join("smoke");
    let d = dir.to_str().unwrap();
    // one byte flipped in the middle of an actor's weights: the manifest catches it
    let f = dir.join("checkpoints/ep0000020/agent0_actor.bpk");
    let good = std::fs::read(&f).unwrap();
    let mut bytes = good.clone();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x10;
    std::fs::write(&f, &bytes).unwrap();
    assert_clean_error(
        &eamarl(&["eval", "--run", d]),
        &["agent0_actor.bpk", "checksum mismatch"],
    );
    std::fs::write(&f, &good).unwrap();
    assert!(
        eamarl(&["eval", "--run", d, "--episodes", "1"])
            .status
            .success()
    );
    // truncated network file
    let f = dir.join("checkpoints/ep0000020/agent1_critic.bpk");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    assert_clean_error(&eamarl(&["eval", "--run", d]), &["agent1_critic.bpk"]);
    std::fs::write(&f, b"not a burnpack file").unwrap();
    assert_clean_error(&eamarl(&["eval", "--run", d]), &["agent1_critic.bpk"]);
    // a network file of another shape, with a manifest rewritten to match it: burnpack's own
    // shape check still refuses it
    std::fs::copy(dir.join("checkpoints/ep0000020/agent1_actor.bpk"), &f).unwrap();
    let sums_path = dir.join("checkpoints/ep0000020/SHA256SUMS");
    let sums = std::fs::read_to_string(&sums_path).unwrap();
    let new_hash = eamarl::run::checkpoint::sha256_hex(&std::fs::read(&f).unwrap());
    let sums: String = sums
        .lines()
        .map(|l| {
            if l.ends_with("  agent1_critic.bpk") {
                format!("{new_hash}  agent1_critic.bpk\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(&sums_path, sums).unwrap();
    assert_clean_error(&eamarl(&["eval", "--run", d]), &["agent1_critic.bpk"]);
    // corrupt state file
    std::fs::write(
        dir.join("checkpoints/ep0000020/state.json"),
        "{\"version\": 1",
    )
    .unwrap();
    assert_clean_error(&eamarl(&["eval", "--run", d]), &["state.json"]);
    // a run whose config was changed to other network sizes: foreign checkpoint
    train_smoke(r, &["--name", "b"]);
    let cfg = dir.with_file_name("b").join("config.toml");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("hidden = 16", "hidden = 32");
    std::fs::write(&cfg, text).unwrap();
    assert_clean_error(
        &eamarl(&["eval", "--run", dir.with_file_name("b").to_str().unwrap()]),
        &[
            "state.json",
            "different setup",
            "algo.hidden = 16 in the checkpoint, 32 here",
        ],
    );
    // no checkpoint at all
    assert_clean_error(&eamarl(&["eval", "--run", r]), &["config.toml"]);
}

#[test]
fn bad_configs_name_the_file_and_the_key() {
    let dir = TempDir::new("cfg");
    let base = std::fs::read_to_string(root().join("configs/smoke.toml")).unwrap();
    let cases: [(&str, &str, &[&str]); 10] = [
        (
            "unknown.toml",
            "batch_size = 32\nbogus = 1\n",
            &["unknown.toml", "algo", "bogus"],
        ),
        (
            "type.toml",
            "batch_size = \"big\"\n",
            &["type.toml", "algo.batch_size"],
        ),
        (
            "batch0.toml",
            "batch_size = 0\n",
            &["batch0.toml", "algo.batch_size"],
        ),
        (
            "gamma.toml",
            "batch_size = 32\ngamma = 1.5\n",
            &["gamma.toml", "algo.gamma"],
        ),
        (
            "gamma0.toml",
            "batch_size = 32\ngamma = 0.0\n",
            &["gamma0.toml", "algo.gamma"],
        ),
        (
            "cap.toml",
            "batch_size = 5000\n",
            &["cap.toml", "algo.buffer_capacity"],
        ),
        (
            "lr.toml",
            "batch_size = 32\nlr = -1.0\n",
            &["lr.toml", "algo.lr"],
        ),
        (
            "ea.toml",
            "batch_size = 32\nea = { times = 2, groups = [[0], [1], [2]] }\n",
            &["ea.toml", "algo.ea.groups"],
        ),
        ("syntax.toml", "batch_size = = 3\n", &["syntax.toml"]),
        (
            "stacked.toml",
            "batch_size = 32\nstacked = true\n",
            &[
                "stacked.toml",
                "algo.stacked",
                "update_order = \"simultaneous\"",
            ],
        ),
    ];
    for (name, algo_tail, needles) in cases {
        let text = base.replace("batch_size = 32\n", algo_tail);
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        let o = eamarl(&[
            "train",
            "--config",
            p.to_str().unwrap(),
            "--runs",
            dir.path().to_str().unwrap(),
            "--quiet",
        ]);
        assert_clean_error(&o, needles);
    }
    let o = eamarl(&["train", "--config", "configs/nope.toml", "--quiet"]);
    assert_clean_error(&o, &["configs/nope.toml", "cannot read"]);
    let p = dir.path().join("ok.toml");
    std::fs::write(&p, &base).unwrap();
    let o = eamarl(&[
        "train",
        "--config",
        p.to_str().unwrap(),
        "--episodes",
        "0",
        "--quiet",
    ]);
    assert_clean_error(&o, &["train.episodes"]);
    let o = eamarl(&["bench", "--config", "configs/nope.toml"]);
    assert_clean_error(&o, &["configs/nope.toml"]);
    let o = eamarl(&[
        "bench",
        "--config",
        "configs/smoke.toml",
        "--set",
        "algo.update_ordr=\"simultaneous\"",
    ]);
    assert_clean_error(&o, &["configs/smoke.toml", "algo.update_ordr"]);
}

#[test]
fn conformance_command_checks_every_golden_file() {
    let mut args = vec!["conformance".to_string()];
    for e in std::fs::read_dir(root().join("tests/golden")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "json") {
            args.push(p.to_str().unwrap().to_string());
        }
    }
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = eamarl(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert_eq!(
        out.lines().filter(|l| l.starts_with("PASS")).count(),
        args.len() - 1,
        "{out}"
    );
    let o = eamarl(&["conformance", "configs/smoke.toml"]);
    assert_clean_error(&o, &["configs/smoke.toml", "not valid JSON"]);
}

#[test]
fn report_groups_runs_over_seeds() {
    let runs = TempDir::new("report");
    let r = runs.path().to_str().unwrap();
    for seed in ["1", "2"] {
        let name = format!("sm-s{seed}");
        train_smoke(r, &["--name", &name, "--seed", seed]);
    }
    let d1 = runs.path().join("sm-s1");
    let d2 = runs.path().join("sm-s2");
    let o = eamarl(&[
        "report",
        d1.to_str().unwrap(),
        d2.to_str().unwrap(),
        "--window",
        "10",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    let row = out
        .lines()
        .find(|l| l.starts_with("| sm |"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(row.starts_with("| sm | 2 | 20 |"), "{row}");
    // the window mean of one run equals the mean of its last rows
    let csv = std::fs::read_to_string(d1.join("metrics.csv")).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap_or(f64::NAN))
        .collect();
    let o = eamarl(&["report", d1.to_str().unwrap(), "--window", "10"]);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        out.contains(&format!("{:.4} ± 0.0000", last[3])),
        "{out} vs {last:?}"
    );
    // a folder of runs with a README beside them: the README is skipped, saying so
    std::fs::write(runs.path().join("README.md"), "notes\n").unwrap();
    let readme = runs.path().join("README.md");
    let o = eamarl(&[
        "report",
        d1.to_str().unwrap(),
        readme.to_str().unwrap(),
        "--window",
        "10",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("skipping") && stderr(&o).contains("README.md"),
        "{}",
        stderr(&o)
    );
    let o = eamarl(&["report", r]);
    assert_clean_error(&o, &["no run folders"]);
    // --csv: an existing file (it may be the user's) is replaced only with --force
    let precious = runs.path().join("precious.csv");
    std::fs::write(&precious, "mine\n").unwrap();
    let (d, p) = (d1.to_str().unwrap(), precious.to_str().unwrap());
    let o = eamarl(&["report", d, "--window", "10", "--csv", p]);
    assert_clean_error(&o, &["precious.csv", "exists", "--force"]);
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "mine\n");
    let o = eamarl(&["report", d, "--window", "10", "--csv", p, "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read_to_string(&precious)
            .unwrap()
            .starts_with("group,")
    );
}

#[test]
fn a_resumed_run_keeps_its_seed() {
    let runs = TempDir::new("reseed");
    let r = runs.path().to_str().unwrap();
    train_smoke_for(r, "4", &[]);
    let dir = runs.path().join("smoke");
    let before = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    let d = dir.to_str().unwrap();
    let o = eamarl(&[
        "train",
        "--resume",
        d,
        "--episodes",
        "8",
        "--seed",
        "99",
        "--quiet",
    ]);
    assert_clean_error(&o, &["--seed", "keeps its own seed", "--name"]);
    assert_eq!(
        std::fs::read_to_string(dir.join("config.toml")).unwrap(),
        before
    );
}

#[test]
fn bench_quick_and_profile_measure_the_smoke_config() {
    let o = crate::common::eamarl_ok(&[
        "bench",
        "--config",
        "configs/smoke.toml",
        "--quick",
        "--repeats",
        "1",
        "--threads",
        "2",
        "--set",
        "algo.update_order=\"simultaneous\"",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        v["config"],
        "configs/smoke.toml --set algo.update_order=\"simultaneous\""
    );
    for key in [
        "env_steps_per_s",
        "update_round_ms",
        "s_per_1000_episodes",
        "ea3_s_per_1000_episodes",
    ] {
        let m = v[key]["median"].as_f64().unwrap();
        assert!(m.is_finite() && m > 0.0, "{key}: {m}");
    }
    // smoke's tensors fit the kept heap: no round faults memory in again
    let faults = v["update_round_page_faults"]["median"].as_f64().unwrap();
    assert!(
        (0.0..100.0).contains(&faults),
        "page faults per round: {faults}"
    );
    let o = crate::common::eamarl_ok(&[
        "bench",
        "--config",
        "configs/smoke.toml",
        "--profile",
        "4",
        "--json",
    ]);
    let p: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let phases: Vec<(String, f64)> = p["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| (x[0].as_str().unwrap().to_string(), x[1].as_f64().unwrap()))
        .collect();
    let names: Vec<&str> = phases.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "sample + gather",
            "upload",
            "target actions",
            "target Q",
            "critic forward",
            "critic backward",
            "critic step",
            "actor forward",
            "actor backward",
            "actor step",
            "read-back",
            "polyak"
        ]
    );
    assert!(phases.iter().all(|(_, ms)| *ms > 0.0), "{phases:?}");
    // the matrix products of a round are part of it, and the smoke round is 3 agents x 1
    // update x (3 target actors + ...) GEMMs of batch 32
    let floor = p["matmul_floor_ms"].as_f64().unwrap();
    assert!(floor > 0.0, "{p}");
    assert!(p["round_gflop"].as_f64().unwrap() > 0.0, "{p}");
}

/// `bench --profile`'s matrix products follow the learner: a shared group's on its m·b rows
/// (fewer than m unshared agents'), none claimed for a kind it does not model.
#[test]
fn profile_models_the_products_of_shared_groups_and_no_others() {
    let gflop = |set: &str| {
        let mut args = vec!["bench", "--config", "configs/smoke.toml", "--profile", "1"];
        args.extend(["--json", "--set", set]);
        let o = crate::common::eamarl_ok(&args);
        let p: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        p["round_gflop"].as_f64()
    };
    let unshared = gflop("algo.share_params=false").unwrap();
    let actor = gflop("algo.share_params=\"actor\"").unwrap();
    let all = gflop("algo.share_params=\"all\"").unwrap();
    // smoke: 3 agents, obs 18, actions 5, hidden 16, batch 32, critic input 69 wide; the
    // shared critic's products per update (MACs): target Q 32·69·16 + 96·16·16 + 96·16, its
    // forward the same plus the index's 96·3·16, … — 543,744 in all, 2 FLOP each
    assert!((all - 2.0 * 543_744e-9).abs() < 1e-12, "{all}");
    assert!(all < actor && actor < unshared, "{all} {actor} {unshared}");
    assert_eq!(gflop("algo.kind=\"matd3\""), None);
}

#[test]
fn flag_errors_are_one_line_naming_the_flag() {
    for (args, needles) in [
        (
            vec![
                "render",
                "--config",
                "configs/smoke.toml",
                "--size",
                "10",
                "--out",
                "x.gif",
            ],
            vec!["--size", "64..=4096"],
        ),
        (
            vec!["report", "runs", "--window", "0"],
            vec!["--window", "less than 1"],
        ),
        (
            vec!["report", "runs", "--window-frac", "1.5"],
            vec!["--window-frac", "(0, 1]"],
        ),
        (vec!["bench", "--repeats", "0"], vec!["--repeats"]),
        (vec!["sweep", "x.toml", "--jobs", "0"], vec!["--jobs"]),
        (vec!["train"], vec!["--config"]),
    ] {
        let o = eamarl(&args);
        assert_clean_error(&o, &needles);
    }
    // --help still prints the whole usage, and succeeds
    let o = eamarl(&["train", "--help"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("--resume"));
}
