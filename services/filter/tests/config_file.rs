//! The committed `config/filter/default.toml` loads and holds the paper's values.

use std::path::Path;

use touchplan_filter::ContactFilterConfig;

fn default_toml() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/filter/default.toml")
}

#[test]
fn default_file_is_the_papers_configuration() {
    let loaded = ContactFilterConfig::from_toml_file(default_toml()).expect("default.toml loads");
    assert_eq!(loaded, ContactFilterConfig::default());
}

#[test]
fn a_broken_copy_is_reported_with_file_key_and_reason() {
    let text = std::fs::read_to_string(default_toml()).expect("readable");
    let broken = text.replace("order = 8 ", "order = 0 ");
    assert_ne!(broken, text, "the default file has an `order = 8` line");
    let dir = std::env::temp_dir().join(format!("touchplan-filter-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("broken.toml");
    std::fs::write(&path, broken).expect("write");
    let err = ContactFilterConfig::from_toml_file(&path)
        .expect_err("invalid input must be refused")
        .to_string();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(
        err,
        format!("{}: filter.order: must be 1..=16, got 0", path.display())
    );
}
