//! One Cosserat rod (eq. 3.7): state, right-hand side and a fixed-step integrator, with
//! forward sensitivities (tangents) in minimal coordinates.
//!
//! The rod is initially straight (`v* = e_z`, `u* = 0`), with shear and extension
//! (`Kse = diag(GA, GA, EA)`) and bending and torsion (`Kbt = diag(EI, EI, GJ)`), optionally
//! loaded by a constant distributed force per unit length (self-weight). Everything is on
//! the stack: integrating allocates nothing.

use nalgebra::{Matrix3, Vector3};

use crate::params::{DistributedLoad, RodParams};

/// State `y = {p, R, n, m}` of a rod at one arc length (global frame for `p`, `n`, `m`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodState {
    /// Centreline position, m.
    pub position_m: Vector3<f64>,
    /// Material orientation `R` (columns: material axes in the global frame).
    pub rotation: Matrix3<f64>,
    /// Internal force `n`, N (exerted by the distal part on the proximal part).
    pub force_n: Vector3<f64>,
    /// Internal moment `m`, N*m.
    pub moment_nm: Vector3<f64>,
}

impl RodState {
    /// All components zero (a zero direction).
    pub fn zero() -> RodState {
        RodState {
            position_m: Vector3::zeros(),
            rotation: Matrix3::zeros(),
            force_n: Vector3::zeros(),
            moment_nm: Vector3::zeros(),
        }
    }

    /// `self + h * k`, component-wise.
    pub fn add_scaled(&self, k: &RodState, h: f64) -> RodState {
        RodState {
            position_m: self.position_m + k.position_m * h,
            rotation: self.rotation + k.rotation * h,
            force_n: self.force_n + k.force_n * h,
            moment_nm: self.moment_nm + k.moment_nm * h,
        }
    }

    /// `self` moved by `h` along `tangent` to first order: `p + h dp`, `R + h R theta^`,
    /// `n + h dn`, `m + h dm` (for finite differences of algebraic maps of a state).
    pub fn add_tangent(&self, tangent: &RodTangent, h: f64) -> RodState {
        self.add_scaled(&tangent.to_direction(self), h)
    }
}

/// A tangent (first-order perturbation, forward sensitivity) of a [`RodState`] `y` in
/// minimal coordinates: the rotation perturbation is `dR = R theta^`, `theta` in the body
/// frame, so a tangent has 12 numbers instead of 15 (and its force never changes along a
/// rod: `dn' = 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodTangent {
    /// `dp`, m.
    pub position_m: Vector3<f64>,
    /// Body-frame rotation vector `theta` of `dR = R theta^`, rad.
    pub rotation: Vector3<f64>,
    /// `dn`, N.
    pub force_n: Vector3<f64>,
    /// `dm`, N*m.
    pub moment_nm: Vector3<f64>,
}

impl RodTangent {
    /// All components zero.
    pub fn zero() -> RodTangent {
        RodTangent {
            position_m: Vector3::zeros(),
            rotation: Vector3::zeros(),
            force_n: Vector3::zeros(),
            moment_nm: Vector3::zeros(),
        }
    }

    /// The tangent at `y` of a direction `dy` in full coordinates: `theta` from the skew part
    /// of `R^T dR` (its symmetric part, zero for directions along rotations, is dropped).
    pub fn from_direction(y: &RodState, dy: &RodState) -> RodTangent {
        let a = y.rotation.tr_mul(&dy.rotation);
        RodTangent {
            position_m: dy.position_m,
            rotation: Vector3::new(
                a[(2, 1)] - a[(1, 2)],
                a[(0, 2)] - a[(2, 0)],
                a[(1, 0)] - a[(0, 1)],
            ) * 0.5,
            force_n: dy.force_n,
            moment_nm: dy.moment_nm,
        }
    }

    /// The direction in full coordinates at `y`: `dR = R theta^`.
    pub fn to_direction(&self, y: &RodState) -> RodState {
        RodState {
            position_m: self.position_m,
            rotation: times_hat(&y.rotation, &self.rotation),
            force_n: self.force_n,
            moment_nm: self.moment_nm,
        }
    }

    /// `self + h * k`, component-wise.
    pub fn add_scaled(&self, k: &RodTangent, h: f64) -> RodTangent {
        RodTangent {
            position_m: self.position_m + k.position_m * h,
            rotation: self.rotation + k.rotation * h,
            force_n: self.force_n + k.force_n * h,
            moment_nm: self.moment_nm + k.moment_nm * h,
        }
    }
}

/// Constitutive and loading data of a rod, in the form the integrator needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodModel {
    shear_extension_compliance: Vector3<f64>,
    bending_torsion_compliance: Vector3<f64>,
    distributed_force_n_per_m: Vector3<f64>,
    outer_radius_m: f64,
}

/// Body-frame loads and strains of a rod state.
struct Strains {
    /// `R^T n`.
    body_force: Vector3<f64>,
    /// `R^T m`.
    body_moment: Vector3<f64>,
    v: Vector3<f64>,
    u: Vector3<f64>,
}

/// `R a^`, column by column: `(R a^) e_j = R (a x e_j)`.
#[inline]
fn times_hat(r: &Matrix3<f64>, a: &Vector3<f64>) -> Matrix3<f64> {
    let (c0, c1, c2) = (r.column(0), r.column(1), r.column(2));
    Matrix3::from_columns(&[
        c1 * a.z - c2 * a.y,
        c2 * a.x - c0 * a.z,
        c0 * a.y - c1 * a.x,
    ])
}

impl RodModel {
    /// Model of a rod with the given material, section and optional self-weight.
    pub fn new(rod: &RodParams, load: Option<&DistributedLoad>) -> Self {
        let k = rod.stiffness();
        let weight = load
            .map(|l| l.gravity_m_s2 * (l.density_kg_m3 * rod.section.area_m2()))
            .unwrap_or_else(Vector3::zeros);
        RodModel {
            shear_extension_compliance: k.shear_extension_n.map(|x| 1.0 / x),
            bending_torsion_compliance: k.bending_torsion_nm2.map(|x| 1.0 / x),
            distributed_force_n_per_m: weight,
            outer_radius_m: rod.section.outer_radius_m(),
        }
    }

    /// Body-frame curvature and twist `u = Kbt^-1 R^T m` (eq. 3.7).
    pub fn curvature(&self, y: &RodState) -> Vector3<f64> {
        (y.rotation.transpose() * y.moment_nm).component_mul(&self.bending_torsion_compliance)
    }

    /// Bending strain at the outer fibre, `r_outer |u_xy|` (Sec. 3.8.3).
    pub fn bending_strain(&self, y: &RodState) -> f64 {
        let u = self.curvature(y);
        self.outer_radius_m * u.x.hypot(u.y)
    }

    /// Body-frame loads and strains `v = Kse^-1 R^T n + e_z`, `u = Kbt^-1 R^T m` (eq. 3.7).
    #[inline]
    fn strains(&self, y: &RodState) -> Strains {
        let body_force = y.rotation.tr_mul(&y.force_n);
        let body_moment = y.rotation.tr_mul(&y.moment_nm);
        Strains {
            v: body_force.component_mul(&self.shear_extension_compliance) + Vector3::z(),
            u: body_moment.component_mul(&self.bending_torsion_compliance),
            body_force,
            body_moment,
        }
    }

    /// `dy/ds` of eq. 3.7 given the strains of `y`.
    #[inline]
    fn rate(&self, y: &RodState, strains: &Strains) -> RodState {
        let dp = y.rotation * strains.v;
        RodState {
            position_m: dp,
            rotation: times_hat(&y.rotation, &strains.u),
            force_n: -self.distributed_force_n_per_m,
            moment_nm: y.force_n.cross(&dp),
        }
    }

    /// The variational equation of eq. 3.7 at `y` (strains and rate `k` of `y`) along the
    /// tangent `dy`. With `dR = R theta^`: `d(R^T n) = R^T dn - theta x R^T n` (likewise for
    /// `m`), `dp' = R (theta x v + dv)`, `theta' = du + theta x u` (from
    /// `(R theta^)' = R u^ theta^ + R theta'^ = dR u^ + R du^`), `dn' = 0` and
    /// `dm' = dn x p' + n x dp'`. `carries_force: false` promises `dn = 0` and skips its terms.
    #[inline(always)]
    fn tangent_rate(
        &self,
        y: &RodState,
        strains: &Strains,
        k: &RodState,
        dy: &RodTangent,
        carries_force: bool,
    ) -> RodTangent {
        let (r, theta) = (&y.rotation, &dy.rotation);
        let mut body_force = -theta.cross(&strains.body_force);
        if carries_force {
            body_force += r.tr_mul(&dy.force_n);
        }
        let dv = body_force.component_mul(&self.shear_extension_compliance);
        let du = (r.tr_mul(&dy.moment_nm) - theta.cross(&strains.body_moment))
            .component_mul(&self.bending_torsion_compliance);
        let ddp = r * (theta.cross(&strains.v) + dv);
        let mut dm = y.force_n.cross(&ddp);
        if carries_force {
            dm += dy.force_n.cross(&k.position_m);
        }
        RodTangent {
            position_m: ddp,
            rotation: du + theta.cross(&strains.u),
            force_n: Vector3::zeros(),
            moment_nm: dm,
        }
    }

    /// `dy/ds` of eq. 3.7.
    pub fn derivative(&self, y: &RodState) -> RodState {
        self.rate(y, &self.strains(y))
    }

    /// `dy/ds` of eq. 3.7 as a tangent at `y` (`R' = R u^` as `theta = u`): the change of a
    /// tip per unit of extra length.
    pub fn derivative_as_tangent(&self, y: &RodState) -> RodTangent {
        let strains = self.strains(y);
        let k = self.rate(y, &strains);
        RodTangent {
            position_m: k.position_m,
            rotation: strains.u,
            force_n: k.force_n,
            moment_nm: k.moment_nm,
        }
    }

    /// Rate of the tangent `dy` at `y` (the linearised eq. 3.7 in the coordinates of
    /// [`RodTangent`]), for integrating tangents alongside a rod.
    pub fn derivative_tangent(&self, y: &RodState, dy: &RodTangent) -> RodTangent {
        let strains = self.strains(y);
        let k = self.rate(y, &strains);
        self.tangent_rate(y, &strains, &k, dy, true)
    }

    /// Integrate from `start` over `length_m` with `steps` fixed steps of the fifth-order
    /// Dormand-Prince method (its 5th-order solution, first-same-as-last: six derivative
    /// evaluations per step).
    ///
    /// `visit(s, &state)` is called at every grid node including both ends (use it for strain
    /// or sampled centrelines; pass `|_, _| {}` for none). Returns the tip state.
    pub fn integrate(
        &self,
        start: &RodState,
        length_m: f64,
        steps: usize,
        visit: impl FnMut(f64, &RodState),
    ) -> RodState {
        self.integrate_with_tangents(start, &mut [], length_m, steps, visit)
    }

    /// [`Self::integrate`] together with `N` tangents: on entry `tangents` hold `dy(0)`, on
    /// return `dy(l)` (at fixed length). The tangents are the same Dormand-Prince steps
    /// applied to the variational equation in [`RodTangent`]'s coordinates (see
    /// [`Self::derivative_tangent`]), so they converge to the derivative of the exact tip at
    /// the method's fifth order, as the tip does to the exact tip. They are not the exact
    /// derivative of the computed (discrete) tip: they differ from it by the grid's
    /// truncation error. Tangents that start with `dn = 0` (moments, angles, positions)
    /// keep it and skip the force terms.
    pub fn integrate_with_tangents<const N: usize>(
        &self,
        start: &RodState,
        tangents: &mut [RodTangent; N],
        length_m: f64,
        steps: usize,
        mut visit: impl FnMut(f64, &RodState),
    ) -> RodState {
        let steps = steps.max(1);
        let h = length_m / steps as f64;
        let carries_force: [bool; N] =
            std::array::from_fn(|t| tangents[t].force_n != Vector3::zeros());
        let mut y = *start;
        visit(0.0, &y);
        let mut k = [RodState::zero(); STAGES];
        let mut dk = [[RodTangent::zero(); STAGES]; N];
        let strains = self.strains(&y);
        k[0] = self.rate(&y, &strains);
        for ((dk, dy), &force) in dk.iter_mut().zip(tangents.iter()).zip(&carries_force) {
            dk[0] = self.tangent_rate(&y, &strains, &k[0], dy, force);
        }
        for step in 0..steps {
            for stage in 1..=STAGES {
                let coefficients = &TABLEAU[stage];
                let last = stage == STAGES;
                let mut y_stage = combine(&y, h, &k, coefficients, stage, last);
                y_stage.force_n = y.force_n - self.distributed_force_n_per_m * (h * NODES[stage]);
                let strains = self.strains(&y_stage);
                let k_stage = self.rate(&y_stage, &strains);
                for ((dk, dy), &force) in dk.iter_mut().zip(tangents.iter_mut()).zip(&carries_force)
                {
                    let dy_stage = combine(dy, h, dk, coefficients, stage, last);
                    let dk_stage =
                        self.tangent_rate(&y_stage, &strains, &k_stage, &dy_stage, force);
                    if !last {
                        dk[stage] = dk_stage;
                    } else {
                        *dy = dy_stage;
                        dk[0] = dk_stage;
                    }
                }
                if !last {
                    k[stage] = k_stage;
                } else {
                    // First same as last: the new state's derivative starts the next step.
                    y = y_stage;
                    k[0] = k_stage;
                }
            }
            visit(h * (step + 1) as f64, &y);
        }
        y
    }
}

/// Derivative evaluations per step (the stage after them is the next step's first).
const STAGES: usize = 6;

/// Stage nodes `c_i` of the Dormand-Prince tableau (row sums), as fractions of a step.
const NODES: [f64; STAGES + 1] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];

/// Dormand-Prince 5(4) tableau: row `i` (1..=5) gives stage `i + 1`'s combination of the
/// earlier stage derivatives, row 6 the fifth-order weights (whose state is also stage 7).
const TABLEAU: [[f64; STAGES]; STAGES + 1] = [
    [0.0; STAGES],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];

/// What a Runge-Kutta stage combines: a state or a tangent. Its internal force is left
/// alone (its rate is the constant `-f` for a state, zero for a tangent, so callers set it
/// exactly: the base state at stage node `c h` has `n - f c h`), and its position only
/// matters at the end of a step: no rate depends on it (`p' = R v`, `m' = n x p'`, and
/// likewise for tangents), so intermediate stages skip it.
trait Stage: Copy {
    /// `self += w * rate` for the rotation and the moment.
    fn add_rate(&mut self, rate: &Self, w: f64);
    /// `self += w * rate` for the position.
    fn add_position_rate(&mut self, rate: &Self, w: f64);
}

/// [`Stage`] for types with the fields of a rod state (the rotation's type differs).
macro_rules! impl_stage {
    ($($kind:ty),*) => {$(
        impl Stage for $kind {
            #[inline(always)]
            fn add_rate(&mut self, rate: &Self, w: f64) {
                self.rotation += rate.rotation * w;
                self.moment_nm += rate.moment_nm * w;
            }

            #[inline(always)]
            fn add_position_rate(&mut self, rate: &Self, w: f64) {
                self.position_m += rate.position_m * w;
            }
        }
    )*};
}

impl_stage!(RodState, RodTangent);

/// `y + h * sum(coefficients[j] * k[j])` over the first `count` stage derivatives, except
/// the internal force, and the position unless `with_position` (see [`Stage`]).
#[inline(always)]
fn combine<T: Stage>(
    y: &T,
    h: f64,
    k: &[T; STAGES],
    coefficients: &[f64; STAGES],
    count: usize,
    with_position: bool,
) -> T {
    let mut out = *y;
    for (kj, &a) in k.iter().zip(coefficients).take(count) {
        if a != 0.0 {
            out.add_rate(kj, h * a);
            if with_position {
                out.add_position_rate(kj, h * a);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::cantilever::clamped;
    use crate::params::{CrossSection, Material, ShearSpec};
    use approx::assert_relative_eq;

    fn wire(radius_m: f64) -> RodParams {
        RodParams {
            material: Material {
                youngs_modulus_pa: 200e9,
                shear: ShearSpec::PoissonRatio(0.3),
            },
            section: CrossSection::SolidWire { radius_m },
        }
    }

    fn cantilever_tip(rod: &RodParams, length_m: f64, tip_force_n: Vector3<f64>) -> RodState {
        crate::cantilever::cantilever_tip(rod, length_m, tip_force_n)
            .expect("the cantilever solves")
    }

    #[test]
    fn small_deflection_cantilever_includes_shear() {
        // Stubby rod so the shear term FL/GA is a sixth of the bending term.
        let rod = wire(0.005);
        let (l, f) = (0.02, 1.0);
        let k = rod.stiffness();
        let (ei, ga) = (k.bending_torsion_nm2.x, k.shear_extension_n.x);
        let tip = cantilever_tip(&rod, l, Vector3::new(f, 0.0, 0.0));
        let bending = f * l.powi(3) / (3.0 * ei);
        let shear = f * l / ga;
        assert!(shear > 0.1 * bending);
        assert_relative_eq!(tip.position_m.x, bending + shear, max_relative = 1e-6);
        // Slope of the centreline tangent (rotation of the cross-section: FL^2 / 2EI).
        let slope = tip.rotation[(0, 2)].atan2(tip.rotation[(2, 2)]);
        assert_relative_eq!(slope, f * l * l / (2.0 * ei), max_relative = 1e-6);
    }

    #[test]
    fn elastica_with_vertical_tip_load() {
        // Slender rod: shear and extension change x/L, delta/L by ~1e-7.
        let rod = wire(0.0005);
        let l = 1.0;
        let ei = rod.stiffness().bending_torsion_nm2.x;
        for (alpha, x_over_l, drop_over_l) in [
            (1.0, 0.943567, 0.301721),
            (2.0, 0.839358, 0.493457),
            (5.0, 0.612372, 0.713792),
            (10.0, 0.445004, 0.810609),
        ] {
            let p = alpha * ei / (l * l);
            let tip = cantilever_tip(&rod, l, Vector3::new(-p, 0.0, 0.0));
            assert!(
                (tip.position_m.z / l - x_over_l).abs() < 1e-4,
                "alpha {alpha}"
            );
            assert!(
                (-tip.position_m.x / l - drop_over_l).abs() < 1e-4,
                "alpha {alpha}"
            );
        }
    }

    #[test]
    fn pure_end_moment_gives_circular_arc_and_strain() {
        let rod = wire(0.0005);
        let model = RodModel::new(&rod, None);
        let ei = rod.stiffness().bending_torsion_nm2.x;
        let moment = 0.02;
        let kappa = moment / ei;
        let start = clamped(Vector3::zeros(), Vector3::new(moment, 0.0, 0.0));
        let mut worst = 0.0_f64;
        let tip = model.integrate(&start, 0.3, 200, |s, y| {
            // Bending about +x: the arc lies in the y-z plane, centre at (0, -1/kappa, 0).
            let exact = Vector3::new(
                0.0,
                ((kappa * s).cos() - 1.0) / kappa,
                (kappa * s).sin() / kappa,
            );
            worst = worst.max((y.position_m - exact).norm());
            assert_relative_eq!(model.bending_strain(y), 0.0005 * kappa, max_relative = 1e-9);
        });
        assert!(worst < 1e-10, "{worst}");
        assert_relative_eq!(model.curvature(&tip).x, kappa, max_relative = 1e-9);
    }

    #[test]
    fn axial_and_torsional_compliance() {
        let rod = wire(0.0005);
        let model = RodModel::new(&rod, None);
        let k = rod.stiffness();
        let l = 0.4;
        let f = 50.0;
        let tip = model.integrate(
            &clamped(Vector3::new(0.0, 0.0, f), Vector3::zeros()),
            l,
            10,
            |_, _| {},
        );
        assert_relative_eq!(
            tip.position_m.z - l,
            f * l / k.shear_extension_n.z,
            max_relative = 1e-9
        );
        let t = 0.01;
        let tip = model.integrate(
            &clamped(Vector3::zeros(), Vector3::new(0.0, 0.0, t)),
            l,
            50,
            |_, _| {},
        );
        let twist = tip.rotation[(1, 0)].atan2(tip.rotation[(0, 0)]);
        assert_relative_eq!(twist, t * l / k.bending_torsion_nm2.z, max_relative = 1e-9);
    }

    #[test]
    fn tangent_rate_is_the_linearised_rate() {
        let load = DistributedLoad {
            density_kg_m3: 8000.0,
            gravity_m_s2: Vector3::new(0.0, -9.81, 0.0),
        };
        let model = RodModel::new(&wire(0.0005), Some(&load));
        let y = RodState {
            position_m: Vector3::new(0.01, 0.02, 0.1),
            rotation: *nalgebra::Rotation3::new(Vector3::new(0.4, -0.2, 0.3)).matrix(),
            force_n: Vector3::new(0.3, -0.2, -1.0),
            moment_nm: Vector3::new(0.01, 0.004, -0.002),
        };
        let dy = RodTangent {
            position_m: Vector3::new(0.2, -0.1, 0.3),
            rotation: Vector3::new(0.3, 0.1, -0.2),
            force_n: Vector3::new(-0.5, 0.2, 0.7),
            moment_nm: Vector3::new(0.01, -0.03, 0.02),
        };
        let rate = model.derivative_tangent(&y, &dy);
        let eps = 1e-6;
        let plus = model.derivative(&y.add_tangent(&dy, eps));
        let minus = model.derivative(&y.add_tangent(&dy, -eps));
        let fd = RodState::zero()
            .add_scaled(&plus, 0.5 / eps)
            .add_scaled(&minus, -0.5 / eps);
        assert_relative_eq!(fd.position_m, rate.position_m, max_relative = 1e-7);
        assert_relative_eq!(fd.moment_nm, rate.moment_nm, max_relative = 1e-7);
        assert_eq!(rate.force_n, Vector3::zeros());
        // d(R u^) = (R theta^)' = R u^ theta^ + R theta'^.
        let r_u = times_hat(&y.rotation, &model.curvature(&y));
        let rotation_rate = times_hat(&r_u, &dy.rotation) + times_hat(&y.rotation, &rate.rotation);
        assert_relative_eq!(fd.rotation, rotation_rate, max_relative = 1e-7);
    }

    /// Largest error of `a` against `reference`, per component relative to its magnitude.
    fn relative_error(a: &RodState, reference: &RodState) -> f64 {
        let e = a.add_scaled(reference, -1.0);
        (e.position_m.amax() / reference.position_m.amax())
            .max(e.rotation.amax() / reference.rotation.amax())
            .max(e.moment_nm.amax() / reference.moment_nm.amax())
    }

    /// Errors of integrated tip tangents (as full-coordinate directions) against central
    /// differences of the computed tip, on a grid of `steps`.
    fn tangent_errors(
        model: &RodModel,
        start: &RodState,
        seeds: &[RodTangent; 2],
        steps: usize,
    ) -> [f64; 2] {
        let l = 0.3;
        let mut tangents = *seeds;
        let tip = model.integrate_with_tangents(start, &mut tangents, l, steps, |_, _| {});
        assert_eq!(tip, model.integrate(start, l, steps, |_, _| {}));
        let eps = 1e-6;
        std::array::from_fn(|t| {
            let plus = model.integrate(&start.add_tangent(&seeds[t], eps), l, steps, |_, _| {});
            let minus = model.integrate(&start.add_tangent(&seeds[t], -eps), l, steps, |_, _| {});
            let fd = RodState::zero()
                .add_scaled(&plus, 0.5 / eps)
                .add_scaled(&minus, -0.5 / eps);
            assert_eq!(tangents[t].force_n, seeds[t].force_n);
            relative_error(&tangents[t].to_direction(&tip), &fd)
        })
    }

    #[test]
    fn tangents_are_the_derivative_to_the_truncation_error() {
        let rod = wire(0.0005);
        let load = DistributedLoad {
            density_kg_m3: 8000.0,
            gravity_m_s2: Vector3::new(0.0, -9.81, 0.0),
        };
        let model = RodModel::new(&rod, Some(&load));
        let start = RodState {
            position_m: Vector3::new(0.01, 0.0, 0.0),
            rotation: *nalgebra::Rotation3::new(Vector3::new(0.1, -0.2, 0.3)).matrix(),
            force_n: Vector3::new(0.3, -0.2, -1.0),
            moment_nm: Vector3::new(0.01, 0.004, -0.002),
        };
        // One tangent carrying a force change, one without (which skips the force terms).
        let seeds = [
            RodTangent {
                position_m: Vector3::new(0.2, -0.1, 0.3),
                rotation: Vector3::new(0.3, 0.1, -0.2),
                force_n: Vector3::new(-0.5, 0.2, 0.7),
                moment_nm: Vector3::new(0.01, -0.03, 0.02),
            },
            RodTangent {
                position_m: Vector3::new(-0.1, 0.0, 0.2),
                rotation: Vector3::new(0.0, 0.4, 0.1),
                force_n: Vector3::zeros(),
                moment_nm: Vector3::new(-0.02, 0.01, 0.005),
            },
        ];
        // Not the derivative of the discrete map, but as close to it as the grid is to the
        // rod: small on the default grid, and falling at the method's (fifth) order.
        let default_grid = tangent_errors(&model, &start, &seeds, 14);
        let finer_grid = tangent_errors(&model, &start, &seeds, 28);
        for (coarse, fine) in default_grid.iter().zip(&finer_grid) {
            assert!(*coarse < 1e-6, "{default_grid:?}");
            assert!(*fine < coarse / 16.0, "{default_grid:?} {finer_grid:?}");
        }
    }

    #[test]
    fn self_weight_changes_internal_force_linearly() {
        let rod = wire(0.0005);
        let load = DistributedLoad {
            density_kg_m3: 8000.0,
            gravity_m_s2: Vector3::new(0.0, 0.0, -9.81),
        };
        let model = RodModel::new(&rod, Some(&load));
        let tip = model.integrate(
            &clamped(Vector3::zeros(), Vector3::zeros()),
            0.5,
            10,
            |_, _| {},
        );
        let weight = 8000.0 * rod.section.area_m2() * 9.81 * 0.5;
        assert_relative_eq!(tip.force_n.z, weight, max_relative = 1e-12);
    }
}
