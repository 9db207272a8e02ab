//! The command-line conventions every touchplan binary shares, and its logging set-up.
//!
//! ```no_run
//! use clap::Parser;
//! #[derive(Parser)]
//! struct Args {
//!     #[command(flatten)]
//!     common: touchplan_runtime::cli::CommonArgs,
//! }
//! let args = Args::parse();
//! args.common.init_logging("filter");
//! ```
//!
//! Logs go to stderr. Human lines are coloured only when stderr is a terminal and `NO_COLOR`
//! is unset or empty ([`color_wanted`]; `TOUCHPLAN_LOG_COLOR=always|never` overrides the
//! terminal test, which is how the supervisor keeps a stage's colours through its pipe when its
//! own stderr is a terminal). JSON lines carry the stage's name as a top-level `stage` field
//! (the supervisor's `TOUCHPLAN_STAGE`, else the program's own name), and
//! [`json_with_stage`] / [`json_wrap`] let the supervisor forward a stage's output as JSON
//! lines whatever the stage printed.
//!
//! A binary's *default* configuration file `config/...` is found with [`default_config`]
//! (`TOUCHPLAN_CONFIG_DIR`, the current directory, beside the executable: [`config_dir`]), so
//! that a stage or tool started from another directory still finds it; a path given on the
//! command line stays relative to the current directory.

use std::borrow::Cow;
use std::io::IsTerminal;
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
    #[arg(long, env = "TOUCHPLAN_NAMESPACE", default_value = touchplan_ipc::Namespace::DEFAULT, global = true)]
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
    pub fn namespace(&self) -> Result<touchplan_ipc::Namespace, touchplan_ipc::ServiceError> {
        touchplan_ipc::Namespace::new(&self.namespace)
    }

    /// Sets up tracing to stderr in the chosen format. Logs carry the stage name.
    pub fn init_logging(&self, stage: &str) {
        init_logging(self.log_format, &self.log_level, stage);
    }
}

/// The environment variable that overrides the terminal test of [`color_wanted`]: `always` or
/// `never` (anything else: decide by the terminal).
pub const COLOR_ENV: &str = "TOUCHPLAN_LOG_COLOR";

/// The environment variable through which the supervisor tells a stage its launch-file name.
pub const STAGE_ENV: &str = "TOUCHPLAN_STAGE";

/// Whether output to `stream` may carry ANSI colours: never when `NO_COLOR` is set to anything
/// non-empty (<https://no-color.org>), else as [`COLOR_ENV`] says, else only when `stream` is a
/// terminal (not a pipe, not a file).
pub fn color_wanted(stream: &impl IsTerminal) -> bool {
    color_decision(
        std::env::var_os("NO_COLOR").as_deref(),
        std::env::var_os(COLOR_ENV).as_deref(),
        stream.is_terminal(),
    )
}

fn color_decision(
    no_color: Option<&std::ffi::OsStr>,
    choice: Option<&std::ffi::OsStr>,
    terminal: bool,
) -> bool {
    if no_color.is_some_and(|v| !v.is_empty()) {
        return false;
    }
    match choice.and_then(|c| c.to_str()) {
        Some("always") => true,
        Some("never") => false,
        _ => terminal,
    }
}

/// The stage name logs carry: the supervisor's [`STAGE_ENV`] if set, else `own`.
fn stage_name(own: &str) -> String {
    std::env::var(STAGE_ENV)
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| own.to_string())
}

/// The environment variable naming the directory of touchplan's configuration files (the
/// repository's or installation's `config/`).
pub const CONFIG_DIR_ENV: &str = "TOUCHPLAN_CONFIG_DIR";

/// Where the *default* `config/...` files of the binaries are, when they are not relative to
/// the current directory. In order:
///
/// 1. `$TOUCHPLAN_CONFIG_DIR`, if set and not empty;
/// 2. none (`None`: the defaults stay relative) when the current directory has a `config/`
///    directory: the repository root, or an installation's working directory (as before);
/// 3. beside the executable: `<exe dir>/config` (a flat installation such as `/opt/touchplan`),
///    `<exe dir>/../../config` (a build's `target/<profile>/`), `<exe dir>/../share/touchplan/config`
///    (an installation prefix), the first that is a directory;
/// 4. none.
///
/// Paths given on the command line are never changed: a relative one stays relative to the
/// current directory.
pub fn config_dir() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok();
    find_config_dir(
        std::env::var_os(CONFIG_DIR_ENV).as_deref(),
        std::path::Path::new("config").is_dir(),
        exe.as_deref(),
        |p| p.is_dir(),
    )
}

fn find_config_dir(
    env: Option<&std::ffi::OsStr>,
    cwd_has_config: bool,
    exe: Option<&std::path::Path>,
    is_dir: impl Fn(&std::path::Path) -> bool,
) -> Option<PathBuf> {
    if let Some(dir) = env.filter(|d| !d.is_empty()) {
        return Some(PathBuf::from(dir));
    }
    if cwd_has_config {
        return None;
    }
    let dir = exe?.parent()?;
    [
        dir.join("config"),
        dir.join("../../config"),
        dir.join("../share/touchplan/config"),
    ]
    .into_iter()
    .find(|c| is_dir(c))
}

/// A binary's default file `config/<rest>`: under [`config_dir`] when there is one, else the
/// relative path itself (relative to the current directory). For `default_value_os_t` of clap
/// and for the `--config` a stage falls back to.
pub fn default_config(path: &str) -> PathBuf {
    resolve_default(path, config_dir().as_deref())
}

fn resolve_default(path: &str, dir: Option<&std::path::Path>) -> PathBuf {
    match (path.strip_prefix("config/"), dir) {
        (Some(rest), Some(dir)) => dir.join(rest),
        _ => PathBuf::from(path),
    }
}

/// The directory the paths inside the shipped configuration files are relative to (they are
/// written `config/robot/crops9.urdf`): the one above [`config_dir`], else `.`.
pub fn config_base() -> PathBuf {
    config_dir()
        .and_then(|d| d.parent().map(std::path::Path::to_path_buf))
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Sets up tracing to stderr (human or JSON). Safe to call once per process.
pub fn init_logging(format: LogFormat, level: &str, stage: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_new(level).unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let result = match format {
        LogFormat::Human => builder
            .with_target(false)
            .with_ansi(color_wanted(&std::io::stderr()))
            .try_init(),
        LogFormat::Json => builder
            .json()
            .with_ansi(false)
            .event_format(StageJson {
                inner: tracing_subscriber::fmt::format()
                    .json()
                    .with_current_span(false),
                stage: stage_name(stage),
            })
            .try_init(),
    };
    if result.is_ok() {
        tracing::debug!(stage, "logging ready");
    }
    // iceoryx2's own lines (warnings and above) go through tracing, in the stage's format (a
    // raw line in a JSON log would break it), target `iceoryx2`, its origin as a field.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    iceoryx2::prelude::set_logger(&IOX_TO_TRACING);
}

/// iceoryx2's logger, forwarding to tracing.
struct IoxToTracing;

static IOX_TO_TRACING: IoxToTracing = IoxToTracing;

impl iceoryx2_log::Log for IoxToTracing {
    fn log(
        &self,
        level: iceoryx2_log::LogLevel,
        origin: std::fmt::Arguments,
        message: std::fmt::Arguments,
    ) {
        use iceoryx2_log::LogLevel as L;
        match level {
            L::Trace | L::Debug => {
                tracing::debug!(target: "iceoryx2", origin = %origin, "{message}")
            }
            L::Info => tracing::info!(target: "iceoryx2", origin = %origin, "{message}"),
            L::Warn => tracing::warn!(target: "iceoryx2", origin = %origin, "{message}"),
            L::Error | L::Fatal => {
                tracing::error!(target: "iceoryx2", origin = %origin, "{message}")
            }
        }
    }
}

/// tracing-subscriber's JSON lines with a top-level `stage` field.
struct StageJson {
    inner: tracing_subscriber::fmt::format::Format<tracing_subscriber::fmt::format::Json>,
    stage: String,
}

impl<S, N> tracing_subscriber::fmt::FormatEvent<S, N> for StageJson
where
    S: tracing::Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
    N: for<'w> tracing_subscriber::fmt::FormatFields<'w> + 'static,
{
    fn format_event(
        &self,
        ctx: &tracing_subscriber::fmt::FmtContext<'_, S, N>,
        mut writer: tracing_subscriber::fmt::format::Writer<'_>,
        event: &tracing::Event<'_>,
    ) -> std::fmt::Result {
        let mut line = String::new();
        self.inner.format_event(
            ctx,
            tracing_subscriber::fmt::format::Writer::new(&mut line),
            event,
        )?;
        let body = line.trim_end_matches('\n');
        writer.write_str(&json_with_stage(body, &self.stage).unwrap_or(Cow::Borrowed(body)))?;
        writer.write_char('\n')
    }
}

/// For a `main` that ends with an error: in JSON format, logs it as one JSON line (level ERROR,
/// the whole chain in `error`) and returns true, and the caller exits 1 instead of letting Rust
/// print `Error: ...` as text; in human format it does nothing and returns false.
pub fn log_final_error(format: LogFormat, e: &anyhow::Error) -> bool {
    if format != LogFormat::Json {
        return false;
    }
    tracing::error!(error = %format!("{e:#}"), "exiting with an error");
    true
}

/// `line` as a JSON object with a top-level `stage` field: unchanged if it has one, with
/// `"stage":<stage>` inserted first if not; `None` if `line` is not a JSON object (e.g. a panic
/// message: see [`json_wrap`]). The other keys keep their order.
pub fn json_with_stage<'a>(line: &'a str, stage: &str) -> Option<Cow<'a, str>> {
    let line = line.trim();
    let serde_json::Value::Object(map) = serde_json::from_str::<serde_json::Value>(line).ok()?
    else {
        return None;
    };
    if map.contains_key("stage") {
        return Some(Cow::Borrowed(line));
    }
    let name = serde_json::Value::String(stage.to_string()).to_string();
    let rest = line[1..].trim_start();
    let sep = if map.is_empty() { "" } else { "," };
    Some(Cow::Owned(format!("{{\"stage\":{name}{sep}{rest}")))
}

/// A line that is not JSON (a panic message, a foreign program's text) as one JSON object in
/// the shape of tracing's: `{"timestamp":..,"stage":..,"stream":..,"fields":{"message":..}}`
/// (no `level`: it is not known). ANSI escape sequences are removed from the text.
pub fn json_wrap(stage: &str, stream: &str, text: &str) -> String {
    use tracing_subscriber::fmt::time::FormatTime;
    let mut timestamp = String::new();
    let _ = tracing_subscriber::fmt::time::SystemTime.format_time(
        &mut tracing_subscriber::fmt::format::Writer::new(&mut timestamp),
    );
    serde_json::json!({
        "timestamp": timestamp,
        "stage": stage,
        "stream": stream,
        "fields": { "message": strip_ansi(text.trim_end()) },
    })
    .to_string()
}

/// `text` without ANSI escape sequences (CSI `ESC [ ... final`, OSC `ESC ] ... BEL|ESC \`, and
/// two-byte `ESC x`).
pub fn strip_ansi(text: &str) -> Cow<'_, str> {
    if !text.contains('\x1b') {
        return Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        if c != '\x1b' {
            out.push(c);
            continue;
        }
        match chars.next() {
            // CSI: parameters and intermediates, then one final byte in 0x40..=0x7e.
            Some('[') => {
                for c in chars.by_ref() {
                    if ('\x40'..='\x7e').contains(&c) {
                        break;
                    }
                }
            }
            // OSC: until BEL or ST (ESC \).
            Some(']') => {
                while let Some(c) = chars.next() {
                    if c == '\x07' {
                        break;
                    }
                    if c == '\x1b' && chars.peek() == Some(&'\\') {
                        chars.next();
                        break;
                    }
                }
            }
            _ => {}
        }
    }
    Cow::Owned(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::OsStr;

    #[test]
    fn colour_only_on_a_terminal_and_never_with_no_color() {
        let yes = Some(OsStr::new("1"));
        assert!(color_decision(None, None, true));
        assert!(!color_decision(None, None, false));
        assert!(!color_decision(yes, None, true), "NO_COLOR=1");
        assert!(
            color_decision(Some(OsStr::new("")), None, true),
            "an empty NO_COLOR is unset"
        );
        assert!(color_decision(None, Some(OsStr::new("always")), false));
        assert!(!color_decision(None, Some(OsStr::new("never")), true));
        assert!(color_decision(None, Some(OsStr::new("auto")), true));
        assert!(
            !color_decision(yes, Some(OsStr::new("always")), true),
            "NO_COLOR wins"
        );
    }

    #[test]
    fn default_configs_come_from_the_env_the_cwd_or_beside_the_executable() {
        use std::path::Path;
        let exe = Path::new("/repo/target/release/touchplan-planner");
        let dirs =
            |set: &'static [&'static str]| move |p: &Path| set.iter().any(|d| Path::new(d) == p);
        // The variable wins, even over a config/ in the current directory.
        assert_eq!(
            find_config_dir(
                Some(OsStr::new("/etc/tp/config")),
                true,
                Some(exe),
                dirs(&[])
            ),
            Some(PathBuf::from("/etc/tp/config"))
        );
        // A config/ in the current directory: defaults stay relative (as before).
        assert_eq!(
            find_config_dir(
                Some(OsStr::new("")),
                true,
                Some(exe),
                dirs(&["/repo/target/release/../../config"])
            ),
            None
        );
        // Elsewhere: the build's repository, a flat installation, a prefix; else nothing.
        assert_eq!(
            find_config_dir(
                None,
                false,
                Some(exe),
                dirs(&["/repo/target/release/../../config"])
            ),
            Some(PathBuf::from("/repo/target/release/../../config"))
        );
        let flat = Path::new("/opt/touchplan/touchplan");
        assert_eq!(
            find_config_dir(
                None,
                false,
                Some(flat),
                dirs(&["/opt/touchplan/config", "/opt/touchplan/../../config"])
            ),
            Some(PathBuf::from("/opt/touchplan/config"))
        );
        let prefix = Path::new("/usr/local/bin/touchplan");
        assert_eq!(
            find_config_dir(
                None,
                false,
                Some(prefix),
                dirs(&["/usr/local/bin/../share/touchplan/config"])
            ),
            Some(PathBuf::from("/usr/local/bin/../share/touchplan/config"))
        );
        assert_eq!(find_config_dir(None, false, Some(exe), dirs(&[])), None);
        assert_eq!(find_config_dir(None, false, None, dirs(&["config"])), None);
    }

    #[test]
    fn only_a_default_under_config_is_moved() {
        use std::path::Path;
        let dir = Some(Path::new("/repo/config"));
        assert_eq!(
            resolve_default("config/robot/crops9.urdf", dir),
            PathBuf::from("/repo/config/robot/crops9.urdf")
        );
        assert_eq!(
            resolve_default("config/robot/crops9.urdf", None),
            PathBuf::from("config/robot/crops9.urdf")
        );
        assert_eq!(
            resolve_default("other/x.toml", dir),
            PathBuf::from("other/x.toml")
        );
        assert_eq!(
            resolve_default("/abs/config/x", dir),
            PathBuf::from("/abs/config/x")
        );
    }

    #[test]
    fn a_json_line_gets_the_stage_field_first_and_keeps_its_keys() {
        let line = r#"{"timestamp":"t","level":"INFO","fields":{"message":"hi"},"target":"x"}"#;
        let out = json_with_stage(line, "sim").expect("a JSON object");
        assert!(
            out.starts_with(r#"{"stage":"sim","timestamp":"t""#),
            "{out}"
        );
        let v: serde_json::Value = serde_json::from_str(&out).expect("valid JSON");
        assert_eq!(v["stage"], "sim");
        assert_eq!(v["fields"]["message"], "hi");
        assert_eq!(v["level"], "INFO");
        assert_eq!(v.as_object().map(|m| m.len()), Some(5));
        // One that has a stage keeps it; an empty object gets one; odd names are escaped.
        let has = r#"{"stage":"planner","x":1}"#;
        assert_eq!(json_with_stage(has, "sim").as_deref(), Some(has));
        assert_eq!(
            json_with_stage(" {} ", "a\"b").as_deref(),
            Some(r#"{"stage":"a\"b"}"#)
        );
    }

    #[test]
    fn non_json_lines_are_not_taken_for_json() {
        for line in [
            "thread 'main' panicked at src/main.rs:3:5:",
            "{not json",
            "[1,2]",
            "\"text\"",
            "",
            "{\"a\":1} trailing",
        ] {
            assert!(json_with_stage(line, "sim").is_none(), "{line:?}");
        }
    }

    #[test]
    fn a_wrapped_line_is_one_json_object_with_stage_stream_and_text() {
        let w = json_wrap(
            "filter",
            "stderr",
            "thread 'main' panicked at \x1b[1mx\x1b[0m\n",
        );
        assert!(!w.contains('\n') && !w.contains('\x1b'), "{w}");
        let v: serde_json::Value = serde_json::from_str(&w).expect("valid JSON");
        assert_eq!(v["stage"], "filter");
        assert_eq!(v["stream"], "stderr");
        assert_eq!(v["fields"]["message"], "thread 'main' panicked at x");
        let ts = v["timestamp"].as_str().expect("timestamp");
        assert!(ts.len() >= 20 && ts.contains('T'), "{ts}");
    }

    #[test]
    fn ansi_sequences_are_stripped() {
        assert_eq!(
            strip_ansi("\x1b[2m2026-01-01\x1b[0m \x1b[32m INFO\x1b[0m ready"),
            "2026-01-01  INFO ready"
        );
        assert_eq!(strip_ansi("plain"), "plain");
        assert!(matches!(strip_ansi("plain"), Cow::Borrowed(_)));
        assert_eq!(
            strip_ansi("a\x1b]8;;http://x\x07link\x1b]8;;\x1b\\b"),
            "alinkb"
        );
        assert_eq!(strip_ansi("a\x1b(Bb\x1b"), "aBb");
        assert_eq!(strip_ansi("\x1b[38;5;196mred"), "red");
    }
}
