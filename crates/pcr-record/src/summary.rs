//! `summarize`: what a recording holds, per channel, and whether any tick is missing.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use mcap::records::Record;
use serde::Serialize;

use crate::channel::Channel;
use crate::error::RecordError;
use crate::scan::RecordingBytes;

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ChannelSummary {
    /// Topic.
    pub topic: String,
    /// Schema name, empty when the channel has no schema.
    pub schema_name: String,
    /// Messages.
    pub message_count: u64,
    /// Earliest log time, ns (none without messages).
    pub first_log_time_ns: Option<u64>,
    /// Latest log time, ns.
    pub last_log_time_ns: Option<u64>,
    /// Sequence numbers missing between the lowest and highest seen (dropped messages).
    pub sequence_gaps: u64,
}

/// The ticks seen on `/pcr/state` (recorded once every tick).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TickRange {
    /// First tick.
    pub first: u64,
    /// Last tick.
    pub last: u64,
    /// Ticks between `first` and `last` with no state message, as inclusive ranges.
    pub missing: Vec<[u64; 2]>,
}

impl TickRange {
    /// Number of ticks missing.
    pub fn missing_count(&self) -> u64 {
        self.missing.iter().map(|[a, b]| b - a + 1).sum()
    }
}

/// What a recording holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecordingSummary {
    /// The file ends with a valid summary section and footer.
    pub complete: bool,
    /// Why reading stopped before the end of the file (a truncated or damaged tail).
    pub damage: Option<String>,
    /// Every channel, in channel-id order.
    pub channels: Vec<ChannelSummary>,
    /// The ticks on `/pcr/state`, when there is any state message.
    pub ticks: Option<TickRange>,
    /// `/pcr/state` messages whose JSON has no `tick` (not written by this crate).
    pub unreadable_ticks: u64,
}

impl RecordingSummary {
    /// The channel with this topic.
    pub fn channel(&self, topic: &str) -> Option<&ChannelSummary> {
        self.channels.iter().find(|c| c.topic == topic)
    }

    /// Messages on all channels.
    pub fn message_count(&self) -> u64 {
        self.channels.iter().map(|c| c.message_count).sum()
    }
}

/// Reads `path` (complete or truncated) and summarises it.
pub fn summarize(path: &Path) -> Result<RecordingSummary, RecordError> {
    let file = RecordingBytes::read(path)?;
    let mut tally = Tally::default();
    let damage = file.scan(|record| {
        tally.add(record);
        Ok(())
    })?;
    Ok(tally.into_summary(file.is_complete(), damage))
}

/// Counts accumulated while scanning.
#[derive(Default)]
struct Tally {
    schema_names: BTreeMap<u16, String>,
    channels: BTreeMap<u16, (String, u16)>,
    sequences: BTreeMap<u16, Vec<u32>>,
    times: BTreeMap<u16, (u64, u64)>,
    ticks: Vec<u64>,
    unreadable_ticks: u64,
}

impl Tally {
    fn add(&mut self, record: Record<'_>) {
        match record {
            Record::Schema { header, .. } => {
                self.schema_names.insert(header.id, header.name);
            }
            Record::Channel(channel) => {
                self.channels
                    .insert(channel.id, (channel.topic, channel.schema_id));
            }
            Record::Message { header, data } => {
                let id = header.channel_id;
                self.sequences.entry(id).or_default().push(header.sequence);
                let range = self.times.entry(id).or_insert((u64::MAX, 0));
                *range = (range.0.min(header.log_time), range.1.max(header.log_time));
                if self.is_state_channel(id) {
                    self.add_tick(&data);
                }
            }
            _ => {}
        }
    }

    fn is_state_channel(&self, id: u16) -> bool {
        self.channels
            .get(&id)
            .is_some_and(|(topic, _)| topic == Channel::State.topic())
    }

    fn add_tick(&mut self, data: &[u8]) {
        let tick = serde_json::from_slice::<serde_json::Value>(data)
            .ok()
            .and_then(|v| v.get("tick").and_then(serde_json::Value::as_u64));
        match tick {
            Some(tick) => self.ticks.push(tick),
            None => self.unreadable_ticks += 1,
        }
    }

    fn into_summary(mut self, complete: bool, damage: Option<String>) -> RecordingSummary {
        let channels = self
            .channels
            .iter()
            .map(|(id, (topic, schema_id))| {
                let sequences = self.sequences.remove(id).unwrap_or_default();
                let times = self.times.get(id).copied();
                ChannelSummary {
                    topic: topic.clone(),
                    schema_name: self
                        .schema_names
                        .get(schema_id)
                        .cloned()
                        .unwrap_or_default(),
                    message_count: sequences.len() as u64,
                    first_log_time_ns: times.map(|t| t.0),
                    last_log_time_ns: times.map(|t| t.1),
                    sequence_gaps: missing_between(sequences),
                }
            })
            .collect();
        RecordingSummary {
            complete,
            damage,
            channels,
            ticks: tick_range(self.ticks),
            unreadable_ticks: self.unreadable_ticks,
        }
    }
}

/// Numbers missing between the lowest and highest of `sequences` (duplicates ignored).
fn missing_between(mut sequences: Vec<u32>) -> u64 {
    sequences.sort_unstable();
    sequences.dedup();
    match (sequences.first(), sequences.last()) {
        (Some(&lo), Some(&hi)) => u64::from(hi - lo) + 1 - sequences.len() as u64,
        _ => 0,
    }
}

fn tick_range(mut ticks: Vec<u64>) -> Option<TickRange> {
    ticks.sort_unstable();
    ticks.dedup();
    let (&first, &last) = (ticks.first()?, ticks.last()?);
    let missing = ticks
        .windows(2)
        .filter(|w| w[1] > w[0] + 1)
        .map(|w| [w[0] + 1, w[1] - 1])
        .collect();
    Some(TickRange {
        first,
        last,
        missing,
    })
}

impl fmt::Display for RecordingSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let state = if self.complete {
            "complete"
        } else {
            "INCOMPLETE (no summary/footer: run `pcr record recover`)"
        };
        writeln!(f, "recording: {state}")?;
        if let Some(damage) = &self.damage {
            writeln!(f, "reading stopped early: {damage}")?;
        }
        writeln!(
            f,
            "{:<16} {:<26} {:>8} {:>10} {:>10} {:>5}",
            "topic", "schema", "messages", "first_s", "last_s", "gaps"
        )?;
        for c in &self.channels {
            let secs =
                |t: Option<u64>| t.map_or("-".to_string(), |t| format!("{:.3}", t as f64 * 1e-9));
            writeln!(
                f,
                "{:<16} {:<26} {:>8} {:>10} {:>10} {:>5}",
                c.topic,
                c.schema_name,
                c.message_count,
                secs(c.first_log_time_ns),
                secs(c.last_log_time_ns),
                c.sequence_gaps
            )?;
        }
        match &self.ticks {
            Some(t) => write!(
                f,
                "ticks {}..={}: {} missing",
                t.first,
                t.last,
                t.missing_count()
            ),
            None => write!(f, "no ticks (no /pcr/state message)"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_sequences_are_counted_between_lowest_and_highest() {
        assert_eq!(missing_between(vec![]), 0);
        assert_eq!(missing_between(vec![3, 4, 5]), 0);
        assert_eq!(missing_between(vec![5, 3, 4, 4]), 0);
        assert_eq!(missing_between(vec![0, 1, 4, 7]), 4);
    }

    #[test]
    fn missing_ticks_are_reported_as_ranges() {
        assert_eq!(tick_range(vec![]), None);
        let range = tick_range(vec![10, 11, 14, 12, 18]).unwrap();
        assert_eq!((range.first, range.last), (10, 18));
        assert_eq!(range.missing, vec![[13, 13], [15, 17]]);
        assert_eq!(range.missing_count(), 4);
    }
}
