//! The README and the manual in docs/: the README stays short, and every relative link (a file,
//! or a heading of a Markdown file) points at something that exists; the results tables under
//! runs/reference are what `eamarl report` prints from the committed runs.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::common::{TempDir, csv_rows, eamarl_ok, root};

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
    let dir = TempDir::new("examples");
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

/// `eamarl report`'s arguments as its section writes them, with each word ending in `*` (a
/// run-folder glob, `dir/prefix*`) expanded as the shell does, less the files.
fn report_args(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    for w in line.split_whitespace() {
        let Some(pattern) = w.strip_suffix('*') else {
            out.push(w.to_string());
            continue;
        };
        let (dir, prefix) = pattern.rsplit_once('/').unwrap();
        let mut runs: Vec<String> = std::fs::read_dir(root().join(dir))
            .unwrap()
            .map(Result::unwrap)
            .filter(|e| e.file_type().unwrap().is_dir())
            .map(|e| e.file_name().into_string().unwrap())
            .filter(|n| n.starts_with(prefix))
            .map(|n| format!("{dir}/{n}"))
            .collect();
        runs.sort();
        assert!(!runs.is_empty(), "no run folder matches {w}");
        out.extend(runs);
    }
    out
}

/// Every results table committed under runs/reference is what `eamarl report` prints from the
/// committed run folders, with the command its section gives: a table cannot be edited by
/// hand, and a change to `report` or to a committed run that moves a number fails here until
/// the table is regenerated. Table 1 at the protocol is also checked inside its section, and the
/// formation/line pages (two reports and prose) hold their reports as printed.
#[test]
fn every_committed_results_table_is_what_report_prints_from_the_committed_runs() {
    // the table under runs/reference (its .csv, and its .md where there is one) | report's arguments
    let cases = "
        table1-80k/table1 | runs/reference/table1-80k/spread-*
        spread/table1 | --sweep configs/experiments/table1.toml $SPREAD
        spread/table4 | --sweep configs/experiments/table4.toml $SPREAD
        spread/matd3 | --sweep configs/experiments/matd3.toml $SPREAD
        spread/learners | --sweep configs/experiments/learners.toml $SPREAD
        spread/learners-eval | --eval --sweep configs/experiments/learners.toml $SPREAD
        spread/qmix_epymarl | $QMIX
        spread/qmix_epymarl-eval | --eval $QMIX
        spread/qmix_ablation | $R/spread/spread-ea3_qmix_reward_norm-s* \
            $R/spread/spread-ea3_qmix_hard_targets-s* $R/spread/spread-ea3_qmix_lr-s* \
            --baseline spread-ea3_qmix_reward_norm
        mpe2/mpe2_scenarios | --sweep configs/experiments/mpe2_scenarios.toml $MPE2
        mpe2/mpe2_scenarios-eval | --eval --sweep configs/experiments/mpe2_scenarios.toml $MPE2
        sharing/n3 | $R/spread/spread-maddpg-s* $R/spread/spread-ea3-s* $R/sharing/spread-* \
            --baseline spread-maddpg
        sharing/n6 | $R/sharing/spread6-* --baseline spread6-maddpg
        many/n3-eval | --eval $R/many/many3-* --baseline many3-maddpg
        many/n6-eval | --eval $R/many/many6-* --baseline many6-maddpg
        many/n15-eval | --eval $R/many/many15-* --baseline many15-maddpg
        many/n30-eval | --eval $R/many/many30-* --baseline many30-maddpg
        formation_line/formation | $R/formation_line/formation-* --baseline formation-maddpg $MIN
        formation_line/formation-eval | $R/formation_line/formation-* --eval \
            --baseline formation-maddpg $MIN
        formation_line/line | $R/formation_line/line-* --baseline line-maddpg $MIN
        formation_line/line-eval | $R/formation_line/line-* --eval --baseline line-maddpg $MIN
        collect_treasure/collect_treasure | $R/collect_treasure/treasure-* \
            --baseline treasure-maddpg --metric collected
        collect_treasure/collect_treasure-eval | $R/collect_treasure/treasure-* --eval \
            --baseline treasure-maddpg --metric collected
        uav/table2 | $R/uav-maddpg-s* $R/uav-ea3-s* $R/uav/uav-* --metric coverage
        uav-ablation/ablation | --sweep configs/experiments/ablation.toml \
            --runs-dir $R/uav-ablation --episodes 20000 --seeds 3 --metric coverage
        world-40k/table3-predators | $R/world-40k/world-maddpg_vs_maddpg-* \
            $R/world-40k/world-maddpg_vs_ea3-* --metric caught --baseline world-maddpg_vs_maddpg
        world-40k/table3-prey | $R/world-40k/world-maddpg_vs_maddpg-* \
            $R/world-40k/world-ea3_vs_maddpg-* --metric caught --baseline world-maddpg_vs_maddpg
        update_order/update_order | $R/spread/spread-maddpg-s* \
            $R/update_order/spread-maddpg-update_ordersimultaneous-* $R/spread/spread-ea3-s* \
            $R/update_order/spread-ea3-update_ordersimultaneous-*
    "
    .replace(
        "$QMIX",
        "$R/spread/spread-qmix-s* $R/spread/spread-qmix_epymarl-s* $R/spread/spread-ea3_qmix-s* \
         $R/spread/spread-ea3_qmix_epymarl-s* $R/spread/spread-vdn-s* \
         $R/spread/spread-vdn_epymarl-s* $R/spread/spread-ea3_vdn-s* \
         $R/spread/spread-ea3_vdn_epymarl-s* --baseline spread-qmix",
    )
    .replace("$SPREAD", "--runs-dir $R/spread --episodes 10000 --seeds 3")
    .replace("$MPE2", "--runs-dir $R/mpe2 --baseline reference-maddpg")
    .replace("$MIN", "--metric distance --minimize")
    .replace("$R", "runs/reference");
    let tmp = TempDir::new("tables");
    let read = |p: &str| std::fs::read_to_string(root().join(p)).unwrap();
    let mut printed = std::collections::BTreeMap::new();
    let mut stale = Vec::new();
    for (i, case) in cases.lines().filter(|l| !l.trim().is_empty()).enumerate() {
        let (table, line) = case.split_once('|').unwrap();
        let table = format!("runs/reference/{}", table.trim());
        let csv = tmp.path().join(format!("{i}.csv"));
        let mut args = vec!["report".to_string()];
        args.extend(report_args(line));
        args.extend(["--csv".into(), csv.to_str().unwrap().into()]);
        let out = eamarl_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
        if std::fs::read_to_string(&csv).unwrap() != read(&format!("{table}.csv")) {
            stale.push(format!("{table}.csv"));
        }
        let stdout = String::from_utf8(out.stdout).unwrap();
        let md = format!("{table}.md");
        if root().join(&md).exists() && read(&md) != stdout {
            stale.push(md);
        }
        printed.insert(table, stdout);
    }
    for (page, tables) in [
        ("formation_line.md", ["formation", "line"]),
        ("formation_line-eval.md", ["formation-eval", "line-eval"]),
    ] {
        let text = read(&format!("runs/reference/formation_line/{page}"));
        for t in tables {
            if !text.contains(printed[&format!("runs/reference/formation_line/{t}")].trim()) {
                stale.push(format!("{page} ({t})"));
            }
        }
    }
    assert!(
        stale.is_empty(),
        "not what `eamarl report` prints from the committed runs: {stale:?}"
    );
    // the protocol section shows its report as printed (less the scenario heading)
    let t1 = &printed["runs/reference/table1-80k/table1"];
    let t1 = t1.trim().trim_start_matches("### simple_spread").trim();
    let section = read("runs/reference/README.md");
    assert!(
        section.contains(t1),
        "runs/reference/README.md does not show table1-80k/table1.md"
    );
}

/// The many-agent section's table (runs/reference/README.md) gives each cell's seeds, greedy
/// reward and 95% interval as its N's report (runs/reference/many/nN-eval.csv) has them.
#[test]
fn the_many_agent_table_is_what_each_ns_report_gives() {
    let text = std::fs::read_to_string(root().join("runs/reference/README.md")).unwrap();
    let labels = [
        ("maddpg", "MADDPG (MLP team critic)"),
        ("ea3", "EA-MADDPG(E=3)"),
        ("pic", "PIC-MADDPG"),
        ("pic_ea3", "PIC + EA3"),
        // the control, configs/experiments/many_control.toml (at N = 6 and 15)
        (
            "pic-updates_per_interval4",
            "PIC, 4 updates per interval (control)",
        ),
    ];
    let f = |x: &str| format!("{:.3}", x.parse::<f64>().unwrap()).replace('-', "\u{2212}");
    let mut wrong = Vec::new();
    for n in [3, 6, 15, 30] {
        let path = format!("runs/reference/many/n{n}-eval.csv");
        let rows = csv_rows(&root().join(&path));
        let head: Vec<&str> = rows[0].split(',').collect();
        let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
        for l in &rows[1..] {
            let v: Vec<&str> = l.split(',').collect();
            if v[col("metric")] != "reward" {
                continue;
            }
            let group = v[col("group")];
            let Some((_, label)) = labels
                .iter()
                .find(|(k, _)| group.ends_with(&format!("-{k}")))
            else {
                wrong.push(format!("{path}: {group} has no row in the section's table"));
                continue;
            };
            let seeds: usize = v[col("seeds")].parse().unwrap();
            let prefix = format!("| {n} | {label} | {seeds} | ");
            let mut want = f(v[col("mean")]);
            if seeds > 1 {
                let ci = format!(" [{}, {}]", f(v[col("ci95_low")]), f(v[col("ci95_high")]));
                want.push_str(&ci);
            }
            let shown = text.lines().find_map(|t| t.strip_prefix(&prefix));
            let ok = shown.is_some_and(|r| r.replace("**", "").starts_with(&want));
            if !ok {
                wrong.push(format!(
                    "N = {n}, {label}: the report gives {seeds} seeds, {want}"
                ));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "runs/reference/README.md's many-agent table: {wrong:?}"
    );
}

/// Every file of a source tree below `dir` (relative to the root), sorted.
fn source_files(dir: &str) -> Vec<String> {
    fn walk(root: &Path, p: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(p).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().to_string();
                out.push(rel.replace('\\', "/"));
            }
        }
    }
    let mut out = Vec::new();
    walk(&root(), &root().join(dir), &mut out);
    out.sort();
    out
}

#[test]
fn the_design_map_names_every_source_file_and_only_those() {
    // docs/design.md is the map a newcomer reads first: a file added, moved or removed must
    // be named there (or struck from it) in the same change
    let map = std::fs::read_to_string(root().join("docs/design.md")).unwrap();
    let files: Vec<String> = ["src", "python/src"]
        .iter()
        .flat_map(|d| source_files(d))
        .collect();
    assert!(files.len() > 80, "{}", files.len());
    let named = |f: &str| {
        map.lines().any(|l| {
            l.split_whitespace()
                .any(|w| w.trim_matches(|c| c == '`' || c == ',' || c == ':') == f)
        })
    };
    let missing: Vec<&String> = files.iter().filter(|f| !named(f)).collect();
    assert!(missing.is_empty(), "not in docs/design.md: {missing:?}");
    // and every source path the map names is there
    let mut gone = Vec::new();
    for w in map.split_whitespace() {
        let w = w.trim_matches(|c: char| c == '`' || c == ',' || c == ':' || c == '(' || c == ')');
        if (w.starts_with("src/") || w.starts_with("python/src/")) && w.ends_with(".rs") {
            let f = w.replace("<name>", "");
            if !f.contains("/.rs") && !root().join(&f).exists() {
                gone.push(f);
            }
        }
    }
    assert!(
        gone.is_empty(),
        "docs/design.md names files that are not there: {gone:?}"
    );
}
