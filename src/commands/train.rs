//! `eamarl train`: a new run from a config (with `--set` and flags), or `--resume RUN`.

use crate::Error;
use crate::cli::TrainArgs;
use crate::config::{Flags, Source, resolve};

pub fn run(a: TrainArgs) -> Result<(), Error> {
    let set = super::overrides(&a.set)?;
    let (source, runs_root) = match &a.resume {
        Some(dir) if a.seed.is_some() => {
            return Err(Error::Usage(format!(
                "--seed: {} keeps its own seed when resumed (its random streams are the seed's); train another seed as a new run (--config … --seed S --name …)",
                dir.display()
            )));
        }
        Some(dir) if !crate::run::rundir::is_run(dir) => {
            return Err(Error::Usage(format!(
                "{}: not an eamarl run (no config.toml and run.json); nothing to resume",
                dir.display()
            )));
        }
        Some(dir) if super::python_env_run(dir) => {
            let mut args = vec![
                "train".to_string(),
                "--resume".into(),
                dir.display().to_string(),
            ];
            if let Some(n) = a.episodes {
                args.extend(["--episodes".to_string(), n.to_string()]);
            }
            if let Some(d) = a.device {
                args.extend(["--device".to_string(), d.to_string()]);
            }
            if let Some(t) = a.threads {
                args.extend(["--threads".to_string(), t.to_string()]);
            }
            args.extend(a.quiet.then(|| "--quiet".to_string()));
            args.extend(super::consent_args(dir, &a.consent)?);
            return super::delegate_to_python(&args);
        }
        Some(dir) => (
            Source::Run(dir),
            dir.parent().map(|p| p.to_path_buf()).unwrap_or_default(),
        ),
        None => {
            let path = a
                .config
                .as_deref()
                .expect("clap requires --config without --resume");
            (Source::File { path, set: &set }, a.runs.clone())
        }
    };
    let flags = Flags {
        seed: a.seed,
        episodes: a.episodes,
        device: a.device,
        name: a.name.clone(),
        threads: a.threads,
    };
    let run = resolve(source, &flags)?;
    let resuming = a.resume.is_some();
    let summary =
        crate::run::train::train_command(&run, runs_root.clone(), resuming, a.force, !a.quiet)?;
    println!(
        "trained {} episodes ({} steps, {} update rounds) in {:.1} s -> {}",
        summary.episodes,
        summary.steps,
        summary.update_rounds,
        summary.wall_s,
        runs_root.join(&run.cfg.name).display()
    );
    for m in &summary.final_metrics {
        println!(
            "  {:<18} {:>12.6} ± {:.6} (last {} episodes)",
            m.name, m.mean, m.std, summary.final_window
        );
    }
    Ok(())
}
