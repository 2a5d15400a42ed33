//! Every shipped config parses and trains: each one for a few episodes with tiny networks, so
//! updates (EA, PER, teams, DDPG critics) run on every scenario.

use std::path::{Path, PathBuf};

use eamarl::config::RunConfig;
use eamarl::run::train::{TrainOptions, train};

use crate::common::{TempDir, resolved, root};

fn configs(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() && p.file_name().is_some_and(|n| n != "experiments") {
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
        let s = train(&resolved(&cfg), &opts).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert_eq!(s.episodes, 4);
        assert!(s.update_rounds > 0, "{}: no update ran", f.display());
        assert!(
            s.final_metrics.iter().all(|m| m.mean.is_finite()),
            "{}: {:?}",
            f.display(),
            s.final_metrics
        );
    }
    // every registered scenario ships a config
    assert_eq!(
        scenarios.len(),
        eamarl::config::ScenarioKind::ALL.len(),
        "{scenarios:?}"
    );
}

/// The paper's experiment files: every cell's config (with its overrides) is valid, 10 seeds
/// and 80,000 episodes each, as the paper ran them.
#[test]
fn every_experiment_file_expands() {
    use eamarl::tools::sweep::{Grid, Scale};
    let cells = [
        ("table1", 4 * 10),
        ("table2", 6 * 10), // the paper's four rows and MATD3, EA3-MATD3
        ("table3", 5 * 10),
        ("table4", 7 * 10),
        ("ablation", 5 * 10),
        ("update_order", 2 * 2 * 10),
        ("matd3", 4 * 10),
        ("learners", 10 * 10), // MADDPG, MATD3, MASAC, QMIX, VDN, each with and without EA
        ("smoke", 2 * 2),
        ("mpe2_scenarios", 4 * 3), // the new mpe2 scenarios, 3 seeds x 5,000 episodes
        ("formation_line", 4 * 3), // formation and line, MADDPG and EA3, 3 seeds x 5,000
        ("collect_treasure", 2 * 3), // MADDPG and EA3, 3 seeds x 5,000
        // shared MADDPG/EA3 at N = 3, all four at N = 6, 3 seeds x 10,000
        ("sharing", 6 * 3),
        // PIC's spread at N = 3, 6, 15, 30: MADDPG, EA3, PIC, PIC + EA3, 3 seeds
        ("many", 16 * 3),
        // its control: PIC with 4 ordinary updates per interval (PIC + EA3's count) at N = 6, 15
        ("many_control", 2 * 3),
        // QMIX and VDN at EPyMARL's settings, with and without EA3, 3 seeds x 10,000
        ("qmix_epymarl", 4 * 3),
        // the shipped EA3-QMIX with one EPyMARL setting each, 3 seeds x 6,000
        ("qmix_ablation", 3 * 3),
    ];
    for (name, n) in cells {
        let f = root().join(format!("configs/experiments/{name}.toml"));
        let g = Grid::load(&f, Scale::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(g.cells.len(), n, "{name}");
        if ["mpe2_scenarios", "formation_line", "collect_treasure"].contains(&name) {
            assert!(g.cells.iter().all(|c| c.episodes == 5_000 && c.seed <= 3));
        } else if name == "qmix_epymarl" {
            assert!(g.cells.iter().all(|c| c.episodes == 10_000 && c.seed <= 3));
        } else if name == "qmix_ablation" {
            assert!(g.cells.iter().all(|c| c.episodes == 6_000 && c.seed <= 3));
        } else if name == "sharing" {
            assert!(g.cells.iter().all(|c| c.episodes == 10_000 && c.seed <= 3));
        } else if name == "many" || name == "many_control" {
            // each config's own budget: 20,000 episodes at N = 3 and 6, 10,000 at 15, 5,000 at 30
            let budget = |c: &eamarl::tools::sweep::Cell| match c.name.split('-').next() {
                Some("many3" | "many6") => 20_000,
                Some("many15") => 10_000,
                _ => 5_000,
            };
            assert!(
                g.cells
                    .iter()
                    .all(|c| c.episodes == budget(c) && c.seed <= 3)
            );
            let control = |c: &eamarl::tools::sweep::Cell| c.name.contains("updates_per_interval4");
            assert!(
                g.cells
                    .iter()
                    .all(|c| control(c) == (name == "many_control"))
            );
        } else if name != "smoke" {
            assert!(g.cells.iter().all(|c| c.episodes == 80_000), "{name}");
            assert_eq!(g.cells.iter().map(|c| c.seed).max(), Some(10), "{name}");
        }
    }
    let dir = std::fs::read_dir(root().join("configs/experiments"))
        .unwrap()
        .count();
    assert_eq!(dir, cells.len(), "an experiment file without a test");
}
