//! The layout of every contract type is written down in `ipc/LAYOUT.md` and in the Python
//! module `examples/python/touchplan_types.py`, both generated from the registry and current;
//! no type has implicit padding, and none can change its layout without its version changing.
//! Every contract type of `ipc/src/types/` is reachable from the registry.

use std::collections::{BTreeMap, BTreeSet};
use touchplan_ipc::{layout, python, registry};

const BLESS: &str = "TOUCHPLAN_BLESS=1 cargo test -p touchplan-ipc --test layout";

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

/// The contract types declared in `ipc/src/types/*.rs` (`pub struct X as "..."` inside
/// `contract!`), read from the source: a type added there is seen here.
fn declared_types() -> BTreeSet<String> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/src/types");
    let mut src = String::new();
    for entry in std::fs::read_dir(dir).expect("read ipc/src/types") {
        let path = entry.expect("ipc/src/types entry").path();
        if path.extension().is_some_and(|e| e == "rs") {
            src += &std::fs::read_to_string(&path).expect("read a file of ipc/src/types");
        }
    }
    src.lines()
        .filter_map(|l| {
            let rest = l.trim().strip_prefix("pub struct ")?;
            let (name, after) = rest.split_once(' ')?;
            after.starts_with("as \"").then(|| name.to_string())
        })
        .collect()
}

#[test]
fn every_contract_type_is_in_the_registry() {
    let declared = declared_types();
    assert!(declared.len() >= 20, "parsed only {declared:?}");
    let registered: BTreeSet<String> = registry::types()
        .iter()
        .map(|t| t.rust_name.to_string())
        .collect();
    let missing: Vec<_> = declared.difference(&registered).collect();
    assert!(
        missing.is_empty(),
        "contract types without a registry entry (a topic or service in ipc/src/registry.rs, or \
         a field of a registered type): {missing:?}"
    );
    let unknown: Vec<_> = registered.difference(&declared).collect();
    assert!(
        unknown.is_empty(),
        "registered but not declared: {unknown:?}"
    );
}

#[test]
fn registry_entries_are_unique_and_consistent() {
    let mut keys = BTreeSet::new();
    let mut suffixes = BTreeSet::new();
    for t in registry::TOPICS {
        assert!(keys.insert(t.key), "key {} twice", t.key);
        assert!(suffixes.insert(t.suffix), "service {} twice", t.suffix);
        assert_eq!(t.layout().type_name, t.type_name);
        assert_eq!(t.layout().size, t.size);
        assert!(t.size <= registry::MAX_SAMPLE_SIZE);
        // Every topic's sample starts with its header (the tools read it without the type).
        let first = t.layout().fields[0];
        assert_eq!(
            (first.name, first.ty, first.offset),
            ("header", "Header", 0)
        );
        assert!(std::ptr::eq(registry::find(t.key).expect("find"), t));
        assert!(std::ptr::eq(registry::find(t.suffix).expect("find"), t));
        assert_eq!(t.schema()["title"], t.type_name);
    }
    for e in registry::EVENTS {
        assert!(suffixes.insert(e.topic.suffix), "{} twice", e.topic.suffix);
    }
    let js = registry::info(&touchplan_ipc::topics::JOINT_STATE).expect("joint state");
    assert_eq!(js.key, "joint_state");
    assert_eq!(
        registry::info(&touchplan_ipc::topics::KEPT_GOAL).map(|t| t.key),
        Some("kept_goal")
    );
}

/// The rows of each type section of a LAYOUT.md: type name -> (field, offset, size, Rust type).
fn rows(doc: &str) -> BTreeMap<String, Vec<[String; 4]>> {
    let mut out = BTreeMap::new();
    for sec in doc.split("\n## ").skip(1) {
        let name = sec.split('`').nth(1).unwrap_or_default().to_string();
        let mut fields = Vec::new();
        for line in sec.lines().filter(|l| l.starts_with("| ")) {
            let cols: Vec<&str> = line
                .split(" | ")
                .map(|c| c.trim_matches(['|', ' ']))
                .collect();
            if cols.len() >= 5 && cols[1].parse::<usize>().is_ok() {
                fields.push([
                    cols[0].to_string(),
                    cols[1].to_string(),
                    cols[2].to_string(),
                    cols[3].to_string(),
                ]);
            }
        }
        out.insert(name, fields);
    }
    out
}

fn check_generated(path: &str, generated: &str, what: &str) -> String {
    // A field type the generators do not know comes out as `?<rust type>` (an array length
    // missing from `layout::CONSTANTS`, say): never valid C or Python.
    let unknown: Vec<&str> = generated.lines().filter(|l| l.contains("?[")).collect();
    assert!(
        unknown.is_empty(),
        "{what}: field types the generator does not know (add the length to \
         touchplan_ipc::layout::CONSTANTS):\n{}",
        unknown.join("\n")
    );
    if std::env::var_os("TOUCHPLAN_BLESS").is_some() {
        std::fs::write(path, generated).unwrap_or_else(|e| panic!("write {path}: {e}"));
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        committed == generated,
        "{what} ({path}) is stale: regenerate it ({BLESS})"
    );
    committed
}

#[test]
fn layout_is_documented_and_versioned() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/LAYOUT.md");
    let generated = layout::render_markdown();
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    let old = rows(&committed);
    let new = rows(&generated);
    assert_eq!(new.len(), layout::all().len());
    for (name, fields) in &new {
        match old.get(name) {
            Some(prev) if prev != fields => panic!(
                "the layout of {name} changed but its version did not: bump the version in its \
                 type name, then regenerate ipc/LAYOUT.md ({BLESS})"
            ),
            _ => {}
        }
    }
    check_generated(path, &generated, "ipc/LAYOUT.md");
}

#[test]
fn the_python_module_is_current() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/python/touchplan_types.py"
    );
    let generated = python::render();
    for t in layout::all() {
        assert!(generated.contains(&format!("\nclass {}(_Contract):", t.rust_name)));
    }
    for t in registry::TOPICS {
        assert!(generated.contains(&format!("\"suffix\": \"{}\"", t.suffix)));
    }
    check_generated(path, &generated, "the Python module");
}
