use std::process::ExitCode;

use clap::Parser;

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
    let cli = match eamarl::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if e.use_stderr() => {
            // one line, like every other error: clap's text without its usage footer
            eprintln!("{}", eamarl::cli::one_line(&e.to_string()));
            return ExitCode::from(2);
        }
        Err(e) => e.exit(), // --help, --version
    };
    match eamarl::commands::run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !matches!(e, eamarl::Error::Exited(_)) {
                eprintln!("error: {e}");
            }
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
