//! # touchplan-report: the paper's figures and table from recordings
//!
//! From MCAP recordings made by `touchplan-record` (one per controller): Fig. 6 of Schuetz et
//! al. (the force on the tactile module over time, from `tactile/sample` `force`, the module's
//! estimate of eq. (3)), Fig. 7 (q_dot^T q_dot over time, from the measured joint velocities),
//! both as PNG and SVG, and `report.md` with one row of [`Metrics`] per controller.
//!
//! PNG text is drawn with an embedded DejaVu Sans through plotters' `ab_glyph` feature: no
//! system font library is needed.
//!
//! ```no_run
//! use touchplan_report::{Metrics, load_run, write_report};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let runs = vec![
//!     load_run("out/baseline.mcap", "baseline")?,
//!     load_run("out/feedback.mcap", "feedback")?,
//! ];
//! let m = Metrics::of(&runs[0], 2.0);
//! println!("peak force {:.1} N", m.peak_force);
//! let report = write_report(&runs, std::path::Path::new("out"))?;
//! print!("{}", report.table);
//! # Ok(()) }
//! ```
#![forbid(unsafe_code)]

pub mod metrics;
pub mod plot;
pub mod relax;
mod report;
pub mod run;

pub use metrics::Metrics;
pub use report::{
    DEFAULT_THRESHOLD_N, Report, ReportError, markdown_table, write_report, write_report_with,
};
pub use run::{LoadError, Run, Series, load_run};
