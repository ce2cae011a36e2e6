//! Rules 4 and 5: nothing is lost from the record but what the recorder's queue counted
//! as dropped, and the daemon's memory does not grow.
//!
//! Rule 4 compares the per-channel sequence gaps of the MCAP (`pcr_record::summarize`)
//! with the `dropped` count of pcrd's closing "recording finished" log line: the gaps
//! may not exceed it, the file must be complete (summary and footer written), and the
//! line must be there. Rule 5 compares pcrd's resident set at the end with the sample
//! after warm-up: growth above [`RSS_TOLERANCE_BYTES`] is a violation.

use pcr_record::RecordingSummary;

/// Growth of the resident set allowed over a run, bytes (16 MiB). A daemon that holds
/// its buffers reaches its working set within the warm-up; what may still come is the
/// allocator's fragmentation and the tick-timing statistics (a few bytes a tick, about
/// 1.5 MB an hour at 25 Hz). A leak of a message a tick (a few hundred bytes) grows
/// more than this within an hour.
pub const RSS_TOLERANCE_BYTES: u64 = 16 << 20;

/// What rule 4 found.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct RecordFindings {
    /// Messages in the file.
    pub messages: u64,
    /// Sequence gaps over all channels.
    pub gaps: u64,
    /// The recorder's count of dropped messages (None: no closing line).
    pub dropped: Option<u64>,
    /// One line per problem.
    pub violations: Vec<String>,
}

/// Checks the recording's gaps against the recorder's count.
pub fn check_record(summary: &RecordingSummary, dropped: Option<u64>) -> RecordFindings {
    let gaps = summary.channels.iter().map(|c| c.sequence_gaps).sum();
    let mut found = RecordFindings {
        messages: summary.message_count(),
        gaps,
        dropped,
        violations: Vec::new(),
    };
    if !summary.complete {
        found.violations.push(format!(
            "the recording is not complete ({})",
            summary.damage.as_deref().unwrap_or("no footer")
        ));
    }
    match dropped {
        None => found
            .violations
            .push("pcrd's log has no \"recording finished\" line with `dropped`".into()),
        Some(dropped) if gaps > dropped => {
            let lossy: Vec<String> = summary
                .channels
                .iter()
                .filter(|c| c.sequence_gaps > 0)
                .map(|c| format!("{} {}", c.topic, c.sequence_gaps))
                .collect();
            found.violations.push(format!(
                "{gaps} messages missing from the record ({}), the recorder counted {dropped} dropped",
                lossy.join(", ")
            ));
        }
        Some(_) => {}
    }
    found
}

/// The `dropped` count of pcrd's closing "recording finished" line in its JSON log.
pub fn recorder_dropped(pcrd_log: &str) -> Option<u64> {
    pcrd_log
        .lines()
        .filter_map(|line| serde_json::from_str::<serde_json::Value>(line).ok())
        .filter(|v| v["fields"]["message"] == "recording finished")
        .filter_map(|v| v["fields"]["dropped"].as_u64())
        .next_back()
}

/// Checks the resident set's growth; the violation, if any.
pub fn check_memory(start_bytes: u64, end_bytes: u64) -> Option<String> {
    if start_bytes == 0 || end_bytes == 0 {
        return Some("pcrd's resident set was not sampled".into());
    }
    let growth = end_bytes.saturating_sub(start_bytes);
    (growth > RSS_TOLERANCE_BYTES).then(|| {
        format!(
            "pcrd's resident set grew {:.1} MiB ({:.1} to {:.1} MiB), more than {} MiB",
            mib(growth),
            mib(start_bytes),
            mib(end_bytes),
            RSS_TOLERANCE_BYTES >> 20
        )
    })
}

/// Bytes in MiB.
pub fn mib(bytes: u64) -> f64 {
    bytes as f64 / f64::from(1u32 << 20)
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcr_record::ChannelSummary;

    fn summary(gaps: u64, complete: bool) -> RecordingSummary {
        RecordingSummary {
            complete,
            damage: None,
            channels: vec![ChannelSummary {
                topic: "/pcr/state".into(),
                schema_name: "pcr.State".into(),
                message_count: 100,
                first_log_time_ns: Some(0),
                last_log_time_ns: Some(1),
                sequence_gaps: gaps,
            }],
            ticks: None,
            unreadable_ticks: 0,
        }
    }

    #[test]
    fn gaps_the_recorder_counted_are_no_violation_and_more_are() {
        assert!(check_record(&summary(3, true), Some(3))
            .violations
            .is_empty());
        let found = check_record(&summary(4, true), Some(3));
        assert_eq!(found.violations.len(), 1);
        assert!(found.violations[0].contains("/pcr/state 4"));
    }

    #[test]
    fn an_incomplete_file_or_a_missing_closing_line_is_a_violation() {
        assert_eq!(
            check_record(&summary(0, false), Some(0)).violations.len(),
            1
        );
        assert_eq!(check_record(&summary(0, true), None).violations.len(), 1);
    }

    #[test]
    fn the_closing_line_is_found_in_a_json_log() {
        let log = concat!(
            "{\"level\":\"INFO\",\"fields\":{\"message\":\"connected\"}}\n",
            "not json\n",
            "{\"level\":\"INFO\",\"fields\":{\"message\":\"recording finished\",\"messages\":10,\"dropped\":2}}\n",
        );
        assert_eq!(recorder_dropped(log), Some(2));
        assert_eq!(recorder_dropped("{}"), None);
    }

    #[test]
    fn memory_growth_beyond_the_tolerance_is_a_violation() {
        let start = 40 << 20;
        assert!(check_memory(start, start + (8 << 20)).is_none());
        assert!(check_memory(start, start + (17 << 20)).is_some());
        assert!(check_memory(0, start).is_some());
    }
}
