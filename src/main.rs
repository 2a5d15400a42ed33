use std::process::ExitCode;

use clap::Parser;

use eamarl::Error;
use eamarl::cli::{Cli, Command};
use eamarl::config::RunConfig;

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Train {
            config,
            seed,
            episodes,
            device,
            name,
            threads,
            runs,
            resume,
            force,
            quiet,
        } => {
            let (mut cfg, runs_root, resuming) = match &resume {
                Some(run_dir) => {
                    let mut cfg = RunConfig::load(&run_dir.join("config.toml"))?;
                    // the folder is the run, whatever name its config carries
                    if let Some(name) = run_dir.file_name() {
                        cfg.name = name.to_string_lossy().to_string();
                    }
                    let root = run_dir
                        .parent()
                        .map(|p| p.to_path_buf())
                        .unwrap_or_default();
                    (cfg, root, true)
                }
                None => {
                    let path = config.expect("clap requires --config without --resume");
                    (RunConfig::load(&path)?, runs, false)
                }
            };
            if let Some(s) = seed {
                cfg.seed = s;
            }
            if let Some(e) = episodes {
                cfg.train.episodes = e;
            }
            if let Some(d) = device {
                cfg.device = d;
            }
            if let Some(n) = name {
                cfg.name = n;
            }
            if let Some(t) = threads {
                cfg.threads = t;
            }
            cfg.validate("command line")?;
            let opts = eamarl::train::TrainOptions {
                runs_root,
                resume: resuming,
                force,
                progress: !quiet,
            };
            let summary = eamarl::on_worker(cfg.threads, || eamarl::train::train(&cfg, &opts))??;
            println!(
                "trained {} episodes ({} steps, {} update rounds) in {:.1} s -> {}",
                summary.episodes,
                summary.steps,
                summary.update_rounds,
                summary.wall_s,
                opts.runs_root.join(&cfg.name).display()
            );
            for m in &summary.final_metrics {
                println!(
                    "  {:<18} {:>12.6} ± {:.6} (last {} episodes)",
                    m.name, m.mean, m.std, summary.final_window
                );
            }
            Ok(())
        }
        Command::Eval {
            run,
            checkpoint,
            episodes,
            seed,
            threads,
            greedy,
            json,
        } => {
            let report = eamarl::on_worker(threads, || {
                eamarl::eval::eval(&run, &checkpoint, episodes, seed, greedy)
            })??;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&report).expect("report serialises")
                );
            } else {
                print!("{}", report.table());
            }
            Ok(())
        }
        Command::Conformance { files } => {
            let mut failed = 0;
            for f in &files {
                let report = eamarl::conformance::check_file(f)?;
                println!("{}", report.line());
                failed += usize::from(!report.passed());
            }
            if failed > 0 {
                return Err(Error::Usage(format!(
                    "{failed} of {} traces deviate beyond tolerance",
                    files.len()
                )));
            }
            Ok(())
        }
        Command::Report { runs, window, at } => {
            if window == 0 {
                return Err(Error::Usage("--window must be at least 1".into()));
            }
            let results = runs
                .iter()
                .map(|r| eamarl::report::read_run(r, window, at))
                .collect::<Result<Vec<_>, _>>()?;
            print!("{}", eamarl::report::table(&results, window));
            Ok(())
        }
        Command::Bench {
            config,
            device,
            threads,
            repeats,
            json,
        } => {
            let mut cfg = RunConfig::load(&config)?;
            if let Some(d) = device {
                cfg.device = d;
            }
            if let Some(t) = threads {
                cfg.threads = t;
            }
            cfg.validate("command line")?;
            if repeats == 0 {
                return Err(Error::Usage("--repeats must be at least 1".into()));
            }
            let sizes = eamarl::bench::BenchSizes {
                repeats,
                ..Default::default()
            };
            let label = config.display().to_string();
            let report =
                eamarl::on_worker(cfg.threads, || eamarl::bench::bench(&cfg, &label, &sizes))?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&report).expect("report serialises")
                );
            } else {
                print!("{}", report.table());
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
