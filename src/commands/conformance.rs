//! `eamarl conformance`: replay golden MPE traces and compare every number.

use crate::Error;
use crate::cli::ConformanceArgs;

pub fn run(a: ConformanceArgs) -> Result<(), Error> {
    let mut failed = 0;
    for f in &a.files {
        let report = crate::tools::conformance::check_file(f)?;
        println!("{}", report.line());
        failed += usize::from(!report.passed());
    }
    if failed > 0 {
        return Err(Error::Usage(format!(
            "{failed} of {} traces deviate beyond tolerance",
            a.files.len()
        )));
    }
    Ok(())
}
