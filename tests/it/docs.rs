//! The README and the manual in docs/: the README stays short, and every relative link (a file,
//! or a heading of a Markdown file) points at something that exists; the results tables under
//! runs/reference are what `eamarl report` prints from the committed runs.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::common::root;

/// The lines of a Markdown text outside its fenced code blocks.
fn prose(text: &str) -> Vec<&str> {
    let mut code = false;
    let mut out = Vec::new();
    for l in text.lines() {
        if l.starts_with("```") {
            code = !code;
        } else if !code {
            out.push(l);
        }
    }
    out
}

/// GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens; a
/// repeated heading gets -1, -2, ….
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: std::collections::BTreeMap<String, usize> = Default::default();
    let mut out = BTreeSet::new();
    for l in prose(text) {
        let Some(h) = l.strip_prefix('#') else {
            continue;
        };
        let h = h.trim_start_matches('#');
        let Some(h) = h.strip_prefix(' ') else {
            continue;
        };
        let s: String = h
            .trim()
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || *c == '_' || *c == '-' || *c == ' ')
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let n = seen.entry(s.clone()).or_insert(0);
        out.insert(if *n == 0 {
            s.clone()
        } else {
            format!("{s}-{n}")
        });
        *n += 1;
    }
    out
}

/// The Markdown files a reader follows links through.
fn manual() -> Vec<PathBuf> {
    let r = root();
    let mut out = vec![r.join("README.md"), r.join("runs/reference/README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(r.join("docs"))
        .expect("docs/ exists")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    out.extend(docs);
    out
}

/// Every `](target)` of the file's prose that is not a URL.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for l in prose(text) {
        let mut rest = l;
        while let Some(at) = rest.find("](") {
            let tail = &rest[at + 2..];
            let end = tail.find(')').unwrap_or(tail.len());
            let t = &tail[..end];
            if !t.contains("://") && !t.starts_with("mailto:") && !t.contains(' ') {
                out.push(t.to_string());
            }
            rest = &tail[end..];
        }
    }
    out
}

fn check(file: &Path, broken: &mut Vec<String>) {
    let text = std::fs::read_to_string(file).unwrap();
    let dir = file.parent().unwrap();
    for t in links(&text) {
        let (path, anchor) = t.split_once('#').unwrap_or((&t, ""));
        let target = if path.is_empty() {
            file.to_path_buf()
        } else {
            dir.join(path)
        };
        let name = format!("{}: ({t})", file.strip_prefix(root()).unwrap().display());
        if !target.exists() {
            broken.push(format!("{name}: no such file"));
        } else if !anchor.is_empty() && target.extension().is_some_and(|x| x == "md") {
            let there = std::fs::read_to_string(&target).unwrap();
            if !anchors(&there).contains(anchor) {
                broken.push(format!("{name}: no such heading"));
            }
        }
    }
}

#[test]
fn every_link_of_the_readme_and_the_manual_points_at_something() {
    let mut broken = Vec::new();
    let files = manual();
    assert!(files.len() >= 8, "{files:?}");
    for f in &files {
        check(f, &mut broken);
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_readme_is_short_and_maps_the_manual() {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let n = text.lines().count();
    assert!(
        n <= 250,
        "README.md has {n} lines (at most 250: the rest belongs in docs/)"
    );
    for f in manual()
        .iter()
        .filter(|f| f.parent().unwrap().ends_with("docs"))
    {
        let rel = f.strip_prefix(root()).unwrap().display().to_string();
        assert!(
            text.contains(&format!("]({rel})")),
            "README.md does not link {rel}"
        );
    }
}

#[test]
fn the_anchor_rule_is_githubs() {
    let a = anchors(
        "# Speed\n## `eamarl train`\n### Update order: reference vs simultaneous, MADDPG and EA-MADDPG(E=3) (`runs/reference/update_order/`)\n## Speed\n```\n# not a heading\n```\n",
    );
    let want: BTreeSet<String> = [
        "speed",
        "eamarl-train",
        "update-order-reference-vs-simultaneous-maddpg-and-ea-maddpge3-runsreferenceupdate_order",
        "speed-1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    assert_eq!(a, want);
}

/// Every key of a config as eamarl writes it (`config.toml` of a run: every table, every
/// scenario's), as dotted paths.
fn config_keys() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("configs/smoke.toml")).unwrap();
    let cfg = eamarl::config::RunConfig::from_toml(&text, "smoke.toml").unwrap();
    let value: toml::Value = toml::from_str(&cfg.to_toml()).unwrap();
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&p, v, out);
                }
            }
            _ => out.push(prefix.to_string()),
        }
    }
    let mut out = Vec::new();
    walk("", &value, &mut out);
    // the team table's keys (a config without teams writes none)
    for k in ["kind", "lr", "ea", "per", "share_params"] {
        out.push(format!("teams.<team>.{k}"));
    }
    out
}

#[test]
fn every_config_key_is_documented_in_its_section() {
    let docs = std::fs::read_to_string(root().join("docs/configs.md")).unwrap();
    let section = |heading: &str| -> String {
        let at = docs
            .find(&format!("\n## {heading}\n"))
            .unwrap_or_else(|| panic!("docs/configs.md has no section {heading}"));
        let rest = &docs[at + 1..];
        let end = rest[3..].find("\n## ").map_or(rest.len(), |e| e + 3);
        rest[..end].to_string()
    };
    let keys = config_keys();
    assert!(keys.len() > 80, "{keys:?}");
    let mut missing = Vec::new();
    for key in &keys {
        let parts: Vec<&str> = key.split('.').collect();
        let heading = match parts[0] {
            "env" => "`[env]`",
            "algo" => "`[algo]`",
            "train" => "`[train]`",
            "teams" => "`[teams.<team>]`",
            _ => "Top level",
        };
        // `leaf` on its own, or as `[table] leaf` / `[table.sub]` (a table's key, a table)
        let leaf = parts[parts.len() - 1];
        let table = parts[..parts.len() - 1].join(".");
        let text = section(heading);
        let documented = text.contains(&format!("`{leaf}`"))
            || text.contains(&format!("`[{table}] {leaf}`"))
            || text.contains(&format!("`[{key}]`"));
        if !documented {
            missing.push(key.clone());
        }
    }
    assert!(
        missing.is_empty(),
        "config keys docs/configs.md does not document in their section: {missing:?}"
    );
}

/// The fenced blocks of README.md and docs/ whose info string is `<lang> test` (a block a
/// user would paste, tested as written), in file order: (file:line, code).
fn tagged(lang: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for f in manual()
        .iter()
        .filter(|f| !f.ends_with("runs/reference/README.md"))
    {
        let text = std::fs::read_to_string(f).unwrap();
        let name = f.strip_prefix(root()).unwrap().display().to_string();
        let mut block: Option<(usize, String)> = None;
        for (n, l) in text.lines().enumerate() {
            match &mut block {
                Some((start, code)) if l.starts_with("```") => {
                    out.push((format!("{name}:{start}"), std::mem::take(code)));
                    block = None;
                }
                Some((_, code)) => {
                    code.push_str(l);
                    code.push('\n');
                }
                None if l.trim_end() == format!("```{lang} test") => {
                    block = Some((n + 1, String::new()))
                }
                None => {}
            }
        }
    }
    out
}

#[test]
fn the_manuals_tagged_shell_examples_run_as_written() {
    // each `sh test` block, in order, in one scratch folder holding the repository's configs,
    // with `eamarl` (and `cargo run --release --`) the binary under test, every command's
    // episodes scaled down by EAMARL_EXAMPLE_EPISODES (the text is not edited)
    let blocks = tagged("sh");
    assert!(blocks.len() >= 3, "{blocks:?}");
    let dir = crate::common::TempDir::new("examples");
    let bin = dir.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for shared in ["configs", "tests"] {
        std::os::unix::fs::symlink(root().join(shared), dir.path().join(shared)).unwrap();
    }
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_eamarl"), bin.join("eamarl")).unwrap();
    let shim = "#!/usr/bin/env bash\n\
        if [ \"$1 $2 $3\" = \"run --release --\" ]; then shift 3; exec eamarl \"$@\"; fi\n\
        echo \"the examples' cargo runs only 'cargo run --release --': $*\" >&2; exit 97\n";
    std::fs::write(bin.join("cargo"), shim).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(bin.join("cargo"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    for (at, code) in &blocks {
        let o = std::process::Command::new("bash")
            .args(["-euo", "pipefail", "-c", code])
            .current_dir(dir.path())
            .env("PATH", &path)
            .env(eamarl::cli::EXAMPLE_EPISODES, "12")
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "the example at {at} failed:\n{code}\n--- stderr:\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    // they did what they say: the runs (the resumed one extended to 2K), the sweep's figure,
    // the renders, the job lists
    let p = |f: &str| dir.path().join(f);
    assert!(p("runs/spread-maddpg/summary.json").is_file());
    let resumed = std::fs::read_to_string(p("runs/spread-ea3-shared/summary.json")).unwrap();
    let resumed: serde_json::Value = serde_json::from_str(&resumed).unwrap();
    assert_eq!(resumed["episodes"], 24, "{resumed}");
    for f in [
        "table1.png",
        "spread-ea3-shared.gif",
        "uav-random.gif",
        "table1.sbatch",
        "jobs.txt",
    ] {
        assert!(p(f).is_file(), "{f}");
    }
    assert!(std::fs::read_dir(p("frames")).unwrap().count() > 1);
}

/// The run folders under `dir` whose names start with `prefix`, in name order (what the shell's
/// `dir/prefix*` gives `eamarl report`, less the files).
fn runs_named(dir: &str, prefix: &str) -> Vec<String> {
    let mut out: Vec<String> = std::fs::read_dir(root().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir() && p.file_name().unwrap().to_str().unwrap().starts_with(prefix))
        .map(|p| {
            p.strip_prefix(root())
                .unwrap()
                .to_str()
                .unwrap()
                .to_string()
        })
        .collect();
    out.sort();
    assert!(!out.is_empty(), "no runs {dir}/{prefix}*");
    out
}

/// Every results table committed under runs/reference is what `eamarl report` prints from the
/// committed run folders, with the command its section gives: a table cannot be edited by
/// hand, and a change to `report` or to a committed run that moves a number fails here until
/// the table is regenerated. Table 1 at the protocol is also checked inside its section.
#[test]
fn every_committed_results_table_is_what_report_prints_from_the_committed_runs() {
    let tmp = crate::common::TempDir::new("tables");
    let spread = "--runs-dir runs/reference/spread --episodes 10000 --seeds 3";
    let mpe2 = "--runs-dir runs/reference/mpe2 --baseline reference-maddpg";
    let sweep = |exp: &str, s: &str, eval: bool| -> Vec<String> {
        let mut a = vec![
            "--sweep".to_string(),
            format!("configs/experiments/{exp}.toml"),
        ];
        a.extend(s.split(' ').map(str::to_string));
        if eval {
            a.push("--eval".into());
        }
        a
    };
    let opts = |runs: Vec<String>, rest: &str| -> Vec<String> {
        runs.into_iter()
            .chain(rest.split(' ').map(str::to_string))
            .collect()
    };
    let n3: Vec<String> = ["maddpg", "ea3"]
        .iter()
        .flat_map(|g| (1..=3).map(move |s| format!("runs/reference/spread/spread-{g}-s{s}")))
        .chain(runs_named("runs/reference/sharing", "spread-"))
        .collect();
    let fl = "runs/reference/formation_line";
    let ct = "runs/reference/collect_treasure";
    let minimize = "--metric distance --minimize";
    let cases: Vec<(Vec<String>, String)> = vec![
        (
            runs_named("runs/reference/table1-80k", "spread-"),
            "runs/reference/table1-80k/table1".into(),
        ),
        (
            sweep("table1", spread, false),
            "runs/reference/spread/table1".into(),
        ),
        (
            sweep("table4", spread, false),
            "runs/reference/spread/table4".into(),
        ),
        (
            sweep("matd3", spread, false),
            "runs/reference/spread/matd3".into(),
        ),
        (
            sweep("learners", spread, false),
            "runs/reference/spread/learners".into(),
        ),
        (
            sweep("learners", spread, true),
            "runs/reference/spread/learners-eval".into(),
        ),
        (
            sweep("mpe2_scenarios", mpe2, false),
            "runs/reference/mpe2/mpe2_scenarios".into(),
        ),
        (
            sweep("mpe2_scenarios", mpe2, true),
            "runs/reference/mpe2/mpe2_scenarios-eval".into(),
        ),
        (
            opts(n3, "--baseline spread-maddpg"),
            "runs/reference/sharing/n3".into(),
        ),
        (
            opts(
                runs_named("runs/reference/sharing", "spread6-"),
                "--baseline spread6-maddpg",
            ),
            "runs/reference/sharing/n6".into(),
        ),
        (
            opts(
                runs_named(fl, "formation-"),
                &format!("--baseline formation-maddpg {minimize}"),
            ),
            format!("{fl}/formation"),
        ),
        (
            opts(
                runs_named(fl, "formation-"),
                &format!("--eval --baseline formation-maddpg {minimize}"),
            ),
            format!("{fl}/formation-eval"),
        ),
        (
            opts(
                runs_named(fl, "line-"),
                &format!("--baseline line-maddpg {minimize}"),
            ),
            format!("{fl}/line"),
        ),
        (
            opts(
                runs_named(fl, "line-"),
                &format!("--eval --baseline line-maddpg {minimize}"),
            ),
            format!("{fl}/line-eval"),
        ),
        (
            opts(
                runs_named(ct, "treasure-"),
                "--baseline treasure-maddpg --metric collected",
            ),
            format!("{ct}/collect_treasure"),
        ),
        (
            opts(
                runs_named(ct, "treasure-"),
                "--eval --baseline treasure-maddpg --metric collected",
            ),
            format!("{ct}/collect_treasure-eval"),
        ),
    ];
    let mut stale = Vec::new();
    for (i, (args, table)) in cases.iter().enumerate() {
        let csv = tmp.path().join(format!("{i}.csv"));
        let mut a: Vec<&str> = vec!["report"];
        a.extend(args.iter().map(String::as_str));
        a.extend(["--csv", csv.to_str().unwrap()]);
        let out = crate::common::eamarl_ok(&a);
        let committed = std::fs::read_to_string(root().join(format!("{table}.csv"))).unwrap();
        if std::fs::read_to_string(&csv).unwrap() != committed {
            stale.push(format!("{table}.csv"));
        }
        let md = root().join(format!("{table}.md"));
        if md.exists()
            && std::fs::read_to_string(&md).unwrap() != String::from_utf8_lossy(&out.stdout)
        {
            stale.push(format!("{table}.md"));
        }
    }
    assert!(
        stale.is_empty(),
        "not what `eamarl report` prints from the committed runs: {stale:?}"
    );
    // the protocol section shows its report as printed (less the scenario heading)
    let t1 = std::fs::read_to_string(root().join("runs/reference/table1-80k/table1.md")).unwrap();
    let t1 = t1.trim().trim_start_matches("### simple_spread").trim();
    let section = std::fs::read_to_string(root().join("runs/reference/README.md")).unwrap();
    assert!(
        section.contains(t1),
        "runs/reference/README.md does not show table1-80k/table1.md"
    );
}
