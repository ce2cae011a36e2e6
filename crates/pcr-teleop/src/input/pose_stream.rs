//! Absolute pose devices (a Geomagic Touch, a tracker) as newline-delimited JSON, and
//! the clutch that maps device motion relative to where it was engaged.
//!
//! One sample per line:
//! `{"t_s": 12.5, "position_m": [x, y, z], "orientation_xyzw": [x, y, z, w],
//!   "clutch": true, "buttons": [false, true]}`.
//! `t_s` is the device's own clock (samples not newer than the last are dropped);
//! freshness is judged by arrival time. The clutch flag is this device's deadman, and
//! like every deadman it must be *pressed* to drive: a stream that (re)connects or
//! resumes after a stall with the clutch already held stays disabled until the clutch
//! has been seen released.
//!
//! [`LineFramer`] splits the byte stream into lines at the edge: bounded in length
//! ([`MAX_LINE_BYTES`]) and checked for UTF-8, so a client that never sends a newline,
//! or sends binary, costs a counted rejection and never memory or the tick's time.

use std::time::Duration;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::buttons::{ActiveRoles, ButtonAssignment};
use super::{Freshness, Motion, OperatorCommand};
use crate::settings_error::{check_range, SettingsError};

/// One sample of the stream, as sent.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSample {
    /// Device timestamp, s.
    pub t_s: f64,
    /// Stylus position in the device frame, m.
    pub position_m: [f64; 3],
    /// Stylus orientation as a unit quaternion `[x, y, z, w]`.
    pub orientation_xyzw: [f64; 4],
    /// Clutch held: the device drives the robot only while true.
    pub clutch: bool,
    /// Other buttons, numbered from 0.
    #[serde(default)]
    pub buttons: Vec<bool>,
}

/// Why a line was not accepted.
#[derive(Debug, Error)]
pub enum PoseStreamError {
    /// Not a JSON sample of the expected shape.
    #[error("bad pose sample: {0}")]
    Json(#[from] serde_json::Error),
    /// A number is NaN or infinite.
    #[error("pose sample has a non-finite number")]
    NonFinite,
    /// The quaternion is far from unit length (norm given).
    #[error("orientation quaternion has norm {0}, expected 1")]
    NotUnitQuaternion(f64),
    /// The timestamp is not after the last accepted one.
    #[error("sample at t = {t_s} s is not newer than the last one at {last_s} s")]
    OutOfOrder {
        /// This sample's time.
        t_s: f64,
        /// The last accepted time.
        last_s: f64,
    },
}

/// Quaternions whose norm is within this of 1 are renormalised, others rejected.
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

impl PoseSample {
    /// Parses and validates one line.
    pub fn parse(line: &str) -> Result<Self, PoseStreamError> {
        let sample: Self = serde_json::from_str(line)?;
        let numbers = sample
            .position_m
            .iter()
            .chain(&sample.orientation_xyzw)
            .chain([&sample.t_s]);
        if !numbers.into_iter().all(|v| v.is_finite()) {
            return Err(PoseStreamError::NonFinite);
        }
        let [x, y, z, w] = sample.orientation_xyzw;
        let norm = Quaternion::new(w, x, y, z).norm();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(PoseStreamError::NotUnitQuaternion(norm));
        }
        Ok(sample)
    }

    /// The device pose.
    pub fn pose(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.orientation_xyzw;
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.position_m)),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        )
    }
}

/// Pose stream settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseStreamSettings {
    /// No sample for this long makes the stream stale (zero command), ms. Default 100.
    #[serde(default = "default_stale_after_ms")]
    pub stale_after_ms: u64,
    /// Jaw rate while a jaw button is held, deg/s. Default 45.
    #[serde(default = "default_jaw_deg_s")]
    pub jaw_deg_s: f64,
    /// Roles of the numbered buttons. Default none.
    #[serde(default)]
    pub buttons: Vec<ButtonAssignment>,
    /// Force feedback: the device is sent this many newtons per newton the robot senses
    /// (a session with `[teleop.sensing]`; TCP clients only). Default 1.
    #[serde(default = "default_force_feedback_scale")]
    pub force_feedback_scale: f64,
    /// The largest force the device is sent, N: a larger one keeps its direction at
    /// this magnitude. Default 0.8 (below a Geomagic Touch's 0.88 N continuous force).
    #[serde(default = "default_force_feedback_max_n")]
    pub force_feedback_max_n: f64,
}

fn default_stale_after_ms() -> u64 {
    100
}
fn default_jaw_deg_s() -> f64 {
    45.0
}
fn default_force_feedback_scale() -> f64 {
    1.0
}
fn default_force_feedback_max_n() -> f64 {
    0.8
}

impl Default for PoseStreamSettings {
    fn default() -> Self {
        Self {
            stale_after_ms: default_stale_after_ms(),
            jaw_deg_s: default_jaw_deg_s(),
            buttons: Vec::new(),
            force_feedback_scale: default_force_feedback_scale(),
            force_feedback_max_n: default_force_feedback_max_n(),
        }
    }
}

impl PoseStreamSettings {
    /// Checks ranges that serde cannot.
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::settings::check_stale_timeout("stale_after_ms", self.stale_after_ms)?;
        check_range(
            "jaw_deg_s",
            self.jaw_deg_s,
            0.0,
            crate::settings::JAW_MAX_RATE_DEG_S,
            "a speed in [0, 180] deg/s",
        )?;
        check_range(
            "force_feedback_scale",
            self.force_feedback_scale,
            0.0,
            10.0,
            "a scale in [0, 10]",
        )?;
        check_range(
            "force_feedback_max_n",
            self.force_feedback_max_n,
            0.0,
            10.0,
            "a force in [0, 10] N",
        )
    }
}

/// One line of force feedback to a pose-stream client (docs/pose-stream.md): the sensed
/// tip force in the device's frame (the clutch maps device translations onto the robot's
/// base axes unrotated, so the base frame), scaled and saturated by `settings`.
/// `valid` is false, and the force zero, when the daemon has no fresh estimate: a haptic
/// device then renders nothing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ForceFeedback {
    /// Daemon time of the tick, s.
    pub t_s: f64,
    /// The force to render, N (device frame).
    pub force_n: [f64; 3],
    /// A fresh estimate stands behind `force_n`.
    pub valid: bool,
    /// The scaled force was larger than `force_feedback_max_n` and was cut to it.
    pub saturated: bool,
}

impl ForceFeedback {
    /// The feedback at `now` for the sensed force `force_n` (N, base frame; `None`: no
    /// fresh estimate).
    pub fn new(
        now: Duration,
        force_n: Option<Vector3<f64>>,
        settings: &PoseStreamSettings,
    ) -> Self {
        let scaled = force_n
            .filter(|f| f.iter().all(|v| v.is_finite()))
            .map(|f| f * settings.force_feedback_scale);
        let max = settings.force_feedback_max_n;
        let saturated = scaled.is_some_and(|f| f.norm() > max);
        let rendered = match scaled {
            Some(f) if saturated => f * (max / f.norm()),
            Some(f) => f,
            None => Vector3::zeros(),
        };
        Self {
            t_s: now.as_secs_f64(),
            force_n: rendered.into(),
            valid: scaled.is_some(),
            saturated,
        }
    }

    /// The JSON line, without its newline.
    pub fn line(&self) -> String {
        // A struct of numbers and booleans always serialises.
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// The live state of a pose stream.
#[derive(Debug, Clone)]
pub struct PoseStream {
    settings: PoseStreamSettings,
    last: Option<PoseSample>,
    freshness: Freshness,
    /// The clutch has been seen released since the stream (re)connected or resumed
    /// after a stall: only then may a held clutch drive.
    armed: bool,
}

impl PoseStream {
    /// A stream that has received nothing.
    pub fn new(settings: PoseStreamSettings) -> Self {
        let timeout = Duration::from_millis(settings.stale_after_ms);
        Self {
            settings,
            last: None,
            freshness: Freshness::new(timeout),
            armed: false,
        }
    }

    /// Parses one line received at `now`; a bad line changes nothing. A good line after
    /// a stall (no good line for `stale_after_ms`) disarms the clutch like a reconnect.
    pub fn handle_line(&mut self, now: Duration, line: &str) -> Result<(), PoseStreamError> {
        let sample = PoseSample::parse(line)?;
        if let Some(last) = &self.last {
            if sample.t_s <= last.t_s {
                return Err(PoseStreamError::OutOfOrder {
                    t_s: sample.t_s,
                    last_s: last.t_s,
                });
            }
        }
        if !self.freshness.is_fresh(now) {
            self.armed = false;
        }
        self.armed |= !sample.clutch;
        self.last = Some(sample);
        self.freshness.touch(now);
        Ok(())
    }

    /// The settings it was made with (the force feedback's scale and saturation).
    pub fn settings(&self) -> &PoseStreamSettings {
        &self.settings
    }

    /// The stream closed: stop, and need a fresh clutch press after it reconnects.
    pub fn disconnect(&mut self) {
        self.last = None;
        self.freshness.reset();
        self.armed = false;
    }

    /// The command at `now`: the device pose, enabled while the clutch is held.
    pub fn command(&self, now: Duration) -> OperatorCommand {
        let Some(sample) = self.last.as_ref().filter(|_| self.freshness.is_fresh(now)) else {
            return OperatorCommand::stop();
        };
        let roles = ActiveRoles::from_held(&self.settings.buttons, |b| {
            usize::try_from(b)
                .ok()
                .and_then(|i| sample.buttons.get(i))
                .copied()
                .unwrap_or(false)
        });
        if !sample.clutch || !self.armed {
            return OperatorCommand {
                clear_fault: roles.clear_fault,
                zero_forces: roles.zero_forces,
                toggle_stiffness: roles.toggle_stiffness,
                ..OperatorCommand::stop()
            };
        }
        OperatorCommand {
            enabled: true,
            motion: Motion::DevicePose(sample.pose()),
            jaws: roles.jaw_commands(self.settings.jaw_deg_s.to_radians()),
            clear_fault: false,
            go_home: roles.go_home,
            zero_forces: false,
            toggle_stiffness: roles.toggle_stiffness,
        }
    }
}

/// Longest pose-stream line accepted, in bytes (newline excluded). A sample is about
/// 150 bytes; the bound leaves room for many buttons and pretty-printed numbers.
pub const MAX_LINE_BYTES: usize = 4096;

/// Why [`LineFramer`] refused a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum LineError {
    /// Longer than [`MAX_LINE_BYTES`]: dropped up to its newline, reported once.
    #[error("line longer than {MAX_LINE_BYTES} bytes")]
    TooLong,
    /// Not valid UTF-8.
    #[error("line is not UTF-8 (byte {at} is invalid)")]
    NotUtf8 {
        /// Offset of the first invalid byte.
        at: usize,
    },
}

/// Splits a byte stream into newline-terminated lines (`\n`, an optional `\r` before it
/// removed), sans-IO: feed chunks as they arrive. Holds at most [`MAX_LINE_BYTES`] of
/// an unfinished line; a longer one is reported as [`LineError::TooLong`] as soon as it
/// overflows and its rest skipped up to the next newline. Blank lines are skipped.
#[derive(Debug, Clone, Default)]
pub struct LineFramer {
    pending: Vec<u8>,
    skipping: bool,
}

impl LineFramer {
    /// Feeds `bytes`; `each` gets every completed line (or why it was refused) in order.
    pub fn push(&mut self, bytes: &[u8], mut each: impl FnMut(Result<&str, LineError>)) {
        for piece in bytes.split_inclusive(|&b| b == b'\n') {
            let (body, ended) = match piece.strip_suffix(b"\n") {
                Some(body) => (body, true),
                None => (piece, false),
            };
            self.take(body, &mut each);
            if ended {
                self.end_line(&mut each);
            }
        }
    }

    /// The stream ended: a last line without a newline still counts.
    pub fn finish(&mut self, mut each: impl FnMut(Result<&str, LineError>)) {
        self.end_line(&mut each);
    }

    fn take(&mut self, body: &[u8], each: &mut impl FnMut(Result<&str, LineError>)) {
        if self.skipping {
            return;
        }
        if self.pending.len() + body.len() > MAX_LINE_BYTES {
            self.pending.clear();
            self.skipping = true;
            each(Err(LineError::TooLong));
            return;
        }
        self.pending.extend_from_slice(body);
    }

    fn end_line(&mut self, each: &mut impl FnMut(Result<&str, LineError>)) {
        let line = self.pending.strip_suffix(b"\r").unwrap_or(&self.pending);
        if !self.skipping && !line.iter().all(u8::is_ascii_whitespace) {
            match std::str::from_utf8(line) {
                Ok(text) => each(Ok(text)),
                Err(e) => each(Err(LineError::NotUtf8 {
                    at: e.valid_up_to(),
                })),
            }
        }
        self.pending.clear();
        self.skipping = false;
    }
}

/// Motion scaling of the clutch mapping.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClutchSettings {
    /// Robot translation per device translation. Default 0.25 (a stylus moves
    /// centimetres for the gripper's millimetres).
    #[serde(default = "default_translation_scale")]
    pub translation_scale: f64,
    /// Fraction of the device's rotation angle applied to the robot. Default 1.
    #[serde(default = "default_rotation_scale")]
    pub rotation_scale: f64,
}

fn default_translation_scale() -> f64 {
    0.25
}
fn default_rotation_scale() -> f64 {
    1.0
}

impl Default for ClutchSettings {
    fn default() -> Self {
        Self {
            translation_scale: default_translation_scale(),
            rotation_scale: default_rotation_scale(),
        }
    }
}

impl ClutchSettings {
    /// Checks both scales are in (0, 10].
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_range(
            "translation_scale",
            self.translation_scale,
            1e-9,
            10.0,
            "a scale in (0, 10]",
        )?;
        check_range(
            "rotation_scale",
            self.rotation_scale,
            1e-9,
            10.0,
            "a scale in (0, 10]",
        )
    }
}

/// Maps an absolute device pose to a robot target relative to the clutch instant:
/// `p = s·(p_d − p_d0) + p_t0`, `R = (R_d R_d0⁻¹)^k · R_t0` (the device's rotation
/// since the clutch, in the base frame, its angle scaled by `k`). Engaging returns the
/// current target exactly, so engaging never jumps.
///
/// When the robot cannot follow (a step cut to the actuators' speed, held at the strain
/// limit or the workspace box, or a missed solver deadline), [`Clutch::slip_to`] moves
/// the anchor so that the device's last pose maps to where the robot went: like the
/// velocity inputs, the part of a motion the robot did not make is forgotten, so the
/// target never runs away from the robot (each step stays one tick of the device's
/// motion, which the solver answers within its deadline) and backing off a limit moves
/// the robot at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clutch {
    settings: ClutchSettings,
    anchor: Option<(Isometry3<f64>, Isometry3<f64>)>,
    /// The device pose and the target of the last [`Clutch::map`] since the anchor.
    last: Option<(Isometry3<f64>, Isometry3<f64>)>,
}

impl Clutch {
    /// A released clutch.
    pub fn new(settings: ClutchSettings) -> Self {
        Self {
            settings,
            anchor: None,
            last: None,
        }
    }

    /// Releases the clutch; the next [`Clutch::map`] re-anchors.
    pub fn release(&mut self) {
        self.anchor = None;
        self.last = None;
    }

    /// Re-anchors at (the device's last pose, `reached`) when the last target was not
    /// reached, so the next target is `reached` moved by the device's motion since.
    /// Does nothing while released or when the last target was reached exactly.
    pub fn slip_to(&mut self, reached: &Isometry3<f64>) {
        if let Some((device, target)) = self.last {
            if target != *reached {
                self.anchor = Some((device, *reached));
                self.last = Some((device, *reached));
            }
        }
    }

    /// The robot target for `device`, anchoring at (`device`, `current_target`) on the
    /// first call after a release.
    pub fn map(
        &mut self,
        device: &Isometry3<f64>,
        current_target: &Isometry3<f64>,
    ) -> Isometry3<f64> {
        let (device0, target0) = *self.anchor.get_or_insert((*device, *current_target));
        let s = &self.settings;
        let dp = device.translation.vector - device0.translation.vector;
        let dr = (device.rotation * device0.rotation.inverse()).powf(s.rotation_scale);
        let target = Isometry3::from_parts(
            Translation3::from(target0.translation.vector + dp * s.translation_scale),
            dr * target0.rotation,
        );
        self.last = Some((*device, target));
        target
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const LINE: &str = r#"{"t_s": 1.0, "position_m": [0.1, 0.0, 0.0], "orientation_xyzw": [0, 0, 0, 1], "clutch": true, "buttons": [true]}"#;

    #[test]
    fn parses_a_valid_line() {
        let s = PoseSample::parse(LINE).unwrap();
        assert!(s.clutch);
        assert_eq!(s.pose().translation.vector, Vector3::new(0.1, 0.0, 0.0));
    }

    #[test]
    fn rejects_bad_lines() {
        assert!(matches!(
            PoseSample::parse("{"),
            Err(PoseStreamError::Json(_))
        ));
        let unknown = LINE.replace("\"clutch\"", "\"grip\": 1, \"clutch\"");
        assert!(matches!(
            PoseSample::parse(&unknown),
            Err(PoseStreamError::Json(_))
        ));
        let stretched = LINE.replace("[0, 0, 0, 1]", "[0, 0, 0, 2]");
        assert!(
            matches!(PoseSample::parse(&stretched), Err(PoseStreamError::NotUnitQuaternion(n)) if n == 2.0)
        );
        let huge = LINE.replace("0.1", "1e999");
        assert!(PoseSample::parse(&huge).is_err());
    }

    fn at(t_s: f64, clutch: bool) -> String {
        LINE.replace("\"t_s\": 1.0", &format!("\"t_s\": {t_s}"))
            .replace("\"clutch\": true", &format!("\"clutch\": {clutch}"))
    }

    fn ms(ms: u64) -> Duration {
        Duration::from_millis(ms)
    }

    #[test]
    fn stream_drops_old_samples_and_goes_stale() {
        let mut stream = PoseStream::new(PoseStreamSettings::default());
        let t = Duration::from_secs(5);
        stream.handle_line(t, &at(0.5, false)).unwrap();
        stream.handle_line(t, LINE).unwrap();
        assert!(matches!(
            stream.handle_line(t, LINE),
            Err(PoseStreamError::OutOfOrder { .. })
        ));
        assert!(stream.command(t + Duration::from_millis(100)).enabled);
        assert_eq!(
            stream.command(t + Duration::from_millis(101)),
            OperatorCommand::stop()
        );
    }

    #[test]
    fn a_clutch_held_at_connect_after_a_reconnect_or_a_stall_needs_a_fresh_press() {
        let mut stream = PoseStream::new(PoseStreamSettings::default());
        // Connected with the clutch already held: nothing drives.
        stream.handle_line(ms(0), &at(1.0, true)).unwrap();
        assert!(!stream.command(ms(0)).enabled);
        stream.handle_line(ms(10), &at(1.01, false)).unwrap();
        stream.handle_line(ms(20), &at(1.02, true)).unwrap();
        assert!(stream.command(ms(20)).enabled, "released, then pressed");
        // The client reconnects with the clutch held: a release is needed again.
        stream.disconnect();
        stream.handle_line(ms(30), &at(1.03, true)).unwrap();
        assert!(!stream.command(ms(30)).enabled);
        stream.handle_line(ms(40), &at(1.04, false)).unwrap();
        stream.handle_line(ms(50), &at(1.05, true)).unwrap();
        assert!(stream.command(ms(50)).enabled);
        // A stall longer than stale_after_ms with the clutch held all along.
        stream.handle_line(ms(251), &at(1.06, true)).unwrap();
        assert!(!stream.command(ms(251)).enabled, "resumed after a stall");
        stream.handle_line(ms(260), &at(1.07, false)).unwrap();
        stream.handle_line(ms(270), &at(1.08, true)).unwrap();
        assert!(stream.command(ms(270)).enabled);
        // Rejected lines change nothing, a gap within stale_after_ms is no stall.
        assert!(stream.handle_line(ms(300), "garbage").is_err());
        stream.handle_line(ms(360), &at(1.09, true)).unwrap();
        assert!(stream.command(ms(360)).enabled);
    }

    #[test]
    fn a_released_clutch_still_clears_faults() {
        let settings = PoseStreamSettings {
            buttons: vec![ButtonAssignment {
                button: 0,
                role: super::super::buttons::ButtonRole::ClearFault,
            }],
            ..PoseStreamSettings::default()
        };
        let mut stream = PoseStream::new(settings);
        stream.handle_line(ms(0), &at(1.0, false)).unwrap();
        let command = stream.command(ms(0));
        assert!(command.clear_fault && !command.enabled);
        stream.handle_line(ms(10), &at(1.01, true)).unwrap();
        assert!(!stream.command(ms(10)).clear_fault, "never while clutched");
    }

    fn frame(framer: &mut LineFramer, bytes: &[u8]) -> Vec<Result<String, LineError>> {
        let mut out = Vec::new();
        framer.push(bytes, |l| out.push(l.map(str::to_owned)));
        out
    }

    #[test]
    fn lines_are_split_across_chunks_and_crlf_and_blank_lines_handled() {
        let mut framer = LineFramer::default();
        assert!(frame(&mut framer, b"ab").is_empty());
        assert_eq!(
            frame(&mut framer, b"c\r\n\n  \nde\nf"),
            vec![Ok("abc".to_owned()), Ok("de".to_owned())]
        );
        let mut last = Vec::new();
        framer.finish(|l| last.push(l.map(str::to_owned)));
        assert_eq!(last, vec![Ok("f".to_owned())]);
    }

    #[test]
    fn an_endless_line_is_refused_once_without_growing_and_the_next_line_is_read() {
        let mut framer = LineFramer::default();
        let chunk = vec![b'x'; 1000];
        let mut refusals = 0;
        for _ in 0..10_000 {
            for line in frame(&mut framer, &chunk) {
                assert_eq!(line, Err(LineError::TooLong));
                refusals += 1;
            }
            assert!(framer.pending.capacity() <= 2 * MAX_LINE_BYTES);
        }
        assert_eq!(refusals, 1, "10 MB without a newline: one refusal");
        assert_eq!(
            frame(&mut framer, b"tail\nnext\n"),
            vec![Ok("next".to_owned())]
        );
        let exactly = vec![b'y'; MAX_LINE_BYTES];
        let mut line = exactly.clone();
        line.push(b'\n');
        assert_eq!(frame(&mut framer, &line).len(), 1);
        assert!(frame(
            &mut LineFramer::default(),
            &[exactly.as_slice(), b"y\n"].concat()
        )[0]
        .is_err());
    }

    #[test]
    fn invalid_utf8_refuses_that_line_only() {
        let mut framer = LineFramer::default();
        assert_eq!(
            frame(&mut framer, b"ok\n\xffbad\nok again\n"),
            vec![
                Ok("ok".to_owned()),
                Err(LineError::NotUtf8 { at: 0 }),
                Ok("ok again".to_owned())
            ]
        );
    }

    #[test]
    fn releasing_the_clutch_disables() {
        let mut stream = PoseStream::new(PoseStreamSettings::default());
        stream
            .handle_line(Duration::ZERO, &LINE.replace("true, \"b", "false, \"b"))
            .unwrap();
        assert!(!stream.command(Duration::ZERO).enabled);
    }

    #[test]
    fn engaging_does_not_jump_and_motion_is_scaled_relative() {
        let mut clutch = Clutch::new(ClutchSettings {
            translation_scale: 0.5,
            rotation_scale: 1.0,
        });
        let target0 = Isometry3::new(Vector3::new(0.0, 0.0, 0.042), Vector3::new(0.0, 0.0, 0.3));
        let device0 = Isometry3::new(Vector3::new(0.2, 0.1, 0.0), Vector3::new(1.0, 0.0, 0.0));
        assert_relative_eq!(clutch.map(&device0, &target0), target0, epsilon = 1e-15);
        let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.2);
        let device1 =
            Isometry3::from_parts(Translation3::new(0.22, 0.1, -0.01), turn * device0.rotation);
        let mapped = clutch.map(&device1, &Isometry3::identity());
        assert_relative_eq!(
            mapped.translation.vector,
            Vector3::new(0.01, 0.0, 0.037),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            (mapped.rotation * target0.rotation.inverse()).scaled_axis(),
            Vector3::new(0.0, 0.2, 0.0),
            epsilon = 1e-12
        );
        clutch.release();
        let re_anchored = Isometry3::translation(0.0, 0.0, 0.05);
        assert_relative_eq!(
            clutch.map(&device1, &re_anchored),
            re_anchored,
            epsilon = 1e-15
        );
    }

    #[test]
    fn a_motion_the_robot_did_not_make_is_forgotten() {
        let mut clutch = Clutch::new(ClutchSettings {
            translation_scale: 0.5,
            rotation_scale: 1.0,
        });
        let start = Isometry3::translation(0.0, 0.0, 0.042);
        let device = |x: f64| Isometry3::translation(x, 0.0, 0.0);
        clutch.map(&device(0.0), &start);
        // The device moves 4 mm (2 mm of target); the robot only made 0.5 mm.
        let wanted = clutch.map(&device(0.004), &start);
        assert_relative_eq!(wanted.translation.x, 0.002, epsilon = 1e-15);
        let reached = Isometry3::translation(0.0005, 0.0, 0.042);
        clutch.slip_to(&reached);
        // The next target is where the robot went plus the device's motion since:
        // 1 mm of device is 0.5 mm of target, not the 1.5 mm of backlog as well.
        let next = clutch.map(&device(0.005), &start);
        assert_relative_eq!(next.translation.x, 0.001, epsilon = 1e-15);
        // Backing the device off moves the target back at once (no dead zone).
        let back = clutch.map(&device(0.004), &start);
        assert_relative_eq!(back.translation.x, 0.0005, epsilon = 1e-15);
        // A reached target leaves the anchor alone, and a released clutch has none.
        clutch.slip_to(&back);
        assert_relative_eq!(
            clutch.map(&device(0.006), &start).translation.x,
            0.0015,
            epsilon = 1e-15
        );
        clutch.release();
        clutch.slip_to(&reached);
        assert_relative_eq!(clutch.map(&device(0.009), &start), start, epsilon = 1e-15);
    }

    #[test]
    fn force_feedback_is_scaled_saturated_and_invalid_without_an_estimate() {
        let settings = PoseStreamSettings {
            force_feedback_scale: 0.5,
            force_feedback_max_n: 1.0,
            ..PoseStreamSettings::default()
        };
        let now = Duration::from_millis(1500);
        let small = ForceFeedback::new(now, Some(Vector3::new(1.0, 0.0, -1.0)), &settings);
        assert_eq!(small.force_n, [0.5, 0.0, -0.5]);
        assert!(small.valid && !small.saturated);
        let big = ForceFeedback::new(now, Some(Vector3::new(0.0, 4.0, 0.0)), &settings);
        assert_eq!(
            big.force_n,
            [0.0, 1.0, 0.0],
            "cut to the maximum, direction kept"
        );
        assert!(big.valid && big.saturated);
        for none in [None, Some(Vector3::new(f64::NAN, 0.0, 0.0))] {
            let feedback = ForceFeedback::new(now, none, &settings);
            assert_eq!(feedback.force_n, [0.0; 3]);
            assert!(!feedback.valid);
        }
        let line: serde_json::Value = serde_json::from_str(&small.line()).unwrap();
        assert_eq!(line["t_s"], 1.5);
        assert_eq!(line["force_n"][2], -0.5);
        let bad = PoseStreamSettings {
            force_feedback_max_n: f64::INFINITY,
            ..PoseStreamSettings::default()
        };
        assert_eq!(bad.validate().unwrap_err().key, "force_feedback_max_n");
    }
}
