//! Golden MPE traces: our world reproduces every number of every file in tests/golden/.

use eamarl::env::scenario::{Common, MpeArgs};
use eamarl::env::scenarios::ScenarioKind;
use eamarl::env::world::{ActionSign, Integrator};
use eamarl::tools::conformance::check_file;

use crate::common::{TempDir, root};

fn golden_files() -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(root().join("tests/golden"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_golden_trace_is_reproduced_bit_for_bit() {
    let files = golden_files();
    assert!(files.len() >= 27, "golden traces missing: {files:?}");
    for f in files {
        let r = check_file(&f).unwrap_or_else(|e| panic!("{e}"));
        assert!(r.passed(), "{}", r.line());
        assert_eq!(r.steps, 25);
        // not just within tolerance: exactly equal
        assert!(r.max_abs.iter().all(|&d| d == 0.0), "{}", r.line());
    }
}

#[test]
fn seeded_resets_reproduce_the_recorded_initial_states() {
    for f in golden_files() {
        let d: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
        if d["package"]["name"] != "mpe2" {
            continue; // the original MPE reset from numpy's global MT19937
        }
        let module = d["env"]["module"].as_str().unwrap();
        let seed = d["env"]["reset_seed"].as_u64().unwrap();
        // the scenario builds itself from mpe2's constructor arguments (no scenario named here)
        let name = module.rsplit('.').next().unwrap();
        let kind = ScenarioKind::from_name(name).unwrap_or_else(|| panic!("{module}"));
        let common = Common {
            integrator: Integrator::Mpe2,
            action_sign: ActionSign::Mpe2,
            max_steps: 25,
        };
        let args = MpeArgs {
            kwargs: &d["env"]["kwargs"],
            original: false,
        };
        let scenario = kind.from_mpe(&args, &common).unwrap().unwrap();
        let env = eamarl::env::Env::new(scenario, 25, seed);
        let st = &d["initial"]["state"];
        // entities are the agents, then the landmarks
        let recorded = st["agents"]
            .as_array()
            .unwrap()
            .iter()
            .chain(st["landmarks"].as_array().unwrap());
        for (k, e) in recorded.enumerate() {
            let want: Vec<f64> = e["p_pos"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert_eq!(
                env.world.entities[k].pos.to_vec(),
                want,
                "{}: entity {k}",
                f.display()
            );
        }
        // and the observations (a hidden goal drawn first, too)
        for (i, name) in d["agent_order"].as_array().unwrap().iter().enumerate() {
            let want: Vec<f64> = d["initial"]["obs_f64"][name.as_str().unwrap()]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert_eq!(env.obs(i).to_vec(), want, "{}: agent {i}", f.display());
        }
    }
}

#[test]
fn a_perturbed_trace_fails() {
    let dir = TempDir::new("golden");
    let src = root().join("tests/golden/simple_spread_v3_seed10.json");
    let mut d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src).unwrap()).unwrap();
    let x = d["steps"][7]["state"]["agents"][1]["p_pos"][0]
        .as_f64()
        .unwrap();
    d["steps"][7]["state"]["agents"][1]["p_pos"][0] = serde_json::json!(x + 1e-9);
    let p = dir.path().join("bad.json");
    std::fs::write(&p, serde_json::to_string(&d).unwrap()).unwrap();
    let r = check_file(&p).unwrap();
    assert!(!r.passed());
    assert!(r.max_abs[2] > 5e-10 && r.max_abs[2] < 2e-9, "{}", r.line());
}

#[test]
fn an_unsupported_scenario_is_a_clear_error() {
    let dir = TempDir::new("golden");
    let src = root().join("tests/golden/simple_spread_v3_seed0.json");
    let mut d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src).unwrap()).unwrap();
    d["env"]["module"] = serde_json::json!("mpe2.simple_football_v1");
    let p = dir.path().join("tag.json");
    std::fs::write(&p, serde_json::to_string(&d).unwrap()).unwrap();
    let e = check_file(&p).unwrap_err().to_string();
    assert!(
        e.contains("tag.json") && e.contains("env.module") && e.contains("not supported"),
        "{e}"
    );
    std::fs::write(&p, "{ not json").unwrap();
    let e = check_file(&p).unwrap_err().to_string();
    assert!(e.contains("not valid JSON"), "{e}");
}
