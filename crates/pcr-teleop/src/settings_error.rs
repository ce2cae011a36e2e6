//! The error every settings section returns from `validate()`.

use thiserror::Error;

/// A settings value that deserialized but makes no sense.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("`{}`: {problem}", self.path())]
pub struct SettingsError {
    /// The subsection `key` belongs to, relative to the section that was validated (`""`
    /// for that section's own keys), set by [`SettingsError::within`] where a section
    /// checks one of its subsections: a key left at its default, which no line of the
    /// file names, is still named in its own subsection.
    pub subsection: &'static str,
    /// The offending key, as written in its (sub)section; `""` for the subsection itself.
    pub key: &'static str,
    /// What is wrong, with the value found.
    pub problem: String,
}

impl SettingsError {
    /// The error at `key` of the section being validated.
    pub fn new(key: &'static str, problem: String) -> Self {
        SettingsError {
            subsection: "",
            key,
            problem,
        }
    }

    /// The error of subsection `subsection` (one level: a subsection's own subsections
    /// are not checked through it).
    pub fn within(self, subsection: &'static str) -> Self {
        debug_assert!(
            self.subsection.is_empty(),
            "{subsection}.{}",
            self.subsection
        );
        SettingsError { subsection, ..self }
    }

    /// The key's dotted path in the section validated: `subsection.key`, `key`, or
    /// `subsection` for an error about the subsection as a whole.
    pub fn path(&self) -> String {
        match (self.subsection, self.key) {
            ("", key) => key.to_owned(),
            (subsection, "") => subsection.to_owned(),
            (subsection, key) => format!("{subsection}.{key}"),
        }
    }
}

/// A number as a person reads it in a message: as given when it is of a size one types,
/// else in scientific notation, so that a bad `1e300` or `1e-12` is echoed as `1.000e300`
/// and not with hundreds or a dozen digits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shown(pub f64);

impl std::fmt::Display for Shown {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = self.0;
        if x == 0.0 || !x.is_finite() || (1e-4..1e6).contains(&x.abs()) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:.3e}")
        }
    }
}

/// Checks `lo <= value <= hi` (and finiteness) for the key `key`.
pub(crate) fn check_range(
    key: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    expected: &str,
) -> Result<(), SettingsError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(SettingsError::new(
            key,
            format!("{} is not {expected}", Shown(value)),
        ))
    }
}

/// Checks `lo <= value <= hi` for the integer key `key`.
pub(crate) fn check_count(
    key: &'static str,
    value: u64,
    lo: u64,
    hi: u64,
    expected: &str,
) -> Result<(), SettingsError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(SettingsError::new(
            key,
            format!("{value} is not {expected}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_shown_as_typed_unless_tiny_or_huge() {
        for (x, shown) in [
            (20.0, "20"),
            (-42.5, "-42.5"),
            (0.0, "0"),
            (0.0001, "0.0001"),
            (1e300, "1.000e300"),
            (-1e9, "-1.000e9"),
            (1e-12, "1.000e-12"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ] {
            assert_eq!(Shown(x).to_string(), shown);
        }
        let error = check_range("offset_mm", 1e300, -100.0, 100.0, "within +-100 mm");
        assert_eq!(
            error.map_err(|e| e.problem),
            Err("1.000e300 is not within +-100 mm".to_owned())
        );
    }
}
