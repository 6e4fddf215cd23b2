//! A tiny bit-set newtype generator for the two flag fields on the wire.
//!
//! Hand-rolled rather than a `bitflags` dependency: two fixed sets, and the
//! `Display` form (comma-separated names, `-` when empty) is part of the
//! documented text format that the C reference decoder reproduces.

macro_rules! wire_flags {
    (
        $(#[$meta:meta])*
        pub struct $name:ident($repr:ty) {
            $( $(#[$fmeta:meta])* const $flag:ident = $bit:expr, $text:literal; )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
        pub struct $name($repr);

        impl $name {
            $( $(#[$fmeta])* pub const $flag: $name = $name($bit); )+

            /// Every defined bit; the rest are reserved, sent as 0 and ignored on receipt.
            pub const ALL: $name = $name(0 $( | $bit )+);

            const NAMES: &'static [($name, &'static str)] = &[$( ($name::$flag, $text) ),+];

            pub const fn empty() -> $name {
                $name(0)
            }

            /// Keeps the defined bits and drops reserved ones.
            pub const fn from_bits_truncate(bits: $repr) -> $name {
                $name(bits & $name::ALL.0)
            }

            pub const fn bits(self) -> $repr {
                self.0
            }

            pub const fn contains(self, other: $name) -> bool {
                self.0 & other.0 == other.0
            }

            pub const fn is_empty(self) -> bool {
                self.0 == 0
            }

            /// Sets `flag` when `on`, clears it otherwise.
            pub fn set(&mut self, flag: $name, on: bool) {
                if on {
                    self.0 |= flag.0;
                } else {
                    self.0 &= !flag.0;
                }
            }
        }

        impl core::ops::BitOr for $name {
            type Output = $name;
            fn bitor(self, rhs: $name) -> $name {
                $name(self.0 | rhs.0)
            }
        }

        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                if self.is_empty() {
                    return f.write_str("-");
                }
                let mut first = true;
                for (flag, text) in $name::NAMES {
                    if self.contains(*flag) {
                        if !first {
                            f.write_str(",")?;
                        }
                        f.write_str(text)?;
                        first = false;
                    }
                }
                Ok(())
            }
        }
    };
}

pub(crate) use wire_flags;
