//! `pcr calibrate jaws`: fitting pulley diameters and writing them back into a config.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_success, pcr, repo};

use std::path::{Path, PathBuf};

/// A scratch copy of the gripper config and a samples file of jaws with pulley diameters
/// `d1`, `d2` (mm) and home angles `home_deg`, angles = home + differential / d (rad).
fn fixture(name: &str, d_mm: [f64; 2], home_deg: [f64; 2]) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("pcr-calibrate-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("gripper.toml");
    let text = std::fs::read_to_string(repo().join("config/gripper-pcr.toml")).unwrap();
    // The mapping file the config names is looked up next to it.
    std::fs::write(&config, text).unwrap();
    for entry in std::fs::read_dir(repo().join("config")).unwrap() {
        let entry = entry.unwrap();
        let target = dir.join(entry.file_name());
        if !target.exists() {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
    let mut csv = String::from("jaw,cable_differential_mm,angle_deg\n");
    for jaw in 0..2 {
        for k in -3..=3 {
            let differential_mm = f64::from(k) * 1.5;
            let angle = home_deg[jaw].to_radians() + differential_mm / d_mm[jaw];
            csv.push_str(&format!(
                "{},{differential_mm},{}\n",
                jaw + 1,
                angle.to_degrees()
            ));
        }
    }
    let samples = dir.join("samples.csv");
    std::fs::write(&samples, csv).unwrap();
    (config, samples)
}

/// Runs `pcr calibrate jaws` on `config` with `samples` and the `extra` flags.
fn calibrate(config: &Path, samples: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "calibrate",
        "jaws",
        "--config",
        config.to_str().unwrap(),
        "--samples",
        samples.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    pcr(&args)
}

#[test]
fn fits_the_diameters_and_leaves_the_file_alone_without_write() {
    let (config, samples) = fixture("dry", [3.2, 4.1], [0.0, 0.0]);
    let before = std::fs::read_to_string(&config).unwrap();
    let out = calibrate(&config, &samples, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("jaw 1: pulley diameter 3.2000 mm"),
        "{stdout}"
    );
    assert!(
        stdout.contains("jaw 2: pulley diameter 4.1000 mm"),
        "{stdout}"
    );
    assert_eq!(std::fs::read_to_string(&config).unwrap(), before);
}

#[test]
fn write_updates_only_the_calibrated_keys() {
    let (config, samples) = fixture("write", [3.2, 4.1], [5.0, -2.0]);
    let before = std::fs::read_to_string(&config).unwrap();
    let out = calibrate(&config, &samples, &["--fit-home", "--write"]);
    assert_success(&out);
    let after = std::fs::read_to_string(&config).unwrap();
    let changed: Vec<(&str, &str)> = before
        .lines()
        .zip(after.lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(before.lines().count(), after.lines().count());
    assert_eq!(changed.len(), 2, "{changed:?}");
    assert!(after.contains("pulley_diameter_mm = [3.2, 4.1]"), "{after}");
    assert!(after.contains("jaw_home_deg = [5.0, -2.0]"), "{after}");
    let reloaded = pcr_config_reload(&config);
    assert!(reloaded.contains("converged"), "{reloaded}");
}

/// The written file still loads: solve with it.
fn pcr_config_reload(config: &Path) -> String {
    let out = pcr(&[
        "solve",
        "--config",
        config.to_str().unwrap(),
        "--q-mm",
        "0,0,0,0,0,0",
    ]);
    assert_success(&out);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn bad_samples_are_named_and_change_nothing() {
    let (config, samples) = fixture("bad", [3.2, 4.1], [0.0, 0.0]);
    let before = std::fs::read_to_string(&config).unwrap();
    std::fs::write(
        &samples,
        "jaw,cable_differential_mm,angle_deg\n1,1.0,10\n3,1.0,10\n",
    )
    .unwrap();
    let out = calibrate(&config, &samples, &["--write"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("samples.csv:3: jaw must be 1 or 2"));
    std::fs::write(&samples, "jaw,cable_differential_mm,angle_deg\n1,1.0,10\n").unwrap();
    let too_few = calibrate(&config, &samples, &["--write"]);
    assert_eq!(too_few.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&too_few.stderr).contains("jaw 2"),
        "{}",
        String::from_utf8_lossy(&too_few.stderr)
    );
    assert_eq!(std::fs::read_to_string(&config).unwrap(), before);
}
