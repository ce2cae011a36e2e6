//! `[experiment]`: what enables an experiment's playlist (`pcrd --input
//! experiment:FILE`, `pcr experiment run`): an operator's held input, or a bench mode
//! the session must switch on, whose speed is capped ([`crate::bounds::BENCH_SPEED_MAX`]).
//!
//! ```toml
//! [experiment]
//! hold = "gamepad"          # the input whose deadman must be held (default gamepad)
//! # or, on a bench with nobody at the robot:
//! # bench_mode = true
//! # bench_speed_mm_s = 0.5  # at most 1
//! # bench_speed_deg_s = 2.5 # at most 5
//! ```

use serde::Deserialize;

use crate::bounds::BENCH_SPEED_MAX;
use crate::error::KeyError;

/// `[experiment]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSection {
    /// The input whose deadman enables the playlist: `gamepad`, `spacemouse`,
    /// `pose:ADDR` or `stdin` (a pose stream's clutch). Default `gamepad`.
    #[serde(default)]
    pub hold: Option<String>,
    /// Run the playlist with no input held (a bench with nobody at the robot).
    /// Default false.
    #[serde(default)]
    pub bench_mode: bool,
    /// Bench mode's translation speed, mm/s (at most 1). Default 0.5.
    #[serde(default = "default_bench_speed_mm_s")]
    pub bench_speed_mm_s: f64,
    /// Bench mode's rotation speed, deg/s (at most 5). Default 2.5.
    #[serde(default = "default_bench_speed_deg_s")]
    pub bench_speed_deg_s: f64,
}

fn default_bench_speed_mm_s() -> f64 {
    0.5
}
fn default_bench_speed_deg_s() -> f64 {
    2.5
}

impl Default for ExperimentSection {
    fn default() -> Self {
        Self {
            hold: None,
            bench_mode: false,
            bench_speed_mm_s: default_bench_speed_mm_s(),
            bench_speed_deg_s: default_bench_speed_deg_s(),
        }
    }
}

/// What enables a playlist, validated.
#[derive(Debug, Clone, PartialEq)]
pub enum ExperimentHold {
    /// This input's deadman (its `--input` text, parsed by the daemon).
    Input(String),
    /// No hold; at most these speeds, SI (m/s, rad/s).
    Bench {
        /// Translation speed, m/s.
        linear_m_s: f64,
        /// Rotation speed, rad/s.
        angular_rad_s: f64,
    },
}

impl Default for ExperimentHold {
    fn default() -> Self {
        Self::Input("gamepad".into())
    }
}

impl ExperimentSection {
    /// The validated hold: the speeds are checked even when bench mode is off, so a
    /// file switched on later holds no surprise; a hold and bench mode together are
    /// refused (which one would enable the playlist?).
    pub(crate) fn into_hold(self) -> Result<ExperimentHold, KeyError> {
        let speed = |key: &str, v: f64, max: f64, unit: &str| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(v)
            } else {
                Err(KeyError::new(
                    key,
                    format!("{v}: a bench-mode speed is above 0 and at most {max} {unit}"),
                ))
            }
        };
        let mm_s = speed(
            "experiment.bench_speed_mm_s",
            self.bench_speed_mm_s,
            BENCH_SPEED_MAX.0,
            "mm/s",
        )?;
        let deg_s = speed(
            "experiment.bench_speed_deg_s",
            self.bench_speed_deg_s,
            BENCH_SPEED_MAX.1,
            "deg/s",
        )?;
        match (self.bench_mode, self.hold) {
            (true, Some(_)) => Err(KeyError::new(
                "experiment.hold",
                "a held input and bench_mode = true: give one (bench mode needs no hold)",
            )),
            (true, None) => Ok(ExperimentHold::Bench {
                linear_m_s: mm_s * 1e-3,
                angular_rad_s: deg_s.to_radians(),
            }),
            (false, hold) => Ok(ExperimentHold::Input(
                hold.unwrap_or_else(|| "gamepad".into()),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hold(text: &str) -> Result<ExperimentHold, KeyError> {
        toml::from_str::<ExperimentSection>(text)
            .unwrap()
            .into_hold()
    }

    #[test]
    fn the_default_is_the_gamepad_held_and_bench_mode_must_be_asked_for() {
        assert_eq!(hold("").unwrap(), ExperimentHold::Input("gamepad".into()));
        assert_eq!(
            hold("hold = \"pose:127.0.0.1:9000\"").unwrap(),
            ExperimentHold::Input("pose:127.0.0.1:9000".into())
        );
        let ExperimentHold::Bench { linear_m_s, .. } = hold("bench_mode = true").unwrap() else {
            panic!("bench mode")
        };
        assert!((linear_m_s - 0.5e-3).abs() < 1e-15);
    }

    #[test]
    fn a_faster_bench_or_two_enables_are_refused_at_their_key() {
        for (text, key) in [
            (
                "bench_mode = true\nbench_speed_mm_s = 2.0",
                "experiment.bench_speed_mm_s",
            ),
            ("bench_speed_mm_s = 2.0", "experiment.bench_speed_mm_s"),
            (
                "bench_mode = true\nbench_speed_deg_s = nan",
                "experiment.bench_speed_deg_s",
            ),
            (
                "bench_mode = true\nbench_speed_deg_s = 0.0",
                "experiment.bench_speed_deg_s",
            ),
            ("bench_mode = true\nhold = \"gamepad\"", "experiment.hold"),
        ] {
            assert_eq!(hold(text).unwrap_err().key.to_string(), key, "{text}");
        }
        assert!(toml::from_str::<ExperimentSection>("speed = 3").is_err());
    }
}
