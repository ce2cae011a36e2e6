//! Recordings written by the Recorder, read back with the mcap crate, summarised,
//! truncated and recovered.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;

use std::time::Duration;

use common::{record_session, record_tick, temp_path};
use pcr_record::messages::{SetpointsMsg, StateMsg};
use pcr_record::{recover, summarize, Channel, RecordError, Recorder, RecorderConfig};

const TICKS: u64 = 120;
/// Per-tick messages of the session in `common` that are not periodic.
const GATE_REJECTIONS: u64 = 12;

fn session(
    name: &str,
) -> (
    tempfile::TempDir,
    std::path::PathBuf,
    pcr_record::RecordStats,
) {
    let (dir, path) = temp_path(name);
    let stats = record_session(
        &path,
        TICKS,
        Duration::from_millis(1),
        Duration::from_millis(20),
    );
    (dir, path, stats)
}

#[test]
fn summary_counts_every_channel_and_finds_no_missing_tick() {
    let (_dir, path, stats) = session("run.mcap");
    assert_eq!(stats.dropped, 0);
    let summary = summarize(&path).unwrap();
    assert!(summary.complete);
    assert_eq!(summary.damage, None);
    assert_eq!(summary.channels.len(), Channel::ALL.len());
    for channel in Channel::ALL {
        let c = summary.channel(channel.topic()).unwrap();
        assert_eq!(c.schema_name, channel.schema_name());
        assert_eq!(
            c.message_count,
            stats.written[channel.topic()],
            "{}",
            c.topic
        );
        assert_eq!(c.sequence_gaps, 0, "{}", c.topic);
    }
    // The session has one extra (failed) solve at tick 7.
    assert_eq!(summary.channel("/pcr/ik").unwrap().message_count, TICKS + 1);
    for topic in ["/pcr/state", "/pcr/setpoints", "/tf", "/scene"] {
        let c = summary.channel(topic).unwrap();
        assert_eq!(c.message_count, TICKS, "{topic}");
        assert_eq!(c.first_log_time_ns, Some(0));
        assert_eq!(c.last_log_time_ns, Some((TICKS - 1) * common::TICK_NS));
    }
    assert_eq!(
        summary.channel("/pcr/gate").unwrap().message_count,
        TICKS + GATE_REJECTIONS
    );
    assert_eq!(summary.channel("/pcr/faults").unwrap().message_count, 1);
    let ticks = summary.ticks.clone().unwrap();
    assert_eq!(
        (ticks.first, ticks.last, ticks.missing_count()),
        (0, TICKS - 1, 0)
    );
    let text = summary.to_string();
    assert!(text.contains("recording: complete"), "{text}");
    assert!(text.contains("/pcr/setpoints"), "{text}");
}

#[test]
fn read_messages_gives_one_channel_back_as_written_and_names_what_is_wrong() {
    let (_dir, path, stats) = session("read.mcap");
    let setpoints: Vec<SetpointsMsg> = pcr_record::read_messages(&path).unwrap();
    assert_eq!(setpoints.len() as u64, stats.written["/pcr/setpoints"]);
    for (tick, m) in setpoints.iter().enumerate() {
        assert_eq!(m.seq, tick as u64);
        // Bit for bit: a replay depends on it.
        assert_eq!(m.legs_m, common::leg_setpoints(tick as u64));
    }
    let session = pcr_record::read_session(&path).unwrap();
    assert_eq!(session["config"], "config/gripper-pcr.toml");

    // The magic and nothing readable: no channel.
    let (_other, damaged) = temp_path("damaged.mcap");
    std::fs::write(&damaged, [mcap::MAGIC, b"junk"].concat()).unwrap();
    match pcr_record::read_messages::<StateMsg>(&damaged) {
        Err(RecordError::MissingChannel { topic, .. }) => assert_eq!(topic, "/pcr/state"),
        other => panic!("expected a missing channel, got {other:?}"),
    }
    // A /pcr/state message that is not a state.
    let (_third, bad) = temp_path("bad.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&bad).unwrap());
    let mut writer = mcap::Writer::new(file).unwrap();
    let channel = writer
        .add_channel(0, "/pcr/state", "json", &Default::default())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence: 3,
        log_time: 0,
        publish_time: 0,
    };
    writer
        .write_to_known_channel(&header, b"{\"tick\":1}")
        .unwrap();
    writer.finish().unwrap();
    drop(writer);
    match pcr_record::read_messages::<StateMsg>(&bad) {
        Err(e @ RecordError::BadMessage { .. }) => {
            let text = e.to_string();
            assert!(text.contains("`/pcr/state` message 3"), "{text}");
        }
        other => panic!("expected a bad message, got {other:?}"),
    }
}

#[test]
fn messages_read_back_with_the_mcap_crate_as_written() {
    let (_dir, path, _) = session("roundtrip.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let mut setpoints = Vec::new();
    let mut states = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let schema = message
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(message.channel.message_encoding, "json");
        assert_eq!(message.log_time, message.publish_time);
        match message.channel.topic.as_str() {
            "/pcr/setpoints" => {
                let m: SetpointsMsg = serde_json::from_slice(&message.data).unwrap();
                assert_eq!(message.log_time, m.stamp.t_ns);
                assert_eq!(u64::from(message.sequence), m.seq);
                setpoints.push(m);
            }
            "/pcr/state" => {
                let m: StateMsg = serde_json::from_slice(&message.data).unwrap();
                assert_eq!(u64::from(message.sequence), m.stamp.tick);
                states += 1;
            }
            _ => {}
        }
    }
    assert_eq!(states, TICKS);
    assert_eq!(setpoints.len() as u64, TICKS);
    assert!(setpoints.iter().enumerate().all(|(i, m)| m.seq == i as u64));
    // The session metadata record is there.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let index = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == pcr_record::SESSION_METADATA)
        .expect("session metadata");
    let metadata = mcap::read::metadata(&bytes, index).unwrap();
    assert_eq!(metadata.metadata["config"], "config/gripper-pcr.toml");
    // Flushed about every 20 ms over > 120 ms: several chunks, not one.
    assert!(
        summary.chunk_indexes.len() >= 3,
        "{} chunks",
        summary.chunk_indexes.len()
    );
}

/// Messages held by the chunks that end before `cut` in a complete recording.
fn messages_in_chunks_before(bytes: &[u8], cut: usize) -> u64 {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    summary
        .chunk_indexes
        .iter()
        .filter(|c| (c.chunk_start_offset + c.chunk_length) as usize <= cut)
        .map(|c| summary.stream_chunk(bytes, c).unwrap().count() as u64)
        .sum()
}

#[test]
fn a_truncated_recording_is_recovered_with_every_complete_chunk() {
    let (dir, path, stats) = session("crashed.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    // Cut in the middle of a chunk half-way through, as a crash mid-write would.
    let middle = &summary.chunk_indexes[summary.chunk_indexes.len() / 2];
    let cut = (middle.chunk_start_offset + middle.chunk_length / 2) as usize;
    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..cut]).unwrap();

    let damaged = summarize(&truncated).unwrap();
    assert!(!damaged.complete);
    assert!(damaged.damage.is_some());
    assert!(damaged.to_string().contains("INCOMPLETE"));
    assert!(
        mcap::Summary::read(&bytes[..cut]).is_err()
            || mcap::Summary::read(&bytes[..cut]).unwrap().is_none()
    );

    let recovered = dir.path().join("recovered.mcap");
    let report = recover(&truncated, &recovered).unwrap();
    let expected = messages_in_chunks_before(&bytes, cut);
    assert!(expected > 0 && expected < stats.total_written());
    assert_eq!(report.messages, expected);
    assert_eq!(report.orphan_messages, 0);
    assert!(report.damage.is_some());

    let fixed = summarize(&recovered).unwrap();
    assert!(fixed.complete);
    assert_eq!(fixed.damage, None);
    assert_eq!(fixed.message_count(), expected);
    assert_eq!(fixed.channels.len(), Channel::ALL.len());
    let ticks = fixed.ticks.unwrap();
    assert_eq!((ticks.first, ticks.missing_count()), (0, 0));
    assert!(ticks.last > 0 && ticks.last < TICKS - 1, "{ticks:?}");
    // The recovered file reads strictly (with end magic) and each message is the original.
    let fixed_bytes = std::fs::read(&recovered).unwrap();
    let original: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .collect();
    for (i, message) in mcap::MessageStream::new(&fixed_bytes).unwrap().enumerate() {
        let message = message.unwrap();
        assert_eq!(message.channel.topic, original[i].channel.topic);
        assert_eq!(message.sequence, original[i].sequence);
        assert_eq!(message.data, original[i].data);
    }
}

#[test]
fn recovering_a_complete_recording_keeps_everything() {
    let (dir, path, stats) = session("whole.mcap");
    let out = dir.path().join("copy.mcap");
    let report = recover(&path, &out).unwrap();
    assert_eq!(report.messages, stats.total_written());
    assert_eq!(report.damage, None);
    assert_eq!(summarize(&out).unwrap(), summarize(&path).unwrap());
}

#[test]
fn a_full_queue_drops_and_counts_and_the_gaps_show_in_the_summary() {
    let (_dir, path) = temp_path("flood.mcap");
    let rec = Recorder::start(RecorderConfig {
        path: Some(path.clone()),
        queue_capacity: 1,
        ..RecorderConfig::default()
    })
    .unwrap();
    let setpoints = |tick: u64| SetpointsMsg {
        stamp: pcr_record::Stamp { tick, t_ns: tick },
        seq: tick,
        legs_m: [0.0; 6],
        cables_m: [0.0; 4],
        jaw_rad: [0.0; 2],
    };
    let flood = 20_000;
    let mut refused = 0;
    for tick in 0..flood {
        if !rec.record(&setpoints(tick)) {
            refused += 1;
        }
    }
    // One more once the writer has caught up, so that the flood's drops lie before a
    // written message (drops after the last one are no gap).
    let mut tries = 0;
    while !rec.record(&setpoints(flood)) {
        refused += 1;
        tries += 1;
        assert!(tries < 10_000, "the writer never caught up");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let sent = flood + 1 + tries;
    assert_eq!(rec.dropped(), refused);
    let stats = rec.finish().unwrap();
    assert!(stats.dropped > 0, "a queue of one never filled");
    assert_eq!(stats.dropped, refused);
    assert_eq!(stats.written["/pcr/setpoints"] + stats.dropped, sent);
    let channel = summarize(&path)
        .unwrap()
        .channel("/pcr/setpoints")
        .cloned()
        .unwrap();
    assert_eq!(channel.message_count, sent - refused);
    // Drops after the last written message do not show as gaps; all others do.
    assert!(channel.sequence_gaps <= refused && channel.sequence_gaps > 0);
}

#[test]
fn dropping_a_recorder_still_finishes_the_file() {
    let (_dir, path) = temp_path("dropped.mcap");
    {
        let rec = Recorder::start(RecorderConfig {
            path: Some(path.clone()),
            ..RecorderConfig::default()
        })
        .unwrap();
        for tick in 0..5 {
            record_tick(&rec, tick);
        }
    }
    let summary = summarize(&path).unwrap();
    assert!(summary.complete);
    assert_eq!(summary.channel("/pcr/state").unwrap().message_count, 5);
}

#[test]
fn bad_paths_are_clear_errors() {
    let (dir, _) = temp_path("unused");
    let missing_dir = dir.path().join("no/such/dir/run.mcap");
    let err = Recorder::start(RecorderConfig {
        path: Some(missing_dir.clone()),
        ..RecorderConfig::default()
    })
    .unwrap_err();
    assert!(
        matches!(&err, RecordError::Io { path, .. } if *path == missing_dir),
        "{err}"
    );

    // A device that takes no data: the schemas written at start already fail.
    let full = Recorder::start(RecorderConfig {
        path: Some("/dev/full".into()),
        ..RecorderConfig::default()
    })
    .unwrap_err();
    assert!(matches!(full, RecordError::Write { .. }), "{full}");
    let text = full.to_string();
    assert!(
        text.starts_with("/dev/full: ") && text.contains("No space left on device"),
        "{text}"
    );

    let not_mcap = dir.path().join("notes.txt");
    std::fs::write(&not_mcap, b"hello").unwrap();
    assert!(matches!(
        summarize(&not_mcap),
        Err(RecordError::NotMcap { .. })
    ));
    let out = dir.path().join("out.mcap");
    assert!(matches!(
        recover(&not_mcap, &out),
        Err(RecordError::NotMcap { .. })
    ));
    assert!(!out.exists(), "a refused recovery writes nothing");
    let (_keep, recording) = temp_path("in_place.mcap");
    record_session(&recording, 3, Duration::ZERO, Duration::from_secs(1));
    let before = std::fs::read(&recording).unwrap();
    assert!(matches!(
        recover(&recording, &recording),
        Err(RecordError::RecoverInPlace { .. })
    ));
    assert_eq!(std::fs::read(&recording).unwrap(), before);
    assert!(matches!(
        summarize(&dir.path().join("absent.mcap")),
        Err(RecordError::Io { .. })
    ));
}

#[test]
fn a_recording_still_being_written_is_recoverable_up_to_the_last_flush() {
    let (dir, path) = temp_path("live.mcap");
    let flush = Duration::from_millis(30);
    let rec = Recorder::start(RecorderConfig {
        path: Some(path.clone()),
        flush_interval: flush,
        ..RecorderConfig::default()
    })
    .unwrap();
    for tick in 0..10 {
        record_tick(&rec, tick);
    }
    // What a crash now would leave: the bytes on disk, no summary, no footer.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let crashed = dir.path().join("crashed.mcap");
    let recovered = dir.path().join("recovered.mcap");
    let ticks = loop {
        std::thread::sleep(flush * 2);
        std::fs::copy(&path, &crashed).unwrap();
        assert!(!summarize(&crashed).unwrap().complete);
        recover(&crashed, &recovered).unwrap();
        match summarize(&recovered).unwrap().ticks {
            Some(ticks) if ticks.last == 9 => break ticks,
            _ => assert!(std::time::Instant::now() < deadline, "never flushed"),
        }
    };
    assert_eq!((ticks.first, ticks.missing_count()), (0, 0));
    rec.finish().unwrap();
}
