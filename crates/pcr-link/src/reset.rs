//! Sans-IO detection of a board reset from the frames the host receives
//! (docs/protocol.md Sec. 2, step 5): an unsolicited READY, or a board clock that went back.

use crate::message::{Message, Ready};

/// Why the host should assume the board reset (and repeat the configuration handshake).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResetEvidence {
    /// The board announced itself again.
    Ready(Ready),
    /// `board_time_ms` in TELEMETRY or FAULT went backwards.
    ClockWentBack {
        /// Board time of the previous frame.
        before_ms: u32,
        /// Board time of this frame.
        now_ms: u32,
    },
}

/// Watches the board clock across frames.
#[derive(Debug, Clone, Default)]
pub struct ResetDetector {
    last_board_time_ms: Option<u32>,
}

/// A clock step back by less than this is the u32 wrap after 49.7 days, not a reset.
const WRAP_WINDOW_MS: u32 = 1 << 31;

impl ResetDetector {
    /// A detector that has seen nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget the clock (call after a completed handshake).
    pub fn clear(&mut self) {
        self.last_board_time_ms = None;
    }

    /// Looks at one received message; `Some` if it shows the board reset.
    pub fn observe(&mut self, message: &Message) -> Option<ResetEvidence> {
        let now_ms = match message {
            Message::Ready(ready) => {
                self.clear();
                return Some(ResetEvidence::Ready(*ready));
            }
            Message::Telemetry(t) => t.board_time_ms,
            Message::Fault(f) => f.board_time_ms,
            _ => return None,
        };
        let before = self.last_board_time_ms.replace(now_ms)?;
        let went_back = now_ms < before && before - now_ms < WRAP_WINDOW_MS;
        went_back.then_some(ResetEvidence::ClockWentBack {
            before_ms: before,
            now_ms,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{BoardState, ConfigSource, FaultReport, Faults};

    fn fault_at(board_time_ms: u32) -> Message {
        Message::Fault(FaultReport {
            faults: Faults::WATCHDOG,
            new_faults: Faults::WATCHDOG,
            actuator_mask: 0,
            board_time_ms,
            setpoint_seq: 0,
        })
    }

    #[test]
    fn a_clock_that_goes_back_is_a_reset_and_a_wrap_is_not() {
        let mut d = ResetDetector::new();
        assert_eq!(d.observe(&fault_at(5_000)), None);
        assert_eq!(d.observe(&fault_at(5_040)), None);
        assert_eq!(
            d.observe(&fault_at(120)),
            Some(ResetEvidence::ClockWentBack {
                before_ms: 5_040,
                now_ms: 120
            })
        );
        assert_eq!(d.observe(&fault_at(u32::MAX - 10)), None);
        assert_eq!(d.observe(&fault_at(30)), None, "wrap after 49.7 days");
    }

    #[test]
    fn an_unsolicited_ready_is_a_reset() {
        let ready = Ready {
            firmware_major: 0,
            firmware_minor: 1,
            firmware_patch: 0,
            protocol_version: 1,
            actuator_count: 10,
            reset_cause: 0x02,
            config_source: ConfigSource::Eeprom,
            state: BoardState::Idle,
        };
        let mut d = ResetDetector::new();
        d.observe(&fault_at(9_000));
        assert_eq!(
            d.observe(&Message::Ready(ready)),
            Some(ResetEvidence::Ready(ready))
        );
        assert_eq!(
            d.observe(&fault_at(10)),
            None,
            "the clock restarts after READY"
        );
        assert_eq!(d.observe(&Message::Hello), None);
    }
}
