//! Jaw calibration (seed Sec. 3.8.2): fitting a jaw's effective pulley diameter from
//! measured jaw angles.
//!
//! The Kevlar thread and pulley diameters are hard to measure, so they are estimated
//! to minimise the error between commanded and measured jaw angles. With the cable
//! model of [`crate::gripper`] a differential cable displacement `δ = (c_a − q_a) −
//! (c_b − q_b)` turns the jaw to `α = α_home + δ / D`, so minimising the squared angle
//! error is linear least squares in `1/D` (and `α_home` when it is not known). Only the
//! effective diameter (pulley plus thread, at the thread's centreline) is observable;
//! subtract a known thread diameter to get the pulley's.

use thiserror::Error;

/// One calibration measurement of one jaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JawSample {
    /// Differential cable displacement applied, m (first cable minus second, each
    /// relative to its leg).
    pub cable_differential_m: f64,
    /// The jaw opening angle measured, rad.
    pub measured_angle_rad: f64,
}

/// Whether the jaw's angle at zero differential is known or fitted too.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HomeAngle {
    /// The angle at zero differential is known, rad.
    Known(f64),
    /// Fit it together with the diameter.
    Fit,
}

/// The fitted calibration of one jaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PulleyFit {
    /// Effective pulley diameter, m.
    pub diameter_m: f64,
    /// Jaw angle at zero differential, rad (the known one, or fitted).
    pub home_angle_rad: f64,
    /// Root-mean-square angle residual over the samples, rad.
    pub rms_residual_rad: f64,
}

/// Why no diameter could be fitted.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum CalibrationError {
    /// Fewer samples than unknowns (plus the ones that carry no information).
    #[error("need at least {needed} samples with distinct cable displacements, got {got}")]
    TooFewSamples {
        /// Samples needed.
        needed: usize,
        /// Informative samples given.
        got: usize,
    },
    /// A sample holds NaN or infinity.
    #[error("sample {0} is not finite")]
    NonFinite(usize),
    /// The data say the jaw turns the wrong way or not at all (fitted `1/D` given).
    #[error("fitted angle per cable displacement {0} rad/m is not positive: check cable order and signs")]
    NotPositive(f64),
}

/// Fits the effective pulley diameter of one jaw by least squares on angle error.
pub fn fit_pulley_diameter(
    samples: &[JawSample],
    home: HomeAngle,
) -> Result<PulleyFit, CalibrationError> {
    if let Some(bad) = samples
        .iter()
        .position(|s| !(s.cable_differential_m.is_finite() && s.measured_angle_rad.is_finite()))
    {
        return Err(CalibrationError::NonFinite(bad));
    }
    let (gain, home_angle_rad) = match home {
        HomeAngle::Known(alpha0) => (fit_through(samples, alpha0)?, alpha0),
        HomeAngle::Fit => fit_line(samples)?,
    };
    if !(gain > 0.0 && gain.is_finite()) {
        return Err(CalibrationError::NotPositive(gain));
    }
    let sum_sq: f64 = samples
        .iter()
        .map(|s| (s.measured_angle_rad - home_angle_rad - gain * s.cable_differential_m).powi(2))
        .sum();
    Ok(PulleyFit {
        diameter_m: 1.0 / gain,
        home_angle_rad,
        rms_residual_rad: (sum_sq / samples.len() as f64).sqrt(),
    })
}

/// `argmin_k Σ (α − α0 − k δ)²`.
fn fit_through(samples: &[JawSample], alpha0: f64) -> Result<f64, CalibrationError> {
    let sxx: f64 = samples.iter().map(|s| s.cable_differential_m.powi(2)).sum();
    let informative = samples
        .iter()
        .filter(|s| s.cable_differential_m != 0.0)
        .count();
    if informative == 0 {
        return Err(CalibrationError::TooFewSamples { needed: 1, got: 0 });
    }
    let sxy: f64 = samples
        .iter()
        .map(|s| s.cable_differential_m * (s.measured_angle_rad - alpha0))
        .sum();
    Ok(sxy / sxx)
}

/// `argmin_(k, α0) Σ (α − α0 − k δ)²`, returned as `(k, α0)`.
fn fit_line(samples: &[JawSample]) -> Result<(f64, f64), CalibrationError> {
    let Some(first) = samples.first() else {
        return Err(CalibrationError::TooFewSamples { needed: 2, got: 0 });
    };
    if samples
        .iter()
        .all(|s| s.cable_differential_m == first.cable_differential_m)
    {
        return Err(CalibrationError::TooFewSamples { needed: 2, got: 1 });
    }
    let n = samples.len() as f64;
    let mean_x = samples.iter().map(|s| s.cable_differential_m).sum::<f64>() / n;
    let mean_y = samples.iter().map(|s| s.measured_angle_rad).sum::<f64>() / n;
    let sxx: f64 = samples
        .iter()
        .map(|s| (s.cable_differential_m - mean_x).powi(2))
        .sum();
    let sxy: f64 = samples
        .iter()
        .map(|s| (s.cable_differential_m - mean_x) * (s.measured_angle_rad - mean_y))
        .sum();
    let gain = sxy / sxx;
    Ok((gain, mean_y - gain * mean_x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn samples(diameter_m: f64, home: f64, noise: &[f64]) -> Vec<JawSample> {
        noise
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let angle = -1.2 + 0.3 * i as f64;
                JawSample {
                    cable_differential_m: diameter_m * (angle - home),
                    measured_angle_rad: angle + e,
                }
            })
            .collect()
    }

    #[test]
    fn exact_data_give_the_diameter_back() {
        let data = samples(0.0042, 0.1, &[0.0; 9]);
        let fit = fit_pulley_diameter(&data, HomeAngle::Fit).unwrap();
        assert_relative_eq!(fit.diameter_m, 0.0042, epsilon = 1e-12);
        assert_relative_eq!(fit.home_angle_rad, 0.1, epsilon = 1e-12);
        assert!(fit.rms_residual_rad < 1e-12);
        let known = fit_pulley_diameter(&data, HomeAngle::Known(0.1)).unwrap();
        assert_relative_eq!(known.diameter_m, 0.0042, epsilon = 1e-12);
    }

    #[test]
    fn noisy_data_give_the_least_squares_answer() {
        // Zero-mean alternating noise on symmetric angles: the slope is unbiased.
        let noise = [0.01, -0.01, 0.01, -0.01, 0.0, 0.01, -0.01, 0.01, -0.01];
        let data = samples(0.004, 0.0, &noise);
        let fit = fit_pulley_diameter(&data, HomeAngle::Known(0.0)).unwrap();
        // Closed form for comparison.
        let sxy: f64 = data
            .iter()
            .map(|s| s.cable_differential_m * s.measured_angle_rad)
            .sum();
        let sxx: f64 = data.iter().map(|s| s.cable_differential_m.powi(2)).sum();
        assert_relative_eq!(fit.diameter_m, sxx / sxy, epsilon = 1e-15);
        assert!((fit.diameter_m - 0.004).abs() < 1e-4);
        assert!(fit.rms_residual_rad > 0.005);
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let one = [JawSample {
            cable_differential_m: 0.001,
            measured_angle_rad: 0.2,
        }];
        assert_eq!(
            fit_pulley_diameter(&one, HomeAngle::Fit),
            Err(CalibrationError::TooFewSamples { needed: 2, got: 1 })
        );
        assert_eq!(
            fit_pulley_diameter(&[], HomeAngle::Fit),
            Err(CalibrationError::TooFewSamples { needed: 2, got: 0 })
        );
        let zero = [JawSample {
            cable_differential_m: 0.0,
            measured_angle_rad: 0.2,
        }];
        assert!(matches!(
            fit_pulley_diameter(&zero, HomeAngle::Known(0.0)),
            Err(CalibrationError::TooFewSamples { .. })
        ));
        let reversed = samples(-0.004, 0.0, &[0.0; 4]);
        assert!(matches!(
            fit_pulley_diameter(&reversed, HomeAngle::Fit),
            Err(CalibrationError::NotPositive(_))
        ));
        let nan = [JawSample {
            cable_differential_m: f64::NAN,
            measured_angle_rad: 0.2,
        }];
        assert_eq!(
            fit_pulley_diameter(&nan, HomeAngle::Fit),
            Err(CalibrationError::NonFinite(0))
        );
    }

    proptest! {
        #[test]
        fn the_fit_minimises_the_squared_angle_error(
            diameter in 0.001..0.01f64,
            noise in prop::collection::vec(-0.05..0.05f64, 3..12),
            nudge in -0.05..0.05f64,
        ) {
            let data = samples(diameter, 0.0, &noise);
            let fit = fit_pulley_diameter(&data, HomeAngle::Fit).unwrap();
            let cost = |k: f64, a0: f64| -> f64 {
                data.iter().map(|s| (s.measured_angle_rad - a0 - k * s.cable_differential_m).powi(2)).sum()
            };
            let best = cost(1.0 / fit.diameter_m, fit.home_angle_rad);
            prop_assert!(best <= cost(1.0 / fit.diameter_m * (1.0 + nudge), fit.home_angle_rad) + 1e-15);
            prop_assert!(best <= cost(1.0 / fit.diameter_m, fit.home_angle_rad + nudge) + 1e-15);
        }
    }
}
