//! The Python ctypes module for clients in Python (`examples/python/touchplan_types.py`),
//! generated from the [registry](crate::registry): every contract type as a
//! `ctypes.Structure` with its iceoryx2 type name, the flag and code names, and the services.
//!
//! `cargo run -p touchplan-ipc --bin touchplan-ipc-layout -- --python >
//! examples/python/touchplan_types.py`; a test fails when the committed module is stale.

use crate::contract::JsonKind;
use crate::layout::{CONSTANTS, FieldType, TypeLayout, all, one_line};
use crate::registry;
use std::fmt::Write as _;

const HEAD: &str = r#""""touchplan's sample types as ctypes structures, for clients written in Python.

Generated from touchplan's topic registry (ipc/src/registry.rs) by
``cargo run -p touchplan-ipc --bin touchplan-ipc-layout -- --python``; do not edit.
Field for field as in ``ipc/LAYOUT.md``: every type is ``#[repr(C)]``, little-endian, without
implicit padding, so ctypes' natural alignment gives the same offsets. Each type carries its
iceoryx2 type name ``touchplan.<Name>.v<N>`` through a ``type_name()`` classmethod, which is
where the iceoryx2 Python package (``iceoryx2.get_type_name``) looks for it; a different name or
size makes iceoryx2 refuse the service with an incompatible-types error.

``TOPICS`` and ``EVENTS`` list every service with its QoS; the flag and code tables are classes
(``StageState.RUNNING``), and a type's own flags and codes are also its class attributes
(``JointState.POWERED``). Sizes are asserted at import; ``check_layout.py`` checks every field's
offset and size against ``ipc/LAYOUT.md``.

This module needs only the standard library (no iceoryx2), so the layout check runs anywhere.
"""

import ctypes
import sys

if sys.byteorder != "little":
    raise ImportError("touchplan samples are little-endian; this host is not")

"#;

const BASE: &str = r#"
u8 = ctypes.c_uint8
i8 = ctypes.c_int8
u16 = ctypes.c_uint16
i16 = ctypes.c_int16
u32 = ctypes.c_uint32
i32 = ctypes.c_int32
u64 = ctypes.c_uint64
i64 = ctypes.c_int64
f64 = ctypes.c_double


class _Contract(ctypes.Structure):
    """A contract type: a ``ctypes.Structure`` with an iceoryx2 type name."""

    _type_name_ = ""
    _size_ = 0

    @classmethod
    def type_name(cls) -> str:
        """The iceoryx2 type name, verbatim as the Rust side declares it."""
        return cls._type_name_

    def set_text(self, field: str, text: str) -> None:
        """Writes a zero-padded UTF-8 text field (truncated at a UTF-8 boundary)."""
        desc = getattr(type(self), field)
        raw = text.encode("utf-8")[: desc.size].decode("utf-8", "ignore").encode("utf-8")
        at = ctypes.addressof(self) + desc.offset
        ctypes.memset(at, 0, desc.size)
        ctypes.memmove(at, raw, len(raw))

    def get_text(self, field: str) -> str:
        """Reads a zero-padded UTF-8 text field."""
        return bytes(getattr(self, field)).split(b"\0", 1)[0].decode("utf-8", "replace")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{n}={getattr(self, n)!r}' for n, _ in self._fields_)})"
"#;

fn py_type(t: &FieldType) -> String {
    match t {
        FieldType::Primitive(p) => p.clone(),
        FieldType::Contract(c) => c.clone(),
        FieldType::Array(elem, n, name) => {
            let e = match **elem {
                FieldType::Array(..) => format!("({})", py_type(elem)),
                _ => py_type(elem),
            };
            format!("{e} * {}", name.clone().unwrap_or_else(|| n.to_string()))
        }
    }
}

fn docstring(out: &mut String, indent: &str, doc: &str) {
    const Q: &str = "\"\"\"";
    let mut doc = one_line(doc).replace('\\', "\\\\").replace(Q, "'''");
    if doc.is_empty() {
        return;
    }
    if doc.ends_with('"') {
        doc.push(' ');
    }
    let width = 96 - indent.len();
    let mut lines = Vec::new();
    let mut cur = String::from(Q);
    for word in doc.split(' ') {
        if cur != Q && cur.len() + 1 + word.len() > width {
            lines.push(std::mem::take(&mut cur));
        }
        if !(cur.is_empty() || cur == Q) {
            cur.push(' ');
        }
        cur.push_str(word);
    }
    cur.push_str(Q);
    lines.push(cur);
    for l in lines {
        let _ = writeln!(out, "{indent}{l}");
    }
    out.push('\n');
}

fn class_of(out: &mut String, t: &TypeLayout) {
    let _ = writeln!(out, "\nclass {}(_Contract):", t.rust_name);
    docstring(out, "    ", t.doc);
    let _ = writeln!(out, "    _type_name_ = \"{}\"", t.type_name);
    let _ = writeln!(out, "    _size_ = {}", t.size);
    out.push_str("    _fields_ = [\n");
    for f in t.fields {
        let ty = FieldType::parse(f.ty).map_or_else(|| format!("?{}", f.ty), |p| py_type(&p));
        let _ = writeln!(out, "        (\"{}\", {ty}),", f.name);
    }
    out.push_str("    ]\n");
    for f in t.fields {
        let names = match f.json {
            JsonKind::Flags(n) | JsonKind::Code(n) if n.name.starts_with(t.rust_name) => n,
            _ => continue,
        };
        let _ = writeln!(out, "    # {}", f.name);
        for (code, name) in names.entries {
            let _ = writeln!(out, "    {} = {code}", name.to_uppercase());
        }
    }
}

fn producer(p: crate::Producer) -> String {
    match p {
        crate::Producer::Stage(s) => format!("\"{s}\""),
        crate::Producer::Any => "None".to_string(),
    }
}

/// Renders the Python module.
pub fn render() -> String {
    let mut out = String::from(HEAD);
    for (name, value) in CONSTANTS {
        let _ = writeln!(out, "{name} = {value}");
    }
    out.push_str(BASE);
    for n in crate::names::ALL {
        let _ = writeln!(out, "\n\nclass {}:", n.name);
        docstring(&mut out, "    ", &format!("Codes of {}.", n.doc));
        for (code, name) in n.entries {
            let _ = writeln!(out, "    {} = {code}", name.to_uppercase());
        }
        let names: Vec<String> = n
            .entries
            .iter()
            .map(|(c, name)| format!("{c}: \"{name}\""))
            .collect();
        let _ = writeln!(out, "    NAMES = {{{}}}", names.join(", "));
    }
    let types = all();
    for t in &types {
        out.push('\n');
        class_of(&mut out, t);
    }
    out.push_str("\n\n#: Every contract type, by its Rust name.\nCONTRACT_TYPES = {\n");
    for t in &types {
        let _ = writeln!(out, "    \"{0}\": {0},", t.rust_name);
    }
    out.push_str("}\n\n");
    out.push_str(
        "#: Every publish-subscribe service: key -> name below the namespace, payload, QoS, \
         producer\n#: (a stage's name; None: any client may publish).\nTOPICS = {\n",
    );
    for t in registry::TOPICS {
        let _ = writeln!(
            out,
            "    \"{}\": {{\"suffix\": \"{}\", \"type\": {}, \"max_publishers\": {}, \
             \"history\": {}, \"buffer\": {}, \"producer\": {}}},",
            t.key,
            t.suffix,
            t.rust_name,
            t.qos.max_publishers,
            t.qos.history,
            t.qos.subscriber_max_buffer,
            producer(t.producer)
        );
    }
    out.push_str("}\n\n#: Every event service: name below the namespace -> limits.\nEVENTS = {\n");
    for e in registry::EVENTS {
        let _ = writeln!(
            out,
            "    \"{}\": {{\"max_notifiers\": {}, \"max_listeners\": {}}},",
            e.topic.suffix, e.topic.max_notifiers, e.topic.max_listeners
        );
    }
    out.push_str(
        "}\n\nfor _cls in CONTRACT_TYPES.values():\n    \
         assert ctypes.sizeof(_cls) == _cls._size_, (\n        \
         f\"{_cls.__name__}: ctypes size {ctypes.sizeof(_cls)} != {_cls._size_} of ipc/LAYOUT.md\"\n    \
         )\n    assert _cls._type_name_.startswith(f\"touchplan.{_cls.__name__}.v\"), _cls.__name__\n\
         del _cls\n",
    );
    out
}
