//! Replay of a recording's input (`--input replay:FILE.mcap`): the raw events of its
//! `/pcr/input` channel, whatever source made them (gamepad, SpaceMouse, pose stream,
//! script), fed to the same decoder on their original timing.
//!
//! Timing is the original tick grid: an event recorded on tick `k` is due
//! `(k - k0) · period` after the replay starts, `period` the recording's (its
//! `tick_hz` session key, or the mean tick spacing on `/pcr/state` for recordings
//! without it) and `k0` the tick the original session would have started a script
//! on: the tick after the first one that ended idle (the board up), or the first
//! event's tick when the recording never was idle. The replay starts the same way, so
//! both sessions count from the board coming up; events from before `k0` are due at
//! once. Each event is delivered on the replay tick (counted from the start) nearest
//! its due time, so at the recording's rate every event lands on the same tick as in
//! the original session, whatever the jitter of either and even where either's timer
//! skipped a late tick. The replay ends, like a script, at the recording's last tick.

use std::path::{Path, PathBuf};
use std::time::Duration;

use pcr_record::messages::{InputEvent, InputMsg, StateKind, StateMsg};
use pcr_teleop::input::gamepad::GamepadEvent;
use pcr_teleop::input::script::StepCommand;
use pcr_teleop::input::spacemouse::SpnavEvent;
use pcr_teleop::motion::Twist;

use crate::sources::{RawInput, RejectedInput};

/// The session key holding the tick rate of a recording (Hz).
pub const TICK_HZ_KEY: &str = "tick_hz";

/// Which decoder the replayed events need.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordedSource {
    /// Script steps.
    Script,
    /// Gamepad events (the replaying config needs a gamepad mapping).
    Gamepad,
    /// spacenavd events.
    SpaceMouse,
    /// Pose-stream samples.
    Pose,
}

/// A recording's input, ready to replay.
#[derive(Debug, Clone)]
pub struct Replay {
    /// The file.
    pub path: PathBuf,
    /// The source the events came from.
    pub source: RecordedSource,
    /// Each event with its due time after the start, in order.
    pub events: Vec<(Duration, RawInput)>,
    /// When the session ends after the start (the recording's last tick).
    pub end: Duration,
}

/// How an experiment's input is named on `/pcr/input` (`InputSpec::Experiment`'s debug
/// form, as the recorder writes every source).
const EXPERIMENT_SOURCE: &str = "Experiment(";

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot replay: {reason}", path.display())]
pub struct ReplayError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    pub reason: String,
}

impl Replay {
    /// Reads the input of the recording at `path`.
    pub fn load(path: &Path) -> Result<Self, ReplayError> {
        let fail = |reason: String| ReplayError {
            path: path.to_path_buf(),
            reason,
        };
        let inputs: Vec<InputMsg> =
            pcr_record::read_messages(path).map_err(|e| fail(e.to_string()))?;
        let states: Vec<StateMsg> =
            pcr_record::read_messages(path).map_err(|e| fail(e.to_string()))?;
        let session = pcr_record::read_session(path).map_err(|e| fail(e.to_string()))?;
        let period = tick_period(&session, &states).map_err(fail)?;
        if inputs
            .iter()
            .any(|m| m.source.starts_with(EXPERIMENT_SOURCE))
        {
            return Err(fail(
                "an experiment's recording: its playlist follows the robot and is not replayed; \
                 play the playlist again (pcr experiment run)"
                    .into(),
            ));
        }
        let first_event = inputs
            .first()
            .ok_or_else(|| fail("the recording has no input events".into()))?
            .stamp
            .tick;
        let first = start_tick(&states).unwrap_or(first_event);
        let due = |tick: u64| {
            let ticks = u32::try_from(tick.saturating_sub(first)).unwrap_or(u32::MAX);
            period.saturating_mul(ticks)
        };
        let (source, events) = timed_events(&inputs, due).map_err(fail)?;
        let last_tick = states.last().map_or(first, |s| s.stamp.tick);
        let end = due(last_tick).max(events.last().map_or(Duration::ZERO, |e| e.0));
        Ok(Self {
            path: path.to_path_buf(),
            source,
            events,
            end,
        })
    }
}

/// The recording's tick period: its `tick_hz` session key, else the mean spacing of
/// its ticks.
fn tick_period(
    session: &std::collections::BTreeMap<String, String>,
    states: &[StateMsg],
) -> Result<Duration, String> {
    match session.get(TICK_HZ_KEY) {
        Some(text) => period_of(text)
            .ok_or_else(|| format!("session key `{TICK_HZ_KEY}` = `{text}` is not a rate in Hz")),
        None => {
            mean_period(states).ok_or_else(|| "no tick rate: no `tick_hz` and too few ticks".into())
        }
    }
}

/// Every recorded event as the raw event it was, with its due time; all from one
/// source.
fn timed_events(
    inputs: &[InputMsg],
    due: impl Fn(u64) -> Duration,
) -> Result<(RecordedSource, Vec<(Duration, RawInput)>), String> {
    let mut source = None;
    let mut events = Vec::with_capacity(inputs.len());
    for (index, message) in inputs.iter().enumerate() {
        let (kind, event) = raw_input(&message.event)
            .map_err(|reason| format!("/pcr/input message {index}: {reason}"))?;
        match (source, kind) {
            (None, Some(kind)) => source = Some(kind),
            (Some(seen), Some(kind)) if seen != kind => {
                return Err(format!(
                    "/pcr/input message {index}: {kind:?} input after {seen:?} input"
                ))
            }
            _ => {}
        }
        events.push((due(message.stamp.tick), event));
    }
    let source = source.ok_or("the input has only source-lost events")?;
    Ok((source, events))
}

/// The tick a script would have started on: the one after the first idle tick.
pub fn start_tick(states: &[StateMsg]) -> Option<u64> {
    states
        .iter()
        .find(|s| s.state == StateKind::Idle)
        .map(|s| s.stamp.tick + 1)
}

fn period_of(tick_hz: &str) -> Option<Duration> {
    let hz: f64 = tick_hz.parse().ok()?;
    (hz.is_finite() && hz > 0.0).then(|| Duration::from_secs_f64(1.0 / hz))
}

fn mean_period(states: &[StateMsg]) -> Option<Duration> {
    let (first, last) = (states.first()?.stamp, states.last()?.stamp);
    let ticks = u32::try_from(last.tick.checked_sub(first.tick)?).ok()?;
    (ticks > 0).then(|| Duration::from_nanos(last.t_ns.saturating_sub(first.t_ns)) / ticks)
}

/// The raw event a recorded one was, and the source it needs (`None`: any source).
fn raw_input(event: &InputEvent) -> Result<(Option<RecordedSource>, RawInput), String> {
    use RecordedSource as S;
    Ok(match event {
        InputEvent::GamepadConnected => {
            (Some(S::Gamepad), RawInput::Gamepad(GamepadEvent::Connected))
        }
        InputEvent::GamepadDisconnected => (
            Some(S::Gamepad),
            RawInput::Gamepad(GamepadEvent::Disconnected),
        ),
        InputEvent::GamepadAxis { axis, value } => (
            Some(S::Gamepad),
            RawInput::Gamepad(GamepadEvent::Axis {
                axis: named(axis, "gamepad axis")?,
                value: *value,
            }),
        ),
        InputEvent::GamepadButton { button, pressed } => (
            Some(S::Gamepad),
            RawInput::Gamepad(GamepadEvent::Button {
                button: named(button, "gamepad button")?,
                pressed: *pressed,
            }),
        ),
        InputEvent::SpaceMouseMotion {
            translation,
            rotation,
            period_ms,
        } => (
            Some(S::SpaceMouse),
            RawInput::Spnav(SpnavEvent::Motion {
                translation: *translation,
                rotation: *rotation,
                period_ms: *period_ms,
            }),
        ),
        InputEvent::SpaceMouseButton {
            button_number,
            pressed,
        } => (
            Some(S::SpaceMouse),
            RawInput::Spnav(SpnavEvent::Button {
                button: *button_number,
                pressed: *pressed,
            }),
        ),
        InputEvent::PoseSample {
            t_s,
            pose,
            clutch,
            buttons,
        } => {
            let line = serde_json::json!({
                "t_s": t_s,
                "position_m": pose.position_m,
                "orientation_xyzw": pose.orientation_xyzw,
                "clutch": clutch,
                "buttons": buttons,
            });
            (Some(S::Pose), RawInput::Line(line.to_string()))
        }
        InputEvent::ScriptStep {
            at_s,
            deadman,
            linear_m_s,
            angular_rad_s,
            jaw_rad,
            clear_fault,
            go_home,
            zero_forces,
            toggle_stiffness,
            tip_wrench_n,
        } => {
            let [vx, vy, vz] = *linear_m_s;
            let [wx, wy, wz] = *angular_rad_s;
            (
                Some(S::Script),
                RawInput::Script(StepCommand {
                    at_s: *at_s,
                    deadman: *deadman,
                    twist: Twist::from_components([vx, vy, vz, wx, wy, wz]),
                    jaw_rad: *jaw_rad,
                    clear_fault: *clear_fault,
                    go_home: *go_home,
                    zero_forces: *zero_forces,
                    toggle_stiffness: *toggle_stiffness,
                    tip_wrench_n: *tip_wrench_n,
                }),
            )
        }
        InputEvent::SourceLost => (None, RawInput::Lost),
        InputEvent::Rejected { reason, excerpt } => (
            None,
            RawInput::Rejected(RejectedInput {
                reason: reason.clone(),
                excerpt: excerpt.clone(),
            }),
        ),
    })
}

/// A gamepad axis or button by its recorded (gilrs) name.
fn named<T: serde::de::DeserializeOwned>(name: &str, what: &str) -> Result<T, String> {
    serde_json::from_value(serde_json::Value::String(name.to_owned()))
        .map_err(|_| format!("unknown {what} `{name}`"))
}

/// The replay's clock: which events are due at a tick. It counts ticks rather than
/// reading the time, as the core does (it integrates one period per tick), so a tick
/// the timer skipped under load in either session shifts nothing.
#[derive(Debug, Clone)]
pub struct ReplayClock {
    events: Vec<(u64, RawInput)>,
    end_tick: u64,
    next: usize,
    started: bool,
    tick: Option<u64>,
}

impl ReplayClock {
    /// Plays `replay` on ticks of `period`: each event on the tick, counted from the
    /// start, nearest its due time.
    pub fn new(replay: Replay, period: Duration) -> Self {
        let ticks = |d: Duration| {
            let period_ns = period.as_nanos().max(1);
            u64::try_from((d.as_nanos() + period_ns / 2) / period_ns).unwrap_or(u64::MAX)
        };
        Self {
            events: replay
                .events
                .into_iter()
                .map(|(due, event)| (ticks(due), event))
                .collect(),
            end_tick: ticks(replay.end),
            next: 0,
            started: false,
            tick: None,
        }
    }

    /// Marks the start: the next [`Self::advance`] is tick 0.
    pub fn start(&mut self) {
        self.started = true;
    }

    /// Moves to the next tick (nothing before the start).
    pub fn advance(&mut self) {
        if self.started {
            self.tick = Some(self.tick.map_or(0, |t| t + 1));
        }
    }

    /// The next event due on this tick, if any.
    pub fn next_due(&mut self) -> Option<RawInput> {
        let tick = self.tick?;
        let (due, event) = self.events.get(self.next)?;
        if *due > tick {
            return None;
        }
        self.next += 1;
        Some(event.clone())
    }

    /// True once the replay has reached the recording's end.
    pub fn is_finished(&self) -> bool {
        self.tick.is_some_and(|t| t >= self.end_tick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn replay(events: &[(u64, RawInput)], end_ms: u64) -> Replay {
        Replay {
            path: "test.mcap".into(),
            source: RecordedSource::Script,
            events: events
                .iter()
                .map(|(ms, e)| (Duration::from_millis(*ms), e.clone()))
                .collect(),
            end: Duration::from_millis(end_ms),
        }
    }

    #[test]
    fn events_come_on_the_tick_nearest_their_time_and_the_replay_ends_on_time() {
        let events = [
            (0, RawInput::Lost),
            (79, RawInput::Lost),
            (101, RawInput::Lost),
        ];
        let mut clock = ReplayClock::new(replay(&events, 120), Duration::from_millis(40));
        clock.advance();
        assert!(clock.next_due().is_none(), "not started");
        clock.start();
        clock.advance();
        assert!(clock.next_due().is_some(), "tick 0");
        assert!(clock.next_due().is_none());
        clock.advance();
        assert!(clock.next_due().is_none(), "tick 1");
        clock.advance();
        // 79 ms is nearest tick 2 (80 ms), 101 ms is nearest tick 3 (120 ms).
        assert!(clock.next_due().is_some());
        assert!(clock.next_due().is_none());
        assert!(!clock.is_finished());
        clock.advance();
        assert!(clock.next_due().is_some());
        assert!(clock.is_finished());
    }

    fn message(tick: u64, event: InputEvent) -> InputMsg {
        InputMsg {
            stamp: pcr_record::Stamp {
                tick,
                t_ns: tick * 40_000_000,
            },
            source: "test".into(),
            event,
        }
    }

    #[test]
    fn events_are_timed_on_their_ticks_and_must_come_from_one_source() {
        let due = |tick: u64| Duration::from_millis(40 * tick.saturating_sub(10));
        let button = InputEvent::SpaceMouseButton {
            button_number: 0,
            pressed: true,
        };
        let inputs = [
            message(8, InputEvent::SourceLost),
            message(12, button.clone()),
        ];
        let (source, events) = timed_events(&inputs, due).unwrap();
        assert_eq!(source, RecordedSource::SpaceMouse);
        let times: Vec<_> = events.iter().map(|e| e.0).collect();
        assert_eq!(times, [Duration::ZERO, Duration::from_millis(80)]);
        let mixed = [
            message(12, button),
            message(13, InputEvent::GamepadConnected),
        ];
        assert_eq!(
            timed_events(&mixed, due).unwrap_err(),
            "/pcr/input message 1: Gamepad input after SpaceMouse input"
        );
        let lost_only = [message(12, InputEvent::SourceLost)];
        assert!(timed_events(&lost_only, due).is_err());
    }

    #[test]
    fn recorded_events_become_the_raw_events_they_were() {
        let axis = InputEvent::GamepadAxis {
            axis: "LeftStickX".into(),
            value: 0.5,
        };
        let (kind, raw) = raw_input(&axis).unwrap();
        assert_eq!(kind, Some(RecordedSource::Gamepad));
        assert!(matches!(
            raw,
            RawInput::Gamepad(GamepadEvent::Axis {
                axis: pcr_teleop::input::gamepad::AxisId::LeftStickX,
                value
            }) if value == 0.5
        ));
        let bad = InputEvent::GamepadButton {
            button: "Turbo".into(),
            pressed: true,
        };
        assert_eq!(
            raw_input(&bad).unwrap_err(),
            "unknown gamepad button `Turbo`"
        );
        let sample = InputEvent::PoseSample {
            t_s: 1.5,
            pose: pcr_record::messages::PoseMsg {
                position_m: [0.001, 0.0, -0.002],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            },
            clutch: true,
            buttons: vec![false, true],
        };
        let (_, RawInput::Line(line)) = raw_input(&sample).unwrap() else {
            panic!("a pose sample replays as a pose-stream line");
        };
        let parsed = pcr_teleop::input::pose_stream::PoseSample::parse(&line).unwrap();
        assert_eq!(parsed.position_m, [0.001, 0.0, -0.002]);
        assert!(parsed.clutch && parsed.buttons == [false, true]);
        assert_eq!(raw_input(&InputEvent::SourceLost).unwrap().0, None);
    }
}
