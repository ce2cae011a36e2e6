//! The force-sensing experiment of seed Sec. 5.1.3-5.1.4 (Table 5.1) as pure parts: the nine
//! configurations the robot is put in, the three directions the calibration weight pulls
//! in, and the error measures of eq. 5.4. `pcr experiment sensing` runs it against the
//! emulated board's load cells.
//!
//! The seed names its configurations (nominal; tilted, twisted, translated and bent, each
//! both ways) but not how far each goes; [`ConfigurationAmounts`] holds those amounts, with
//! defaults of a size its Fig. 5.1 robot reaches easily.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

/// The seed's 300 g calibration weight as Table 5.1 gives it, N.
pub const CALIBRATION_LOAD_N: f64 = 2.94;

/// How far each configuration is from nominal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfigurationAmounts {
    /// Tilt about the global y axis, the end effector's centroid held, rad.
    pub tilt_rad: f64,
    /// Twist about the z axis, the centroid held, rad.
    pub twist_rad: f64,
    /// Translation along x, orientation held, m.
    pub translation_m: f64,
    /// Bend about the y axis: the end effector at the tip of a constant-curvature arc of
    /// the nominal length that turns by this angle, rad.
    pub bend_rad: f64,
}

impl Default for ConfigurationAmounts {
    /// 10 deg of tilt, twist and bend, 10 mm of translation.
    fn default() -> Self {
        Self {
            tilt_rad: 10f64.to_radians(),
            twist_rad: 10f64.to_radians(),
            translation_m: 0.010,
            bend_rad: 10f64.to_radians(),
        }
    }
}

/// One configuration of the experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct TestConfiguration {
    /// Its name, e.g. `tilted +y` (Table 5.1's rows, with the sense of each).
    pub name: &'static str,
    /// The end-effector pose, global frame.
    pub pose: Isometry3<f64>,
}

/// The nine configurations in Table 5.1's order: nominal; twisted about +z and -z; tilted
/// about +y and -y; translated along +x and -x; bent about +y and -y. Each is relative to
/// `nominal` (the robot's reference pose); `nominal_length_m` is the arc length of a bend.
pub fn configurations(
    nominal: &Isometry3<f64>,
    amounts: &ConfigurationAmounts,
    nominal_length_m: f64,
) -> Vec<TestConfiguration> {
    let turn = |axis: Vector3<f64>, angle: f64| {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_scaled_axis(axis * angle),
        )
    };
    let shift = |x: f64| Isometry3::translation(x, 0.0, 0.0);
    let bend = |angle: f64| bent_tip(angle, nominal_length_m);
    let relative = [
        ("nominal", Isometry3::identity()),
        ("twisted +z", turn(Vector3::z(), amounts.twist_rad)),
        ("twisted -z", turn(Vector3::z(), -amounts.twist_rad)),
        ("tilted +y", turn(Vector3::y(), amounts.tilt_rad)),
        ("tilted -y", turn(Vector3::y(), -amounts.tilt_rad)),
        ("translated +x", shift(amounts.translation_m)),
        ("translated -x", shift(-amounts.translation_m)),
        ("bent +y", bend(amounts.bend_rad)),
        ("bent -y", bend(-amounts.bend_rad)),
    ];
    relative
        .into_iter()
        .map(|(name, offset)| TestConfiguration {
            name,
            pose: nominal * offset,
        })
        .collect()
}

/// Where the tip of a straight rod of length `length_m` along z goes, relative to its
/// straight tip, when it is bent into an arc in the x-z plane that turns by `angle_rad`
/// about y: `x = L (1 - cos a) / a`, `z = L sin a / a - L`, rotated by `a` about y.
fn bent_tip(angle_rad: f64, length_m: f64) -> Isometry3<f64> {
    let a = angle_rad;
    // (1 - cos a) / a and sin a / a, by their series below 1e-4 rad (exact to 1e-12).
    let (lateral, axial) = match a.abs() < 1e-4 {
        true => (a / 2.0, 1.0 - a * a / 6.0),
        false => ((1.0 - a.cos()) / a, a.sin() / a),
    };
    Isometry3::from_parts(
        Translation3::new(length_m * lateral, 0.0, length_m * (axial - 1.0)),
        UnitQuaternion::from_scaled_axis(Vector3::y() * a),
    )
}

/// The directions the weight pulls in, in the seed's order: +x, -y (over a pulley), -z
/// (hanging), each of `magnitude_n`.
pub fn loads(magnitude_n: f64) -> [Vector3<f64>; 3] {
    [
        Vector3::new(magnitude_n, 0.0, 0.0),
        Vector3::new(0.0, -magnitude_n, 0.0),
        Vector3::new(0.0, 0.0, -magnitude_n),
    ]
}

/// How far an estimated force is from the applied one (eq. 5.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EstimateError {
    /// `M_e = | |F_t| - |F_est| |`, N.
    pub magnitude_error_n: f64,
    /// `M_e` over the applied force's magnitude, % (Table 5.1's "%": its text speaks of the
    /// error vector, its numbers are `M_e`'s, e.g. 0.35 N and 12.0 % of 2.94 N).
    pub percent_error: f64,
    /// The error vector's length, `|F_est - F_t|`, N.
    pub error_vector_n: f64,
    /// `Theta_e`, the angle between the two forces, deg; `None` when the estimate is zero
    /// (it has no direction).
    pub angle_error_deg: Option<f64>,
}

/// The errors of eq. 5.4 of `estimated` against `applied` (not zero). The angle is taken
/// as `atan2(|a x b|, a . b)`, equal to the seed's `acos` of the normalised dot product
/// but exact at small angles, where an `acos` of a number near 1 loses half its digits.
pub fn estimate_error(applied: &Vector3<f64>, estimated: &Vector3<f64>) -> EstimateError {
    let angle = match estimated.norm() > 0.0 {
        true => Some(
            applied
                .cross(estimated)
                .norm()
                .atan2(applied.dot(estimated))
                .to_degrees(),
        ),
        false => None,
    };
    EstimateError {
        magnitude_error_n: (applied.norm() - estimated.norm()).abs(),
        percent_error: 100.0 * (applied.norm() - estimated.norm()).abs() / applied.norm(),
        error_vector_n: (estimated - applied).norm(),
        angle_error_deg: angle,
    }
}

/// The median of `values` (the mean of the middle two of an even count); `None` when
/// there are none. NaNs sort last.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: f64 = 0.145;

    #[test]
    fn the_nine_configurations_move_as_their_names_say() {
        let nominal = Isometry3::translation(0.0, 0.0, L);
        let amounts = ConfigurationAmounts::default();
        let configurations = configurations(&nominal, &amounts, L);
        let names: Vec<&str> = configurations.iter().map(|c| c.name).collect();
        assert_eq!(
            names,
            [
                "nominal",
                "twisted +z",
                "twisted -z",
                "tilted +y",
                "tilted -y",
                "translated +x",
                "translated -x",
                "bent +y",
                "bent -y"
            ]
        );
        let offset = |i: usize| nominal.inverse() * configurations[i].pose;
        assert_eq!(offset(0), Isometry3::identity());
        for (i, axis, angle) in [
            (1, Vector3::z(), amounts.twist_rad),
            (3, Vector3::y(), amounts.tilt_rad),
        ] {
            for (k, sign) in [(i, 1.0), (i + 1, -1.0)] {
                assert!(offset(k).translation.vector.norm() < 1e-15);
                let turned = offset(k).rotation.scaled_axis();
                assert!((turned - axis * sign * angle).norm() < 1e-12, "{turned}");
            }
        }
        assert!((offset(5).translation.vector - Vector3::x() * 0.010).norm() < 1e-15);
        assert!((offset(6).translation.vector + Vector3::x() * 0.010).norm() < 1e-15);
        assert_eq!(offset(5).rotation, UnitQuaternion::identity());
    }

    #[test]
    fn a_bend_puts_the_tip_on_the_arc_of_the_nominal_length() {
        // An arc of length L turning by a has radius L / a; its tip is at
        // (R (1 - cos a), 0, R sin a) from the base, tangent along (sin a, 0, cos a).
        let a = 0.3;
        let r = L / a;
        let tip = bent_tip(a, L);
        let expected = Vector3::new(r * (1.0 - a.cos()), 0.0, r * a.sin() - L);
        assert!((tip.translation.vector - expected).norm() < 1e-15);
        let tangent = tip.rotation * Vector3::z();
        assert!((tangent - Vector3::new(a.sin(), 0.0, a.cos())).norm() < 1e-15);
        // Bent the other way, the mirror image; through zero, continuous.
        let back = bent_tip(-a, L);
        assert!((back.translation.x + tip.translation.x).abs() < 1e-15);
        assert!((back.translation.z - tip.translation.z).abs() < 1e-15);
        for a in [1.0001e-4, 0.9999e-4] {
            let (near, series) = (bent_tip(a, L), bent_tip(a * (1.0 - 1e-9), L));
            assert!((near.translation.vector - series.translation.vector).norm() < 1e-12);
        }
        assert_eq!(bent_tip(0.0, L), Isometry3::identity());
    }

    #[test]
    fn the_loads_pull_along_plus_x_minus_y_minus_z() {
        let [x, y, z] = loads(CALIBRATION_LOAD_N);
        assert_eq!(x, Vector3::new(2.94, 0.0, 0.0));
        assert_eq!(y, Vector3::new(0.0, -2.94, 0.0));
        assert_eq!(z, Vector3::new(0.0, 0.0, -2.94));
    }

    #[test]
    fn the_errors_of_eq_5_4_match_a_worked_case() {
        // Table 5.1's nominal +x row (nominal EI): F_est = [2.97, 0.20, 0.22] for
        // F_t = [2.94, 0, 0], M_e 0.04 N, Theta_e 5.69 deg (from the unrounded estimate).
        let applied = Vector3::new(2.94, 0.0, 0.0);
        let estimated = Vector3::new(2.97, 0.20, 0.22);
        let e = estimate_error(&applied, &estimated);
        assert!((e.magnitude_error_n - 0.0448).abs() < 1e-4, "{e:?}");
        assert!(
            (e.percent_error - 100.0 * 0.0448 / 2.94).abs() < 0.01,
            "{e:?}"
        );
        assert!((e.error_vector_n - 0.2989).abs() < 1e-4, "{e:?}");
        let angle = e.angle_error_deg.unwrap_or(f64::NAN);
        assert!((angle - 5.69).abs() < 0.05, "{angle}");
        let exact = estimate_error(&applied, &applied);
        assert_eq!(exact.magnitude_error_n, 0.0);
        assert_eq!(exact.angle_error_deg, Some(0.0));
        let opposite = estimate_error(&applied, &-applied);
        assert!((opposite.angle_error_deg.unwrap_or(f64::NAN) - 180.0).abs() < 1e-12);
        assert_eq!(opposite.percent_error, 0.0);
        assert!((opposite.error_vector_n - 2.0 * 2.94).abs() < 1e-12);
        assert_eq!(
            estimate_error(&applied, &Vector3::zeros()).angle_error_deg,
            None
        );
    }

    #[test]
    fn median_of_odd_even_and_none() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[]), None);
    }
}
