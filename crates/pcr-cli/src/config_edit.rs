//! Calibration results written back into a session file in place: every byte but the
//! values set is kept (comments, layout, key order), and the new text must load as a
//! session before it replaces the old file (through a temporary file and a rename, so a
//! crash leaves one or the other, never half of each).

use std::path::Path;

use crate::CliError;

/// Reads `path`, lets `edit` change its document (given the file's name for errors),
/// validates the result with `pcr_config::parse` and replaces the file with it.
pub fn rewrite(
    path: &Path,
    edit: impl FnOnce(&mut toml_edit::DocumentMut, &str) -> Result<(), CliError>,
) -> Result<(), CliError> {
    let name = path.display().to_string();
    let text = pcr_config::read_text(path)?;
    let mut document: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| CliError::Usage(format!("{name}: {e}")))?;
    edit(&mut document, &name)?;
    let new_text = document.to_string();
    pcr_config::parse(path, &new_text)?;
    let temporary = path.with_extension("toml.calibrating");
    std::fs::write(&temporary, &new_text).map_err(|source| CliError::Read {
        path: temporary.display().to_string(),
        source,
    })?;
    std::fs::rename(&temporary, path).map_err(|source| CliError::Read { path: name, source })
}

/// Sets `key` of `table` to `value`, keeping the comments and spacing around the old
/// value (or adds the key).
pub fn set_value(table: &mut toml_edit::Table, key: &str, value: toml_edit::Value) {
    match table.get_mut(key).and_then(toml_edit::Item::as_value_mut) {
        Some(old) => {
            let decor = old.decor().clone();
            *old = value;
            *old.decor_mut() = decor;
        }
        None => {
            table.insert(key, toml_edit::Item::Value(value));
        }
    }
}
