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
            set,
        } => {
            let (mut cfg, runs_root, resuming) = match &resume {
                Some(run_dir) if seed.is_some() => {
                    return Err(Error::Usage(format!(
                        "--seed: {} keeps its own seed when resumed (its random streams are the seed's); train another seed as a new run (--config … --seed S --name …)",
                        run_dir.display()
                    )));
                }
                Some(run_dir) => {
                    if !eamarl::rundir::is_run(run_dir) {
                        return Err(Error::Usage(format!(
                            "{}: not an eamarl run (no config.toml and run.json); nothing to resume",
                            run_dir.display()
                        )));
                    }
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
                    let overrides = set
                        .iter()
                        .map(|s| eamarl::config::parse_override(s))
                        .collect::<Result<Vec<_>, _>>()
                        .map_err(|m| Error::Usage(format!("--set {m}")))?;
                    (RunConfig::load_with(&path, &overrides)?, runs, false)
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
            let summary =
                eamarl::train::train_command(&cfg, runs_root.clone(), resuming, force, !quiet)?;
            println!(
                "trained {} episodes ({} steps, {} update rounds) in {:.1} s -> {}",
                summary.episodes,
                summary.steps,
                summary.update_rounds,
                summary.wall_s,
                runs_root.join(&cfg.name).display()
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
            who,
            episodes,
            threads,
            json,
        } => {
            let cfg = who.config()?;
            eamarl::limit_matmul_threads(threads);
            let report = eamarl::on_worker(threads, || {
                eamarl::eval::eval(&cfg, who.run.as_deref(), &who.episodes(episodes))
            })??;
            print_report(json, &report, || report.table());
            Ok(())
        }
        Command::Render {
            who,
            episodes,
            out,
            frames,
            force,
            size,
            delay_ms,
        } => {
            let cfg = who.config()?;
            if !(64..=4096).contains(&size) {
                return Err(Error::Usage("--size must be in 64..=4096 pixels".into()));
            }
            if episodes == 0 || episodes > 1000 {
                return Err(Error::Usage("--episodes must be in 1..=1000".into()));
            }
            if let Some(gif) = &out {
                refuse_existing(gif, force)?;
                if gif
                    .extension()
                    .is_none_or(|e| !e.eq_ignore_ascii_case("gif"))
                {
                    return Err(Error::Usage(format!(
                        "{}: the animation's name must end in .gif",
                        gif.display()
                    )));
                }
            }
            if let Some(dir) = &frames {
                let used = std::fs::read_dir(dir)
                    .map(|mut d| d.next().is_some())
                    .unwrap_or(false);
                if used && !force {
                    return Err(Error::Usage(format!(
                        "{}: not empty; pass --force to write frames into it (files of other names are left alone)",
                        dir.display()
                    )));
                }
                std::fs::create_dir_all(dir).map_err(|e| Error::Io {
                    path: dir.display().to_string(),
                    message: e.to_string(),
                })?;
            }
            let opts = eamarl::render::RenderOptions {
                episodes: who.episodes(episodes),
                gif: out.clone(),
                frames: frames.clone(),
                size,
                delay_ms,
            };
            eamarl::limit_matmul_threads(1);
            let r = eamarl::on_worker(1, || {
                eamarl::render::render(&cfg, who.run.as_deref(), &opts)
            })??;
            for (what, p) in [("animation", &out), ("frames", &frames)] {
                if let Some(p) = p {
                    println!(
                        "wrote {what} {} ({} frames, {size}x{size})",
                        p.display(),
                        r.frames
                    );
                }
            }
            print!("{}", r.report.table());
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
        Command::Report {
            runs,
            window,
            window_frac,
            at,
            ci,
            baseline,
            metric,
            minimize,
            smooth,
            csv,
            force,
        } => {
            use eamarl::report;
            let window = match window {
                Some(0) => return Err(Error::Usage("--window must be at least 1".into())),
                Some(n) => report::Window::Episodes(n),
                None if window_frac > 0.0 && window_frac <= 1.0 => {
                    report::Window::Fraction(window_frac)
                }
                None => return Err(Error::Usage("--window-frac must be in (0, 1]".into())),
            };
            let dirs = runs.dirs()?;
            let groups = report::group(report::read_runs(&dirs)?);
            let opts = report::ReportOptions {
                window,
                at,
                ci,
                baseline,
                metric,
                minimize,
                smooth,
            };
            if let Some(path) = &csv {
                refuse_existing(path, force)?;
            }
            let r = report::report(&groups, &opts)?;
            print!("{}", r.markdown());
            if let Some(path) = csv {
                std::fs::write(&path, r.csv()).map_err(|e| Error::Io {
                    path: path.display().to_string(),
                    message: e.to_string(),
                })?;
                eprintln!("wrote {}", path.display());
            }
            Ok(())
        }
        Command::Plot {
            runs,
            out,
            force,
            metric,
            x,
            band,
            title,
            panel_width,
            panel_height,
        } => {
            refuse_existing(&out, force)?;
            if !(100..=4000).contains(&panel_width) || !(100..=4000).contains(&panel_height) {
                return Err(Error::Usage(
                    "--panel-width/--panel-height must be in 100..=4000 pixels".into(),
                ));
            }
            let dirs = runs.dirs()?;
            let groups = eamarl::report::group(eamarl::report::read_runs(&dirs)?);
            let opts = eamarl::plot::PlotOptions {
                metrics: metric,
                x,
                band,
                title,
                panel: (panel_width, panel_height),
            };
            let (w, h) = eamarl::plot::plot(&groups, &opts, &out)?;
            println!(
                "wrote {} ({w}x{h}, {} groups, {} runs)",
                out.display(),
                groups.len(),
                dirs.len()
            );
            Ok(())
        }
        Command::Sweep {
            file,
            runs,
            episodes,
            seeds,
            device,
            jobs,
            only,
            cell,
            list,
            emit,
            out,
            force,
            cpus_per_task,
            mem,
            time,
            partition,
            max_parallel,
            quiet,
        } => {
            use eamarl::sweep;
            let scale = sweep::Scale {
                runs,
                episodes,
                seeds,
                device,
            };
            let grid = sweep::Grid::load(&file, scale)?;
            let exe = std::env::current_exe().map_err(|e| Error::Io {
                path: "eamarl".into(),
                message: format!("cannot find this executable: {e}"),
            })?;
            if let Some(k) = cell {
                println!("{}", sweep::run_cell(&grid, k, !quiet)?);
                return Ok(());
            }
            if list {
                for (k, c) in grid.cells.iter().enumerate() {
                    let state = sweep::cell_state(&grid.dir(c), c)?;
                    println!("{k:>4}  {:<40} {state:?}", grid.dir(c).display());
                }
                return Ok(());
            }
            if let Some(kind) = emit {
                if let Some(path) = &out {
                    refuse_existing(path, force)?;
                }
                let text = match kind {
                    eamarl::cli::Emit::Slurm => {
                        let o = sweep::SlurmOptions {
                            cpus_per_task: cpus_per_task.unwrap_or(grid.threads_per_run),
                            mem,
                            time,
                            partition,
                            max_parallel,
                        };
                        // Slurm opens each task's output file before the task runs: its
                        // folder (eamarl's own) must exist already
                        let logs = grid.runs.join(".sweep-logs");
                        std::fs::create_dir_all(&logs).map_err(|e| Error::Io {
                            path: logs.display().to_string(),
                            message: e.to_string(),
                        })?;
                        sweep::emit_slurm(&grid, &exe, &o)
                    }
                    eamarl::cli::Emit::Parallel => sweep::emit_parallel(&grid, &exe),
                };
                match out {
                    Some(path) => {
                        std::fs::write(&path, text).map_err(|e| Error::Io {
                            path: path.display().to_string(),
                            message: e.to_string(),
                        })?;
                        println!("wrote {} ({} runs)", path.display(), grid.cells.len());
                    }
                    None => print!("{text}"),
                }
                return Ok(());
            }
            for d in &grid.devices {
                d.open()
                    .map_err(|e| Error::Usage(format!("{}: {e}", file.display())))?;
            }
            let jobs = jobs.unwrap_or_else(|| sweep::default_jobs(&grid));
            if jobs == 0 {
                return Err(Error::Usage("--jobs must be at least 1".into()));
            }
            let opts = sweep::SweepOptions {
                jobs,
                progress: !quiet,
                exe,
                only,
            };
            let outcome = sweep::sweep(&grid, &opts)?;
            println!(
                "{}: {} -> {}",
                file.display(),
                outcome.line(),
                grid.runs.display()
            );
            for (name, err) in &outcome.failed {
                println!("  failed {name}: {err}");
            }
            if !outcome.interrupted.is_empty() {
                return Err(Error::Interrupted(format!(
                    "sweep stopped with {} runs left; the same command resumes them",
                    outcome.interrupted.len()
                )));
            }
            if !outcome.failed.is_empty() {
                return Err(Error::Failed(format!(
                    "{} of {} runs failed (their logs: {})",
                    outcome.failed.len(),
                    grid.cells.len(),
                    grid.runs.join(".sweep-logs").display()
                )));
            }
            Ok(())
        }
        Command::Bench {
            config,
            device,
            threads,
            repeats,
            checkpoint,
            profile,
            quick,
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
            cfg.device.open().map_err(Error::Usage)?;
            if repeats == 0 {
                return Err(Error::Usage("--repeats must be at least 1".into()));
            }
            eamarl::limit_matmul_threads(cfg.threads);
            if checkpoint {
                let costs = eamarl::on_worker(cfg.threads, || {
                    [100_000, 1_000_000].map(|n| eamarl::bench::checkpoint_cost(&cfg, n, repeats))
                })?;
                print_report(json, &costs, || costs.iter().map(|c| c.line()).collect());
                return Ok(());
            }
            let label = config.display().to_string();
            if let Some(rounds) = profile {
                if rounds == 0 {
                    return Err(Error::Usage("--profile needs at least 1 round".into()));
                }
                let report = eamarl::on_worker(cfg.threads, || {
                    eamarl::bench::profile(&cfg, &label, rounds)
                })?
                .map_err(|d| Error::Diverged(format!("{}: {d}", config.display())))?;
                print_report(json, &report, || report.table());
                return Ok(());
            }
            let sizes = if quick {
                eamarl::bench::BenchSizes::quick(repeats)
            } else {
                eamarl::bench::BenchSizes {
                    repeats,
                    ..Default::default()
                }
            };
            let report =
                eamarl::on_worker(cfg.threads, || eamarl::bench::bench(&cfg, &label, &sizes))?
                    .map_err(|d| Error::Diverged(format!("{}: {d}", config.display())))?;
            print_report(json, &report, || report.table());
            Ok(())
        }
    }
}

/// Print `report` as pretty JSON (`--json`) or as its `table`.
fn print_report(json: bool, report: &impl serde::Serialize, table: impl FnOnce() -> String) {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(report).expect("reports serialise")
        );
    } else {
        print!("{}", table());
    }
}

/// An output file that exists is replaced only with `--force` (it may be the user's).
fn refuse_existing(path: &std::path::Path, force: bool) -> Result<(), Error> {
    if path.exists() && !force {
        return Err(Error::Usage(format!(
            "{}: exists; pass --force to replace it",
            path.display()
        )));
    }
    Ok(())
}

fn main() -> ExitCode {
    // `eamarl report … | head`: end quietly when the reader goes, like any Unix tool, rather
    // than panic on a write to a closed pipe
    // SAFETY: restores the default disposition of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    eamarl::device::keep_freed_buffers();
    // burn puts reloaded optimiser state on its default device, moving it to the parameters'
    // at the next step; with a GPU feature compiled in that default is the GPU, which may not
    // exist here. A CPU device always does.
    #[cfg(any(feature = "wgpu", feature = "cuda"))]
    if std::env::var_os("BURN_DEVICE").is_none() {
        // SAFETY: the first thing main does; no other thread exists yet.
        unsafe {
            std::env::set_var("BURN_DEVICE", "flex");
        }
    }
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
