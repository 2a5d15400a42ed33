//! The layout's rules: no module imports a module that imports it back (directly or through
//! others), `main.rs` only parses, dispatches and maps errors, and the CLI and the Python
//! package compile every shared crate with one feature set.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use crate::common::root;

/// Every module of `src/` (`algo::maddpg`, `algo` for `algo/mod.rs`) with its code, comments
/// and unit tests left out.
fn modules() -> BTreeMap<String, String> {
    fn walk(dir: &Path, prefix: &[String], out: &mut BTreeMap<String, String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let stem = p.file_stem().unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                let mut next = prefix.to_vec();
                next.push(stem);
                walk(&p, &next, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let mut path = prefix.to_vec();
                if stem != "mod" && !(prefix.is_empty() && (stem == "lib" || stem == "main")) {
                    path.push(stem);
                }
                let text = std::fs::read_to_string(&p).unwrap();
                // unit tests (`use super::*` there is the file itself) are not the layout
                let text = text.split("#[cfg(test)]").next().unwrap_or("");
                let code: String = text
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .map(|l| format!("{l}\n"))
                    .collect();
                out.entry(path.join("::")).or_default().push_str(&code);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(&root().join("src"), &[], &mut out);
    out
}

/// Every source file of the Python extension (`python/src/*.rs`), relative to the root.
fn python_sources() -> Vec<String> {
    let mut out: Vec<String> = std::fs::read_dir(root().join("python/src"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".rs"))
        .map(|n| format!("python/src/{n}"))
        .collect();
    out.sort();
    assert!(out.len() >= 2, "{out:?}");
    out
}

/// The module a path (`algo::maddpg::MaddpgAgent`) names: its longest prefix that is one.
fn module_of(path: &str, mods: &BTreeMap<String, String>) -> String {
    let parts: Vec<&str> = path.split("::").collect();
    (0..=parts.len())
        .rev()
        .map(|k| parts[..k].join("::"))
        .find(|m| mods.contains_key(m))
        .unwrap_or_default()
}

/// Module → the modules it imports (`crate::…`, `super::…`, and its own submodules by name).
fn imports(mods: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let word = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == ':';
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (m, code) in mods {
        let parent = m.rsplit_once("::").map_or("", |p| p.0);
        let mut targets = BTreeSet::new();
        for (i, _) in code.match_indices("crate::") {
            let rest: String = code[i + 7..].chars().take_while(|&c| word(c)).collect();
            targets.insert(module_of(&rest, mods));
        }
        for (i, _) in code.match_indices("super::") {
            let rest: String = code[i + 7..].chars().take_while(|&c| word(c)).collect();
            let full = if parent.is_empty() {
                rest
            } else {
                format!("{parent}::{rest}")
            };
            targets.insert(module_of(&full, mods));
        }
        for line in code.lines() {
            if let Some(rest) = line
                .trim_start()
                .strip_prefix("pub use ")
                .or_else(|| line.trim_start().strip_prefix("use "))
            {
                let child = if m.is_empty() {
                    rest.to_string()
                } else {
                    format!("{m}::{rest}")
                };
                let t = module_of(&child, mods);
                if t.len() > m.len() {
                    targets.insert(t);
                }
            }
        }
        targets.remove(m);
        // the crate root (lib.rs: the Error type, the thread helpers) is below every module
        targets.remove("");
        out.insert(m.clone(), targets);
    }
    out
}

#[test]
fn no_module_imports_one_that_imports_it_back() {
    let mods = modules();
    assert!(mods.contains_key("algo::maddpg") && mods.contains_key("run::train"));
    let g = imports(&mods);
    assert!(
        g["algo::maddpg"].contains("algo::learner"),
        "{:?}",
        g["algo::maddpg"]
    );
    // a circle is a path from a module's import back to the module
    let mut circles = Vec::new();
    for (m, targets) in &g {
        for t in targets {
            let mut seen = BTreeSet::new();
            let mut stack = vec![vec![m.clone(), t.clone()]];
            while let Some(path) = stack.pop() {
                let last = path.last().unwrap();
                if last == m {
                    circles.push(path.join(" → "));
                    break;
                }
                if !seen.insert(last.clone()) {
                    continue;
                }
                for next in g.get(last).into_iter().flatten() {
                    let mut p = path.clone();
                    p.push(next.clone());
                    stack.push(p);
                }
            }
        }
    }
    assert!(
        circles.is_empty(),
        "import circles:\n{}",
        circles.join("\n")
    );
}

#[test]
fn main_parses_dispatches_and_maps_errors() {
    let main = std::fs::read_to_string(root().join("src/main.rs")).unwrap();
    assert!(
        main.lines().count() <= 50,
        "main.rs is {} lines",
        main.lines().count()
    );
    assert!(
        main.contains("commands::run"),
        "main dispatches to the commands"
    );
}

#[test]
fn no_module_outside_algo_names_a_learner_kind() {
    // capabilities are declared by the learner (algo::AlgoKind::capabilities) and checked by
    // capability: a new kind needs no branch elsewhere. Every registered kind, by its variant
    // and by its name in configs, whatever kinds the registry holds
    let mut code: Vec<(String, String)> = modules()
        .into_iter()
        .filter(|(m, _)| m != "algo" && !m.starts_with("algo::"))
        .collect();
    for f in python_sources() {
        let text = std::fs::read_to_string(root().join(&f)).unwrap();
        code.push((f, text.split("#[cfg(test)]").next().unwrap_or("").into()));
    }
    // the one name allowed: `report`'s default baseline is the group of runs *named* maddpg
    // (the paper's rows), a label of run folders, not a learner
    let label = ("tools::report::table", "\"maddpg\"");
    assert!(eamarl::algo::settings::AlgoKind::ALL.len() >= 6);
    for (m, code) in &code {
        for &k in eamarl::algo::settings::AlgoKind::ALL {
            for named in [format!("AlgoKind::{k:?}"), format!("\"{}\"", k.name())] {
                let allowed = (m.as_str(), named.as_str()) == label;
                assert!(allowed || !code.contains(&named), "{m} names {named}");
            }
        }
    }
}

#[test]
fn no_module_outside_the_scenarios_names_a_scenario() {
    // conformance, render, the golden test and the Python package ask the registry and the
    // scenario's hooks (restore_hidden, landmark_colour, from_mpe, from_python): a new scenario
    // needs no branch elsewhere
    let mut code: Vec<(String, String)> = modules()
        .into_iter()
        .filter(|(m, _)| !m.starts_with("env::scenarios"))
        .collect();
    for f in python_sources() {
        let text = std::fs::read_to_string(root().join(&f)).unwrap();
        code.push((f, text.split("#[cfg(test)]").next().unwrap_or("").into()));
    }
    for (m, code) in &code {
        for &k in eamarl::config::ScenarioKind::ALL {
            for named in [format!("\"{}\"", k.name()), format!("ScenarioKind::{k:?}")] {
                let hit = code
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .any(|l| l.contains(&named));
                assert!(!hit, "{m} names {named}");
            }
        }
    }
}

/// Every package the build of `package` compiles, with the features it is compiled with (host
/// and target builds apart), as `cargo tree` resolves them.
fn compiled_with_features(package: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let o = std::process::Command::new(cargo)
        .args([
            "tree",
            "-p",
            package,
            "-e",
            "normal,build",
            "--prefix",
            "none",
        ])
        .args(["--format", "{p}|{f}"])
        .current_dir(root())
        .output()
        .expect("cargo runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| l.trim_end_matches(" (*)").replace(" (proc-macro)", ""))
        .collect()
}

#[test]
fn the_cli_and_the_python_package_compile_burn_once() {
    // `cargo build --release` then `pip install ./python` (or the other order) share every
    // compiled crate only if each crate the CLI builds has the same features in both: one crate
    // with another feature (syn's visit-mut, for pyo3's macros) recompiles all that depend on it
    let cli = compiled_with_features("eamarl");
    let python = compiled_with_features("eamarl-python");
    let differ: Vec<&String> = cli.difference(&python).collect();
    assert!(
        differ.is_empty(),
        "the CLI builds these with other features than the Python package does (name them in \
         Cargo.toml with the Python build's features): {differ:?}"
    );
    assert!(cli.iter().any(|l| l.starts_with("burn-core ")), "{cli:?}");
}
