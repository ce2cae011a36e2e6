//! Whether the Python packages a test drives are installed: a test without them is
//! skipped locally and fails when `CI=true`. Shared by path with pcrd's OpenIGTLink
//! test (`crates/pcrd/tests/openigtlink.rs`) and pcr-record's Python reader test
//! (`crates/pcr-record/tests/python_reader.rs`).

/// Whether `python3` runs `import {modules}`; explains why not.
pub fn python_ready(modules: &str) -> Result<(), String> {
    let probe = std::process::Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
        .map_err(|e| format!("python3 not runnable: {e}"))?;
    if probe.status.success() {
        Ok(())
    } else {
        Err(format!(
            "python3 cannot import {modules} (tools/install-system-deps installs them): {}",
            String::from_utf8_lossy(&probe.stderr)
        ))
    }
}

/// Skips (returns false) without `modules` (e.g. `"pyigtl"`), except under `CI=true`
/// where it fails.
pub fn require_python(modules: &str) -> bool {
    match python_ready(modules) {
        Ok(()) => true,
        Err(why) if std::env::var("CI").is_ok_and(|v| v == "true") => panic!("CI=true and {why}"),
        Err(why) => {
            eprintln!("SKIPPED (not CI): {why}");
            false
        }
    }
}
