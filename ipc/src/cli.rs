//! The command-line conventions every touchplan binary shares, and its logging set-up.
//!
//! ```no_run
//! use clap::Parser;
//! #[derive(Parser)]
//! struct Args {
//!     #[command(flatten)]
//!     common: touchplan_ipc::cli::CommonArgs,
//! }
//! let args = Args::parse();
//! args.common.init_logging("filter");
//! ```

use std::path::PathBuf;

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Default)]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Human,
    /// One JSON object per line.
    Json,
}

/// `--config`, `--namespace`, `--log-format`, `--log-level`: the same on every binary.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Configuration file (TOML) of this program.
    #[arg(long, env = "TOUCHPLAN_CONFIG", global = true)]
    pub config: Option<PathBuf>,
    /// Namespace of every service name (two robots or experiments can share a host).
    #[arg(long, env = "TOUCHPLAN_NAMESPACE", default_value = crate::Namespace::DEFAULT, global = true)]
    pub namespace: String,
    /// Log format.
    #[arg(long, env = "TOUCHPLAN_LOG_FORMAT", value_enum, default_value_t = LogFormat::Human, global = true)]
    pub log_format: LogFormat,
    /// Log level or filter (`info`, `debug`, `touchplan_planner=trace,info`).
    #[arg(long, env = "TOUCHPLAN_LOG", default_value = "info", global = true)]
    pub log_level: String,
}

impl CommonArgs {
    /// The validated namespace.
    pub fn namespace(&self) -> Result<crate::Namespace, crate::ServiceError> {
        crate::Namespace::new(&self.namespace)
    }

    /// Sets up tracing to stderr in the chosen format. Logs carry the stage name.
    pub fn init_logging(&self, stage: &str) {
        init_logging(self.log_format, &self.log_level, stage);
    }
}

/// Sets up tracing to stderr (human or JSON). Safe to call once per process.
pub fn init_logging(format: LogFormat, level: &str, stage: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_new(level).unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let result = match format {
        LogFormat::Human => builder.with_target(false).try_init(),
        LogFormat::Json => builder.json().with_current_span(false).try_init(),
    };
    if result.is_ok() {
        tracing::debug!(stage, "logging ready");
    }
    // iceoryx2 logs through its own logger: keep it to warnings and above.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}
