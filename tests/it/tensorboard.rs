//! TensorBoard event files (`[train] tensorboard = true`): every metrics.csv / eval.csv column
//! as a scalar at the rows' episodes, equal across a kill and resume. (TensorBoard's own reader
//! reads them in the Python suite.)

use std::path::Path;

use eamarl::run::tensorboard::{EVENTS, read};

use crate::common::{TempDir, resume, stderr, train_smoke_for};

const ON: [&str; 8] = [
    "--set",
    "train.eval_every=10",
    "--set",
    "train.eval_episodes=3",
    "--set",
    "train.log_every=5",
    "--set",
    "train.tensorboard=true",
];

/// A run's scalars in file order: (step, tag, value), without the wall-clock tags.
fn scalars(dir: &Path) -> Vec<(i64, String, f32)> {
    let events = read(&dir.join(EVENTS)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(events[0].file_version.as_deref(), Some("brain.Event:2"));
    events[1..]
        .iter()
        .flat_map(|e| {
            let s = e.summary.as_ref().expect("a scalar event");
            s.value
                .iter()
                .map(move |v| (e.step, v.tag.clone(), v.simple_value.unwrap()))
        })
        .filter(|(_, t, _)| !t.ends_with("/wall_s"))
        .collect()
}

/// A CSV's fields as scalars: (episode, prefix/column, value as f32), empty fields left out.
fn csv_scalars(path: &Path, prefix: &str) -> Vec<(i64, String, f32)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut out = Vec::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let ep: i64 = f[0].parse().unwrap();
        for (c, v) in header.iter().zip(&f).skip(1) {
            if *c != "wall_s" && !v.is_empty() {
                out.push((
                    ep,
                    format!("{prefix}/{c}"),
                    v.parse::<f64>().unwrap() as f32,
                ));
            }
        }
    }
    out
}

#[test]
fn events_are_the_csvs_and_survive_a_kill_and_resume() {
    let runs = TempDir::new("tb");
    let r = runs.path().to_str().unwrap();
    train_smoke_for(r, "40", &[&["--name", "whole"][..], &ON].concat());
    let whole = runs.path().join("whole");
    let got = scalars(&whole);
    // every CSV field, in the loop's order: a training row, then the evaluation at that episode
    let mut want = csv_scalars(&whole.join("metrics.csv"), "train");
    want.extend(csv_scalars(&whole.join("eval.csv"), "eval"));
    let order = |s: &(i64, String, f32)| (s.0, !s.1.starts_with("train/"));
    want.sort_by_key(order);
    assert_eq!(got, want);
    assert!(got.iter().any(|s| s.1 == "train/critic_loss"));
    assert!(got.iter().any(|s| s.1 == "eval/reward_std" && s.0 == 40));
    // steps never go back (TensorBoard drops the points after a step that does)
    assert!(got.windows(2).all(|w| w[0].0 <= w[1].0));

    // stopped at 20, with a row and an event written after its last checkpoint (a kill
    // between the two), resumed to 40: the uninterrupted run's scalars
    train_smoke_for(r, "20", &[&["--name", "part"][..], &ON].concat());
    let part = runs.path().join("part");
    let mut csv = std::fs::read_to_string(part.join("metrics.csv")).unwrap();
    csv += "25,625,9.0,1,1,1,1,1\n";
    std::fs::write(part.join("metrics.csv"), csv).unwrap();
    let events = std::fs::read(part.join(EVENTS)).unwrap();
    let one = events[..events.len() / 2].to_vec();
    std::fs::write(part.join(EVENTS), [events.clone(), one].concat()).unwrap();
    let o = resume(&part, Some("40"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(scalars(&part), got);

    // turned on at a resume (the run's config.toml edited): the whole curve, from the start
    train_smoke_for(
        r,
        "20",
        &[
            "--name",
            "late",
            "--set",
            "train.eval_every=10",
            "--set",
            "train.eval_episodes=3",
            "--set",
            "train.log_every=5",
        ],
    );
    let late = runs.path().join("late");
    assert!(!late.join(EVENTS).exists());
    let cfg = std::fs::read_to_string(late.join("config.toml")).unwrap();
    assert!(cfg.contains("tensorboard = false"), "{cfg}");
    std::fs::write(
        late.join("config.toml"),
        cfg.replace("tensorboard = false", "tensorboard = true"),
    )
    .unwrap();
    let o = resume(&late, Some("40"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(scalars(&late), got);
}

#[test]
fn force_removes_the_event_file_with_the_run() {
    let runs = TempDir::new("tb-force");
    let r = runs.path().to_str().unwrap();
    train_smoke_for(r, "10", &["--name", "a", "--set", "train.tensorboard=true"]);
    let dir = runs.path().join("a");
    assert!(dir.join(EVENTS).is_file());
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    train_smoke_for(r, "10", &["--name", "a", "--force"]);
    assert!(!dir.join(EVENTS).exists());
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "mine"
    );
}
