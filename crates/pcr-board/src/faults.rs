//! Fault injection: what can go wrong between the host and the board, as
//! plain seeded values (so a failing run can be replayed exactly).

use std::collections::VecDeque;

use rand::{RngExt, SeedableRng};
use rand_xorshift::XorShiftRng;
use serde::Deserialize;

/// Per-byte fault rates of one direction of the serial line.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LineFaults {
    /// Probability that a byte is lost.
    pub drop_rate: f64,
    /// Probability that a byte has one to eight bits flipped.
    pub corrupt_rate: f64,
    /// Probability that the line stalls before a byte (order is kept).
    pub delay_rate: f64,
    /// Length of one stall in milliseconds.
    pub delay_ms: f64,
}

impl LineFaults {
    /// True if every rate is a probability and the delay finite and not negative.
    pub fn is_valid(&self) -> bool {
        let p = |x: f64| (0.0..=1.0).contains(&x);
        p(self.drop_rate)
            && p(self.corrupt_rate)
            && p(self.delay_rate)
            && self.delay_ms.is_finite()
            && self.delay_ms >= 0.0
    }
}

/// An actuator made slow (worn gearbox, weak motor).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SlowActuator {
    /// Actuator index.
    pub index: usize,
    /// Speed as a fraction of nominal, 0..1.
    pub speed_scale: f64,
}

/// Everything the emulator can be told to break, from flags or a config section.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FaultOptions {
    /// Seed of the byte faults.
    pub seed: u64,
    /// Faults on bytes from the host to the board.
    pub to_board: LineFaults,
    /// Faults on bytes from the board to the host.
    pub to_host: LineFaults,
    /// Actuators jammed from the start.
    pub stuck: Vec<usize>,
    /// Actuators slowed from the start.
    pub slow: Vec<SlowActuator>,
    /// Board time (s) at which the board resets itself (fresh READY, lost state).
    pub reset_at_s: Option<f64>,
    /// Board time (s) at which the pseudo-terminal is closed (unplug).
    pub unplug_at_s: Option<f64>,
    /// Board time (s) from which telemetry frames are no longer sent.
    pub mute_telemetry_at_s: Option<f64>,
}

/// Counts of what a faulty line did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LineStats {
    /// Bytes dropped.
    pub dropped: u64,
    /// Bytes corrupted.
    pub corrupted: u64,
    /// Bytes that stalled the line (each held itself and the bytes behind it).
    pub delayed: u64,
}

impl std::fmt::Display for LineStats {
    /// `3 dropped, 0 corrupted, 12 delayed`: what `pcr emulate` prints when it stops.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} dropped, {} corrupted, {} delayed",
            self.dropped, self.corrupted, self.delayed
        )
    }
}

/// One direction of the serial line with faults applied.
#[derive(Debug)]
pub struct FaultyLine {
    faults: LineFaults,
    rng: XorShiftRng,
    held: VecDeque<(f64, u8)>,
    stats: LineStats,
}

impl FaultyLine {
    /// A line with `faults`, its randomness seeded by `seed`.
    pub fn new(faults: LineFaults, seed: u64) -> Self {
        Self {
            faults,
            rng: XorShiftRng::seed_from_u64(seed),
            held: VecDeque::new(),
            stats: LineStats::default(),
        }
    }

    /// Put bytes on the line at time `now_s`.
    pub fn push(&mut self, now_s: f64, bytes: &[u8]) {
        for &byte in bytes {
            if self.rng.random_bool(self.faults.drop_rate) {
                self.stats.dropped += 1;
                continue;
            }
            let mut byte = byte;
            if self.rng.random_bool(self.faults.corrupt_rate) {
                byte ^= self.rng.random_range(1..=u8::MAX);
                self.stats.corrupted += 1;
            }
            let mut release = self.held.back().map_or(now_s, |&(t, _)| t.max(now_s));
            if self.rng.random_bool(self.faults.delay_rate) {
                release += self.faults.delay_ms * 1e-3;
                self.stats.delayed += 1;
            }
            self.held.push_back((release, byte));
        }
    }

    /// Bytes that have come out of the line by `now_s`, in order.
    pub fn take(&mut self, now_s: f64) -> Vec<u8> {
        let mut out = Vec::new();
        while let Some(&(release, byte)) = self.held.front() {
            if release > now_s {
                break;
            }
            out.push(byte);
            self.held.pop_front();
        }
        out
    }

    /// Forget bytes in flight (unplug, reset).
    pub fn clear(&mut self) {
        self.held.clear();
    }

    /// What the line has done so far.
    pub fn stats(&self) -> LineStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clean_line_passes_everything_at_once() {
        let mut line = FaultyLine::new(LineFaults::default(), 1);
        line.push(0.0, &[1, 2, 3]);
        assert_eq!(line.take(0.0), vec![1, 2, 3]);
        assert_eq!(line.stats(), LineStats::default());
    }

    #[test]
    fn rates_are_honoured_and_seeded() {
        let faults = LineFaults {
            drop_rate: 0.1,
            corrupt_rate: 0.1,
            ..LineFaults::default()
        };
        let run = || {
            let mut line = FaultyLine::new(faults.clone(), 42);
            line.push(0.0, &[0x55; 10_000]);
            (line.take(0.0), line.stats())
        };
        let (bytes, stats) = run();
        assert_eq!(run(), (bytes.clone(), stats), "same seed, same faults");
        assert!((900..1100).contains(&stats.dropped), "{stats:?}");
        assert!((800..1000).contains(&stats.corrupted), "{stats:?}");
        assert_eq!(bytes.len() as u64, 10_000 - stats.dropped);
        let changed = bytes.iter().filter(|&&b| b != 0x55).count() as u64;
        assert_eq!(
            changed, stats.corrupted,
            "a corruption always changes the byte"
        );
    }

    #[test]
    fn rates_outside_0_to_1_and_bad_delays_are_invalid() {
        let ok = LineFaults {
            drop_rate: 1.0,
            delay_ms: 5.0,
            ..LineFaults::default()
        };
        assert!(ok.is_valid());
        for bad in [
            LineFaults {
                drop_rate: 1.5,
                ..ok.clone()
            },
            LineFaults {
                corrupt_rate: f64::NAN,
                ..ok.clone()
            },
            LineFaults {
                delay_ms: f64::INFINITY,
                ..ok.clone()
            },
            LineFaults {
                delay_ms: -1.0,
                ..ok.clone()
            },
        ] {
            assert!(!bad.is_valid(), "{bad:?}");
        }
    }

    #[test]
    fn a_stall_delays_the_rest_of_the_stream_in_order() {
        let faults = LineFaults {
            delay_rate: 1.0,
            delay_ms: 10.0,
            ..LineFaults::default()
        };
        let mut line = FaultyLine::new(faults, 3);
        line.push(0.0, &[1, 2]);
        assert!(line.take(0.0099).is_empty());
        assert_eq!(line.take(0.0101), vec![1]);
        assert_eq!(line.take(0.0201), vec![2]);
    }
}
