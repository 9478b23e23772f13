//! Enums named in configs, flags and files (envs, planners, rules, methods, precisions) get their
//! names from one macro, so each is spelled once and every parse error lists the choices alike.

/// `named!(Type, "what", { Variant => "name", … })` gives `Type::ALL` (every variant, in order),
/// `name()`, `Display` and `FromStr`, whose error is ``unknown what 'x' (one of: a, b, …)``.
#[macro_export]
macro_rules! named {
    ($ty:ident, $what:literal, { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// Every variant, in order.
            pub const ALL: [$ty; [$($name),+].len()] = [$($ty::$variant),+];

            /// The name configs, flags and files use.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),+
                }
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $ty {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                Self::ALL.into_iter().find(|v| v.name() == s).ok_or_else(|| {
                    let names: Vec<&str> = Self::ALL.iter().map(|v| v.name()).collect();
                    format!("unknown {} '{s}' (one of: {})", $what, names.join(", "))
                })
            }
        }
    };
}

#[cfg(test)]
mod tests {
    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Fruit {
        Apple,
        BloodOrange,
    }
    named!(Fruit, "fruit", { Apple => "apple", BloodOrange => "blood-orange" });

    #[test]
    fn names_round_trip_and_a_bad_one_lists_the_choices() {
        assert_eq!(Fruit::ALL, [Fruit::Apple, Fruit::BloodOrange]);
        for f in Fruit::ALL {
            assert_eq!(f.to_string().parse::<Fruit>(), Ok(f));
        }
        assert_eq!("blood-orange".parse(), Ok(Fruit::BloodOrange));
        assert_eq!(
            "pear".parse::<Fruit>(),
            Err("unknown fruit 'pear' (one of: apple, blood-orange)".to_string())
        );
    }
}
