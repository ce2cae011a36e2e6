//! How a session went, as its exit code tells it: a scripted or replayed session is a
//! test of the robot (CI runs the demo), so one that faulted, lost its link or never
//! started must not exit 0. A live session is the operator's: faults in it are part of
//! the work, and it ends with 0 when the operator stops it.

use pcr_teleop::teleop::{Event, FaultReason};

use crate::cli::{EXIT_OK, EXIT_RUNTIME, EXIT_SESSION_FAULTED, EXIT_SESSION_NOT_STARTED};
use crate::daemon::{StopReason, TickObserver, TickReport};

/// Faults a session latched, by kind, as an observer of every tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SessionOutcome {
    /// Faults latched in all.
    pub faults: u64,
    /// Of them, link losses (the link down, back to handshaking or a new session).
    pub link_losses: u64,
    /// The first fault latched.
    pub first_fault: Option<FaultReason>,
}

impl TickObserver for SessionOutcome {
    fn observe(&mut self, report: &TickReport) {
        for event in &report.output.events {
            if let Event::FaultLatched(reason) = event {
                self.faults += 1;
                self.link_losses += u64::from(*reason == FaultReason::LinkLost);
                self.first_fault.get_or_insert(*reason);
            }
        }
    }
}

impl SessionOutcome {
    /// The exit code of a session that ended for `reason`; `timed` for a scripted or
    /// replayed one. Also logs why it is not 0.
    pub fn exit_code(&self, reason: StopReason, timed: bool) -> u8 {
        if reason == StopReason::PortUnusable {
            tracing::error!("the port can never be a board: stopped");
            return EXIT_RUNTIME;
        }
        if reason == StopReason::NeverStarted {
            tracing::error!("the scripted session never started: the board never came up");
            return EXIT_SESSION_NOT_STARTED;
        }
        match self.first_fault.filter(|_| timed) {
            Some(first) => {
                tracing::error!(
                    faults = self.faults,
                    link_losses = self.link_losses,
                    %first,
                    "the scripted session faulted"
                );
                EXIT_SESSION_FAULTED
            }
            None => EXIT_OK,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_timed_session_that_faulted_or_never_started_is_not_ok_a_live_one_is() {
        let clean = SessionOutcome::default();
        let faulted = SessionOutcome {
            faults: 2,
            link_losses: 1,
            first_fault: Some(FaultReason::LinkLost),
        };
        assert_eq!(clean.exit_code(StopReason::ScriptFinished, true), EXIT_OK);
        assert_eq!(
            faulted.exit_code(StopReason::ScriptFinished, true),
            EXIT_SESSION_FAULTED
        );
        assert_eq!(
            faulted.exit_code(StopReason::Signal, true),
            EXIT_SESSION_FAULTED
        );
        assert_eq!(faulted.exit_code(StopReason::Signal, false), EXIT_OK);
        assert_eq!(
            clean.exit_code(StopReason::NeverStarted, true),
            EXIT_SESSION_NOT_STARTED
        );
        assert_eq!(
            clean.exit_code(StopReason::PortUnusable, false),
            EXIT_RUNTIME
        );
    }
}
