//! Whether the independent peer pyigtl can run: the interop tests skip without it locally
//! and fail under `CI=true`. Also included by `crates/pcr-cli/tests/emulate_tracker.rs`.

/// Whether `python3` can import pyigtl; explains why not.
fn python_ready() -> Result<(), String> {
    let probe = std::process::Command::new("python3")
        .args(["-c", "import pyigtl"])
        .output()
        .map_err(|e| format!("python3 not runnable: {e}"))?;
    if probe.status.success() {
        Ok(())
    } else {
        Err(format!(
            "python3 cannot import pyigtl (python3 -m pip install pyigtl): {}",
            String::from_utf8_lossy(&probe.stderr)
        ))
    }
}

/// Skips (returns false) without pyigtl, except under `CI=true` where it fails.
pub fn require_python() -> bool {
    match python_ready() {
        Ok(()) => true,
        Err(why) if std::env::var("CI").is_ok_and(|v| v == "true") => panic!("CI=true and {why}"),
        Err(why) => {
            eprintln!("SKIPPED (not CI): {why}");
            false
        }
    }
}
