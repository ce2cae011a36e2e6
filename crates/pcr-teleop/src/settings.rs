//! The settings of the teleoperation core: the `[teleop]` section of a session file
//! with its subsections, their defaults and the bounds each value is checked against.
//!
//! Every struct derives `serde::Deserialize` with `deny_unknown_fields`; `validate()`
//! checks what serde cannot (ranges, and values that would switch a safety check off),
//! naming the key as written in the section.

use serde::Deserialize;

use crate::board::Range;
use crate::gripper::GripperSettings;
use crate::input::pose_stream::ClutchSettings;
use crate::motion::TwistFrame;
use crate::sensing::SensingSettings;
use crate::settings_error::{check_count, check_range, SettingsError};
use crate::stiffness::StiffnessSettings;
use crate::workspace::WorkspaceSettings;

/// Longest a fault may take to latch, s: a stale board, a tracking error or a failing
/// solver must stop motion within a fraction of a second (issue 9), so every timeout
/// and count of the core is bounded by it.
pub const FAULT_LATCH_MAX_S: f64 = 0.5;

/// Fewest tick periods any timeout of the core spans: one late or lost frame must not
/// latch a fault on its own.
pub const TIMEOUT_MIN_TICKS: f64 = 2.0;

/// Slowest tick rate, Hz: two tick periods (100 ms) must fit well inside the board's
/// largest watchdog (200 ms, docs/protocol.md CONFIG_BOARD).
pub const TICK_HZ_MIN: f64 = 20.0;

/// Fastest tick rate, Hz: what the protocol supports (docs/protocol.md Sec. 2, 5: at
/// 115200 baud the uplink is 79-89 % busy at 100 Hz).
pub const TICK_HZ_MAX: f64 = 100.0;

/// Fastest L12 no-load speed, mm/s (hardware.md, unverified: about 25 mm/s for the
/// 50:1 gear): no configured actuator speed may exceed it.
pub const L12_FASTEST_NO_LOAD_MM_S: f64 = 25.0;

/// Longest L12 stroke, mm (hardware.md: strokes 10 / 30 / 50 / 100 mm).
pub const L12_LONGEST_STROKE_MM: f64 = 100.0;

/// Most bisection solves per tick: each is a solve inside the tick's deadline
/// (search.rs: `1 + max_bisections + 6` solves), and 8 already resolves 1/256 of a step.
pub const MAX_BISECTIONS: u32 = 8;

/// Longest an input device may stay silent before its command counts as stale, ms: a
/// lost device must stop motion within [`FAULT_LATCH_MAX_S`].
pub const INPUT_STALE_MAX_MS: u64 = 500;

/// Checks a device's staleness timeout `key` against [`INPUT_STALE_MAX_MS`].
pub(crate) fn check_stale_timeout(key: &'static str, ms: u64) -> Result<(), SettingsError> {
    crate::settings_error::check_count(
        key,
        ms,
        1,
        INPUT_STALE_MAX_MS,
        "in 1..=500 ms: a silent device must stop motion within the fault latch bound",
    )
}

/// Fastest jaw speed, deg/s: the whole 180 deg of a jaw's travel (seed Sec. 3.8.1) in
/// no less than a second.
pub const JAW_MAX_RATE_DEG_S: f64 = 180.0;

/// Largest effective pulley diameter, mm: the pulley sits inside the 12 mm gripper
/// (seed Sec. 3.8.1).
pub const PULLEY_MAX_DIAMETER_MM: f64 = 12.0;

/// Fastest rotation of an explicit move home, deg/s: a move the operator does not steer
/// is no faster than the devices' default full deflection (10 deg/s).
pub const JOG_MAX_DEG_S: f64 = 10.0;

/// Fastest way back, mm/s: legs the model cannot place move no faster than an explicit
/// move home's default (`jog_speed_mm_s` = 1 mm/s), the operator watching.
pub const WAY_BACK_MAX_MM_S: f64 = 1.0;

/// Which model turns a target pose into leg displacements (`[teleop] ik_model`).
///
/// Whatever the model, the gate checks the Cosserat solution of the legs it sends: an
/// approximate model's legs are solved forward with the Cosserat model, whose strain,
/// forces and stability margin the gate checks, and whose pose error against the target
/// is reported (seed Sec. 4.2.1; docs/approximate-models.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IkModel {
    /// The Cosserat-rod inverse (`F_gw`): the legs that reach the target.
    #[default]
    Cosserat,
    /// The 6-link rigid Stewart-Gough leg lengths (eq. 4.7).
    #[serde(rename = "rigid_6")]
    Rigid6,
    /// The 18-link rigid Stewart-Gough leg lengths (eq. 4.8).
    #[serde(rename = "rigid_18")]
    Rigid18,
    /// The Cosserat Jacobian at home, held constant (eq. 4.9).
    ConstantJacobian,
}

/// Settings of the teleoperation core; one section of the daemon's config file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeleopSettings {
    /// Tick (setpoint) rate, Hz. Default 25 (seed Sec. 3.8.2).
    #[serde(default = "default_tick_hz")]
    pub tick_hz: f64,
    /// Frame the commanded twist is expressed in. Default `body`.
    #[serde(default)]
    pub twist_frame: TwistFrame,
    /// How long the board may leave the daemon's setpoints unanswered, ms: the board
    /// answers every SETPOINTS frame with telemetry, and this long worth of frames at
    /// the tick rate (rounded up, at least one) without any telemetry is a fault.
    /// Counting frames rather than time since the last sample keeps the daemon's own
    /// late ticks from counting against the board. Default 120 (three ticks at 25 Hz).
    /// A clear request also waits this long for its cause to go.
    #[serde(default = "default_telemetry_timeout_ms")]
    pub telemetry_timeout_ms: u64,
    /// Leg tracking error (measured − commanded) that counts as a strike, mm.
    /// Default 1.0 (five ticks of travel at full speed).
    #[serde(default = "default_leg_tracking_limit_mm")]
    pub leg_tracking_limit_mm: f64,
    /// Cable tracking error that counts as a strike, mm. Default 2.0 (the cables'
    /// accuracy is 0.2 mm against the legs' 0.1 mm).
    #[serde(default = "default_cable_tracking_limit_mm")]
    pub cable_tracking_limit_mm: f64,
    /// An actuator beyond its tracking limit in every telemetry sample for this long
    /// makes a tracking fault, ms (0: the first such sample). Default 80 (three samples
    /// at 25 Hz). Time, not a count of ticks, so it means the same at any tick rate.
    #[serde(default = "default_tracking_error_ms")]
    pub tracking_error_ms: u64,
    /// The solve failing (or missing its deadline) with nothing accepted on every tick
    /// for this long makes a fault, ms (0: the first failure). Default 160 (five ticks
    /// at 25 Hz).
    #[serde(default = "default_ik_failure_ms")]
    pub ik_failure_ms: u64,
    /// Bisection solves after a rejected step. Default 4 (step resolution 1/16).
    #[serde(default = "default_max_bisections")]
    pub max_bisections: u32,
    /// Translation speed of an explicit move to a named pose (home), mm/s: the move
    /// runs only while the operator holds the deadman and the go-home control, through
    /// the gate at every tick. Default 1.
    #[serde(default = "default_jog_speed_mm_s")]
    pub jog_speed_mm_s: f64,
    /// Rotation speed of that move, deg/s. Default 5.
    #[serde(default = "default_jog_speed_deg_s")]
    pub jog_speed_deg_s: f64,
    /// Leg speed of a way back, mm/s: after a refused start the operator holding the
    /// deadman drives the legs along the straight line from where they were measured to
    /// the last configuration the gate passed, never beyond it, until the measured legs
    /// solve again (README, "The way back"). The fastest leg moves at this speed.
    /// Default 0.5.
    #[serde(default = "default_way_back_speed_mm_s")]
    pub way_back_speed_mm_s: f64,
    /// Farthest any leg may be from the last configuration the gate passed for a way
    /// back to be offered, mm: a way back undoes a stall, which the tracking check stops
    /// within about the tracking limit. Default 1.5.
    #[serde(default = "default_way_back_max_mm")]
    pub way_back_max_mm: f64,
    /// The model the daemon's inverse solves use. Default `cosserat`.
    #[serde(default)]
    pub ik_model: IkModel,
    /// Box and cone around home.
    #[serde(default)]
    pub workspace: WorkspaceSettings,
    /// Motion scaling of absolute pose devices.
    #[serde(default)]
    pub clutch: ClutchSettings,
    /// Strain limit.
    #[serde(default)]
    pub gate: GateSettings,
    /// Actuator strokes and speeds.
    #[serde(default)]
    pub actuators: ActuatorSettings,
    /// Force sensing from the legs' load cells and the force limit. Default: none.
    #[serde(default)]
    pub sensing: SensingSettings,
    /// The passive stiffness mode (seed Sec. 5.2), when the section is present; it needs
    /// `sensing` with a source. Default: none.
    #[serde(default)]
    pub stiffness: Option<StiffnessSettings>,
    /// Gripper calibration and limits (no default: it is the robot's).
    pub gripper: GripperSettings,
}

fn default_tick_hz() -> f64 {
    25.0
}
fn default_telemetry_timeout_ms() -> u64 {
    120
}
fn default_leg_tracking_limit_mm() -> f64 {
    1.0
}
fn default_cable_tracking_limit_mm() -> f64 {
    2.0
}
fn default_tracking_error_ms() -> u64 {
    80
}
fn default_ik_failure_ms() -> u64 {
    160
}
fn default_jog_speed_mm_s() -> f64 {
    1.0
}
fn default_jog_speed_deg_s() -> f64 {
    5.0
}
fn default_way_back_speed_mm_s() -> f64 {
    0.5
}
fn default_way_back_max_mm() -> f64 {
    1.5
}
fn default_max_bisections() -> u32 {
    4
}

impl TeleopSettings {
    /// Settings with every default and the given gripper.
    pub fn with_gripper(gripper: GripperSettings) -> Self {
        Self {
            tick_hz: default_tick_hz(),
            twist_frame: TwistFrame::default(),
            telemetry_timeout_ms: default_telemetry_timeout_ms(),
            leg_tracking_limit_mm: default_leg_tracking_limit_mm(),
            cable_tracking_limit_mm: default_cable_tracking_limit_mm(),
            tracking_error_ms: default_tracking_error_ms(),
            ik_failure_ms: default_ik_failure_ms(),
            max_bisections: default_max_bisections(),
            jog_speed_mm_s: default_jog_speed_mm_s(),
            jog_speed_deg_s: default_jog_speed_deg_s(),
            way_back_speed_mm_s: default_way_back_speed_mm_s(),
            way_back_max_mm: default_way_back_max_mm(),
            ik_model: IkModel::default(),
            workspace: WorkspaceSettings::default(),
            clutch: ClutchSettings::default(),
            gate: GateSettings::default(),
            actuators: ActuatorSettings::default(),
            sensing: SensingSettings::default(),
            stiffness: None,
            gripper,
        }
    }

    /// Checks every value, this section's and its subsections'.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_range(
            "tick_hz",
            self.tick_hz,
            TICK_HZ_MIN,
            TICK_HZ_MAX,
            &format!("a rate in [{TICK_HZ_MIN}, {TICK_HZ_MAX}] Hz"),
        )?;
        self.actuators
            .validate()
            .map_err(|e| e.within("actuators"))?;
        self.validate_fault_timing()?;
        self.validate_tracking_limits()?;
        self.validate_jog()?;
        self.validate_way_back()?;
        self.validate_workspace()?;
        self.clutch.validate().map_err(|e| e.within("clutch"))?;
        self.gate.validate().map_err(|e| e.within("gate"))?;
        (self.sensing.validate(self.tick_hz)).map_err(|e| e.within("sensing"))?;
        self.validate_stiffness()?;
        self.gripper.validate().map_err(|e| e.within("gripper"))
    }

    /// The stiffness mode's own values, and the force sensing it reads: without a
    /// source there is no force to be compliant to.
    fn validate_stiffness(&self) -> Result<(), SettingsError> {
        let Some(stiffness) = &self.stiffness else {
            return Ok(());
        };
        if !self.sensing.enabled() {
            return Err(SettingsError::new(
                "stiffness",
                "the stiffness mode reads the sensed leg forces: it needs \
                          [teleop.sensing] with a `source` (\"board\" or \"daq\")"
                    .into(),
            ));
        }
        (stiffness.validate(self.actuators.leg_speed_mm_s)).map_err(|e| e.within("stiffness"))
    }

    /// Whole ticks within [`FAULT_LATCH_MAX_S`] at the tick rate (at least one).
    pub fn ticks_within_latch(&self) -> u64 {
        ((FAULT_LATCH_MAX_S * self.tick_hz).floor() as u64).max(1)
    }

    /// Consecutive samples (one per tick) that span `ms`: the first, then one per tick
    /// period until `ms` has passed.
    fn samples_spanning(&self, ms: u64) -> u32 {
        let periods = (ms as f64 * 1e-3 * self.tick_hz).ceil();
        (periods as u32).saturating_add(1)
    }

    /// Consecutive telemetry samples beyond the tracking limit that make a fault
    /// (`tracking_error_ms` at the tick rate).
    pub fn tracking_samples(&self) -> u32 {
        self.samples_spanning(self.tracking_error_ms)
    }

    /// Consecutive failed solves that make a fault (`ik_failure_ms` at the tick rate).
    pub fn ik_failure_ticks(&self) -> u32 {
        self.samples_spanning(self.ik_failure_ms)
    }

    /// The telemetry timeout spans two ticks and at most the latch bound; tracking and
    /// solver failures latch within it too (a huge value would switch the check off).
    fn validate_fault_timing(&self) -> Result<(), SettingsError> {
        let latch_ms = FAULT_LATCH_MAX_S * 1e3;
        let shortest_ms = TIMEOUT_MIN_TICKS * 1e3 / self.tick_hz;
        check_range(
            "telemetry_timeout_ms",
            self.telemetry_timeout_ms as f64,
            shortest_ms,
            latch_ms,
            &format!(
                "in [{shortest_ms}, {latch_ms}] ms: at least {TIMEOUT_MIN_TICKS} ticks at \
                 {} Hz, and a stale board must fault within {latch_ms} ms",
                self.tick_hz
            ),
        )?;
        let latch = FAULT_LATCH_MAX_S * 1e3;
        for (key, ms) in [
            ("tracking_error_ms", self.tracking_error_ms),
            ("ik_failure_ms", self.ik_failure_ms),
        ] {
            check_count(
                key,
                ms,
                0,
                latch as u64,
                &format!("in 0..={latch} ms: a persisting error must fault within {latch} ms"),
            )?;
        }
        check_count(
            "max_bisections",
            u64::from(self.max_bisections),
            0,
            u64::from(MAX_BISECTIONS),
            &format!("in 0..={MAX_BISECTIONS} (each is a solve inside the tick)"),
        )
    }

    fn validate_tracking_limits(&self) -> Result<(), SettingsError> {
        let limits = [
            (
                "leg_tracking_limit_mm",
                self.leg_tracking_limit_mm,
                self.actuators.leg_stroke_mm,
            ),
            (
                "cable_tracking_limit_mm",
                self.cable_tracking_limit_mm,
                self.actuators.cable_stroke_mm,
            ),
        ];
        for (key, limit, stroke) in limits {
            check_range(
                key,
                limit,
                1e-3,
                stroke / 4.0,
                "in [0.001 mm, a quarter of the stroke]: a larger error is a jam, not lag",
            )?;
        }
        Ok(())
    }

    /// An explicit move home is no faster than the legs may go (translation) and than
    /// [`JOG_MAX_DEG_S`] (rotation).
    fn validate_jog(&self) -> Result<(), SettingsError> {
        check_range(
            "jog_speed_mm_s",
            self.jog_speed_mm_s,
            f64::MIN_POSITIVE,
            self.actuators.leg_speed_mm_s,
            &format!(
                "in (0, actuators.leg_speed_mm_s = {}] mm/s",
                self.actuators.leg_speed_mm_s
            ),
        )?;
        check_range(
            "jog_speed_deg_s",
            self.jog_speed_deg_s,
            f64::MIN_POSITIVE,
            JOG_MAX_DEG_S,
            &format!("in (0, {JOG_MAX_DEG_S}] deg/s"),
        )
    }

    /// A way back is slow ([`WAY_BACK_MAX_MM_S`]) and short: no longer than twice the
    /// leg tracking limit, about what a stall leaves.
    fn validate_way_back(&self) -> Result<(), SettingsError> {
        check_range(
            "way_back_speed_mm_s",
            self.way_back_speed_mm_s,
            f64::MIN_POSITIVE,
            WAY_BACK_MAX_MM_S,
            &format!("in (0, {WAY_BACK_MAX_MM_S}] mm/s"),
        )?;
        let longest = 2.0 * self.leg_tracking_limit_mm;
        check_range(
            "way_back_max_mm",
            self.way_back_max_mm,
            f64::MIN_POSITIVE,
            longest,
            &format!("in (0, 2 x leg_tracking_limit_mm = {longest}] mm"),
        )
    }

    fn validate_workspace(&self) -> Result<(), SettingsError> {
        let w = &self.workspace;
        for h in w.half_extent_mm {
            check_range("workspace.half_extent_mm", h, 0.0, 100.0, "in [0, 100] mm")?;
        }
        check_range(
            "workspace.max_tilt_deg",
            w.max_tilt_deg,
            0.0,
            180.0,
            "in [0, 180] deg",
        )?;
        check_range(
            "workspace.max_twist_deg",
            w.max_twist_deg,
            0.0,
            180.0,
            "in [0, 180] deg",
        )
    }
}

/// Gate settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateSettings {
    /// Largest allowed bending strain in any tube (dimensionless). Default 0.025.
    #[serde(default = "default_strain_limit")]
    pub strain_limit: f64,
    /// Largest allowed compliance of the end effector in its softest direction with the
    /// actuators held, mm/N: the stability margin. A parallel continuum robot can reach
    /// poses within its strains and strokes where the held equilibrium has lost its
    /// stability (an elastic snap-through, seed Sec. 3.7.4); the compliance grows without
    /// bound on the way there. Default 5 mm/N, about ten times the gripper PCR's at home.
    #[serde(default = "default_max_compliance_mm_per_n")]
    pub max_compliance_mm_per_n: f64,
}

fn default_strain_limit() -> f64 {
    0.025
}

fn default_max_compliance_mm_per_n() -> f64 {
    5.0
}

impl Default for GateSettings {
    fn default() -> Self {
        Self {
            strain_limit: default_strain_limit(),
            max_compliance_mm_per_n: default_max_compliance_mm_per_n(),
        }
    }
}

impl GateSettings {
    /// Checks the strain limit is in (0, 0.08] (above 8 % NiTi does not recover) and the
    /// compliance limit in [0.01, 100] mm/N (an unbounded one would switch the stability
    /// check off).
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_range(
            "strain_limit",
            self.strain_limit,
            1e-6,
            0.08,
            "a strain in (0, 0.08]",
        )?;
        check_range(
            "max_compliance_mm_per_n",
            self.max_compliance_mm_per_n,
            0.01,
            100.0,
            "a compliance in [0.01, 100] mm/N",
        )
    }
}

/// Strokes and speeds of the L12 actuators.
///
/// Speeds are unverified (hardware.md: roughly 25 / 12 / 5 mm/s for the 50 / 100 /
/// 210:1 gears); the defaults take the slowest gear so that the per-tick step limit
/// never asks for more than the actuator can do.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSettings {
    /// Leg actuator stroke, mm. Default 10 (seed Sec. 3.8.1).
    #[serde(default = "default_leg_stroke_mm")]
    pub leg_stroke_mm: f64,
    /// Position of leg home (q = 0) along the stroke, mm. Default 5 (mid-stroke).
    #[serde(default = "default_leg_home_mm")]
    pub leg_home_mm: f64,
    /// Cable actuator stroke, mm. Default 50 (seed Sec. 3.8.1).
    #[serde(default = "default_cable_stroke_mm")]
    pub cable_stroke_mm: f64,
    /// Position of cable home along the stroke, mm. Default 25 (mid-stroke).
    #[serde(default = "default_cable_home_mm")]
    pub cable_home_mm: f64,
    /// Leg actuator speed under load, mm/s. Default 5 (unverified).
    #[serde(default = "default_speed_mm_s")]
    pub leg_speed_mm_s: f64,
    /// Cable actuator speed under load, mm/s. Default 5 (unverified).
    #[serde(default = "default_speed_mm_s")]
    pub cable_speed_mm_s: f64,
}

fn default_leg_stroke_mm() -> f64 {
    10.0
}
fn default_leg_home_mm() -> f64 {
    5.0
}
fn default_cable_stroke_mm() -> f64 {
    50.0
}
fn default_cable_home_mm() -> f64 {
    25.0
}
fn default_speed_mm_s() -> f64 {
    5.0
}

impl Default for ActuatorSettings {
    fn default() -> Self {
        Self {
            leg_stroke_mm: default_leg_stroke_mm(),
            leg_home_mm: default_leg_home_mm(),
            cable_stroke_mm: default_cable_stroke_mm(),
            cable_home_mm: default_cable_home_mm(),
            leg_speed_mm_s: default_speed_mm_s(),
            cable_speed_mm_s: default_speed_mm_s(),
        }
    }
}

impl ActuatorSettings {
    /// Checks strokes are L12 strokes, homes lie on them and speeds are L12 speeds (a
    /// faster speed would loosen, and a huge one switch off, the gate's per-tick step
    /// limit).
    pub fn validate(&self) -> Result<(), SettingsError> {
        let classes = [
            (
                ("leg_stroke_mm", self.leg_stroke_mm),
                ("leg_home_mm", self.leg_home_mm),
                ("leg_speed_mm_s", self.leg_speed_mm_s),
            ),
            (
                ("cable_stroke_mm", self.cable_stroke_mm),
                ("cable_home_mm", self.cable_home_mm),
                ("cable_speed_mm_s", self.cable_speed_mm_s),
            ),
        ];
        for ((stroke_key, stroke), (home_key, home), (speed_key, speed)) in classes {
            check_range(
                stroke_key,
                stroke,
                f64::MIN_POSITIVE,
                L12_LONGEST_STROKE_MM,
                &format!("in (0, {L12_LONGEST_STROKE_MM}] mm, the longest L12 stroke"),
            )?;
            check_range(home_key, home, 0.0, stroke, "a position on the stroke")?;
            check_range(
                speed_key,
                speed,
                f64::MIN_POSITIVE,
                L12_FASTEST_NO_LOAD_MM_S,
                &format!(
                    "in (0, {L12_FASTEST_NO_LOAD_MM_S}] mm/s, the fastest L12's no-load speed \
                     (a faster one would switch the gate's per-tick step limit off)"
                ),
            )?;
        }
        Ok(())
    }

    /// The legs' allowed displacement from home, m.
    pub fn leg_range(&self) -> Range {
        stroke_range(self.leg_stroke_mm, self.leg_home_mm)
    }

    /// The cables' allowed displacement from home, m.
    pub fn cable_range(&self) -> Range {
        stroke_range(self.cable_stroke_mm, self.cable_home_mm)
    }
}

fn stroke_range(stroke_mm: f64, home_mm: f64) -> Range {
    Range {
        min: -home_mm * 1e-3,
        max: (stroke_mm - home_mm) * 1e-3,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The test data's `[teleop]` section (every default, and a gripper).
    fn shipped() -> TeleopSettings {
        toml::from_str(include_str!("../tests/data/teleop.toml")).unwrap()
    }

    /// The fault waits the same time at any tick rate: as many samples as span the
    /// configured time, one per period.
    #[test]
    fn fault_waits_are_times_whatever_the_tick_rate() {
        for tick_hz in [20.0, 25.0, 50.0, 100.0] {
            let settings = TeleopSettings {
                tick_hz,
                ..shipped()
            };
            let period_ms = 1e3 / tick_hz;
            for (ms, samples) in [
                (settings.tracking_error_ms, settings.tracking_samples()),
                (settings.ik_failure_ms, settings.ik_failure_ticks()),
            ] {
                let spanned_ms = f64::from(samples - 1) * period_ms;
                assert!(spanned_ms >= ms as f64 - 1e-9, "{tick_hz} Hz: {samples}");
                assert!(
                    spanned_ms < ms as f64 + period_ms,
                    "{tick_hz} Hz: {samples}"
                );
            }
        }
        let at_25 = shipped();
        assert_eq!((at_25.tracking_samples(), at_25.ik_failure_ticks()), (3, 5));
        let instant = TeleopSettings {
            tracking_error_ms: 0,
            ..shipped()
        };
        assert_eq!(instant.tracking_samples(), 1);
    }
}
