//! The part every payload accessor shares: the buffer, and its length check.

/// Defines `$name<T: AsRef<[u8]>>`, a thin view of a message payload in a buffer of at
/// least the module's `DLC` bytes, with `new_unchecked`, `new_checked`, `check_len` and
/// `into_inner`; the module adds the field accessors in its own `impl` blocks. Expects
/// `DLC` and `ProtocolError` in scope where it is used.
macro_rules! payload_packet {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        pub struct $name<T: AsRef<[u8]>> {
            buffer: T,
        }

        impl<T: AsRef<[u8]>> $name<T> {
            /// Wraps a buffer without checking its length.
            pub const fn new_unchecked(buffer: T) -> Self {
                $name { buffer }
            }

            /// Wraps a buffer of at least [`DLC`] bytes, else [`ProtocolError::Truncated`].
            pub fn new_checked(buffer: T) -> Result<Self, ProtocolError> {
                let packet = Self::new_unchecked(buffer);
                packet.check_len()?;
                Ok(packet)
            }

            /// [`ProtocolError::Truncated`] if the buffer is shorter than [`DLC`].
            #[inline]
            pub fn check_len(&self) -> Result<(), ProtocolError> {
                if self.buffer.as_ref().len() < usize::from(DLC) {
                    Err(ProtocolError::Truncated)
                } else {
                    Ok(())
                }
            }

            /// The buffer.
            pub fn into_inner(self) -> T {
                self.buffer
            }
        }
    };
}

/// An integer type a packet accessor reads a signal's code as and writes it from.
pub(crate) trait Code: Copy {
    /// The code read from the wire, which fits the type (the field is no wider).
    fn from_code(raw: i32) -> Self;
    /// The code to write.
    fn into_code(self) -> i32;
}

macro_rules! impl_code {
    ($($ty:ty),+) => {$(
        impl Code for $ty {
            #[inline(always)]
            fn from_code(raw: i32) -> Self {
                // Truncation is exact: a field read as this type is at most as wide.
                raw as $ty
            }
            #[inline(always)]
            fn into_code(self) -> i32 {
                i32::from(self)
            }
        }
    )+};
}

impl_code!(u8, i8, u16, i16);

impl Code for bool {
    #[inline(always)]
    fn from_code(raw: i32) -> Self {
        raw != 0
    }
    #[inline(always)]
    fn into_code(self) -> i32 {
        i32::from(self)
    }
}

/// Defines a message's signals from one list: the `field` module (one [`SignalSpec`]
/// constant per signal, documented with its layout), `SIGNALS` (the DBC's signals, in
/// list order), `SIGNAL_DOCS` (their comments and value tables, in the same order) and
/// the packet `$packet` (see [`payload_packet!`]) with one getter and one setter of the
/// integer code per signal, the same on `Fields` (the payload as one word, which the
/// packet's accessors go through: `packet.fields()`, `packet.set_fields(..)`).
///
/// Each entry is
///
/// ```text
/// /// Comment: the DBC's `CM_ SG_` text and the constant's documentation (ASCII).
/// CONST = ctor(name, start, ...) .with_raw_min(..)? => getter -> Type, setter(Type)
///     (, values = VAL_ table)?;
/// ```
///
/// where `ctor` is a [`SignalSpec`] constructor (`signed`, `unsigned`, `flag`). Entries
/// under `reserved` get constants and accessors but are not DBC signals (and their
/// documentation is not a comment). Setters write with [`SignalSpec::write_code`]:
/// unsigned codes wrap, signed ones saturate. Items written in `pub mod field { ... }`
/// go into that module, which sees the parent module's names. Expects `DLC` and
/// `ProtocolError` in scope.
macro_rules! signals {
    (
        $(#[$field_attr:meta])*
        pub mod field { $($field_item:item)* }

        $(#[$packet_attr:meta])*
        packet $packet:ident;

        signals {
            $(
                $(#[doc = $doc:literal])+
                $name:ident = $ctor:ident($($arg:expr),+ $(,)?) $(.$adj:ident($($adj_arg:expr),*))*
                    => $get:ident -> $get_ty:ty, $set:ident($set_ty:ty) $(, values = $values:expr)?;
            )+
        }
        $(
            reserved {
                $(
                    $(#[doc = $rdoc:literal])+
                    $rname:ident = $rctor:ident($($rarg:expr),+ $(,)?)
                        => $rget:ident -> $rget_ty:ty, $rset:ident($rset_ty:ty);
                )+
            }
        )?
    ) => {
        $(#[$field_attr])*
        pub mod field {
            #[allow(unused_imports)]
            use super::*;
            use $crate::protocol::SignalSpec;

            $($field_item)*

            $(
                $(#[doc = $doc])+
                #[doc = ""]
                #[doc = concat!(
                    "Layout: `", stringify!($ctor($($arg),+) $(.$adj($($adj_arg),*))*), "`."
                )]
                pub const $name: SignalSpec = SignalSpec::$ctor($($arg),+)
                    $(.$adj($($adj_arg),*))*;
            )+
            $($(
                $(#[doc = $rdoc])+
                #[doc = ""]
                #[doc = concat!("Layout: `", stringify!($rctor($($rarg),+)), "`.")]
                pub const $rname: SignalSpec = SignalSpec::$rctor($($rarg),+);
            )+)?
        }

        /// Every signal of the message, in bit order, as the DBC lists them (reserved
        /// bits excluded).
        pub const SIGNALS: &[$crate::protocol::SignalSpec] = &[$(field::$name),+];

        /// The DBC's comment and value table of each of [`SIGNALS`], in the same order.
        pub const SIGNAL_DOCS: &[$crate::protocol::SignalDoc] = &[$(
            $crate::protocol::SignalDoc {
                comment: concat!($($doc),+).trim_ascii(),
                values: signals!(@values $($values)?),
            }
        ),+];

        payload_packet! {
            $(#[$packet_attr])*
            $packet
        }

        signals!(@accessors $packet; $($name, $get, $get_ty, $set, $set_ty;)+
            $($($rname, $rget, $rget_ty, $rset, $rset_ty;)+)?);
    };

    (@values) => { &[] };
    (@values $values:expr) => { $values };

    (@accessors $packet:ident;
        $($name:ident, $get:ident, $get_ty:ty, $set:ident, $set_ty:ty;)+
    ) => {
        /// The payload loaded as one little-endian word, with the packet's getters and
        /// setters: a `parse` loads the payload once and takes every signal from it, an
        /// `emit` puts every signal in and stores it once. The packet's own accessors
        /// (one load, or one load and store, per call) go through it too, so each signal
        /// is read and written by one definition.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub(crate) struct Fields(u64);

        impl Fields {
            $(
                #[inline(always)]
                pub(crate) fn $get(self) -> $get_ty {
                    $crate::protocol::packet::Code::from_code(field::$name.word_raw(self.0))
                }

                #[inline(always)]
                pub(crate) fn $set(&mut self, code: $set_ty) {
                    self.0 = field::$name
                        .with_code(self.0, $crate::protocol::packet::Code::into_code(code));
                }
            )+
        }

        impl<T: AsRef<[u8]>> $packet<T> {
            /// Every signal of the payload, from one load of its bytes (bytes past the
            /// buffer read as 0).
            #[inline]
            pub(crate) fn fields(&self) -> Fields {
                Fields($crate::protocol::bits::load_word(self.buffer.as_ref()))
            }

            $(
                #[doc = concat!("The [`field::", stringify!($name), "`] code.")]
                #[inline]
                pub fn $get(&self) -> $get_ty {
                    self.fields().$get()
                }
            )+
        }

        impl<T: AsRef<[u8]> + AsMut<[u8]>> $packet<T> {
            /// Stores `fields` over the payload with one store (bits past the buffer are
            /// dropped: they do not exist on the wire).
            #[inline]
            pub(crate) fn set_fields(&mut self, fields: Fields) {
                $crate::protocol::bits::store_word(self.buffer.as_mut(), fields.0);
            }

            $(
                #[doc = concat!(
                    "Sets the [`field::", stringify!($name), "`] code (an unsigned code ",
                    "modulo 2^len, a signed one saturated to its range)."
                )]
                #[inline]
                pub fn $set(&mut self, code: $set_ty) {
                    let mut fields = self.fields();
                    fields.$set(code);
                    self.set_fields(fields);
                }
            )+
        }
    };
}
