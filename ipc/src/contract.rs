//! The machinery behind every sample type: a declarative macro that defines a `#[repr(C)]`
//! plain-old-data struct, derives iceoryx2's `ZeroCopySend` with an explicit, versioned type
//! name, and records its layout (field, offset, size, type) so that the layout can be written
//! down for C, C++ and Python clients and checked by a test.

/// One field of a contract type, as a C client must mirror it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLayout {
    /// Field name as in the Rust struct.
    pub name: &'static str,
    /// Byte offset from the start of the struct.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// The Rust type, as written (`[f64; 16]`, `Header`, ...).
    pub ty: &'static str,
}

/// A type that crosses process boundaries. Implemented by the [`contract!`] macro only.
pub trait Contract: Copy + Default + 'static {
    /// The iceoryx2 type name: `touchplan.<Name>.v<N>`. Other languages must use it verbatim.
    const TYPE_NAME: &'static str;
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
            $( $(#[doc = $fdoc:expr])* pub $field:ident : $ty:ty ),* $(,)?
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
            const SIZE: usize = core::mem::size_of::<$name>();
            const ALIGN: usize = core::mem::align_of::<$name>();
            fn fields() -> &'static [$crate::contract::FieldLayout] {
                &[ $( $crate::contract::FieldLayout {
                    name: stringify!($field),
                    offset: core::mem::offset_of!($name, $field),
                    size: core::mem::size_of::<$ty>(),
                    ty: stringify!($ty),
                } ),* ]
            }
        }
    };
}
pub(crate) use contract;
