//! `pcr record summarize|recover` on recordings written by the recorder `pcrd` uses.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_success, pcr, scratch};

use std::path::Path;

use pcr_record::messages::{LinkState, Stamp, StateKind, StateMsg};
use pcr_record::{Recorder, RecorderConfig};

/// A recording of `ticks` state messages at 25 Hz, leaving out the ticks in `skip`.
fn write_recording(path: &Path, ticks: u64, skip: &[u64]) {
    let recorder = Recorder::start(RecorderConfig {
        path: Some(path.to_owned()),
        ..RecorderConfig::default()
    })
    .unwrap();
    for tick in (0..ticks).filter(|t| !skip.contains(t)) {
        let stamp = Stamp {
            tick,
            t_ns: tick * 40_000_000,
        };
        assert!(recorder.record(&StateMsg {
            stamp,
            state: StateKind::Engaged,
            fault: None,
            link: LinkState::Up
        }));
    }
    recorder.finish().unwrap();
}

#[test]
fn a_complete_recording_is_summarized_with_exit_0() {
    let dir = scratch("complete");
    let file = dir.join("run.mcap");
    write_recording(&file, 50, &[]);
    let out = pcr(&["record", "summarize", file.to_str().unwrap(), "--json"]);
    assert_success(&out);
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["complete"], true);
    let state = json["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/pcr/state")
        .unwrap();
    assert_eq!(state["message_count"], 50);
    assert_eq!(json["ticks"]["first"], 0);
    assert_eq!(json["ticks"]["last"], 49);
    let table = pcr(&["record", "summarize", file.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&table.stdout).contains("/pcr/state"));
}

#[test]
fn missing_ticks_exit_1() {
    let dir = scratch("gaps");
    let file = dir.join("gaps.mcap");
    write_recording(&file, 50, &[10, 11]);
    let out = pcr(&["record", "summarize", file.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["ticks"]["missing"], serde_json::json!([[10, 11]]));
}

#[test]
fn a_truncated_recording_is_flagged_and_recovered() {
    let dir = scratch("truncated");
    let file = dir.join("whole.mcap");
    write_recording(&file, 200, &[]);
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let damaged = pcr(&["record", "summarize", cut.to_str().unwrap(), "--json"]);
    assert_eq!(damaged.status.code(), Some(1));
    let json: serde_json::Value = serde_json::from_slice(&damaged.stdout).unwrap();
    assert_eq!(json["complete"], false);
    let fixed = dir.join("fixed.mcap");
    let recover = pcr(&[
        "record",
        "recover",
        cut.to_str().unwrap(),
        fixed.to_str().unwrap(),
    ]);
    assert_success(&recover);
    assert!(String::from_utf8_lossy(&recover.stdout).contains("recovered"));
    let again = pcr(&["record", "summarize", fixed.to_str().unwrap(), "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(json["complete"], true, "{json}");
    assert!(json["ticks"]["last"].as_u64().unwrap() > 0);
    assert!(json["ticks"]["missing"].as_array().unwrap().is_empty());
}

#[test]
fn a_file_that_is_not_mcap_exits_2() {
    let dir = scratch("notmcap");
    let file = dir.join("notes.mcap");
    std::fs::write(&file, "not a recording").unwrap();
    let out = pcr(&["record", "summarize", file.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("notes.mcap"));
}
