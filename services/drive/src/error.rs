//! Errors of loading a drive table (or any configuration file that uses the same shape): each
//! names the file, and where it can, the key.

use std::path::{Path, PathBuf};

/// Errors of loading a configuration: each names the file, and where it can, the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema (unknown key, wrong type).
    #[error("{file}: {reason}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// toml's message (it names the key and the line).
        reason: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: key `{key}`: {reason}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// The key (dotted path, `drive[3].sign`).
        key: String,
        /// Why it is refused.
        reason: String,
    },
}

/// A [`ConfigError::Invalid`].
pub fn invalid(file: &Path, key: impl Into<String>, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        key: key.into(),
        reason: reason.into(),
    }
}

/// Reads a file; the error names it.
pub fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        file: path.to_path_buf(),
        source,
    })
}

/// Parses TOML text into `T`; the error names the file (toml names the key and line).
pub fn parse<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        file: path.to_path_buf(),
        reason: e.to_string().trim_end().to_string(),
    })
}
