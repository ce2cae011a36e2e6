//! Where things are in a TOML file: byte offsets to lines and columns, and dotted key
//! paths to spans, so that every configuration error can name file, line and key.

use std::ops::Range;

use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// One step of a key path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeySegment {
    /// A key of a table, e.g. `robot` in `robot.legs`.
    Key(String),
    /// An element of an array, e.g. `[2]` in `base_angles_deg[2]`.
    Index(usize),
}

/// A dotted key path such as `robot.geometry.base_angles_deg[2]`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct KeyPath(pub Vec<KeySegment>);

impl KeyPath {
    /// Parses `a.b[3].c` into segments. Keys with dots inside quotes are not supported
    /// (the project's schema has none).
    pub fn parse(dotted: &str) -> Self {
        let mut segments = Vec::new();
        for part in dotted.split('.').filter(|p| !p.is_empty()) {
            let mut rest = part;
            if let Some(open) = rest.find('[') {
                segments.push(KeySegment::Key(rest[..open].to_owned()));
                rest = &rest[open..];
                while let Some(close) = rest.find(']') {
                    if let Ok(index) = rest[1..close].parse() {
                        segments.push(KeySegment::Index(index));
                    }
                    rest = &rest[close + 1..];
                }
            } else {
                segments.push(KeySegment::Key(rest.to_owned()));
            }
        }
        Self(segments)
    }

    /// The path with one more key appended.
    pub fn child(&self, key: &str) -> Self {
        let mut segments = self.0.clone();
        segments.push(KeySegment::Key(key.to_owned()));
        Self(segments)
    }
}

impl std::fmt::Display for KeyPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, segment) in self.0.iter().enumerate() {
            match segment {
                KeySegment::Key(key) if i == 0 => write!(f, "{key}")?,
                KeySegment::Key(key) => write!(f, ".{key}")?,
                KeySegment::Index(index) => write!(f, "[{index}]")?,
            }
        }
        Ok(())
    }
}

/// A parsed document that answers "which line is this offset on" and "where is this key".
pub struct SourceMap<'a> {
    text: &'a str,
    root: Option<Spanned<DeTable<'a>>>,
}

impl<'a> SourceMap<'a> {
    /// Indexes `text`. A document that does not parse still maps offsets to lines; it just
    /// has no keys to look up.
    pub fn new(text: &'a str) -> Self {
        Self {
            text,
            root: DeTable::parse(text).ok(),
        }
    }

    /// 1-based line and column of a byte offset.
    pub fn line_column(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        (line, before[line_start..].chars().count() + 1)
    }

    /// The span of the value at `path`, or of the nearest ancestor that exists (so that a
    /// missing key points at the table that lacks it).
    pub fn span_of(&self, path: &KeyPath) -> Option<Range<usize>> {
        let root = self.root.as_ref()?;
        let mut best = root.span();
        let mut current: Option<&DeValue<'a>> = None;
        let mut table: Option<&DeTable<'a>> = Some(root.get_ref());
        for segment in &path.0 {
            let next = match (segment, table, current) {
                (KeySegment::Key(key), Some(t), _) => t.get(key.as_str()),
                (KeySegment::Index(i), _, Some(DeValue::Array(array))) => array.get(*i),
                _ => None,
            };
            let Some(value) = next else { break };
            best = value.span();
            current = Some(value.get_ref());
            table = value.get_ref().as_table();
        }
        Some(best)
    }

    /// The deepest key path whose key or value contains `offset`.
    pub fn key_path_at(&self, offset: usize) -> KeyPath {
        let mut path = KeyPath::default();
        if let Some(root) = &self.root {
            descend_table(root.get_ref(), offset, &mut path);
        }
        path
    }
}

/// Depth-first search for the entry containing `offset`. Tables declared with a header
/// (`[robot.geometry]`) do not span their children, so every table is searched.
fn descend_table(table: &DeTable<'_>, offset: usize, path: &mut KeyPath) -> bool {
    for (key, value) in table.iter() {
        path.0.push(KeySegment::Key(key.get_ref().to_string()));
        if descend_value(value.get_ref(), offset, path)
            || contains(&key.span(), offset)
            || contains(&value.span(), offset)
        {
            return true;
        }
        path.0.pop();
    }
    false
}

fn descend_value(value: &DeValue<'_>, offset: usize, path: &mut KeyPath) -> bool {
    match value {
        DeValue::Table(table) => descend_table(table, offset, path),
        DeValue::Array(array) => {
            for (index, element) in array.iter().enumerate() {
                path.0.push(KeySegment::Index(index));
                if descend_value(element.get_ref(), offset, path)
                    || contains(&element.span(), offset)
                {
                    return true;
                }
                path.0.pop();
            }
            false
        }
        _ => false,
    }
}

fn contains(span: &Range<usize>, offset: usize) -> bool {
    span.start <= offset && offset < span.end.max(span.start + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "[robot]\nlegs = 6\n\n[robot.geometry]\nbase_angles_deg = [1.0, 2.0, 3.0]\n";

    #[test]
    fn offsets_map_to_one_based_lines_and_columns() {
        let map = SourceMap::new(DOC);
        assert_eq!(map.line_column(0), (1, 1));
        let legs = DOC.find("legs").unwrap();
        assert_eq!(map.line_column(legs), (2, 1));
        let six = DOC.find('6').unwrap();
        assert_eq!(map.line_column(six), (2, 8));
    }

    #[test]
    fn key_paths_find_their_values_and_back() {
        let map = SourceMap::new(DOC);
        let path = KeyPath::parse("robot.geometry.base_angles_deg[2]");
        assert_eq!(path.to_string(), "robot.geometry.base_angles_deg[2]");
        let span = map.span_of(&path).unwrap();
        assert_eq!(&DOC[span.clone()], "3.0");
        assert_eq!(map.key_path_at(span.start), path);
    }

    #[test]
    fn a_missing_key_points_at_its_table() {
        let map = SourceMap::new(DOC);
        let span = map
            .span_of(&KeyPath::parse("robot.geometry.platform_radius_mm"))
            .unwrap();
        let (line, _) = map.line_column(span.start);
        assert!(line == 4 || line == 5, "line {line}");
    }
}
