//! Configuration errors. Every error that concerns the content of a file names the file,
//! the line and column, and the dotted key, so a lab user can fix it without guessing.

use std::fmt;
use std::path::PathBuf;

use crate::source::{KeyPath, KeySegment, SourceMap};

/// A place in a configuration file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file, as it was given.
    pub file: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// The dotted key path, e.g. `robot.section.inner_diameter_mm`.
    pub key: String,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: key `{}`",
            self.file.display(),
            self.line,
            self.column,
            self.key
        )
    }
}

/// Why a configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read at all.
    #[error("{}: cannot read: {source}", file.display())]
    Read {
        /// The file, as it was given.
        file: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML, has an unknown or missing key, a value of the wrong
    /// type, or a value that is not physical.
    #[error("{location}: {message}")]
    Invalid {
        /// Where.
        location: Location,
        /// What is wrong, in words.
        message: String,
    },
}

impl ConfigError {
    /// The location, for errors that have one.
    pub fn location(&self) -> Option<&Location> {
        match self {
            Self::Read { .. } => None,
            Self::Invalid { location, .. } => Some(location),
        }
    }
}

/// A problem with one key, before it is located in a file. Section validators return
/// these; [`locate`] turns them into [`ConfigError`]s.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyError {
    /// The offending key.
    pub key: KeyPath,
    /// What is wrong with it.
    pub message: String,
}

impl KeyError {
    /// An error about the key at dotted path `key`.
    pub fn new(key: &str, message: impl Into<String>) -> Self {
        Self {
            key: KeyPath::parse(key),
            message: message.into(),
        }
    }
}

/// Places a [`KeyError`] in its file.
pub fn locate(file: &std::path::Path, text: &str, error: KeyError) -> ConfigError {
    let map = SourceMap::new(text);
    let offset = map.span_of(&error.key).map_or(0, |span| span.start);
    let (line, column) = map.line_column(offset);
    ConfigError::Invalid {
        location: Location {
            file: file.to_owned(),
            line,
            column,
            key: error.key.to_string(),
        },
        message: error.message,
    }
}

/// Turns a TOML/serde error into a located [`ConfigError`]: the key comes from the span
/// (the deepest key there), plus the field name for "missing field" errors, whose span is
/// the table that lacks it; a duplicate key (a file that does not parse) is named by
/// `duplicate_key_path`.
pub fn from_toml(file: &std::path::Path, text: &str, error: &toml::de::Error) -> ConfigError {
    let map = SourceMap::new(text);
    let span = error.span().unwrap_or(0..0);
    let offset = span.start;
    let (line, column) = map.line_column(offset);
    let mut key = map.key_path_at(offset);
    if let Some(missing) = quoted_after(error.message(), "missing field ") {
        key = key.child(missing);
    }
    if key.0.is_empty() && error.message().contains("duplicate key") {
        key = duplicate_key_path(text, span);
    }
    ConfigError::Invalid {
        location: Location {
            file: file.to_owned(),
            line,
            column,
            key: key.to_string(),
        },
        message: error.message().trim().to_owned(),
    }
}

/// Placeholder for a duplicated key, so that the rest of the file parses.
const STAND_IN_KEY: &str = "pcr_config_duplicate_key";

/// The dotted path of the duplicated key at `span` (which covers just its last
/// segment): the file with that one occurrence renamed parses, so the stand-in's path
/// there is the duplicate's. A file with further errors falls back to the key alone.
fn duplicate_key_path(text: &str, span: std::ops::Range<usize>) -> KeyPath {
    let (Some(before), Some(written), Some(after)) = (
        text.get(..span.start),
        text.get(span.clone()),
        text.get(span.end..),
    ) else {
        return KeyPath::default();
    };
    let name = written.trim_matches(|c| c == '"' || c == '\'');
    let renamed = format!("{before}{STAND_IN_KEY}{after}");
    let mut path = SourceMap::new(&renamed).key_path_at(span.start);
    match path.0.last_mut() {
        Some(KeySegment::Key(last)) if last == STAND_IN_KEY => *last = name.to_owned(),
        _ => path = KeyPath::parse(name),
    }
    path
}

/// The text between backticks right after `prefix` in `message`.
fn quoted_after<'m>(message: &'m str, prefix: &str) -> Option<&'m str> {
    let rest = &message[message.find(prefix)? + prefix.len()..];
    let rest = rest.strip_prefix('`')?;
    Some(&rest[..rest.find('`')?])
}
