//! The Zenoh configuration of the bridge: a Zenoh configuration file if one is named (access
//! control, TLS, anything Zenoh has), then the bridge's own keys on top: mode, listen and
//! connect endpoints, multicast scouting. The defaults keep everything on 127.0.0.1.

use crate::config::ZenohConfig;

/// Why the Zenoh configuration cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SessionConfigError {
    /// The Zenoh configuration file could not be read or is not valid.
    #[error("zenoh.config: {file}: {reason}")]
    File {
        /// The file.
        file: String,
        /// Zenoh's error.
        reason: String,
    },
    /// Zenoh refused one of the bridge's keys.
    #[error("zenoh.{key}: {reason}")]
    Key {
        /// The bridge's key.
        key: &'static str,
        /// Zenoh's error.
        reason: String,
    },
}

/// The Zenoh configuration for `c`.
pub fn zenoh_config(c: &ZenohConfig) -> Result<zenoh::Config, SessionConfigError> {
    let mut cfg = match &c.config {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| SessionConfigError::File {
            file: path.display().to_string(),
            reason: e.to_string(),
        })?,
        None => zenoh::Config::default(),
    };
    let set = |cfg: &mut zenoh::Config, key: &'static str, zkey: &str, v: serde_json::Value| {
        cfg.insert_json5(zkey, &v.to_string())
            .map_err(|e| SessionConfigError::Key {
                key,
                reason: e.to_string(),
            })
    };
    set(&mut cfg, "mode", "mode", c.mode.clone().into())?;
    set(
        &mut cfg,
        "listen",
        "listen/endpoints",
        c.listen.clone().into(),
    )?;
    set(
        &mut cfg,
        "connect",
        "connect/endpoints",
        c.connect.clone().into(),
    )?;
    set(
        &mut cfg,
        "multicast_scouting",
        "scouting/multicast/enabled",
        c.multicast_scouting.into(),
    )?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_stay_on_localhost() {
        let cfg = zenoh_config(&ZenohConfig::default()).expect("valid");
        assert_eq!(
            cfg.get_json("listen/endpoints").expect("key"),
            r#"["tcp/127.0.0.1:7448"]"#
        );
        assert_eq!(cfg.get_json("connect/endpoints").expect("key"), "[]");
        assert_eq!(
            cfg.get_json("scouting/multicast/enabled").expect("key"),
            "false"
        );
    }

    #[test]
    fn the_shipped_zenoh_files_load() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/bridge");
        for f in ["zenoh-acl.json5", "zenoh-tls.json5"] {
            let c = ZenohConfig {
                config: Some(format!("{dir}/{f}").into()),
                ..Default::default()
            };
            zenoh_config(&c).unwrap_or_else(|e| panic!("{f}: {e}"));
        }
    }

    #[test]
    fn a_broken_zenoh_file_names_itself() {
        let dir = std::env::temp_dir().join(format!("tp-bridge-zcfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let f = dir.join("bad.json5");
        std::fs::write(&f, "{ mode: 3 }").expect("write");
        let c = ZenohConfig {
            config: Some(f.clone()),
            ..Default::default()
        };
        let e = zenoh_config(&c).expect_err("bad").to_string();
        assert!(e.contains("bad.json5"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }
}
