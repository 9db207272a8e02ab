//! The layout of every contract type is written down in `ipc/LAYOUT.md`, has no implicit
//! padding, and cannot change without its version changing.

use touchplan_ipc::layout;

#[test]
fn fields_cover_every_type_without_implicit_padding() {
    for t in layout::all() {
        let mut end = 0;
        for f in t.fields {
            assert_eq!(
                f.offset, end,
                "{}: implicit padding before {}",
                t.rust_name, f.name
            );
            end = f.offset + f.size;
        }
        assert_eq!(end, t.size, "{}: implicit padding at the end", t.rust_name);
    }
}

#[test]
fn type_names_are_unique_and_versioned() {
    let mut seen = std::collections::HashSet::new();
    for t in layout::all() {
        assert!(seen.insert(t.type_name), "duplicate {}", t.type_name);
        let parts: Vec<_> = t.type_name.split('.').collect();
        assert_eq!(parts.len(), 3, "{}", t.type_name);
        assert_eq!(parts[0], "touchplan");
        assert_eq!(parts[1], t.rust_name);
        assert!(
            parts[2]
                .strip_prefix('v')
                .is_some_and(|v| v.parse::<u32>().is_ok()),
            "{}",
            t.type_name
        );
    }
}

/// Parses `LAYOUT.md` into (type name -> rendered section).
fn sections(doc: &str) -> std::collections::HashMap<String, String> {
    let mut out = std::collections::HashMap::new();
    for sec in doc.split("\n## ").skip(1) {
        let name = sec.split('`').nth(1).unwrap_or_default().to_string();
        out.insert(name, sec.trim_end().to_string());
    }
    out
}

#[test]
fn layout_is_documented_and_versioned() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/LAYOUT.md");
    let generated = layout::render_markdown();
    if std::env::var_os("TOUCHPLAN_BLESS").is_some() {
        std::fs::write(path, &generated).expect("write LAYOUT.md");
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    let old = sections(&committed);
    let new = sections(&generated);
    for (name, sec) in &new {
        match old.get(name) {
            Some(prev) if prev != sec => panic!(
                "the layout of {name} changed but its version did not: bump the version in its \
                 type name, then regenerate ipc/LAYOUT.md (TOUCHPLAN_BLESS=1 cargo test -p touchplan-ipc --test layout)"
            ),
            Some(_) => {}
            None => panic!(
                "{name} is not in ipc/LAYOUT.md: regenerate it \
                 (TOUCHPLAN_BLESS=1 cargo test -p touchplan-ipc --test layout)"
            ),
        }
    }
    assert_eq!(
        committed, generated,
        "ipc/LAYOUT.md is stale: regenerate it"
    );
}
