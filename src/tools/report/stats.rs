//! The statistics of a report: the final window of a run, the 95% interval over seeds, the
//! moving average of a curve.

use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::rng::Pcg64;
use crate::run::metrics::{mean_sample_std, quantile};

/// The final window of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window {
    /// The last fraction of the run's episodes (the paper: the last 20,000 of 80,000 = 0.25).
    Fraction(f64),
    /// The last N episodes.
    Episodes(usize),
}

impl Window {
    pub fn episodes(&self, end: f64) -> f64 {
        match *self {
            Window::Fraction(f) => f * end,
            Window::Episodes(n) => n as f64,
        }
    }

    pub fn describe(&self) -> String {
        match *self {
            Window::Fraction(f) => format!("the last {:.0}% of each run's episodes", f * 100.0),
            Window::Episodes(n) => format!("the last {n} episodes of each run"),
        }
    }
}

/// How the 95% interval over seeds is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CiMethod {
    /// mean ± t(0.975, n − 1) · s / √n.
    T,
    /// Percentile bootstrap of the mean over seeds (10,000 resamples, seeded).
    Bootstrap,
}

/// The 95% confidence interval of the mean of `v` (None with fewer than 2 values).
pub fn ci95(v: &[f64], method: CiMethod, rng: &mut Pcg64) -> Option<(f64, f64)> {
    if v.len() < 2 {
        return None;
    }
    let (m, s) = mean_sample_std(v);
    match method {
        CiMethod::T => {
            let t = StudentsT::new(0.0, 1.0, (v.len() - 1) as f64)
                .expect("n − 1 ≥ 1 degrees of freedom")
                .inverse_cdf(0.975);
            let h = t * s / (v.len() as f64).sqrt();
            Some((m - h, m + h))
        }
        CiMethod::Bootstrap => {
            const B: usize = 10_000;
            let n = v.len();
            let means: Vec<f64> = (0..B)
                .map(|_| (0..n).map(|_| v[rng.below(n as u64) as usize]).sum::<f64>() / n as f64)
                .collect();
            // numpy's default percentile rule at both ends (linear between order statistics)
            Some((quantile(&means, 0.025), quantile(&means, 0.975)))
        }
    }
}

/// Trailing moving average of `y` (at episodes `x`) over `w` episodes.
pub fn smooth(x: &[f64], y: &[f64], w: usize) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let v: Vec<f64> = (0..=i)
                .filter(|&j| x[j] > x[i] - w.max(1) as f64)
                .map(|j| y[j])
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        })
        .collect()
}
