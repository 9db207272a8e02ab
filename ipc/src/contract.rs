//! The machinery behind every sample type: a declarative macro that defines a `#[repr(C)]`
//! plain-old-data struct, derives iceoryx2's `ZeroCopySend` with an explicit, versioned type
//! name, records its layout (field, offset, size, type, documentation) so that the layout can be
//! written down for C, C++ and Python clients and checked by a test, and gives it its JSON form
//! (serde `Serialize` and `Deserialize`, a JSON schema; see [`crate::json`]).
//!
//! A field may carry one `#[json(...)]` annotation after its documentation:
//!
//! | annotation | JSON form |
//! |---|---|
//! | (none) | the value: numbers, arrays, nested objects |
//! | `#[json(skip)]` | left out (explicit padding) |
//! | `#[json(text)]` | a zero-padded UTF-8 byte array as a string |
//! | `#[json(flags = NAMES)]` | a bit set as the list of its flags' names ([`crate::names`]) |
//! | `#[json(code = NAMES)]` | an enumeration code as its name |
//! | `#[json(count = FIELD)]` | an array trimmed to the first `FIELD` entries |
//!
//! A type whose first field is `header: Header` implements [`crate::HasHeader`].
//! Serialization runs only in tools, never on a stage's cyclic path.

use crate::names::Names;

/// How a field appears in JSON (the `#[json(...)]` annotation of [`contract!`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JsonKind {
    /// The value as it is.
    Plain,
    /// Left out (explicit padding).
    Skip,
    /// A zero-padded UTF-8 text.
    Text,
    /// A bit set, as the names of its flags.
    Flags(&'static Names),
    /// An enumeration code, as its name.
    Code(&'static Names),
    /// An array trimmed to the value of the named count field.
    Count(&'static str),
}

/// One field of a contract type, as a C client must mirror it.
#[derive(Debug, Clone, Copy)]
pub struct FieldLayout {
    /// Field name as in the Rust struct.
    pub name: &'static str,
    /// Byte offset from the start of the struct.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// The Rust type, as written (`[f64; 16]`, `Header`, ...).
    pub ty: &'static str,
    /// The field's documentation (with its unit).
    pub doc: &'static str,
    /// Its JSON form.
    pub json: JsonKind,
    /// The contract type the field is or holds (arrays: the element's), if any.
    pub nested: Option<fn() -> crate::layout::TypeLayout>,
    /// The JSON schema of the field's type (before its [`JsonKind`] applies).
    pub schema: fn() -> serde_json::Value,
}

/// A type that crosses process boundaries. Implemented by the [`contract!`] macro only.
pub trait Contract: Copy + Default + 'static {
    /// The iceoryx2 type name: `touchplan.<Name>.v<N>`. Other languages must use it verbatim.
    const TYPE_NAME: &'static str;
    /// The Rust name of the type.
    const RUST_NAME: &'static str;
    /// The type's documentation.
    const DOC: &'static str;
    /// Size of the type in bytes.
    const SIZE: usize;
    /// Alignment of the type in bytes.
    const ALIGN: usize;
    /// The fields in declaration (and memory) order.
    fn fields() -> &'static [FieldLayout];
}

/// Defines a contract type. Every field must be named and public; padding must be explicit
/// (a test checks that the fields cover the struct without gaps).
macro_rules! contract {
    (
        $(#[doc = $doc:expr])*
        pub struct $name:ident as $type_name:literal {
            $(
                $(#[doc = $fdoc:expr])*
                $(#[json($($kind:tt)*)])?
                pub $field:ident : $ty:ty
            ),* $(,)?
        }
    ) => {
        $(#[doc = $doc])*
        #[doc = ""]
        #[doc = concat!("iceoryx2 type name: `", $type_name, "`.")]
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
        #[type_name($type_name)]
        pub struct $name {
            $( $(#[doc = $fdoc])* pub $field: $ty ),*
        }

        impl Default for $name {
            fn default() -> Self {
                // SAFETY: every contract type consists of integers, floats and arrays or
                // contract types thereof, for which the all-zero bit pattern is valid.
                unsafe { core::mem::zeroed() }
            }
        }

        impl $crate::contract::Contract for $name {
            const TYPE_NAME: &'static str = $type_name;
            const RUST_NAME: &'static str = stringify!($name);
            const DOC: &'static str = concat!($($doc, "\n"),*);
            const SIZE: usize = core::mem::size_of::<$name>();
            const ALIGN: usize = core::mem::align_of::<$name>();
            fn fields() -> &'static [$crate::contract::FieldLayout] {
                &[ $( $crate::contract::FieldLayout {
                    name: stringify!($field),
                    offset: core::mem::offset_of!($name, $field),
                    size: core::mem::size_of::<$ty>(),
                    ty: stringify!($ty),
                    doc: concat!($($fdoc, "\n"),*),
                    json: $crate::contract::contract!(@kind [$($($kind)*)?]),
                    nested: <$ty as $crate::json::JsonForm>::NESTED,
                    schema: <$ty as $crate::json::JsonForm>::schema,
                } ),* ]
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                use serde::ser::SerializeStruct as _;
                let n = 0 $( + $crate::contract::contract!(@one [$($($kind)*)?]) )*;
                let mut m = s.serialize_struct(stringify!($name), n)?;
                $( $crate::contract::contract!(@ser m self $field [$($($kind)*)?]); )*
                m.end()
            }
        }

        impl $crate::json::JsonForm for $name {
            const NESTED: Option<fn() -> $crate::layout::TypeLayout> =
                Some($crate::layout::TypeLayout::of::<$name>);

            fn write_json<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                serde::Serialize::serialize(self, s)
            }

            fn from_json(v: &serde_json::Value) -> Result<Self, $crate::json::JsonError> {
                let map = $crate::json::object(v, &[
                    $( $crate::contract::contract!(@key $field [$($($kind)*)?]) ),*
                ])?;
                let mut out = Self::default();
                $(
                    if let Some(x) = map.get(stringify!($field)) {
                        $crate::contract::contract!(@de out map x $field [$($($kind)*)?])
                            .map_err(|e| e.at(stringify!($field)))?;
                    }
                )*
                Ok(out)
            }

            fn schema() -> serde_json::Value {
                $crate::json::object_schema::<$name>()
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let v = <serde_json::Value as serde::Deserialize>::deserialize(d)?;
                <$name as $crate::json::JsonForm>::from_json(&v)
                    .map_err(<D::Error as serde::de::Error>::custom)
            }
        }

        $crate::contract::contract!(@header $name; $($field)*);
    };

    (@kind []) => { $crate::contract::JsonKind::Plain };
    (@kind [skip]) => { $crate::contract::JsonKind::Skip };
    (@kind [text]) => { $crate::contract::JsonKind::Text };
    (@kind [flags = $t:path]) => { $crate::contract::JsonKind::Flags(&$t) };
    (@kind [code = $t:path]) => { $crate::contract::JsonKind::Code(&$t) };
    (@kind [count = $c:ident]) => { $crate::contract::JsonKind::Count(stringify!($c)) };

    (@one [skip]) => { 0 };
    (@one [$($k:tt)*]) => { 1 };

    (@key $f:ident [skip]) => { "" };
    (@key $f:ident [$($k:tt)*]) => { stringify!($f) };

    (@ser $m:ident $s:ident $f:ident []) => {
        $m.serialize_field(stringify!($f), &$crate::json::Plain(&$s.$f))?
    };
    (@ser $m:ident $s:ident $f:ident [skip]) => {};
    (@ser $m:ident $s:ident $f:ident [text]) => {
        $m.serialize_field(stringify!($f), $crate::types::read_text(&$s.$f))?
    };
    (@ser $m:ident $s:ident $f:ident [flags = $t:path]) => {
        $m.serialize_field(stringify!($f), &$crate::json::FlagNames($s.$f.into(), &$t))?
    };
    (@ser $m:ident $s:ident $f:ident [code = $t:path]) => {
        $m.serialize_field(stringify!($f), &$crate::json::CodeName($s.$f.into(), &$t))?
    };
    (@ser $m:ident $s:ident $f:ident [count = $c:ident]) => {
        $m.serialize_field(
            stringify!($f),
            &$crate::json::Seq(&$s.$f[..($s.$c as usize).min($s.$f.len())]),
        )?
    };

    (@de $o:ident $map:ident $x:ident $f:ident []) => {
        $crate::json::JsonForm::from_json($x).map(|v| $o.$f = v)
    };
    (@de $o:ident $map:ident $x:ident $f:ident [skip]) => {{
        let _ = $x;
        Ok::<(), $crate::json::JsonError>(())
    }};
    (@de $o:ident $map:ident $x:ident $f:ident [text]) => {
        $crate::json::text_from_json($x, &mut $o.$f)
    };
    (@de $o:ident $map:ident $x:ident $f:ident [flags = $t:path]) => {
        $crate::json::flags_from_json($x, &$t).and_then($crate::json::narrow).map(|v| $o.$f = v)
    };
    (@de $o:ident $map:ident $x:ident $f:ident [code = $t:path]) => {
        $crate::json::code_from_json($x, &$t).and_then($crate::json::narrow).map(|v| $o.$f = v)
    };
    (@de $o:ident $map:ident $x:ident $f:ident [count = $c:ident]) => {
        $crate::json::prefix_from_json($x, &mut $o.$f).and_then(|n| {
            $crate::json::agree_count(
                &mut $o.$c,
                $map.contains_key(stringify!($c)),
                n,
                stringify!($c),
            )
        })
    };

    (@header $name:ident; header $($rest:ident)*) => {
        impl $crate::services::HasHeader for $name {
            fn header(&self) -> &$crate::types::Header { &self.header }
            fn header_mut(&mut self) -> &mut $crate::types::Header { &mut self.header }
        }
    };
    (@header $name:ident; $($rest:ident)*) => {};
}
pub(crate) use contract;
