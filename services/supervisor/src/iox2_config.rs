//! `touchplan iox2-config [PATH] [--force]`: writes the iceoryx2 configuration file with
//! touchplan's root path and prefix ([`touchplan_ipc::IoxSettings::from_env`]: the current
//! `TOUCHPLAN_IOX2_ROOT` / `TOUCHPLAN_IOX2_PREFIX` or their defaults), so that iceoryx2's own
//! tools (`iox2 service list`, `iox2 node list`, ...) and clients in other languages that load
//! iceoryx2's default configuration see touchplan's services.
//!
//! The `iox2` command of iceoryx2 0.10 has no flag or variable for its configuration: it reads
//! the first of `./config/iceoryx2.toml`, `~/.config/iceoryx2/iceoryx2.toml` and
//! `/etc/iceoryx2/iceoryx2.toml`. The default path written is therefore
//! `./config/iceoryx2.toml` (run `iox2` from the same directory). Every key left out keeps
//! iceoryx2's default, which is what touchplan uses besides the root and the prefix.

use anyhow::{Context, bail};
use std::path::{Path, PathBuf};
use touchplan_ipc::IoxSettings;

/// Where `iox2` 0.10 looks for its configuration, in order.
pub const SEARCHED: [&str; 3] = [
    "./config/iceoryx2.toml",
    "~/.config/iceoryx2/iceoryx2.toml",
    "/etc/iceoryx2/iceoryx2.toml",
];

/// The default output path.
pub const DEFAULT_PATH: &str = "config/iceoryx2.toml";

/// The file's text for `settings`.
pub fn render(settings: &IoxSettings) -> anyhow::Result<String> {
    let mut root = settings.root.to_string_lossy().into_owned();
    if !root.ends_with('/') {
        root.push('/');
    }
    // TOML basic strings: quote with the serializer (backslashes, quotes, control characters).
    let q = |s: &str| toml::Value::String(s.to_string()).to_string();
    Ok(format!(
        "# iceoryx2 configuration for touchplan's services, written by `touchplan iox2-config`.\n\
         # iox2 0.10 reads only {}, {} or {}.\n\
         # Keys left out keep iceoryx2's defaults (as touchplan does).\n\
         [global]\n\
         root-path = {}\n\
         prefix = {}\n",
        SEARCHED[0],
        SEARCHED[1],
        SEARCHED[2],
        q(&root),
        q(&settings.prefix)
    ))
}

/// Writes the file for `settings` to `path` (refusing to replace an existing file unless
/// `force`); returns the path written.
pub fn write(settings: &IoxSettings, path: Option<&Path>, force: bool) -> anyhow::Result<PathBuf> {
    let path = path.map_or_else(|| PathBuf::from(DEFAULT_PATH), Path::to_path_buf);
    if path.exists() && !force {
        bail!(
            "{} exists: not replaced (give --force to overwrite it)",
            path.display()
        );
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&path, render(settings)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iceoryx2_reads_back_touchplans_root_and_prefix() {
        let dir = std::env::temp_dir().join(format!("tp-iox2cfg-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let settings = IoxSettings {
            root: dir.join("root"),
            prefix: "tp_x_".into(),
        };
        let path = dir.join("config/iceoryx2.toml");
        write(&settings, Some(&path), false).expect("written");
        let e = write(&settings, Some(&path), false).expect_err("exists");
        assert!(e.to_string().contains("--force"), "{e}");
        write(&settings, Some(&path), true).expect("forced");
        // The oracle: iceoryx2's own parser, against the configuration touchplan builds.
        use touchplan_ipc::iceoryx2::prelude::{FilePath, SemanticString};
        let fp = FilePath::new(path.to_string_lossy().as_bytes()).expect("file path");
        let read =
            touchplan_ipc::iceoryx2::config::Config::from_file(&fp).expect("iceoryx2 reads it");
        let ours = settings.config().expect("touchplan's config");
        assert_eq!(read.global.root_path(), ours.global.root_path());
        assert_eq!(read.global.prefix, ours.global.prefix);
        assert_eq!(read.defaults, ours.defaults);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
