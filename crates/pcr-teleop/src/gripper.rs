//! The cable-driven gripper (seed Sec. 3.8.1-3.8.2): jaw angle limits and the map
//! from leg and jaw positions to the four cable actuator positions.
//!
//! Each jaw has a capstan pulley; its Kevlar cable leaves through one tube leg and
//! returns through another. Each cable actuator follows the displacement of the leg
//! its cable runs through exactly, so the cable length above the fixed platform
//! equals the leg's and the jaw holds its angle while the platform moves. A jaw turns
//! when its two cable actuators move in opposite directions by `(D/2)·Δα`:
//!
//! `c_k = q_leg(k) + σ_k · (D_j / 2) · (α_j − α_j,home)`, σ = +1 for the first cable of
//! jaw j, −1 for the second.
//!
//! Jaw angles α are opening angles: measured from the gripper axis, positive away from
//! the other jaw. The jaws touch when `α_1 + α_2` reaches 0, so the virtual limit that
//! keeps them from colliding is `α_1 + α_2 >= min_gap`.

use serde::{Deserialize, Serialize};

use crate::board::CABLES;
use crate::ik::LEGS;
use crate::input::JawCommand;
use crate::settings_error::{check_range, SettingsError};

/// Gripper geometry, calibration and virtual limits.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperSettings {
    /// Effective pulley diameter of jaw 1 and jaw 2 (pulley plus thread), mm. No
    /// default: it comes from calibration ([`crate::calibration`]).
    pub pulley_diameter_mm: [f64; 2],
    /// The leg (0-based, seed numbering minus one) each cable runs through: cables
    /// 0 and 1 are jaw 1's two ends, cables 2 and 3 jaw 2's. No default: it is the
    /// robot's build.
    pub cable_legs: [usize; CABLES],
    /// Jaw angles when all cables sit at home, deg. Default 0 (jaws closed, along
    /// the axis).
    #[serde(default)]
    pub jaw_home_deg: [f64; 2],
    /// Allowed range of each jaw's opening angle, deg. Default [-90, 90]: the 180 deg
    /// of travel of Sec. 3.8.1.
    #[serde(default = "default_jaw_range_deg")]
    pub jaw_range_deg: [[f64; 2]; 2],
    /// Smallest allowed sum of the two opening angles, deg. Default 0: the jaws may
    /// close onto each other but not pass.
    #[serde(default)]
    pub min_gap_deg: f64,
    /// Largest jaw speed, deg/s. Default 90.
    #[serde(default = "default_jaw_rate_deg_s")]
    pub max_rate_deg_s: f64,
}

fn default_jaw_range_deg() -> [[f64; 2]; 2] {
    [[-90.0, 90.0]; 2]
}
fn default_jaw_rate_deg_s() -> f64 {
    90.0
}

impl GripperSettings {
    /// Checks diameters, leg numbers, ranges and that home satisfies the limits.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use crate::settings::{JAW_MAX_RATE_DEG_S, PULLEY_MAX_DIAMETER_MM};
        for d in self.pulley_diameter_mm {
            check_range(
                "pulley_diameter_mm",
                d,
                f64::MIN_POSITIVE,
                PULLEY_MAX_DIAMETER_MM,
                "in (0, 12] mm: the pulley sits inside the 12 mm gripper",
            )?;
        }
        for (k, leg) in self.cable_legs.iter().enumerate() {
            if *leg >= LEGS || self.cable_legs[..k].contains(leg) {
                return Err(SettingsError::new(
                    "cable_legs",
                    format!("{:?} must be four different legs in 0..6", self.cable_legs),
                ));
            }
        }
        for (range, home) in self.jaw_range_deg.iter().zip(self.jaw_home_deg) {
            check_range(
                "jaw_range_deg",
                range[1],
                range[0],
                180.0,
                "an upper bound above the lower, at most 180",
            )?;
            check_range(
                "jaw_range_deg",
                range[0],
                -180.0,
                range[1],
                "a lower bound of at least -180",
            )?;
            check_range(
                "jaw_home_deg",
                home,
                range[0],
                range[1],
                "inside jaw_range_deg",
            )?;
        }
        let home_gap = self.jaw_home_deg[0] + self.jaw_home_deg[1];
        check_range(
            "min_gap_deg",
            self.min_gap_deg,
            -360.0,
            home_gap,
            "at most the gap at jaw_home_deg",
        )?;
        check_range(
            "max_rate_deg_s",
            self.max_rate_deg_s,
            f64::MIN_POSITIVE,
            JAW_MAX_RATE_DEG_S,
            &format!("in (0, {JAW_MAX_RATE_DEG_S}] deg/s"),
        )
    }

    /// The cable map in SI units.
    pub fn cable_map(&self) -> CableMap {
        CableMap {
            pulley_diameter_m: self.pulley_diameter_mm.map(|d| d * 1e-3),
            cable_legs: self.cable_legs,
            jaw_home_rad: self.jaw_home_deg.map(f64::to_radians),
            slack_m: [0.0; CABLES],
        }
    }

    /// The jaw limits in SI units.
    pub fn jaw_limits(&self) -> JawLimits {
        JawLimits {
            range_rad: self.jaw_range_deg.map(|r| r.map(f64::to_radians)),
            min_gap_rad: self.min_gap_deg.to_radians(),
            max_rate_rad_s: self.max_rate_deg_s.to_radians(),
        }
    }
}

/// Maps legs and jaw angles to cable actuator positions and back (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CableMap {
    /// Effective pulley diameters, m.
    pub pulley_diameter_m: [f64; 2],
    /// The leg each cable runs through.
    pub cable_legs: [usize; CABLES],
    /// Jaw angles with all cables at home, rad.
    pub jaw_home_rad: [f64; 2],
    /// Each cable actuator's offset from the calibrated map that both ends of a jaw
    /// share (the cable's slack or pre-tension), m: zero from the calibration; set from
    /// the measured positions at start-up ([`CableMap::seeded_at`]) so that the first
    /// hold moves no cable. It does not change the jaw angle.
    pub slack_m: [f64; CABLES],
}

impl CableMap {
    /// Cable actuator displacements from home, m, for leg displacements `legs_m` and
    /// jaw angles `jaw_rad`.
    pub fn cables(&self, legs_m: &[f64; LEGS], jaw_rad: &[f64; 2]) -> [f64; CABLES] {
        std::array::from_fn(|k| {
            let jaw = k / 2;
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            let wrap = 0.5 * self.pulley_diameter_m[jaw] * (jaw_rad[jaw] - self.jaw_home_rad[jaw]);
            legs_m[self.cable_legs[k]] + sign * wrap + self.slack_m[k]
        })
    }

    /// The jaw angles of the measured legs and cables, and this map with the cables'
    /// slack set so that it gives back exactly `cables_m` for them.
    pub fn seeded_at(&self, legs_m: &[f64; LEGS], cables_m: &[f64; CABLES]) -> (Self, [f64; 2]) {
        let calibrated = Self {
            slack_m: [0.0; CABLES],
            ..*self
        };
        let jaw_rad = calibrated.jaw_angles(legs_m, cables_m);
        let mapped = calibrated.cables(legs_m, &jaw_rad);
        let seeded = Self {
            slack_m: std::array::from_fn(|k| cables_m[k] - mapped[k]),
            ..calibrated
        };
        (seeded, jaw_rad)
    }

    /// The jaw angles realised by cable positions `cables_m` given legs `legs_m`
    /// (the inverse of [`CableMap::cables`], averaging the two ends of each cable).
    pub fn jaw_angles(&self, legs_m: &[f64; LEGS], cables_m: &[f64; CABLES]) -> [f64; 2] {
        std::array::from_fn(|jaw| {
            let relative = |k: usize| cables_m[k] - self.slack_m[k] - legs_m[self.cable_legs[k]];
            let differential = relative(2 * jaw) - relative(2 * jaw + 1);
            self.jaw_home_rad[jaw] + differential / self.pulley_diameter_m[jaw]
        })
    }
}

/// Virtual jaw limits (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JawLimits {
    /// Per jaw `[min, max]` opening angle, rad.
    pub range_rad: [[f64; 2]; 2],
    /// Smallest allowed `α_1 + α_2`, rad.
    pub min_gap_rad: f64,
    /// Largest jaw speed, rad/s.
    pub max_rate_rad_s: f64,
}

impl JawLimits {
    /// The first jaw whose angle in `jaw_rad` lies outside its range, or the gap when
    /// the two are closer than the minimum gap (NaN lies outside everything).
    pub fn violation(&self, jaw_rad: &[f64; 2]) -> Option<(usize, JawLimit)> {
        let outside = (0..2).find(|&j| {
            let [min, max] = self.range_rad[j];
            !(min..=max).contains(&jaw_rad[j])
        });
        match outside {
            Some(jaw) => Some((jaw, JawLimit::Range)),
            None if jaw_rad[0] + jaw_rad[1] < self.min_gap_rad => Some((0, JawLimit::Gap)),
            None => None,
        }
    }
}

/// How far beyond a virtual limit a *measured* jaw may lie and still count as at the
/// limit, rad: the jaws' holding accuracy, 1 deg (issue 4: 70 um of cable differential
/// over the 4 mm pulley, what the averaged pots resolve). Jaws parked on a limit (the
/// shipped home is both jaws at the minimum gap) read a hair on either side of it; a
/// start-up that refused those would lock the robot out until the next session.
pub const JAW_MEASUREMENT_TOLERANCE_RAD: f64 = std::f64::consts::PI / 180.0;

impl JawLimits {
    /// Measured jaw angles as the jaws to command. Within [`JAW_MEASUREMENT_TOLERANCE_RAD`]
    /// of its range a jaw is moved onto it, and within twice that (a sum of two angles) of
    /// the minimum gap the jaws are moved onto the gap. Further beyond either they are
    /// taken as measured: they stand there (a jammed leg dragged a cable, a jaw pushed by
    /// tissue), moving them at start-up would be motion nobody commanded, and refusing
    /// would lock the robot out for good. [`next_jaw_angles`] then lets them move only
    /// back towards the limits. Only a reading that is not a number is an error.
    pub fn settle_measured(&self, jaw_rad: &[f64; 2]) -> Result<[f64; 2], (usize, JawLimit)> {
        if let Some(jaw) = (0..2).find(|&j| !jaw_rad[j].is_finite()) {
            return Err((jaw, JawLimit::Range));
        }
        let tol = JAW_MEASUREMENT_TOLERANCE_RAD;
        let onto_range = |j: usize| {
            let [min, max] = self.range_rad[j];
            let a = jaw_rad[j];
            match (a < min && a >= min - tol, a > max && a <= max + tol) {
                (true, _) => min,
                (_, true) => max,
                _ => a,
            }
        };
        let mut settled = [onto_range(0), onto_range(1)];
        let deficit = self.min_gap_rad - (settled[0] + settled[1]);
        if deficit > 0.0 && deficit <= 2.0 * tol {
            let clamp = |j: usize, a: f64| a.clamp(self.range_rad[j][0], self.range_rad[j][1]);
            settled[0] = clamp(0, settled[0] + deficit / 2.0);
            let left = self.min_gap_rad - (settled[0] + settled[1]);
            settled[1] = clamp(1, settled[1] + left.max(0.0));
        }
        Ok(settled)
    }
}

/// Which virtual limit stopped a jaw short of its command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JawLimit {
    /// The jaw's own range.
    Range,
    /// The minimum gap to the other jaw.
    Gap,
}

/// The jaw angles after one tick of `dt_s` seconds.
///
/// Commands are followed at no more than the rate limit, inside each jaw's range and
/// the minimum gap. Jaw 1 is limited against jaw 2's previous angle, then jaw 2 against
/// jaw 1's new one, so from any `previous` inside the limits the result is inside them
/// too. From `previous` jaws beyond a limit (seeded there, see
/// [`JawLimits::settle_measured`]) they never go further: a jaw beyond its range may only
/// come back, and the gap never shrinks (their sum is the floor until it reaches the
/// minimum gap). The second value says, per jaw, which limit (if any) cut its command.
pub fn next_jaw_angles(
    limits: &JawLimits,
    previous: [f64; 2],
    commands: [JawCommand; 2],
    dt_s: f64,
) -> ([f64; 2], [Option<JawLimit>; 2]) {
    let step = limits.max_rate_rad_s * dt_s;
    let desired = |jaw: usize| {
        let wanted = match commands[jaw] {
            JawCommand::Hold => previous[jaw],
            JawCommand::Rate(rate) => previous[jaw] + rate * dt_s,
            JawCommand::Angle(angle) => angle,
        };
        let wanted = if wanted.is_finite() {
            wanted
        } else {
            previous[jaw]
        };
        wanted.clamp(previous[jaw] - step, previous[jaw] + step)
    };
    let gap = limits.min_gap_rad.min(previous[0] + previous[1]);
    let (first, first_limit) = limit_one(limits, 0, desired(0), previous[0], gap - previous[1]);
    let (second, second_limit) = limit_one(limits, 1, desired(1), previous[1], gap - first);
    ([first, second], [first_limit, second_limit])
}

/// Limits jaw `jaw`'s desired angle to its range and to at least `gap_floor`; a jaw at
/// `previous` beyond its range may stay there or come back, never go further.
fn limit_one(
    limits: &JawLimits,
    jaw: usize,
    desired: f64,
    previous: f64,
    gap_floor: f64,
) -> (f64, Option<JawLimit>) {
    let [lo, hi] = limits.range_rad[jaw];
    let (lo, hi) = (lo.min(previous), hi.max(previous));
    if desired > hi {
        (hi, Some(JawLimit::Range))
    } else if desired < gap_floor.max(lo) {
        let limit = if gap_floor >= lo {
            JawLimit::Gap
        } else {
            JawLimit::Range
        };
        (gap_floor.max(lo), Some(limit))
    } else {
        (desired, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn settings() -> GripperSettings {
        GripperSettings {
            pulley_diameter_mm: [4.0, 5.0],
            cable_legs: [0, 1, 3, 4],
            jaw_home_deg: [0.0, 0.0],
            jaw_range_deg: default_jaw_range_deg(),
            min_gap_deg: 0.0,
            max_rate_deg_s: 90.0,
        }
    }

    #[test]
    fn a_jaw_turns_when_its_cables_move_oppositely_by_half_diameter_times_angle() {
        let map = settings().cable_map();
        let legs = [0.0; LEGS];
        let c = map.cables(&legs, &[1.0, 0.0]);
        assert_relative_eq!(c[0], 0.002);
        assert_relative_eq!(c[1], -0.002);
        assert_eq!([c[2], c[3]], [0.0, 0.0]);
    }

    #[test]
    fn each_cable_follows_its_leg() {
        let map = settings().cable_map();
        let legs = [0.001, 0.002, 0.003, 0.004, 0.005, 0.006];
        assert_eq!(map.cables(&legs, &[0.0, 0.0]), [0.001, 0.002, 0.004, 0.005]);
    }

    #[test]
    fn a_map_seeded_at_measured_cables_gives_them_back_with_the_jaw_angles() {
        let map = settings().cable_map();
        let legs = [0.001, 0.002, 0.003, 0.004, 0.005, 0.006];
        let jaws = [0.3, -0.2];
        let mut measured = map.cables(&legs, &jaws);
        // Cable 0 and 1 both 40 um further out: slack, not a jaw angle.
        measured[0] += 4e-5;
        measured[1] += 4e-5;
        let (seeded, jaw_rad) = map.seeded_at(&legs, &measured);
        assert_relative_eq!(jaw_rad[0], jaws[0], epsilon = 1e-12);
        assert_relative_eq!(jaw_rad[1], jaws[1], epsilon = 1e-12);
        for (got, want) in seeded.cables(&legs, &jaw_rad).iter().zip(&measured) {
            assert_relative_eq!(*got, *want, epsilon = 1e-15);
        }
        let back = seeded.jaw_angles(&legs, &measured);
        assert_relative_eq!(back[0], jaws[0], epsilon = 1e-12);
        assert_relative_eq!(seeded.slack_m[2], 0.0, epsilon = 1e-15);
    }

    #[test]
    fn validation_catches_bad_builds() {
        let mut s = settings();
        s.cable_legs = [0, 1, 1, 2];
        assert_eq!(s.validate().map_err(|e| e.key), Err("cable_legs"));
        let mut s = settings();
        s.cable_legs[3] = 6;
        assert_eq!(s.validate().map_err(|e| e.key), Err("cable_legs"));
        let mut s = settings();
        s.min_gap_deg = 5.0;
        assert_eq!(s.validate().map_err(|e| e.key), Err("min_gap_deg"));
        assert_eq!(settings().validate(), Ok(()));
    }

    #[test]
    fn jaws_are_rate_limited_towards_an_angle_target() {
        let limits = settings().jaw_limits();
        let (next, cut) = next_jaw_angles(
            &limits,
            [0.0, 0.0],
            [JawCommand::Angle(1.0), JawCommand::Hold],
            0.04,
        );
        assert_relative_eq!(next[0], 90f64.to_radians() * 0.04);
        assert_eq!(next[1], 0.0);
        assert_eq!(cut, [None, None]);
    }

    /// The soak's start-up lock-out: jaws parked on the gap read a hair inside it.
    #[test]
    fn measured_jaws_within_the_holding_accuracy_of_a_limit_settle_onto_it() {
        let limits = JawLimits {
            range_rad: [[-0.5, 1.5]; 2],
            min_gap_rad: 0.0,
            max_rate_rad_s: 1.0,
        };
        let tol = JAW_MEASUREMENT_TOLERANCE_RAD;
        let settled = limits.settle_measured(&[-0.3 * tol, -0.5 * tol]).unwrap();
        assert!(limits.violation(&settled).is_none(), "{settled:?}");
        assert!(
            (settled[0] + settled[1]).abs() < 1e-12,
            "onto the gap: {settled:?}"
        );
        assert_eq!(limits.settle_measured(&[0.2, 0.3]), Ok([0.2, 0.3]));
        assert_eq!(
            limits.settle_measured(&[1.5 + 0.5 * tol, 0.0]),
            Ok([1.5, 0.0])
        );
        // Further inside the gap: taken as measured, not moved.
        assert_eq!(
            limits.settle_measured(&[-1.1 * tol, -1.1 * tol]),
            Ok([-1.1 * tol, -1.1 * tol])
        );
        // Further beyond a range: taken as measured too.
        assert_eq!(
            limits.settle_measured(&[1.5 + 1.1 * tol, 0.0]),
            Ok([1.5 + 1.1 * tol, 0.0])
        );
        assert!(limits.settle_measured(&[f64::NAN, 0.0]).is_err());
    }

    #[test]
    fn jaws_inside_the_gap_may_only_open_until_it_is_reached() {
        let limits = JawLimits {
            range_rad: [[-0.5, 1.5]; 2],
            min_gap_rad: 0.0,
            max_rate_rad_s: 1.0,
        };
        let inside = [-0.1, -0.05];
        // Holding stays; closing either jaw is cut at the present sum; nothing jumps.
        let (held, _) = next_jaw_angles(&limits, inside, [JawCommand::Hold; 2], 0.01);
        assert_eq!(held, inside);
        let close = [JawCommand::Rate(-1.0), JawCommand::Rate(-1.0)];
        let (closed, cut) = next_jaw_angles(&limits, inside, close, 0.01);
        assert!(
            closed[0] + closed[1] >= inside[0] + inside[1] - 1e-15,
            "{closed:?}"
        );
        assert_eq!(cut, [Some(JawLimit::Gap), Some(JawLimit::Gap)]);
        // Opening is followed at the rate limit, and the floor rises with it to the gap.
        let open = [JawCommand::Rate(1.0), JawCommand::Rate(1.0)];
        let mut jaws = inside;
        for _ in 0..20 {
            let sum = jaws[0] + jaws[1];
            let (next, _) = next_jaw_angles(&limits, jaws, open, 0.01);
            assert!(next[0] + next[1] > sum);
            jaws = next;
        }
        assert!(limits.violation(&jaws).is_none(), "{jaws:?}");
        let (after, cut) = next_jaw_angles(&limits, jaws, close, 1.0);
        assert!(
            after[0] + after[1] >= -1e-12,
            "back at the gap, never inside: {after:?}"
        );
        assert!(cut.contains(&Some(JawLimit::Gap)));
    }

    #[test]
    fn a_jaw_beyond_its_range_may_only_come_back_without_a_jump() {
        let limits = JawLimits {
            range_rad: [[-0.5, 1.5]; 2],
            min_gap_rad: -10.0,
            max_rate_rad_s: 1.0,
        };
        let beyond = [1.7, 0.0];
        let further = [JawCommand::Rate(1.0), JawCommand::Hold];
        let (next, cut) = next_jaw_angles(&limits, beyond, further, 0.01);
        assert_eq!(
            next, beyond,
            "held where it stands, not pulled onto the range"
        );
        assert_eq!(cut[0], Some(JawLimit::Range));
        let back = [JawCommand::Rate(-1.0), JawCommand::Hold];
        let (next, cut) = next_jaw_angles(&limits, beyond, back, 0.01);
        assert!((next[0] - 1.69).abs() < 1e-12, "{next:?}");
        assert_eq!(cut, [None, None]);
        assert!(limits.settle_measured(&[f64::NAN, 0.0]).is_err());
    }

    #[test]
    fn measured_jaws_outside_a_limit_are_named() {
        let limits = JawLimits {
            min_gap_rad: 0.1,
            ..settings().jaw_limits()
        };
        assert_eq!(limits.violation(&[0.05, 0.06]), None);
        assert_eq!(limits.violation(&[0.05, 0.04]), Some((0, JawLimit::Gap)));
        let beyond = limits.range_rad[1][1] + 1e-3;
        assert_eq!(
            limits.violation(&[0.05, beyond]),
            Some((1, JawLimit::Range))
        );
        assert_eq!(
            limits.violation(&[f64::NAN, 0.1]),
            Some((0, JawLimit::Range))
        );
    }

    #[test]
    fn closing_past_the_other_jaw_stops_at_the_gap() {
        let limits = JawLimits {
            min_gap_rad: 0.1,
            ..settings().jaw_limits()
        };
        let (next, cut) = next_jaw_angles(
            &limits,
            [0.05, 0.06],
            [JawCommand::Rate(-1.0), JawCommand::Rate(-1.0)],
            0.04,
        );
        assert_relative_eq!(next[0] + next[1], 0.1);
        assert_eq!(cut[1], Some(JawLimit::Gap));
    }

    #[test]
    fn opening_beyond_the_range_stops_at_the_range() {
        let limits = settings().jaw_limits();
        let top = 90f64.to_radians();
        let (next, cut) = next_jaw_angles(
            &limits,
            [top - 0.01, 0.0],
            [JawCommand::Rate(1.0), JawCommand::Hold],
            0.04,
        );
        assert_eq!(next[0], top);
        assert_eq!(cut[0], Some(JawLimit::Range));
    }

    fn command() -> impl Strategy<Value = JawCommand> {
        prop_oneof![
            Just(JawCommand::Hold),
            (-10.0..10.0f64).prop_map(JawCommand::Rate),
            (-4.0..4.0f64).prop_map(JawCommand::Angle),
        ]
    }

    proptest! {
        #[test]
        fn cable_compensation_keeps_the_jaw_angle_for_any_leg_motion(
            legs in prop::array::uniform6(-0.005..0.005f64),
            jaws in prop::array::uniform2(-1.5..1.5f64),
        ) {
            let map = settings().cable_map();
            let cables = map.cables(&legs, &jaws);
            let seen = map.jaw_angles(&legs, &cables);
            prop_assert!((seen[0] - jaws[0]).abs() < 1e-9 && (seen[1] - jaws[1]).abs() < 1e-9);
            // The cable length above the platform relative to its leg does not depend
            // on the legs at all.
            let at_home = map.cables(&[0.0; LEGS], &jaws);
            for k in 0..CABLES {
                prop_assert!((cables[k] - legs[map.cable_legs[k]] - at_home[k]).abs() < 1e-12);
            }
        }

        #[test]
        fn jaw_updates_never_leave_the_limits(
            gap in -0.5..0.5f64,
            start in prop::array::uniform2(-1.5..1.5f64),
            commands in prop::collection::vec(prop::array::uniform2(command()), 1..20),
        ) {
            let limits = JawLimits { min_gap_rad: gap, ..settings().jaw_limits() };
            prop_assume!(start[0] + start[1] >= gap);
            let mut jaws = start;
            for c in commands {
                let (next, _) = next_jaw_angles(&limits, jaws, c, 0.04);
                for j in 0..2 {
                    prop_assert!(next[j] >= limits.range_rad[j][0] && next[j] <= limits.range_rad[j][1]);
                    prop_assert!((next[j] - jaws[j]).abs() <= limits.max_rate_rad_s * 0.04 + 1e-12);
                }
                prop_assert!(next[0] + next[1] >= gap - 1e-12);
                jaws = next;
            }
        }
    }
}
