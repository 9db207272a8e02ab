//! The JSON form of the contract types: what tools write (recordings, `touchplan topic echo`)
//! and read (`touchplan topic pub`), and its JSON schema (draft 2020-12).
//!
//! One object per sample with the field names of `ipc/src/types/`; explicit padding is left
//! out; flags are lists of names and enumeration codes are names ([`crate::names`]); text
//! fields are strings; arrays with a count in the same type are trimmed to it; non-finite floats
//! are written as `null` (JSON has no NaN). Every field's schema carries its documentation, with
//! its unit.
//!
//! Reading is strict: an unknown field, a value of the wrong type or range, an unknown name, an
//! array of the wrong length, a text too long, a `null` where a number belongs are refused with
//! the path of the offending value. A field left out is zero (the contract's default); a count
//! left out is the length of the arrays it counts, a count given must equal it.
//!
//! Only tools serialize: no stage does so on its cyclic path.

use crate::contract::{Contract, JsonKind};
use crate::layout::TypeLayout;
use crate::names::Names;
use serde::Serialize;
use serde::ser::SerializeSeq as _;
use serde_json::{Map, Value, json};

/// A value that could not be read from JSON: where, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{reason}", if path.is_empty() { String::new() } else { format!("{path}: ") })]
pub struct JsonError {
    /// Where (`waypoints[2][0]`; empty: the whole value).
    pub path: String,
    /// Why.
    pub reason: String,
}

impl JsonError {
    /// An error at the value itself.
    pub fn new(reason: impl Into<String>) -> Self {
        Self {
            path: String::new(),
            reason: reason.into(),
        }
    }

    /// The same error inside field `name`.
    pub fn at(mut self, name: &str) -> Self {
        self.path = if self.path.is_empty() {
            name.to_string()
        } else if self.path.starts_with('[') {
            format!("{name}{}", self.path)
        } else {
            format!("{name}.{}", self.path)
        };
        self
    }

    fn at_index(mut self, i: usize) -> Self {
        self.path = if self.path.is_empty() || self.path.starts_with('[') {
            format!("[{i}]{}", self.path)
        } else {
            format!("[{i}].{}", self.path)
        };
        self
    }
}

/// A type with a JSON form: numbers, fixed arrays and contract types.
pub trait JsonForm: Sized {
    /// The contract type this is or holds (arrays: the element's).
    const NESTED: Option<fn() -> TypeLayout> = None;
    /// Writes the value.
    fn write_json<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error>;
    /// Reads a value (strict).
    fn from_json(v: &Value) -> Result<Self, JsonError>;
    /// The JSON schema of the value.
    fn schema() -> Value;
}

/// Serializes a [`JsonForm`] value.
pub struct Plain<'a, T>(pub &'a T);

impl<T: JsonForm> Serialize for Plain<'_, T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.write_json(s)
    }
}

/// Serializes a slice of [`JsonForm`] values as an array.
pub struct Seq<'a, T>(pub &'a [T]);

impl<T: JsonForm> Serialize for Seq<'_, T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for v in self.0 {
            seq.serialize_element(&Plain(v))?;
        }
        seq.end()
    }
}

macro_rules! integer_form {
    ($($t:ty),*) => { $(
        impl JsonForm for $t {
            fn write_json<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                self.serialize(s)
            }
            fn from_json(v: &Value) -> Result<Self, JsonError> {
                let n = v.as_i64().map(i128::from).or_else(|| v.as_u64().map(i128::from));
                match n {
                    Some(n) => <$t>::try_from(n).map_err(|_| JsonError::new(format!(
                        "{n} is out of range for {} ({}..={})",
                        stringify!($t), <$t>::MIN, <$t>::MAX
                    ))),
                    None => Err(JsonError::new(format!(
                        "expected an integer ({}), found {}", stringify!($t), kind(v)
                    ))),
                }
            }
            fn schema() -> Value {
                json!({"type": "integer", "minimum": <$t>::MIN, "maximum": <$t>::MAX})
            }
        }
    )* };
}
integer_form!(u8, i8, u16, i16, u32, i32, u64, i64);

impl JsonForm for f64 {
    fn write_json<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // serde_json writes a non-finite float as null.
        self.serialize(s)
    }
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        v.as_f64()
            .ok_or_else(|| JsonError::new(format!("expected a number, found {}", kind(v))))
    }
    fn schema() -> Value {
        json!({"type": ["number", "null"]})
    }
}

impl<T: JsonForm + Copy + Default, const N: usize> JsonForm for [T; N] {
    const NESTED: Option<fn() -> TypeLayout> = T::NESTED;
    fn write_json<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Seq(&self[..]).serialize(s)
    }
    fn from_json(v: &Value) -> Result<Self, JsonError> {
        let mut out = [T::default(); N];
        let n = prefix_from_json(v, &mut out)?;
        if n != N {
            return Err(JsonError::new(format!(
                "expected an array of {N} values, found {n}"
            )));
        }
        Ok(out)
    }
    fn schema() -> Value {
        json!({"type": "array", "items": T::schema(), "minItems": N, "maxItems": N})
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// A bit set written as the names of its flags (unknown bits as `bitN`).
pub struct FlagNames(pub i64, pub &'static Names);

impl Serialize for FlagNames {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(None)?;
        for bit in 0..63 {
            let b = 1i64 << bit;
            if self.0 & b == 0 {
                continue;
            }
            match self.1.name_of(b) {
                Some(name) => seq.serialize_element(name)?,
                None => seq.serialize_element(&format!("bit{bit}"))?,
            }
        }
        seq.end()
    }
}

/// An enumeration code written as its name (a code without a name as the integer).
pub struct CodeName(pub i64, pub &'static Names);

impl Serialize for CodeName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.1.name_of(self.0) {
            Some(name) => s.serialize_str(name),
            None => s.serialize_i64(self.0),
        }
    }
}

/// `v` as an object without keys other than `known` (empty names are ignored).
pub fn object<'a>(v: &'a Value, known: &[&str]) -> Result<&'a Map<String, Value>, JsonError> {
    let map = v
        .as_object()
        .ok_or_else(|| JsonError::new(format!("expected an object, found {}", kind(v))))?;
    for k in map.keys() {
        if !known.contains(&k.as_str()) {
            let fields: Vec<&str> = known.iter().copied().filter(|f| !f.is_empty()).collect();
            return Err(JsonError::new(format!(
                "unknown field {k:?}; the fields are {}",
                fields.join(", ")
            )));
        }
    }
    Ok(map)
}

/// Reads a string into a zero-padded text field.
pub fn text_from_json<const N: usize>(v: &Value, dst: &mut [u8; N]) -> Result<(), JsonError> {
    let s = v
        .as_str()
        .ok_or_else(|| JsonError::new(format!("expected a string, found {}", kind(v))))?;
    if s.len() > N {
        return Err(JsonError::new(format!(
            "{} bytes, at most {N} fit",
            s.len()
        )));
    }
    if s.contains('\0') {
        return Err(JsonError::new("a text holds no NUL character"));
    }
    crate::types::write_text(dst, s);
    Ok(())
}

/// Reads a list of flag names (or `bitN`) into a bit set.
pub fn flags_from_json(v: &Value, names: &Names) -> Result<i64, JsonError> {
    let list = v.as_array().ok_or_else(|| {
        JsonError::new(format!(
            "expected a list of flag names ({}), found {}",
            names.names().collect::<Vec<_>>().join(", "),
            kind(v)
        ))
    })?;
    let mut bits = 0i64;
    for (i, item) in list.iter().enumerate() {
        let name = item.as_str().unwrap_or_default();
        let bit = names.code_of(name).or_else(|| {
            name.strip_prefix("bit")
                .and_then(|b| b.parse::<u32>().ok())
                .filter(|b| *b < 63)
                .map(|b| 1i64 << b)
        });
        match bit {
            Some(b) => bits |= b,
            None => {
                return Err(JsonError::new(format!(
                    "unknown flag {item}; the flags are {}",
                    names.names().collect::<Vec<_>>().join(", ")
                ))
                .at_index(i));
            }
        }
    }
    Ok(bits)
}

/// Reads the name of an enumeration code.
pub fn code_from_json(v: &Value, names: &Names) -> Result<i64, JsonError> {
    v.as_str().and_then(|s| names.code_of(s)).ok_or_else(|| {
        JsonError::new(format!(
            "expected one of {}, found {v}",
            names.names().collect::<Vec<_>>().join(", ")
        ))
    })
}

/// Narrows a code to the field's integer type.
pub fn narrow<T: TryFrom<i64>>(v: i64) -> Result<T, JsonError> {
    T::try_from(v).map_err(|_| JsonError::new(format!("{v} does not fit the field")))
}

/// Reads an array into the first entries of `dst`; returns how many.
pub fn prefix_from_json<T: JsonForm>(v: &Value, dst: &mut [T]) -> Result<usize, JsonError> {
    let list = v
        .as_array()
        .ok_or_else(|| JsonError::new(format!("expected an array, found {}", kind(v))))?;
    if list.len() > dst.len() {
        return Err(JsonError::new(format!(
            "{} values, at most {} fit",
            list.len(),
            dst.len()
        )));
    }
    for (i, (item, d)) in list.iter().zip(dst.iter_mut()).enumerate() {
        *d = T::from_json(item).map_err(|e| e.at_index(i))?;
    }
    Ok(list.len())
}

/// Checks an array of `n` entries against its count field: a count given must be `n`; a count
/// left out becomes `n` (and every array it counts must then have that length).
pub fn agree_count<C>(count: &mut C, given: bool, n: usize, name: &str) -> Result<(), JsonError>
where
    C: Copy + TryFrom<usize> + Into<i64>,
{
    let have: i64 = (*count).into();
    if given || have != 0 {
        if have != n as i64 {
            return Err(JsonError::new(format!("{n} values, but {name} is {have}")));
        }
        return Ok(());
    }
    *count = C::try_from(n).map_err(|_| JsonError::new(format!("{n} values do not fit")))?;
    Ok(())
}

fn names_schema(names: &Names) -> Value {
    Value::Array(names.names().map(|n| json!(n)).collect())
}

/// The schema of a contract type's object: every field but the skipped ones, each with its
/// documentation as the description.
pub fn object_schema<T: Contract>() -> Value {
    let mut props = Map::new();
    let mut required = Vec::new();
    for f in T::fields() {
        let mut s = match f.json {
            JsonKind::Skip => continue,
            JsonKind::Plain => (f.schema)(),
            JsonKind::Text => json!({"type": "string", "maxLength": f.size}),
            JsonKind::Flags(names) => json!({
                "type": "array",
                "uniqueItems": true,
                "items": {"anyOf": [
                    {"enum": names_schema(names)},
                    {"type": "string", "pattern": "^bit[0-9]+$"},
                ]},
            }),
            JsonKind::Code(names) => json!({"anyOf": [
                {"enum": names_schema(names)},
                {"type": "integer", "description": "a code without a name"},
            ]}),
            JsonKind::Count(count) => {
                let mut s = (f.schema)();
                if let Some(m) = s.as_object_mut() {
                    m.remove("minItems");
                }
                let _ = count;
                s
            }
        };
        let mut doc = f.doc.lines().map(str::trim).collect::<Vec<_>>().join(" ");
        match f.json {
            JsonKind::Flags(n) => doc.push_str(&format!(" Flags ({}).", n.name)),
            JsonKind::Code(n) => doc.push_str(&format!(" Names of {}.", n.name)),
            JsonKind::Count(c) => doc.push_str(&format!(" The first `{c}` entries.")),
            _ => {}
        }
        if let Some(m) = s.as_object_mut() {
            m.insert("description".into(), json!(doc.trim()));
        }
        props.insert(f.name.to_string(), s);
        required.push(f.name);
    }
    let doc = T::DOC.lines().map(str::trim).collect::<Vec<_>>().join(" ");
    json!({
        "type": "object",
        "title": T::TYPE_NAME,
        "description": doc.trim(),
        "properties": props,
        "required": required,
        "additionalProperties": false,
    })
}

/// The schema of a contract type as a standalone document (with `$schema`).
pub fn schema_document<T: Contract + JsonForm>() -> Value {
    let mut s = T::schema();
    if let Some(m) = s.as_object_mut() {
        m.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
    }
    s
}
