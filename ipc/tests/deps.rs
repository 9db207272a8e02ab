//! The contracts stay contracts: `touchplan-ipc`'s normal dependencies are iceoryx2, serde and
//! small helpers, never the stage runtime's (command line, logging set-up, signals). A pure
//! library or a client of the contract builds this crate alone; the runtime is
//! `touchplan-runtime`.

use serde_json::Value;
use std::process::Command;

/// Dependencies that belong to the stage runtime (`runtime/`), not to the contracts.
const RUNTIME_ONLY: &[&str] = &["clap", "nix", "tracing-subscriber", "anyhow"];

/// The names of `touchplan-ipc`'s normal (not dev, not build) dependencies, from
/// `cargo metadata` of the workspace.
fn normal_dependencies() -> Vec<String> {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    let out = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .args(["--manifest-path", manifest])
        .output()
        .expect("run cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata's JSON");
    let packages = meta["packages"].as_array().expect("packages");
    let ipc = packages
        .iter()
        .find(|p| p["name"] == "touchplan-ipc")
        .expect("package touchplan-ipc in the workspace's metadata");
    ipc["dependencies"]
        .as_array()
        .expect("dependencies")
        .iter()
        .filter(|d| d["kind"].is_null())
        .map(|d| d["name"].as_str().expect("dependency name").to_string())
        .collect()
}

#[test]
fn the_contracts_do_not_depend_on_the_runtime_crates() {
    let deps = normal_dependencies();
    // The metadata is read at all: the contract's own base is there.
    for needed in ["iceoryx2", "serde"] {
        assert!(
            deps.iter().any(|d| d == needed),
            "touchplan-ipc should depend on {needed}; its dependencies: {deps:?}"
        );
    }
    let wrong: Vec<&String> = deps
        .iter()
        .filter(|d| RUNTIME_ONLY.contains(&d.as_str()))
        .collect();
    assert!(
        wrong.is_empty(),
        "touchplan-ipc (the contracts) depends on {wrong:?}: these belong to the stage runtime \
         (touchplan-runtime, runtime/); move the code that needs them there. Its dependencies: \
         {deps:?}"
    );
    assert!(
        !deps.iter().any(|d| d.starts_with("touchplan-")),
        "touchplan-ipc depends on nothing of the project; its dependencies: {deps:?}"
    );
}
