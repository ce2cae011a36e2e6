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
                return Err(SettingsError {
                    key: "step.at_s",
                    problem: format!(
                        "{} must be >= 0 and after the previous step ({previous})",
                        step.at_s
                    ),
                });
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
        let t = elapsed.as_secs_f64();
        if t >= self.end_s {
            return OperatorCommand::stop();
        }
        let Some(step) = self.steps.iter().rev().find(|s| s.at_s <= t) else {
            return OperatorCommand::stop();
        };
        let [vx, vy, vz] = step.linear_mm_s.map(|v| v * 1e-3);
        let [wx, wy, wz] = step.angular_deg_s.map(f64::to_radians);
        let jaws = step.jaw_deg.map_or([JawCommand::Hold; 2], |j| {
            j.map(|a| JawCommand::Angle(a.to_radians()))
        });
        OperatorCommand {
            enabled: step.deadman,
            motion: Motion::Velocity(if step.deadman {
                Twist::from_components([vx, vy, vz, wx, wy, wz])
            } else {
                Twist::zero()
            }),
            jaws: if step.deadman {
                jaws
            } else {
                [JawCommand::Hold; 2]
            },
            clear_fault: step.clear_fault,
        }
    }
}

/// Plays a timeline against the monotonic clock from the first tick it is asked for.
#[derive(Debug, Clone)]
pub struct ScriptPlayer {
    timeline: Timeline,
    started_at: Option<Duration>,
}

impl ScriptPlayer {
    /// A player that starts at its first [`ScriptPlayer::command`].
    pub fn new(timeline: Timeline) -> Self {
        Self {
            timeline,
            started_at: None,
        }
    }

    /// The command at `now`; the first call marks the start of the session.
    pub fn command(&mut self, now: Duration) -> OperatorCommand {
        let start = *self.started_at.get_or_insert(now);
        self.timeline.command_at(now.saturating_sub(start))
    }

    /// True once the session has run to its end.
    pub fn is_finished(&self, now: Duration) -> bool {
        self.started_at
            .is_some_and(|start| now.saturating_sub(start).as_secs_f64() >= self.timeline.end_s)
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
                    at_s: 0.5,
                    deadman: true,
                    linear_mm_s: [1.0, 0.0, 0.0],
                    angular_deg_s: [0.0, 0.0, 90.0],
                    jaw_deg: None,
                    clear_fault: false,
                },
                ScriptStep {
                    at_s: 2.0,
                    deadman: false,
                    linear_mm_s: [5.0, 0.0, 0.0],
                    angular_deg_s: [0.0; 3],
                    jaw_deg: Some([30.0, 0.0]),
                    clear_fault: false,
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
            Motion::DevicePose(_) => panic!("scripts command velocities"),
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
