//! The non-dimensional compliance study of seed Sec. 4.4: at the nominal configuration
//! (every `q = 0`, no load), the transverse compliance `C_xx = dp_x / dF_x` of a
//! Stewart-Gough PCR made non-dimensional as `Pi_3 = C_xx EI / L^3`, swept over the
//! angular offset `Pi_1 = theta` and the aspect ratio `Pi_2 = r / L`, and a least-squares
//! surrogate `Pi_3 ~ f(theta, r/L)` fitted to the sweep.
//!
//! The designs are the seed's hexapod pattern (Fig. 4.1, the prototype of Sec. 3.7.1):
//! leg `i` (0-based) passes the base at angle `120 deg * floor(i/2) + s_i theta` and meets
//! the end effector at `120 deg * floor((i+1)/2) - 60 deg - s_i theta`, with
//! `s_i = -1` for even and `+1` for odd `i`, both on a circle of radius `r`. At
//! `theta = 0` the legs of a pair share a hole; at 30 deg all legs are straight and
//! equally spaced. Rod, length `L`, joints and base of the study come from the given
//! parameters; only the hole pattern changes.

use nalgebra::{DMatrix, DVector};
use pcr_model::{
    Formulation, LegGeometry, MatrixWorkspace, ParamError, Robot, RobotParams, Solver,
    SolverOptions,
};
use rayon::prelude::*;
use serde::Serialize;

/// Number of legs of the seed's hexapod pattern.
const LEGS: usize = 6;

/// Why a design cannot be studied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// The pattern is a hexapod; the given robot has another leg count.
    #[error("the Sec. 4.4 study uses the seed's six-leg pattern; this robot has {0} legs")]
    LegCount(usize),
    /// The design's parameters are invalid (e.g. a non-positive radius).
    #[error("invalid design: {0}")]
    Params(String),
    /// The nominal configuration did not converge or its matrices are singular.
    #[error("no nominal solution at offset {offset_deg} deg, r/L {aspect_ratio}")]
    NoSolution {
        /// The design's angular offset, deg.
        offset_deg: f64,
        /// The design's aspect ratio.
        aspect_ratio: f64,
    },
}

impl From<ParamError> for DesignError {
    fn from(e: ParamError) -> Self {
        DesignError::Params(e.to_string())
    }
}

/// `params` with the seed's hexapod hole pattern at angular offset `offset_rad` on circles
/// of radius `radius_m` (base and end effector); everything else unchanged.
pub fn seed_pattern(
    params: &RobotParams,
    offset_rad: f64,
    radius_m: f64,
) -> Result<RobotParams, DesignError> {
    if params.legs.len() != LEGS {
        return Err(DesignError::LegCount(params.legs.len()));
    }
    let mut design = params.clone();
    let third = 120f64.to_radians();
    for (i, leg) in design.legs.iter_mut().enumerate() {
        let sign = if i % 2 == 0 { -1.0 } else { 1.0 };
        let base = third * (i / 2) as f64 + sign * offset_rad;
        let platform = third * i.div_ceil(2) as f64 - third / 2.0 - sign * offset_rad;
        let placed = LegGeometry::on_circles(radius_m, base, radius_m, platform, leg.stroke);
        leg.base_position_m = placed.base_position_m;
        leg.attachment_m = placed.attachment_m;
    }
    design.validate()?;
    Ok(design)
}

/// The transverse compliance `C_xx` (m/N) of `params` at its nominal configuration: the
/// forward solve of `q = 0` without load, then `C[0][0]` of the B-matrix compliance.
pub fn nominal_compliance_xx(params: &RobotParams) -> Option<f64> {
    let robot = Robot::new(params.clone()).ok()?;
    let knowns = robot.straight_guess(robot.reference_pose(), &[]);
    let mut solver = Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    let (state, _) = solver.solve_cold(&knowns).ok()?;
    let c = MatrixWorkspace::new(robot).compliance(&state)?;
    Some(c[(0, 0)])
}

/// `Pi_3 = C_xx EI / L^3` of a compliance `c_xx_m_per_n` for the rod and length of `params`.
pub fn pi3_of(params: &RobotParams, c_xx_m_per_n: f64) -> f64 {
    let ei = params.rod.stiffness().bending_torsion_nm2.x;
    c_xx_m_per_n * ei / params.nominal_length_m.powi(3)
}

/// The grid of the sweep: angular offsets (deg) and aspect ratios `r/L`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyGrid {
    /// Angular offsets `theta`, deg.
    pub offsets_deg: Vec<f64>,
    /// Aspect ratios `r/L`.
    pub aspect_ratios: Vec<f64>,
}

impl StudyGrid {
    /// The seed's ranges, `theta` over 0-30 deg and `r/L` over 0.0625-0.4, with
    /// `offsets` and `aspects` equally spaced values (ends included; at least 2 each).
    pub fn seed_ranges(offsets: usize, aspects: usize) -> Self {
        Self {
            offsets_deg: linspace(0.0, 30.0, offsets.max(2)),
            aspect_ratios: linspace(0.0625, 0.4, aspects.max(2)),
        }
    }
}

fn linspace(from: f64, to: f64, count: usize) -> Vec<f64> {
    let step = (to - from) / (count - 1) as f64;
    (0..count).map(|k| from + step * k as f64).collect()
}

/// One design of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StudyPoint {
    /// Angular offset `Pi_1 = theta`, deg.
    pub offset_deg: f64,
    /// Aspect ratio `Pi_2 = r/L`.
    pub aspect_ratio: f64,
    /// `C_xx`, m/N.
    pub c_xx_m_per_n: f64,
    /// `Pi_3 = C_xx EI / L^3`.
    pub pi3: f64,
}

/// `Pi_3` of the seed pattern at `offset_deg` and `aspect_ratio` on the rod, length and
/// joints of `params`.
pub fn study_point(
    params: &RobotParams,
    offset_deg: f64,
    aspect_ratio: f64,
) -> Result<StudyPoint, DesignError> {
    let radius = aspect_ratio * params.nominal_length_m;
    let design = seed_pattern(params, offset_deg.to_radians(), radius)?;
    let c_xx = nominal_compliance_xx(&design).ok_or(DesignError::NoSolution {
        offset_deg,
        aspect_ratio,
    })?;
    Ok(StudyPoint {
        offset_deg,
        aspect_ratio,
        c_xx_m_per_n: c_xx,
        pi3: pi3_of(&design, c_xx),
    })
}

/// Every point of `grid` (row by row: each aspect ratio over all offsets), in parallel;
/// `tick` is called once per finished point (a progress bar). A design whose nominal
/// configuration does not solve is an `Err` in its place.
pub fn sweep(
    params: &RobotParams,
    grid: &StudyGrid,
    tick: &(dyn Fn() + Sync),
) -> Vec<Result<StudyPoint, DesignError>> {
    let points: Vec<(f64, f64)> = grid
        .aspect_ratios
        .iter()
        .flat_map(|&a| grid.offsets_deg.iter().map(move |&o| (o, a)))
        .collect();
    points
        .par_iter()
        .map(|&(offset, aspect)| {
            let point = study_point(params, offset, aspect);
            tick();
            point
        })
        .collect()
}

/// Powers of `s` (from 1) and of `theta / 30 deg` (from 0) in the basis, each times
/// `(r/L)^0..=2`.
const S_POWERS: std::ops::RangeInclusive<i32> = 1..=3;
const T_POWERS: std::ops::RangeInclusive<i32> = 0..=3;
const RHO_POWERS: std::ops::RangeInclusive<i32> = 0..=2;
/// Candidate transition widths `x0` of the fit (a log-spaced grid, 1e-3 to 1e-1).
const WIDTH_CANDIDATES: usize = 41;

/// A least-squares surrogate of the sweep:
/// `ln Pi_3 ~ sum_ij a_ij s^i rho^j + sum_ij b_ij t^i rho^j` with `rho = r/L`,
/// `t = theta / 30 deg`, `s = x^2 / (x^2 + x0^2)` and `x = 2 rho sin(30 deg - theta)` (the
/// horizontal offset between a leg's base hole and its attachment, over `L`), for
/// `i` in 1..=3 (`s`) or 0..=3 (`t`) and `j` in 0..=2: 21 coefficients, linear in them.
/// `s` carries the sharp rise of the compliance as the legs straighten near 30 deg
/// (where six parallel guided beams give `Pi_3 = 1/72`); its denominator is at least
/// `x0^2 > 0`, so the form is well-posed everywhere. The width `x0` is chosen from a
/// log-spaced grid by the smallest residual; the coefficients by SVD least squares.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Surrogate {
    /// The transition width `x0` (dimensionless).
    pub width: f64,
    /// `a_ij` then `b_ij`, row by row in `i`, `j` fastest.
    pub coefficients: Vec<f64>,
    /// How well it reproduces the sweep's `Pi_3` (not its log: the fit minimises the log's
    /// residual, so a poor fit could even have a negative `R^2`).
    pub score: Score,
    /// Points fitted.
    pub points: usize,
}

impl Surrogate {
    /// The basis functions at one design.
    fn basis(width: f64, offset_deg: f64, aspect_ratio: f64) -> Vec<f64> {
        let x = 2.0 * aspect_ratio * (30.0 - offset_deg).to_radians().sin();
        let s = x * x / (x * x + width * width);
        let t = offset_deg / 30.0;
        let products = |base: f64, powers: std::ops::RangeInclusive<i32>| {
            powers.flat_map(move |i| RHO_POWERS.map(move |j| base.powi(i) * aspect_ratio.powi(j)))
        };
        products(s, S_POWERS).chain(products(t, T_POWERS)).collect()
    }

    /// The surrogate's `Pi_3` at `offset_deg` and `aspect_ratio`.
    pub fn eval(&self, offset_deg: f64, aspect_ratio: f64) -> f64 {
        let basis = Self::basis(self.width, offset_deg, aspect_ratio);
        basis
            .iter()
            .zip(&self.coefficients)
            .map(|(b, c)| b * c)
            .sum::<f64>()
            .exp()
    }

    /// Fits the surrogate to `points`; `None` with fewer points than coefficients or a
    /// non-positive `Pi_3`.
    pub fn fit(points: &[StudyPoint]) -> Option<Self> {
        let unknowns = Self::basis(0.01, 0.0, 0.1).len();
        if points.len() < unknowns || points.iter().any(|p| !p.pi3.is_finite() || p.pi3 <= 0.0) {
            return None;
        }
        let target = DVector::from_iterator(points.len(), points.iter().map(|p| p.pi3.ln()));
        let widths = (0..WIDTH_CANDIDATES)
            .map(|k| 10f64.powf(-3.0 + 2.0 * k as f64 / (WIDTH_CANDIDATES - 1) as f64));
        let (width, coefficients, _) = widths
            .filter_map(|width| {
                let a = DMatrix::from_fn(points.len(), unknowns, |r, c| {
                    Self::basis(width, points[r].offset_deg, points[r].aspect_ratio)[c]
                });
                let c = a.clone().svd(true, true).solve(&target, 1e-12).ok()?;
                let residual = (&a * &c - &target).norm_squared();
                Some((width, c, residual))
            })
            .min_by(|x, y| x.2.total_cmp(&y.2))?;
        let mut surrogate = Self {
            width,
            coefficients: coefficients.iter().copied().collect(),
            score: Score::default(),
            points: points.len(),
        };
        let score = Score::of(points, |theta, rho| surrogate.eval(theta, rho));
        surrogate.score = score;
        Some(surrogate)
    }
}

/// How well a function of `(theta_deg, r/L)` reproduces `Pi_3` over a sweep.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Score {
    /// `1 - SS_res / SS_tot` of `Pi_3`.
    pub r_squared: f64,
    /// Largest `|f - Pi_3| / Pi_3`, percent.
    pub max_percent_error: f64,
    /// Where: `[theta_deg, r/L]`.
    pub max_error_at: [f64; 2],
}

impl Score {
    /// The score of `f` against `points`.
    pub fn of(points: &[StudyPoint], f: impl Fn(f64, f64) -> f64) -> Self {
        let mean = points.iter().map(|p| p.pi3).sum::<f64>() / points.len() as f64;
        let (mut residual, mut total) = (0.0, 0.0);
        let mut score = Score::default();
        for p in points {
            let fit = f(p.offset_deg, p.aspect_ratio);
            residual += (fit - p.pi3).powi(2);
            total += (p.pi3 - mean).powi(2);
            let error = 100.0 * (fit - p.pi3).abs() / p.pi3;
            if error > score.max_percent_error {
                score.max_percent_error = error;
                score.max_error_at = [p.offset_deg, p.aspect_ratio];
            }
        }
        score.r_squared = 1.0 - residual / total;
        score
    }
}

/// The seed's fitted eq. 4.12 with its printed coefficients, `theta` in radians (the
/// reading under which it matches the sweep; in degrees it is off by orders of
/// magnitude). Its denominator `c5 theta r/L + c6 + c7 r/L` vanishes at
/// `theta = (-c6 - c7 r/L) / (c5 r/L)`, 30.2-31.5 deg over the seed's aspect ratios: a
/// pole just past the swept range.
pub fn seed_equation_4_12(offset_deg: f64, aspect_ratio: f64) -> f64 {
    // The seed's digits, as printed (c5 is 180/pi).
    #[allow(clippy::excessive_precision)]
    const C: [f64; 8] = [
        0.000489911011960653,
        -7.708585607305636e-4,
        0.001122924359743,
        -0.019046236046962,
        57.295779513082323,
        -0.0923645619398372,
        -30.0023461726314,
        -0.175434258024175,
    ];
    let t = offset_deg.to_radians();
    let rho = aspect_ratio;
    let denominator = C[4] * t * rho + C[5] + C[6] * rho;
    C[0] + C[1] * t + C[2] * t * t + C[3] * t.powi(4) / denominator + C[7] * t.powi(7)
}
