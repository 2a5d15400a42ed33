//! Every shipped config parses and trains: each one for a few episodes with tiny networks, so
//! updates (EA, PER, teams, DDPG critics) run on every scenario.

use std::path::{Path, PathBuf};

use eamarl::config::RunConfig;
use eamarl::train::{TrainOptions, train};

use crate::common::{TempDir, root};

fn configs(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            configs(&p, out);
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
}

#[test]
fn every_shipped_config_trains() {
    let mut files = Vec::new();
    configs(&root().join("configs"), &mut files);
    files.sort();
    assert!(files.len() >= 30, "{files:?}");
    let runs = TempDir::new("configs");
    let mut scenarios = std::collections::BTreeSet::new();
    for f in &files {
        let mut cfg = RunConfig::load(f).unwrap_or_else(|e| panic!("{e}"));
        scenarios.insert(format!("{:?}", cfg.env.scenario));
        // the config's algorithm, at toy sizes
        cfg.algo.hidden = 16;
        cfg.algo.batch_size = 32;
        cfg.algo.buffer_capacity = 2000;
        cfg.algo.warmup = 50;
        cfg.train.episodes = 4;
        cfg.train.save_every = 2;
        cfg.device = eamarl::config::DeviceKind::Ndarray;
        let opts = TrainOptions::new(runs.path());
        let s = train(&cfg, &opts).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert_eq!(s.episodes, 4);
        assert!(s.update_rounds > 0, "{}: no update ran", f.display());
        assert!(
            s.final_metrics.iter().all(|m| m.mean.is_finite()),
            "{}: {:?}",
            f.display(),
            s.final_metrics
        );
    }
    assert_eq!(scenarios.len(), 5, "{scenarios:?}");
}
