//! Young's modulus from a cantilever test (seed Sec. 5.1.5): a rod of the robot's material
//! and section is clamped horizontally with a free length `L`, known weights are hung
//! from its tip, and the tip's deflection along the load is measured. The modulus is the
//! one whose Cosserat cantilever ([`pcr_model::cantilever`], any deflection) best predicts
//! the measured deflections in least squares; the seed found 161 GPa against the nominal
//! 193 GPa of AISI 302/304.
//!
//! The fit is over `ln E` by Brent's method in a factor of 4 either side of the nominal
//! modulus; its 95 % confidence interval is the linearised one, `t(0.975, n - 1) s /
//! |d delta / d E|` with `s^2` the residuals' variance over `n - 1` degrees of freedom.
//! Deflections are taken from the unloaded rod (its self-weight is not modelled: it adds
//! the same sag to every reading, a few tenths of a millimetre on the seed's rod).

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::brent::BrentOpt;
use nalgebra::Vector3;
use pcr_model::cantilever::{cantilever_tip, CantileverError};
use pcr_model::RodParams;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// One reading: a tip load and the deflection it gave.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CantileverReading {
    /// The weight hung from the tip, N.
    pub load_n: f64,
    /// The tip's deflection along the load, from the unloaded rod, m.
    pub deflection_m: f64,
}

/// The calibrated modulus.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModulusFit {
    /// The modulus the rod's parameters had, Pa.
    pub nominal_pa: f64,
    /// The calibrated modulus, Pa.
    pub youngs_modulus_pa: f64,
    /// Half-width of its 95 % confidence interval, Pa (infinite from a single reading).
    pub ci95_pa: f64,
    /// The calibrated bending stiffness `E I`, N m^2.
    pub bending_stiffness_nm2: f64,
    /// Root mean square of the deflection residuals, m.
    pub residual_rms_m: f64,
}

/// Why the modulus could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModulusError {
    /// No readings, or one that is not finite, or a load that is not positive.
    #[error("reading {0}: a load must be a finite number above 0 N and a deflection finite")]
    BadReading(usize),
    /// No readings at all.
    #[error("no readings: hang at least one weight (the seed used 10, 20, 50 and 100 g)")]
    NoReadings,
    /// The free length is not a finite positive number.
    #[error("the cantilever's free length must be finite and above 0")]
    BadLength,
    /// A cantilever did not solve.
    #[error(transparent)]
    Cantilever(#[from] CantileverError),
    /// The optimiser stopped on an error.
    #[error("the optimiser failed: {0}")]
    Optimiser(String),
}

/// The deflection along the load of a rod of `rod`, free length `length_m`, under a tip
/// load of `load_n` across it, m.
pub fn deflection_m(rod: &RodParams, length_m: f64, load_n: f64) -> Result<f64, CantileverError> {
    // Clamped along +z, the weight along -x: the deflection is the tip's -x.
    let tip = cantilever_tip(rod, length_m, Vector3::new(-load_n, 0.0, 0.0))?;
    Ok(-tip.position_m.x)
}

/// Fits Young's modulus of `rod` (its section and Poisson ratio as given, its modulus the
/// nominal start) to `readings` on a cantilever of free length `length_m`.
pub fn fit_youngs_modulus(
    rod: &RodParams,
    length_m: f64,
    readings: &[CantileverReading],
) -> Result<ModulusFit, ModulusError> {
    check(length_m, readings)?;
    let nominal = rod.material.youngs_modulus_pa;
    let problem = Residuals {
        rod: *rod,
        length_m,
        readings,
    };
    let spread = 4f64.ln();
    let solver = BrentOpt::new(-spread, spread).set_tolerance(1e-10, 1e-12);
    let result = Executor::new(&problem, solver)
        .configure(|state| state.param(0.0).max_iters(200))
        .run()
        .map_err(|e| ModulusError::Optimiser(e.to_string()))?;
    let log_ratio = result.state().get_best_param().copied().unwrap_or(0.0);
    let modulus = nominal * log_ratio.exp();
    let residuals = problem.residuals(modulus)?;
    let n = readings.len();
    let ssr: f64 = residuals.iter().map(|r| r * r).sum();
    Ok(ModulusFit {
        nominal_pa: nominal,
        youngs_modulus_pa: modulus,
        ci95_pa: problem.ci95(modulus, ssr)?,
        bending_stiffness_nm2: modulus * rod.section.second_moment_m4(),
        residual_rms_m: (ssr / n as f64).sqrt(),
    })
}

fn check(length_m: f64, readings: &[CantileverReading]) -> Result<(), ModulusError> {
    if !(length_m.is_finite() && length_m > 0.0) {
        return Err(ModulusError::BadLength);
    }
    if readings.is_empty() {
        return Err(ModulusError::NoReadings);
    }
    match readings
        .iter()
        .position(|r| !(r.load_n.is_finite() && r.load_n > 0.0 && r.deflection_m.is_finite()))
    {
        Some(k) => Err(ModulusError::BadReading(k + 1)),
        None => Ok(()),
    }
}

/// The readings against the model, as a function of the modulus.
struct Residuals<'a> {
    rod: RodParams,
    length_m: f64,
    readings: &'a [CantileverReading],
}

impl Residuals<'_> {
    /// Predicted minus measured deflection of each reading at modulus `e_pa`, m.
    fn residuals(&self, e_pa: f64) -> Result<Vec<f64>, CantileverError> {
        let mut rod = self.rod;
        rod.material.youngs_modulus_pa = e_pa;
        self.readings
            .iter()
            .map(|r| Ok(deflection_m(&rod, self.length_m, r.load_n)? - r.deflection_m))
            .collect()
    }

    /// The linearised 95 % half-width of the fitted `e_pa` with residual sum `ssr`.
    fn ci95(&self, e_pa: f64, ssr: f64) -> Result<f64, CantileverError> {
        let dof = self.readings.len().saturating_sub(1);
        if dof == 0 {
            return Ok(f64::INFINITY);
        }
        let h = 1e-4 * e_pa;
        let (up, down) = (self.residuals(e_pa + h)?, self.residuals(e_pa - h)?);
        let slope_sq: f64 = up
            .iter()
            .zip(&down)
            .map(|(a, b)| ((a - b) / (2.0 * h)).powi(2))
            .sum();
        let t =
            StudentsT::new(0.0, 1.0, dof as f64).map_or(f64::INFINITY, |d| d.inverse_cdf(0.975));
        let variance = ssr / dof as f64;
        Ok(t * (variance / slope_sq).sqrt())
    }
}

impl CostFunction for &Residuals<'_> {
    type Param = f64;
    type Output = f64;

    fn cost(&self, log_ratio: &f64) -> Result<f64, argmin::core::Error> {
        let e = self.rod.material.youngs_modulus_pa * log_ratio.exp();
        let residuals = self.residuals(e)?;
        Ok(residuals.iter().map(|r| r * r).sum())
    }
}
