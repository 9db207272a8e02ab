//! [`ContactFilterConfig`]: the filter stage's parameters, their checks and the TOML loader.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{DesignError, DirectionError, DirectionFilter, FilterKind, FilterSpec};

/// Parameters of one [`crate::ContactFilter`]. Defaults are the paper's values (Sec. IV-E.4,
/// IV-E.5 and the experiments of Sec. V).
///
/// In a TOML file these are the keys of the `[filter]` table (see `config/filter/default.toml`);
/// a missing key takes its default, an unknown key is an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactFilterConfig {
    /// Low-pass prototype: `"butterworth"` (the paper's) or `"bessel"`.
    pub kind: FilterKind,
    /// Low-pass order, `1..=16`. Paper: 8.
    pub order: usize,
    /// Low-pass cutoff (Hz), `0 < cutoff_hz < sample_rate_hz / 2`. Paper: 10 Hz.
    pub cutoff_hz: f64,
    /// The rate the filter is stepped at (Hz). Paper: 1 kHz (the 1 ms control cycle).
    pub sample_rate_hz: f64,
    /// Largest rotation rate of the force direction (rad/s), `> 0`; `inf` disables the
    /// direction filter. The paper gives no value.
    ///
    /// Default `2*pi` rad/s (one turn per second, 6.3 mrad per 1 ms step): a 90 degree change
    /// of the contact normal then takes 250 ms, about the 2% settling time of the paper's
    /// low-pass (256 ms), so for a real change of contact the direction filter adds little lag
    /// on top of the low-pass; but a direction that swings because the filtered force passes
    /// near zero, or flips under dynamic loads on the cover during motion (what the paper
    /// filters it for), is held to that rate, and a 180 degree flip takes 0.5 s. It is also
    /// well above the planner's nullspace joint-rate limit of 2 rad/s (Sec. V), so the filter
    /// does not hide a direction change the manipulator could follow.
    pub omega_max_rad_s: f64,
    /// Force threshold `F_th` of eq. (35) (N), finite and `>= 0`. Paper: 2 N. The one `F_th`
    /// key of the pipeline: the planner uses the published `F_p` as given.
    pub threshold_n: f64,
    /// Whether eq. (35) is applied (if false, `F_p = F_sen`, and the planner uses `F_sen`).
    pub apply_threshold: bool,
}

impl Default for ContactFilterConfig {
    fn default() -> Self {
        Self {
            kind: FilterKind::Butterworth,
            order: 8,
            cutoff_hz: 10.0,
            sample_rate_hz: 1000.0,
            omega_max_rad_s: 2.0 * std::f64::consts::PI,
            threshold_n: 2.0,
            apply_threshold: true,
        }
    }
}

/// A parameter that failed [`ContactFilterConfig::validate`]: which key and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ValidationError {
    /// The key, as in the `[filter]` table (`order`, `cutoff_hz`, ...).
    pub key: &'static str,
    /// What is wrong, with the value found.
    pub reason: String,
}

/// Why a configuration file could not be used. The message names the file, the key
/// (`filter.<key>`) and the reason, e.g.
/// `config/filter/default.toml: filter.order: must be 1..=16, got 0`.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file as given.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not valid TOML, a wrong type, or an unknown key.
    #[error("{file}: {key}: {reason}")]
    Parse {
        /// The file as given.
        file: String,
        /// Where in the document (`filter.order`), or `(document)` for a syntax error.
        key: String,
        /// The parser's message, with the line.
        reason: String,
    },
    /// Well-formed but out of range.
    #[error("{file}: {key}: {reason}")]
    Invalid {
        /// The file as given.
        file: String,
        /// `filter.<key>`.
        key: String,
        /// What is wrong.
        reason: String,
    },
}

impl From<DesignError> for ValidationError {
    fn from(e: DesignError) -> Self {
        let key = e.parameter();
        let text = e.to_string();
        // DesignError's messages are "<parameter>: <reason>".
        let reason = text
            .strip_prefix(key)
            .and_then(|r| r.strip_prefix(": "))
            .unwrap_or(&text)
            .to_string();
        Self { key, reason }
    }
}

impl From<DirectionError> for ValidationError {
    fn from(e: DirectionError) -> Self {
        match e {
            DirectionError::OmegaMax { omega_max_rad_s } => Self {
                key: "omega_max_rad_s",
                reason: format!("must be > 0 (inf disables the limit), got {omega_max_rad_s}"),
            },
            DirectionError::SampleRate { sample_rate_hz } => Self {
                key: "sample_rate_hz",
                reason: format!("must be finite and > 0, got {sample_rate_hz}"),
            },
        }
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FilterFile {
    #[serde(default)]
    filter: ContactFilterConfig,
}

impl ContactFilterConfig {
    /// The low-pass part as a [`FilterSpec`].
    pub fn spec(&self) -> FilterSpec {
        FilterSpec::new(self.kind, self.order, self.cutoff_hz, self.sample_rate_hz)
    }

    /// Checks every parameter (including that the low-pass can be designed).
    ///
    /// ```
    /// use touchplan_filter::ContactFilterConfig;
    ///
    /// let bad = ContactFilterConfig { order: 0, ..Default::default() };
    /// assert_eq!(bad.validate().expect_err("invalid input must be refused").to_string(), "order: must be 1..=16, got 0");
    /// ```
    pub fn validate(&self) -> Result<(), ValidationError> {
        let spec = self.spec();
        spec.design().map_err(ValidationError::from)?;
        DirectionFilter::new(self.omega_max_rad_s, self.sample_rate_hz)
            .map_err(ValidationError::from)?;
        if !(self.threshold_n.is_finite() && self.threshold_n >= 0.0) {
            return Err(ValidationError {
                key: "threshold_n",
                reason: format!("must be finite and >= 0, got {}", self.threshold_n),
            });
        }
        Ok(())
    }

    /// Parses the `[filter]` table of a TOML document and validates it; `origin` names the
    /// document in errors (a file name).
    ///
    /// ```
    /// use touchplan_filter::ContactFilterConfig;
    ///
    /// let c = ContactFilterConfig::from_toml_str("[filter]\norder = 4\n", "inline")?;
    /// assert_eq!(c.order, 4);
    /// assert_eq!(c.cutoff_hz, 10.0);
    /// let e = ContactFilterConfig::from_toml_str("[filter]\ncutoff_hz = 600.0\n", "f.toml")
    ///     .expect_err("invalid input must be refused");
    /// assert!(e.to_string().starts_with("f.toml: filter.cutoff_hz: must be finite"));
    /// # Ok::<(), touchplan_filter::ConfigError>(())
    /// ```
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let parse_error = |key: String, e: toml::de::Error| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            let message = e.message().trim_end().to_string();
            ConfigError::Parse {
                file: origin.to_string(),
                key,
                reason: match line {
                    Some(l) => format!("{message} (line {l})"),
                    None => message,
                },
            }
        };
        let de = toml::Deserializer::parse(text)
            .map_err(|e| parse_error("(document)".to_string(), e))?;
        let file: FilterFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let key = if path == "." {
                "(document)".to_string()
            } else {
                path
            };
            parse_error(key, e.into_inner())
        })?;
        file.filter.validate().map_err(|e| ConfigError::Invalid {
            file: origin.to_string(),
            key: format!("filter.{}", e.key),
            reason: e.reason,
        })?;
        Ok(file.filter)
    }

    /// Reads, parses and validates a TOML file (see [`ContactFilterConfig::from_toml_str`]).
    pub fn from_toml_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: file.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        ContactFilterConfig::from_toml_str(text, "config/filter/default.toml")
            .expect_err("invalid input must be refused")
            .to_string()
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = ContactFilterConfig::default();
        assert_eq!(c.kind, FilterKind::Butterworth);
        assert_eq!(c.order, 8);
        assert_eq!(c.cutoff_hz, 10.0);
        assert_eq!(c.sample_rate_hz, 1000.0);
        assert_eq!(c.threshold_n, 2.0);
        assert!(c.apply_threshold);
        c.validate().expect("defaults are valid");
        assert_eq!(
            ContactFilterConfig::from_toml_str("", "empty").expect("empty file is all defaults"),
            c
        );
    }

    #[test]
    fn errors_name_file_key_and_reason() {
        assert_eq!(
            err("[filter]\norder = 0\n"),
            "config/filter/default.toml: filter.order: must be 1..=16, got 0"
        );
        assert_eq!(
            err("[filter]\norder = 17\n"),
            "config/filter/default.toml: filter.order: must be 1..=16, got 17"
        );
        assert!(
            err("[filter]\ncutoff_hz = 0.0\n")
                .starts_with("config/filter/default.toml: filter.cutoff_hz: must be finite")
        );
        assert!(
            err("[filter]\nsample_rate_hz = -5.0\n")
                .starts_with("config/filter/default.toml: filter.sample_rate_hz: must be")
        );
        assert!(
            err("[filter]\nomega_max_rad_s = 0.0\n")
                .starts_with("config/filter/default.toml: filter.omega_max_rad_s: must be > 0")
        );
        assert!(
            err("[filter]\nthreshold_n = -1.0\n")
                .starts_with("config/filter/default.toml: filter.threshold_n: must be finite")
        );
        assert!(
            err("[filter]\nthreshold_n = nan\n")
                .starts_with("config/filter/default.toml: filter.threshold_n: must be finite")
        );
        let e = err("[filter]\norder = \"eight\"\n");
        assert!(
            e.starts_with("config/filter/default.toml: filter.order: invalid type"),
            "{e}"
        );
        assert!(e.ends_with("(line 2)"), "{e}");
        let e = err("[filter]\nkind = \"chebyshev\"\n");
        assert!(
            e.starts_with("config/filter/default.toml: filter.kind: unknown variant"),
            "{e}"
        );
        let e = err("[filter]\nordr = 8\n");
        assert!(e.contains("unknown field `ordr`"), "{e}");
        assert!(e.starts_with("config/filter/default.toml: filter"), "{e}");
        let e = err("[filtre]\norder = 8\n");
        assert!(e.contains("unknown field `filtre`"), "{e}");
        let e = err("[filter\n");
        assert!(
            e.starts_with("config/filter/default.toml: (document): "),
            "{e}"
        );
    }

    #[test]
    fn missing_file_is_named() {
        let e = ContactFilterConfig::from_toml_file("/nonexistent/filter.toml")
            .expect_err("invalid input must be refused");
        assert!(
            e.to_string()
                .starts_with("/nonexistent/filter.toml: cannot read")
        );
    }

    #[test]
    fn infinite_omega_disables_the_direction_limit() {
        let c = ContactFilterConfig::from_toml_str("[filter]\nomega_max_rad_s = inf\n", "x")
            .expect("inf is allowed");
        assert!(c.omega_max_rad_s.is_infinite());
    }
}
