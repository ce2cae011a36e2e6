//! A recording opens with the Python `mcap` package (PyPI), which knows nothing of our
//! code: every channel has a JSON Schema and every message validates against it.
//!
//! Needs `python3 -m pip install mcap jsonschema`. Without them the test is skipped
//! locally, and fails when `CI=true`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;
#[path = "../../pcr-igtl/tests/common/python.rs"]
mod python;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const SCRIPT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/read_with_python_mcap.py"
);

/// What the script imports (PyPI `mcap` and `jsonschema`).
const PACKAGES: &str = "mcap.reader, jsonschema";

fn read_with_python(path: &Path) -> Result<BTreeMap<String, u64>, String> {
    let out = Command::new("python3")
        .arg(SCRIPT)
        .arg(path)
        .output()
        .map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())
}

#[test]
fn python_mcap_reads_every_channel_and_validates_every_message() {
    if !python::require_python(PACKAGES) {
        return;
    }
    let (_dir, path) = common::temp_path("python.mcap");
    let stats = common::record_session(
        &path,
        60,
        Duration::from_millis(1),
        Duration::from_millis(10),
    );
    let counts = read_with_python(&path).unwrap_or_else(|e| panic!("python reader: {e}"));
    let expected: BTreeMap<String, u64> = stats
        .written
        .iter()
        .map(|(topic, n)| (topic.to_string(), *n))
        .collect();
    assert_eq!(counts, expected);
    assert_eq!(counts["/pcr/state"], 60);

    // A recording recovered from a truncated copy opens as well.
    let bytes = std::fs::read(&path).unwrap();
    let truncated = path.with_file_name("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let recovered = path.with_file_name("recovered.mcap");
    let report = pcr_record::recover(&truncated, &recovered).unwrap();
    let counts = read_with_python(&recovered).unwrap_or_else(|e| panic!("python reader: {e}"));
    assert_eq!(counts.values().sum::<u64>(), report.messages);
    assert!(report.messages > 0);
}

#[test]
fn python_reader_rejects_a_message_that_breaks_its_schema() {
    if python::python_ready(PACKAGES).is_err() {
        return; // reported by the test above
    }
    // A recording written behind our back: a /pcr/setpoints channel with our schema
    // and a message missing `legs_m`.
    let (_dir, path) = common::temp_path("bad.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut writer = mcap::Writer::new(file).unwrap();
    let channel = pcr_record::Channel::Setpoints;
    let schema = writer
        .add_schema(channel.schema_name(), "jsonschema", &channel.schema_json())
        .unwrap();
    let id = writer
        .add_channel(schema, channel.topic(), "json", &BTreeMap::new())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: id,
        sequence: 0,
        log_time: 0,
        publish_time: 0,
    };
    let bad = br#"{"tick":0,"t_ns":0,"seq":0,"cables_m":[0,0,0,0],"jaw_rad":[0,0]}"#;
    writer.write_to_known_channel(&header, bad).unwrap();
    writer.finish().unwrap();
    drop(writer);
    let err = read_with_python(&path).unwrap_err();
    assert!(err.contains("legs_m"), "{err}");
}
