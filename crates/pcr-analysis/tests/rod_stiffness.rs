//! Young's modulus from a cantilever test (seed Sec. 5.1.5) on readings made with a known
//! modulus: the seed's rod (AISI 302/304, 1.04 mm, 160 mm free, 10-100 g), its 161 GPa.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

use pcr_analysis::rod_stiffness::{
    deflection_m, fit_youngs_modulus, CantileverReading, ModulusError,
};
use pcr_model::{CrossSection, Material, RodParams, ShearSpec};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xorshift::XorShiftRng;

const LENGTH_M: f64 = 0.16;
const GRAMS: [f64; 4] = [10.0, 20.0, 50.0, 100.0];
const G: f64 = 9.80665;

/// The seed's rod with modulus `e_pa`.
fn rod(e_pa: f64) -> RodParams {
    RodParams {
        material: Material {
            youngs_modulus_pa: e_pa,
            shear: ShearSpec::PoissonRatio(0.29),
        },
        section: CrossSection::SolidWire { radius_m: 0.52e-3 },
    }
}

/// Readings of the seed's weights on a rod of `e_pa`, with Gaussian noise of `sigma_m`.
fn readings(e_pa: f64, sigma_m: f64, seed: u64) -> Vec<CantileverReading> {
    let mut rng = XorShiftRng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma_m).unwrap();
    GRAMS
        .iter()
        .map(|g| {
            let load_n = g * 1e-3 * G;
            let exact = deflection_m(&rod(e_pa), LENGTH_M, load_n).unwrap();
            CantileverReading {
                load_n,
                deflection_m: exact + noise.sample(&mut rng),
            }
        })
        .collect()
}

#[test]
fn exact_readings_give_the_modulus_back_from_the_nominal_one() {
    let fit = fit_youngs_modulus(&rod(193e9), LENGTH_M, &readings(161e9, 0.0, 1)).unwrap();
    assert!(
        (fit.youngs_modulus_pa / 161e9 - 1.0).abs() < 1e-6,
        "{fit:?}"
    );
    assert!(fit.residual_rms_m < 1e-9, "{fit:?}");
    // The seed: EI = 0.0092 N m^2 at 161 GPa.
    assert!(
        (fit.bending_stiffness_nm2 - 0.0092).abs() < 0.00005,
        "{fit:?}"
    );
}

#[test]
fn the_large_deflections_are_the_elasticas_not_the_linear_formulas() {
    // 100 g on 160 mm of 1.04 mm steel: F L^3 / 3EI would be 0.14 m, near the length
    // itself; the Cosserat rod bends far less along the load.
    let e = 161e9;
    let i = std::f64::consts::PI * 0.52e-3f64.powi(4) / 4.0;
    let f = 0.1 * G;
    let linear = f * LENGTH_M.powi(3) / (3.0 * e * i);
    let elastica = deflection_m(&rod(e), LENGTH_M, f).unwrap();
    assert!(
        linear > 0.13 && elastica < 0.8 * linear,
        "linear {linear}, elastica {elastica}"
    );
    // A small load agrees with the linear formula (and its shear term) to 0.1 %.
    let f = 1e-4;
    let small = deflection_m(&rod(e), LENGTH_M, f).unwrap();
    assert!((small / (f * LENGTH_M.powi(3) / (3.0 * e * i)) - 1.0).abs() < 1e-3);
}

#[test]
fn with_half_a_millimetre_of_reading_error_the_modulus_is_within_2_percent_and_its_interval() {
    for seed in 1..=3 {
        let fit =
            fit_youngs_modulus(&rod(193e9), LENGTH_M, &readings(161e9, 0.5e-3, seed)).unwrap();
        let error = fit.youngs_modulus_pa / 161e9 - 1.0;
        assert!(error.abs() < 0.02, "seed {seed}: {fit:?}");
        assert!(fit.ci95_pa.is_finite() && fit.ci95_pa > 0.0, "{fit:?}");
        assert!(fit.ci95_pa < 0.05 * 161e9, "seed {seed}: {fit:?}");
    }
}

#[test]
fn bad_readings_are_named() {
    let mut bad = readings(161e9, 0.0, 1);
    bad[2].load_n = -1.0;
    assert_eq!(
        fit_youngs_modulus(&rod(193e9), LENGTH_M, &bad),
        Err(ModulusError::BadReading(3))
    );
    bad[2].load_n = 1.0;
    bad[0].deflection_m = f64::NAN;
    assert_eq!(
        fit_youngs_modulus(&rod(193e9), LENGTH_M, &bad),
        Err(ModulusError::BadReading(1))
    );
    assert_eq!(
        fit_youngs_modulus(&rod(193e9), LENGTH_M, &[]),
        Err(ModulusError::NoReadings)
    );
    assert_eq!(
        fit_youngs_modulus(&rod(193e9), 0.0, &bad[1..]),
        Err(ModulusError::BadLength)
    );
    // A single reading fits exactly, with no interval.
    let one = fit_youngs_modulus(&rod(193e9), LENGTH_M, &readings(161e9, 0.0, 1)[..1]).unwrap();
    assert!(one.ci95_pa.is_infinite());
}
