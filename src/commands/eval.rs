//! `eamarl eval`: a run's checkpoint (or a baseline policy) on evaluation episodes.

use super::print_report;
use crate::Error;
use crate::cli::EvalArgs;

pub fn run(a: EvalArgs) -> Result<(), Error> {
    if let Some(dir) = a.who.run.as_deref().filter(|d| super::python_env_run(d)) {
        if a.who.policy != crate::tools::eval::Policy::Trained || a.who.device.is_some() {
            return Err(Error::Usage(format!(
                "{}: a run on a Python env is evaluated with its trained policy on its own device",
                dir.display()
            )));
        }
        let mut args = vec![
            "eval".to_string(),
            dir.display().to_string(),
            "--checkpoint".into(),
            a.who.checkpoint.clone(),
            "--episodes".into(),
            a.episodes.to_string(),
            "--seed".into(),
            a.who.seed.to_string(),
        ];
        args.extend(a.who.greedy.then(|| "--greedy".to_string()));
        args.extend(a.json.then(|| "--json".to_string()));
        args.extend(super::consent_args(dir, &a.consent)?);
        return super::delegate_to_python(&args);
    }
    let run = a.who.resolve()?;
    crate::limit_matmul_threads(a.threads);
    let report = crate::on_worker(a.threads, || {
        crate::tools::eval::eval(&run, a.who.run.as_deref(), &a.who.episodes(a.episodes))
    })??;
    print_report(a.json, &report, || report.table());
    Ok(())
}
