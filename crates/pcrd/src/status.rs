//! The operator's one-line live status: state, pose, strain margin, jaw angles, link
//! rate and the last fault. The tick publishes it into a watch channel (never
//! blocking); a task prints it a few times a second when stderr is a terminal.

use std::io::{IsTerminal, Write};
use std::time::Duration;

use pcr_teleop::ik::LEGS;
use pcr_teleop::teleop::{Event, StiffnessMode};
use pcr_teleop::TeleopState;
use tokio::sync::watch;

use crate::daemon::TickReport;
use crate::link::LinkCounters;
use crate::sensing::SensingSnapshot;
use crate::sources::InputStats;
use pcr_teleop::sensing::SensedWrench;

/// What the status line shows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StatusLine {
    /// Daemon time, s.
    pub time_s: f64,
    /// The core's state.
    pub state: String,
    /// Target position, mm.
    pub position_mm: [f64; 3],
    /// Largest tube strain of the last solve, if any.
    pub max_strain: Option<f64>,
    /// Commanded jaw angles, deg.
    pub jaw_deg: [f64; 2],
    /// Telemetry frames received so far.
    pub telemetry_frames: u64,
    /// The most recent fault, as text.
    pub last_fault: Option<String>,
    /// The link's and the input's trouble counters that are not zero, as text (empty
    /// on a clean line): they appear as soon as they move.
    pub trouble: String,
    /// Why the recording's file failed (`file: cause`), once it has.
    pub recording_failed: Option<String>,
    /// The tracker's streams that have no pose, in words (`TRACKER TipToTracker stale
    /// 0.3 s`), while any has none.
    pub tracker: Option<String>,
    /// The sensed tip force, when `[teleop.sensing]` has a source: `F 1.23+-0.08 N`, or
    /// why there is none.
    pub force: Option<String>,
    /// The stiffness mode, with `[teleop.stiffness]`: `STIFF on 0.123 mm` (the largest
    /// leg offset from `q_d`), `STIFF switching on` or `stiff off`.
    pub stiffness: Option<String>,
}

impl StatusLine {
    /// The status after `report`, keeping nothing from before except what the core
    /// carries (the last fault is taken from the state when one is latched).
    pub fn of(report: &TickReport) -> Self {
        let t = report.output.target.translation.vector * 1e3;
        let max_strain = report.output.search.map(|search| {
            search
                .accepted
                .map_or(search.full_outcome.max_strain, |a| a.outcome.max_strain)
                .into_iter()
                .fold(0.0, f64::max)
        });
        let last_fault = report.output.events.iter().rev().find_map(|e| match e {
            Event::FaultLatched(reason) => Some(reason.to_string()),
            Event::StartRefused(why) => Some(format!("start refused: {why}")),
            _ => None,
        });
        let last_fault = last_fault.or_else(|| match report.output.state {
            TeleopState::Fault(reason) => Some(reason.to_string()),
            _ if report.output.way_back_offered => Some(WAY_BACK_OFFERED.into()),
            _ => None,
        });
        Self {
            time_s: report.now.as_secs_f64(),
            state: state_name(report.output.state),
            position_mm: [t.x, t.y, t.z],
            max_strain,
            jaw_deg: report.jaw_rad.map(f64::to_degrees),
            telemetry_frames: report.link.counters.telemetry,
            last_fault,
            trouble: trouble(
                &report.link.counters,
                report.link.queue_dropped,
                &report.input_stats,
            ),
            recording_failed: None,
            tracker: report.tracker.as_ref().and_then(|t| t.trouble()),
            force: report
                .sensing
                .as_ref()
                .map(|s| force_text(s, report.sensed.as_ref())),
            stiffness: report
                .stiffness
                .map(|mode| stiffness_text(mode, report.stiffness_offsets_m)),
        }
    }

    /// The line as printed.
    pub fn render(&self, telemetry_hz: f64, strain_limit: f64) -> String {
        let [x, y, z] = self.position_mm;
        let margin = self.max_strain.map_or("  -  ".to_owned(), |e| {
            format!("{:+.2}%", (strain_limit - e) * 100.0)
        });
        let mut trouble = match self.trouble.is_empty() {
            true => String::new(),
            false => format!(" | {}", self.trouble),
        };
        if let Some(why) = &self.recording_failed {
            trouble.push_str(&format!(" | RECORDING FAILED {why}"));
        }
        if let Some(tracker) = &self.tracker {
            trouble.push_str(&format!(" | {tracker}"));
        }
        if let Some(force) = &self.force {
            trouble.push_str(&format!(" | {force}"));
        }
        if let Some(stiffness) = &self.stiffness {
            trouble.push_str(&format!(" | {stiffness}"));
        }
        format!(
            "{:8.1}s {:<12} p=({x:+6.2},{y:+6.2},{z:6.2})mm margin {margin} jaws {:5.1}/{:5.1}deg link {telemetry_hz:4.1}Hz fault {}{trouble}",
            self.time_s,
            self.state,
            self.jaw_deg[0],
            self.jaw_deg[1],
            self.last_fault.as_deref().unwrap_or("-"),
        )
    }
}

/// The sensed force as the operator reads it: its magnitude with the bound of its
/// largest-bound component, or why the core has none.
fn force_text(sensing: &SensingSnapshot, sensed: Option<&SensedWrench>) -> String {
    match (sensed, sensing.offsets_n) {
        (Some(w), _) => format!("F {:.2}+-{:.2} N", w.magnitude_n(), w.force_bound_n.max()),
        (None, None) => "F not zeroed".into(),
        (None, Some(_)) => "F STALE".into(),
    }
}

/// The stiffness mode as the operator reads it: on with its largest leg offset.
fn stiffness_text(mode: StiffnessMode, offsets_m: Option<[f64; LEGS]>) -> String {
    match (mode, offsets_m) {
        (StiffnessMode::On(_), Some(offsets)) => {
            let largest = offsets.iter().fold(0.0, |a: f64, v| a.max(v.abs()));
            format!("STIFF on {:.3} mm", largest * 1e3)
        }
        (StiffnessMode::On(_), None) => "STIFF on".into(),
        (StiffnessMode::Requested, _) => "STIFF switching on".into(),
        (StiffnessMode::Off, _) => "stiff off".into(),
    }
}

/// The non-zero trouble counters of the link and the input, `name count` each.
fn trouble(link: &LinkCounters, queue_dropped: u64, input: &InputStats) -> String {
    let counts = [
        ("bad-frames", link.decode_drops.total()),
        ("retries", link.config_retries),
        ("losses", link.losses),
        ("resets", link.board_resets),
        ("board-errors", link.board_errors),
        (
            "tx-dropped",
            link.outgoing_dropped + queue_dropped + link.setpoints_refused,
        ),
        ("write-failures", link.write_failures),
        ("input-rejected", input.rejected),
        ("input-dropped", input.dropped),
        ("input-lost", input.losses),
    ];
    counts
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(name, n)| format!("{name} {n}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// What the fault column says while a refused start offers a way back.
const WAY_BACK_OFFERED: &str =
    "start refused: hold the deadman to drive the legs back to the last accepted configuration";

fn state_name(state: TeleopState) -> String {
    match state {
        TeleopState::Disconnected => "disconnected".into(),
        TeleopState::Handshaking => "handshaking".into(),
        TeleopState::Starting => "starting".into(),
        TeleopState::WayBack => "WAY-BACK".into(),
        TeleopState::Idle => "idle".into(),
        TeleopState::Engaged => "ENGAGED".into(),
        TeleopState::Fault(_) => "FAULT".into(),
    }
}

/// Refresh period of the printed line.
const REFRESH: Duration = Duration::from_millis(200);

/// Prints the status line on stderr while it is a terminal, until the sender goes.
pub async fn print_status(mut status: watch::Receiver<StatusLine>, strain_limit: f64) {
    if !std::io::stderr().is_terminal() {
        return;
    }
    let mut last_frames = 0u64;
    let mut last_fault = None;
    let mut interval = tokio::time::interval(REFRESH);
    loop {
        interval.tick().await;
        if status.has_changed().is_err() {
            break;
        }
        let mut line = status.borrow_and_update().clone();
        let frames = line.telemetry_frames;
        let hz = frames.saturating_sub(last_frames) as f64 / REFRESH.as_secs_f64();
        last_frames = frames;
        if line.last_fault.is_some() {
            last_fault.clone_from(&line.last_fault);
        }
        line.last_fault.clone_from(&last_fault);
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\r\x1b[2K{}", line.render(hz, strain_limit));
        let _ = err.flush();
    }
    let _ = writeln!(std::io::stderr());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trouble_counters_appear_on_the_status_line_once_they_move() {
        let mut link = LinkCounters::default();
        let mut input = InputStats::default();
        assert_eq!(trouble(&link, 0, &input), "");
        link.decode_drops.crc = 3;
        link.config_retries = 1;
        input.rejected = 5;
        let text = trouble(&link, 0, &input);
        assert_eq!(text, "bad-frames 3 retries 1 input-rejected 5");
        let line = StatusLine {
            trouble: text,
            ..StatusLine::default()
        };
        assert!(line
            .render(25.0, 0.025)
            .ends_with("fault - | bad-frames 3 retries 1 input-rejected 5"));
        assert!(StatusLine::default()
            .render(25.0, 0.025)
            .ends_with("fault -"));
        let tracker = StatusLine {
            tracker: Some("TRACKER TipToTracker stale 0.3 s".into()),
            ..StatusLine::default()
        };
        assert!(tracker
            .render(25.0, 0.025)
            .ends_with("fault - | TRACKER TipToTracker stale 0.3 s"));
    }

    #[test]
    fn the_stiffness_mode_shows_its_largest_leg_offset() {
        assert_eq!(stiffness_text(StiffnessMode::Off, None), "stiff off");
        assert_eq!(
            stiffness_text(StiffnessMode::Requested, None),
            "STIFF switching on"
        );
        let gain = pcr_teleop::stiffness::StiffnessGain {
            pose: nalgebra::Isometry3::identity(),
            q_d_m: [0.0; LEGS],
            tau_d_n: [0.0; LEGS],
            k_p_inv_m_per_n: [[0.0; LEGS]; LEGS],
            alpha: 1.0,
            loop_radius: 0.7,
        };
        let offsets = [1e-5, -1.23e-4, 0.0, 0.0, 5e-5, 0.0];
        assert_eq!(
            stiffness_text(StiffnessMode::On(gain), Some(offsets)),
            "STIFF on 0.123 mm"
        );
    }
}
