//! Enumerations chosen by name (on the command line, in files): one [`Named`] trait so every
//! such type parses and lists its values the same way, and the binary's command line builds its
//! choices from it (no argument-parser types in the library).

/// A value that is not one of an enumeration's names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} {value:?} (expected one of: {expected})")]
pub struct UnknownName {
    pub what: &'static str,
    pub value: String,
    pub expected: String,
}

/// A small enumeration with a name and a one-line description per value.
pub trait Named: Sized + Copy + 'static {
    /// What the values are (for messages), e.g. "planner".
    const WHAT: &'static str;
    /// Every value, in the order they are listed.
    const ALL: &'static [Self];

    /// The value's name (lower case, as typed).
    fn name(self) -> &'static str;

    /// One line on what the value means.
    fn help(self) -> &'static str;

    /// The value called `s` (exactly its name).
    fn from_name(s: &str) -> Result<Self, UnknownName> {
        Self::ALL
            .iter()
            .copied()
            .find(|v| v.name() == s)
            .ok_or_else(|| UnknownName {
                what: Self::WHAT,
                value: s.to_owned(),
                expected: Self::ALL
                    .iter()
                    .map(|v| v.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Dir {
        Up,
        Down,
    }

    impl Named for Dir {
        const WHAT: &'static str = "direction";
        const ALL: &'static [Dir] = &[Dir::Up, Dir::Down];
        fn name(self) -> &'static str {
            match self {
                Dir::Up => "up",
                Dir::Down => "down",
            }
        }
        fn help(self) -> &'static str {
            ""
        }
    }

    #[test]
    fn names_parse_and_an_unknown_one_is_named_with_the_choices() {
        assert_eq!(Dir::from_name("down"), Ok(Dir::Down));
        let e = Dir::from_name("Sideways").expect_err("unknown").to_string();
        assert_eq!(
            e,
            "unknown direction \"Sideways\" (expected one of: up, down)"
        );
    }
}
