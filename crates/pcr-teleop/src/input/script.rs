//! Scripted sessions: a timeline of twists, jaw targets and deadman state for bench
//! runs and CI.
//!
//! A timeline is a list of steps; each holds from its `at_s` until the next step's
//! (piecewise constant), and the session ends at `end_s`. Example (TOML):
//!
//! ```toml
//! end_s = 4.0
//! [[step]]
//! at_s = 0.0
//! deadman = true
//! linear_mm_s = [1.0, 0.0, 0.0]
//! [[step]]
//! at_s = 2.0
//! deadman = true
//! jaw_deg = [40.0, -40.0]
//! ```

use std::time::Duration;

use serde::Deserialize;

use super::{JawCommand, Motion, OperatorCommand};
use crate::motion::Twist;
use crate::settings_error::{check_range, SettingsError};

/// Largest component of a scripted tip wrench, N (N m): far beyond what a 12 mm gripper
/// holds, well short of what would only be a typo.
pub const MAX_SCRIPTED_WRENCH: f64 = 50.0;

/// One step of a timeline.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptStep {
    /// Start of the step, s from the start of the session.
    pub at_s: f64,
    /// Deadman held during the step (required: scripts say when they move).
    pub deadman: bool,
    /// Commanded linear velocity, mm/s. Default zero.
    #[serde(default)]
    pub linear_mm_s: [f64; 3],
    /// Commanded angular velocity, deg/s. Default zero.
    #[serde(default)]
    pub angular_deg_s: [f64; 3],
    /// Jaw target angles, deg, reached at the gripper's rate limit. Default: hold.
    pub jaw_deg: Option<[f64; 2]>,
    /// Ask to clear a latched fault during the step. Default false.
    #[serde(default)]
    pub clear_fault: bool,
    /// Move home at the jog speed during the step (with the deadman held) instead of
    /// following the twist. Default false.
    #[serde(default)]
    pub go_home: bool,
    /// Take the load cells' zero during the step (with the deadman up, the robot idle
    /// and unloaded). Default false.
    #[serde(default)]
    pub zero_forces: bool,
    /// Press the stiffness mode's switch during the step (a step with it, then one
    /// without, is one press: it toggles the mode once). Default false.
    #[serde(default)]
    pub toggle_stiffness: bool,
    /// Hang this tip wrench `[Fx, Fy, Fz, Mx, My, Mz]` (N, N m, base frame) on the
    /// emulated robot from this step on (`pcrd --emulate` with `[teleop.sensing] source =
    /// "board"`; no operator command: a load for demos and tests). Default: unchanged.
    #[serde(default)]
    pub tip_wrench_n: Option<[f64; 6]>,
}

/// A step in SI units, as it takes effect: what the record's `/pcr/input` holds for
/// it and what a replay of that record plays back, so both give the same command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepCommand {
    /// Start of the step, s from the start of the session.
    pub at_s: f64,
    /// Deadman held.
    pub deadman: bool,
    /// Commanded twist, m/s and rad/s.
    pub twist: Twist,
    /// Jaw target angles, rad; `None` holds the jaws.
    pub jaw_rad: Option<[f64; 2]>,
    /// Ask to clear a latched fault.
    pub clear_fault: bool,
    /// Move home at the jog speed.
    pub go_home: bool,
    /// Take the load cells' zero.
    pub zero_forces: bool,
    /// Press the stiffness mode's switch.
    pub toggle_stiffness: bool,
    /// Hang this tip wrench on the emulated robot, N and N m.
    pub tip_wrench_n: Option<[f64; 6]>,
}

impl StepCommand {
    /// The operator command while this step is in force: no motion and jaws held
    /// without the deadman.
    pub fn command(&self) -> OperatorCommand {
        OperatorCommand {
            enabled: self.deadman,
            motion: Motion::Velocity(if self.deadman {
                self.twist
            } else {
                Twist::zero()
            }),
            jaws: match self.jaw_rad {
                Some(angles) if self.deadman => angles.map(JawCommand::Angle),
                _ => [JawCommand::Hold; 2],
            },
            clear_fault: self.clear_fault,
            go_home: self.deadman && self.go_home,
            zero_forces: !self.deadman && self.zero_forces,
            toggle_stiffness: self.toggle_stiffness,
        }
    }
}

impl ScriptStep {
    /// This step in SI units.
    pub fn in_si(&self) -> StepCommand {
        let [vx, vy, vz] = self.linear_mm_s.map(|v| v * 1e-3);
        let [wx, wy, wz] = self.angular_deg_s.map(f64::to_radians);
        StepCommand {
            at_s: self.at_s,
            deadman: self.deadman,
            twist: Twist::from_components([vx, vy, vz, wx, wy, wz]),
            jaw_rad: self.jaw_deg.map(|j| j.map(f64::to_radians)),
            clear_fault: self.clear_fault,
            go_home: self.go_home,
            zero_forces: self.zero_forces,
            toggle_stiffness: self.toggle_stiffness,
            tip_wrench_n: self.tip_wrench_n,
        }
    }
}

/// A whole scripted session.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timeline {
    /// End of the session, s; the command is stop from then on.
    pub end_s: f64,
    /// The steps, in strictly increasing `at_s`.
    #[serde(rename = "step")]
    pub steps: Vec<ScriptStep>,
}

impl Timeline {
    /// Checks times are finite, increasing and end after the last step starts, and
    /// that every number is finite.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let mut previous = f64::NEG_INFINITY;
        for step in &self.steps {
            if !(step.at_s.is_finite() && step.at_s >= 0.0 && step.at_s > previous) {
                return Err(SettingsError::new(
                    "step.at_s",
                    format!(
                        "{} must be >= 0 and after the previous step ({previous})",
                        step.at_s
                    ),
                ));
            }
            previous = step.at_s;
            let jaw = step.jaw_deg.unwrap_or_default();
            for v in step
                .linear_mm_s
                .iter()
                .chain(&step.angular_deg_s)
                .chain(&jaw)
            {
                check_range("step", *v, f64::MIN, f64::MAX, "a finite number")?;
            }
            for v in step.tip_wrench_n.unwrap_or_default() {
                check_range(
                    "step.tip_wrench_n",
                    v,
                    -MAX_SCRIPTED_WRENCH,
                    MAX_SCRIPTED_WRENCH,
                    &format!("within +-{MAX_SCRIPTED_WRENCH} N (N m)"),
                )?;
            }
        }
        check_range(
            "end_s",
            self.end_s,
            previous.max(0.0),
            f64::MAX,
            "a finite time after the last step",
        )
    }

    /// The command `elapsed` after the start of the session.
    pub fn command_at(&self, elapsed: Duration) -> OperatorCommand {
        self.step_at(elapsed)
            .map_or_else(OperatorCommand::stop, |i| self.steps[i].in_si().command())
    }

    /// The index of the step in force `elapsed` after the start (none before the
    /// first step and from `end_s` on).
    fn step_at(&self, elapsed: Duration) -> Option<usize> {
        let t = elapsed.as_secs_f64();
        if t >= self.end_s {
            return None;
        }
        self.steps.iter().rposition(|s| s.at_s <= t)
    }
}

/// Plays a timeline against the monotonic clock from its start (the first
/// [`ScriptPlayer::start`] or [`ScriptPlayer::command`]).
#[derive(Debug, Clone)]
pub struct ScriptPlayer {
    timeline: Timeline,
    started_at: Option<Duration>,
    in_force: Option<usize>,
}

impl ScriptPlayer {
    /// A player that starts when first started or asked for a command.
    pub fn new(timeline: Timeline) -> Self {
        Self {
            timeline,
            started_at: None,
            in_force: None,
        }
    }

    /// Marks the start of the session at `now` (once: later calls change nothing).
    pub fn start(&mut self, now: Duration) {
        self.started_at.get_or_insert(now);
    }

    /// The command at `now`; the first call marks the start of the session.
    pub fn command(&mut self, now: Duration) -> OperatorCommand {
        self.start(now);
        self.timeline.command_at(self.elapsed(now))
    }

    /// The step that took effect since the last call, if the session has started and
    /// a new step is in force at `now` (steps shorter than the calls' spacing that
    /// were never in force at a call are skipped, as [`Self::command`] skips them).
    pub fn newly_in_force(&mut self, now: Duration) -> Option<StepCommand> {
        self.started_at?;
        let step = self.timeline.step_at(self.elapsed(now));
        if step == self.in_force {
            return None;
        }
        self.in_force = step;
        step.map(|i| self.timeline.steps[i].in_si())
    }

    fn elapsed(&self, now: Duration) -> Duration {
        self.started_at
            .map_or(Duration::ZERO, |start| now.saturating_sub(start))
    }

    /// True once the session has run to its end.
    pub fn is_finished(&self, now: Duration) -> bool {
        self.started_at.is_some() && self.elapsed(now).as_secs_f64() >= self.timeline.end_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn timeline() -> Timeline {
        Timeline {
            end_s: 3.0,
            steps: vec![
                ScriptStep {
                    tip_wrench_n: None,
                    zero_forces: false,
                    toggle_stiffness: false,
                    at_s: 0.5,
                    deadman: true,
                    linear_mm_s: [1.0, 0.0, 0.0],
                    angular_deg_s: [0.0, 0.0, 90.0],
                    jaw_deg: None,
                    clear_fault: false,
                    go_home: false,
                },
                ScriptStep {
                    tip_wrench_n: None,
                    zero_forces: false,
                    toggle_stiffness: false,
                    at_s: 2.0,
                    deadman: false,
                    linear_mm_s: [5.0, 0.0, 0.0],
                    angular_deg_s: [0.0; 3],
                    jaw_deg: Some([30.0, 0.0]),
                    clear_fault: false,
                    go_home: false,
                },
            ],
        }
    }

    #[test]
    fn steps_hold_until_the_next_and_the_session_ends() {
        let mut player = ScriptPlayer::new(timeline());
        let t0 = Duration::from_secs(100);
        assert_eq!(player.command(t0), OperatorCommand::stop());
        let c = player.command(t0 + Duration::from_millis(1999));
        assert!(c.enabled);
        match c.motion {
            Motion::Velocity(t) => {
                assert_relative_eq!(t.linear.x, 0.001);
                assert_relative_eq!(t.angular.z, std::f64::consts::FRAC_PI_2);
            }
            other => panic!("scripts command velocities, not {other:?}"),
        }
        let released = player.command(t0 + Duration::from_secs(2));
        assert!(!released.enabled);
        assert_eq!(
            released.motion,
            Motion::Velocity(Twist::zero()),
            "no motion without the deadman"
        );
        assert!(!player.is_finished(t0 + Duration::from_millis(2999)));
        assert!(player.is_finished(t0 + Duration::from_secs(3)));
        assert_eq!(
            player.command(t0 + Duration::from_secs(3)),
            OperatorCommand::stop()
        );
    }

    #[test]
    fn each_step_is_reported_once_as_it_takes_effect() {
        let mut player = ScriptPlayer::new(timeline());
        let t0 = Duration::from_secs(100);
        assert_eq!(player.newly_in_force(t0), None, "not started");
        player.start(t0);
        assert_eq!(player.newly_in_force(t0), None, "before the first step");
        let first = player
            .newly_in_force(t0 + Duration::from_millis(500))
            .unwrap();
        assert_eq!(first, timeline().steps[0].in_si());
        assert_relative_eq!(first.twist.linear.x, 0.001);
        assert_eq!(
            first.command(),
            player.command(t0 + Duration::from_millis(500))
        );
        assert_eq!(player.newly_in_force(t0 + Duration::from_secs(1)), None);
        let second = player.newly_in_force(t0 + Duration::from_secs(2)).unwrap();
        assert_eq!(second.jaw_rad, Some([30f64.to_radians(), 0.0]));
        assert!(!second.command().enabled);
        assert_eq!(second.command().jaws, [JawCommand::Hold; 2]);
        // From the end on no step is in force: nothing new to report.
        assert_eq!(player.newly_in_force(t0 + Duration::from_secs(3)), None);
    }

    #[test]
    fn unordered_steps_are_rejected() {
        let mut t = timeline();
        t.steps[1].at_s = 0.5;
        assert_eq!(t.validate().map_err(|e| e.key), Err("step.at_s"));
        let mut t = timeline();
        t.end_s = 1.0;
        assert_eq!(t.validate().map_err(|e| e.key), Err("end_s"));
        assert_eq!(timeline().validate(), Ok(()));
    }
}
