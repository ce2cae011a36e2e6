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
            format!("{value} is not {expected}"),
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
