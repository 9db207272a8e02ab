//! The layout of every contract type and every service, written down for clients in other
//! languages, generated from the [registry](crate::registry).
//!
//! `ipc/LAYOUT.md` ([`render_markdown`], `touchplan-ipc-layout > ipc/LAYOUT.md`) and the Python
//! ctypes module `examples/python/touchplan_types.py` ([`crate::python::render`],
//! `touchplan-ipc-layout --python`) are generated from this module; a test fails when either is
//! stale, and when a layout changes while the type name (its version) stays the same.

use crate::contract::{Contract, FieldLayout, JsonKind};
use crate::registry;
use crate::types::*;
use std::fmt::Write as _;

/// The layout of one contract type.
#[derive(Debug, Clone, Copy)]
pub struct TypeLayout {
    /// The Rust name of the type.
    pub rust_name: &'static str,
    /// The iceoryx2 type name (with version).
    pub type_name: &'static str,
    /// The type's documentation.
    pub doc: &'static str,
    /// Size in bytes.
    pub size: usize,
    /// Alignment in bytes.
    pub align: usize,
    /// Fields in memory order.
    pub fields: &'static [FieldLayout],
}

impl TypeLayout {
    /// The layout of `T`.
    pub fn of<T: Contract>() -> Self {
        Self {
            rust_name: T::RUST_NAME,
            type_name: T::TYPE_NAME,
            doc: T::DOC,
            size: T::SIZE,
            align: T::ALIGN,
            fields: T::fields(),
        }
    }
}

/// Every contract type, nested types first (the registry's types, [`registry::types`]).
pub fn all() -> Vec<TypeLayout> {
    registry::types()
}

/// The named array lengths of `ipc/src/types/`.
pub const CONSTANTS: &[(&str, usize)] = &[
    ("MAX_JOINTS", MAX_JOINTS),
    ("MAX_CONTACTS", MAX_CONTACTS),
    ("MAX_WAYPOINTS", MAX_WAYPOINTS),
    ("STAGE_NAME_LEN", STAGE_NAME_LEN),
    ("CONTROL_TEXT_LEN", CONTROL_TEXT_LEN),
    ("MAX_STAGES", MAX_STAGES),
    ("CAN_MAX_DATA", CAN_MAX_DATA),
    ("MAX_BRIDGE_KEYS", MAX_BRIDGE_KEYS),
];

/// A field type as written in Rust, parsed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FieldType {
    /// A primitive (`u8`, `f64`, ...).
    Primitive(String),
    /// A contract type by its Rust name.
    Contract(String),
    /// `[elem; len]`, with the length's constant name if it has one.
    Array(Box<FieldType>, usize, Option<String>),
}

impl FieldType {
    /// Parses `[f64; MAX_JOINTS]`, `[[f64; 3]; 16]`, `Header`, `u32`.
    pub fn parse(rust: &str) -> Option<Self> {
        let rust = rust.replace(' ', "");
        if let Some(inner) = rust.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
            let pos = inner.rfind(';')?;
            let (elem, len) = (&inner[..pos], &inner[pos + 1..]);
            let (n, name) = match len.parse::<usize>() {
                Ok(n) => (n, None),
                Err(_) => (
                    CONSTANTS.iter().find(|c| c.0 == len)?.1,
                    Some(len.to_string()),
                ),
            };
            return Some(Self::Array(Box::new(Self::parse(elem)?), n, name));
        }
        Some(match rust.as_str() {
            "u8" | "i8" | "u16" | "i16" | "u32" | "i32" | "u64" | "i64" | "f32" | "f64" => {
                Self::Primitive(rust)
            }
            other if other.chars().all(|c| c.is_ascii_alphanumeric()) => {
                Self::Contract(other.to_string())
            }
            _ => return None,
        })
    }
}

/// The C type a field maps to (`double[16]`, `uint8_t[64]`, `touchplan_Header`, ...).
pub fn c_type(rust: &str) -> String {
    fn go(t: &FieldType) -> String {
        match t {
            FieldType::Array(elem, n, _) => format!("{}[{n}]", go(elem)),
            FieldType::Primitive(p) => match p.as_str() {
                "u8" => "uint8_t".into(),
                "i8" => "int8_t".into(),
                "u16" => "uint16_t".into(),
                "i16" => "int16_t".into(),
                "u32" => "uint32_t".into(),
                "i32" => "int32_t".into(),
                "u64" => "uint64_t".into(),
                "i64" => "int64_t".into(),
                "f32" => "float".into(),
                _ => "double".into(),
            },
            FieldType::Contract(c) => format!("touchplan_{c}"),
        }
    }
    FieldType::parse(rust).map_or_else(|| format!("?{rust}"), |t| go(&t))
}

/// The JSON form of a field, in words (the LAYOUT.md column).
pub fn json_form(f: &FieldLayout) -> String {
    match f.json {
        JsonKind::Plain => String::new(),
        JsonKind::Skip => "left out".into(),
        JsonKind::Text => "string".into(),
        JsonKind::Flags(n) => format!("flag names ({})", n.name),
        JsonKind::Code(n) => format!("name ({})", n.name),
        JsonKind::Count(c) => format!("first `{c}`"),
    }
}

/// A documentation text on one line.
pub fn one_line(doc: &str) -> String {
    doc.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

fn producer(p: crate::Producer) -> String {
    match p {
        crate::Producer::Stage(s) => s.to_string(),
        crate::Producer::Any => "any".to_string(),
    }
}

fn services_markdown(out: &mut String) {
    out.push_str("# Services\n\n");
    out.push_str(
        "Every name is `<namespace>/<name>` (default namespace `touchplan`). Safe overflow is \
         on everywhere: a slow reader loses its oldest samples and never blocks a writer. \
         `max_subscribers` is 16 and `max_nodes` 32 for every topic. A service that exists \
         with another QoS is refused. Producer `any`: clients may publish (the readers \
         validate); otherwise only that stage's current instance.\n\n",
    );
    out.push_str(
        "| topic | key | type | producer | max pub | history | buffer | why |\n\
         |---|---|---|---|---:|---:|---:|---|\n",
    );
    for t in registry::TOPICS {
        let _ = writeln!(
            out,
            "| `{}` | {} | `{}` | {} | {} | {} | {} | {} |",
            t.suffix,
            t.key,
            t.type_name,
            producer(t.producer),
            t.qos.max_publishers,
            t.qos.history,
            t.qos.subscriber_max_buffer,
            t.why.replace('|', "\\|")
        );
    }
    out.push_str("\n| event | max notifiers | max listeners | what |\n|---|---:|---:|---|\n");
    for e in registry::EVENTS {
        let _ = writeln!(
            out,
            "| `{}` | {} | {} | {} |",
            e.topic.suffix,
            e.topic.max_notifiers,
            e.topic.max_listeners,
            one_line(e.doc).replace('|', "\\|")
        );
    }
    out.push_str("\n| request-response | request | response | what |\n|---|---|---|---|\n");
    for s in registry::REQUEST_RESPONSE {
        let _ = writeln!(
            out,
            "| `{}` | `{}` | `{}` | {} |",
            s.suffix,
            (s.request)().type_name,
            (s.response)().type_name,
            s.doc.replace('|', "\\|")
        );
    }
    out.push('\n');
}

fn names_markdown(out: &mut String) {
    out.push_str("# Flags and codes\n\n");
    out.push_str(
        "The JSON form writes these names instead of the integers (flags: the list of the set \
         flags' names; codes: the name, or the integer of a code without one).\n\n",
    );
    for n in crate::names::ALL {
        let entries: Vec<String> = n
            .entries
            .iter()
            .map(|(c, name)| format!("{c} `{name}`"))
            .collect();
        let _ = writeln!(out, "- **{}** ({}): {}", n.name, n.doc, entries.join(", "));
    }
    out.push('\n');
}

/// Renders the layout document (`ipc/LAYOUT.md`).
pub fn render_markdown() -> String {
    let mut out = String::new();
    out.push_str("# touchplan sample layouts\n\n");
    out.push_str(
        "Generated from the topic registry (`ipc/src/registry.rs`) by \
         `cargo run -p touchplan-ipc --bin touchplan-ipc-layout > ipc/LAYOUT.md`; do not edit. \
         Every type is `#[repr(C)]`, little-endian, without implicit padding. A C, C++ or \
         Python (ctypes) client mirrors the fields in this order and gives iceoryx2 the type \
         name verbatim (iceoryx2 0.10.0; a different name or size fails with \
         IncompatibleTypes). `examples/python/touchplan_types.py` is generated from the same \
         registry.\n\n",
    );
    services_markdown(&mut out);
    names_markdown(&mut out);
    out.push_str("# Types\n\n");
    out.push_str(
        "Units are SI (m, rad, N, N m, s); times are CLOCK_MONOTONIC nanoseconds. The JSON \
         column says how the field appears in JSON where it is not the plain value.\n\n",
    );
    for t in all() {
        let _ = writeln!(
            out,
            "## {} — `{}` ({} bytes, align {})\n",
            t.rust_name, t.type_name, t.size, t.align
        );
        let doc = one_line(t.doc);
        if !doc.is_empty() {
            let _ = writeln!(out, "{doc}\n");
        }
        out.push_str(
            "| field | offset | size | Rust type | C type | JSON | description |\n\
             |---|---:|---:|---|---|---|---|\n",
        );
        for f in t.fields {
            let _ = writeln!(
                out,
                "| {} | {} | {} | `{}` | `{}` | {} | {} |",
                f.name,
                f.offset,
                f.size,
                f.ty.replace(' ', ""),
                c_type(f.ty),
                json_form(f),
                one_line(f.doc).replace('|', "\\|")
            );
        }
        out.push('\n');
    }
    out
}
