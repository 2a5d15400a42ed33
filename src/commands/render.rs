//! `eamarl render`: evaluation episodes drawn as an animated GIF and/or PNG frames.

use super::refuse_existing;
use crate::Error;
use crate::cli::RenderArgs;

pub fn run(a: RenderArgs) -> Result<(), Error> {
    let run = a.who.resolve()?;
    if let Some(gif) = &a.out {
        refuse_existing(gif, a.force)?;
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
    if let Some(dir) = &a.frames {
        let used = std::fs::read_dir(dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(false);
        if used && !a.force {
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
    let opts = crate::tools::render::RenderOptions {
        episodes: a.who.episodes(a.episodes),
        gif: a.out.clone(),
        frames: a.frames.clone(),
        size: a.size,
        delay_ms: a.delay_ms,
    };
    crate::limit_matmul_threads(1);
    let r = crate::on_worker(1, || {
        crate::tools::render::render(&run, a.who.run.as_deref(), &opts)
    })??;
    for (what, p) in [("animation", &a.out), ("frames", &a.frames)] {
        if let Some(p) = p {
            println!(
                "wrote {what} {} ({} frames, {s}x{s})",
                p.display(),
                r.frames,
                s = a.size
            );
        }
    }
    print!("{}", r.report.table());
    Ok(())
}
