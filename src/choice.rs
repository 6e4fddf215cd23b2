//! Enums a flag or a setting selects by name: `FromStr`, `Display` and the list of names come from
//! one table per enum, so the command line (which lists the names in its help) and the library
//! cannot disagree on spelling.

/// A name that is none of a choice's names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{given}` is not one of: {}", expected.join(", "))]
pub struct UnknownChoice {
    pub given: String,
    pub expected: &'static [&'static str],
}

/// `named_choices!(Profile { "accurate" => Accurate, "light" => Light })` gives `Profile::NAMES`,
/// `FromStr` (erring with [`UnknownChoice`]) and `Display`.
macro_rules! named_choices {
    ($ty:ty { $($name:literal => $variant:ident),+ $(,)? }) => {
        impl $ty {
            /// Every accepted name, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$($name),+];
        }

        impl std::str::FromStr for $ty {
            type Err = $crate::choice::UnknownChoice;

            fn from_str(s: &str) -> Result<Self, Self::Err> {
                match s {
                    $($name => Ok(Self::$variant),)+
                    _ => Err($crate::choice::UnknownChoice {
                        given: s.to_owned(),
                        expected: Self::NAMES,
                    }),
                }
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(match self {
                    $(Self::$variant => $name,)+
                })
            }
        }
    };
}
pub(crate) use named_choices;

#[cfg(test)]
mod tests {
    #[derive(Debug, PartialEq)]
    enum Fruit {
        Apple,
        Pear,
    }
    named_choices!(Fruit { "apple" => Apple, "pear" => Pear });

    #[test]
    fn names_parse_and_print_back() {
        assert_eq!("pear".parse::<Fruit>(), Ok(Fruit::Pear));
        assert_eq!(Fruit::Apple.to_string(), "apple");
        assert_eq!(Fruit::NAMES, ["apple", "pear"]);
        let err = "plum".parse::<Fruit>().unwrap_err();
        assert_eq!(err.to_string(), "`plum` is not one of: apple, pear");
    }
}
