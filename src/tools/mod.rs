//! The library side of the tools around training: conformance against golden traces, eval and
//! render, report and plot, sweep, bench.
pub mod bench;
pub mod conformance;
pub mod eval;
pub mod plot;
pub mod render;
pub mod report;
pub mod sweep;
