//! One Cosserat rod (eq. 3.7): state, right-hand side and a fixed-step RK4 integrator.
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
    /// All components zero (a zero tangent).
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
}

/// Constitutive and loading data of a rod, in the form the integrator needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodModel {
    shear_extension_compliance: Vector3<f64>,
    bending_torsion_compliance: Vector3<f64>,
    distributed_force_n_per_m: Vector3<f64>,
    outer_radius_m: f64,
}

/// Body-frame strains of a rod state.
struct Strains {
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

    /// Body-frame strains `v = Kse^-1 R^T n + e_z` and `u = Kbt^-1 R^T m` (eq. 3.7).
    #[inline]
    fn strains(&self, y: &RodState) -> Strains {
        let r = &y.rotation;
        Strains {
            v: r.tr_mul(&y.force_n)
                .component_mul(&self.shear_extension_compliance)
                + Vector3::z(),
            u: r.tr_mul(&y.moment_nm)
                .component_mul(&self.bending_torsion_compliance),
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

    /// Tangent of the rate along `dy`, given the strains and the rate `k` of `y`.
    #[inline(always)]
    fn tangent_rate(
        &self,
        y: &RodState,
        strains: &Strains,
        k: &RodState,
        dy: &RodState,
    ) -> RodState {
        let (r, dr) = (&y.rotation, &dy.rotation);
        let dv = (dr.tr_mul(&y.force_n) + r.tr_mul(&dy.force_n))
            .component_mul(&self.shear_extension_compliance);
        let du = (dr.tr_mul(&y.moment_nm) + r.tr_mul(&dy.moment_nm))
            .component_mul(&self.bending_torsion_compliance);
        let ddp = dr * strains.v + r * dv;
        RodState {
            position_m: ddp,
            rotation: times_hat(dr, &strains.u) + times_hat(r, &du),
            force_n: Vector3::zeros(),
            moment_nm: dy.force_n.cross(&k.position_m) + y.force_n.cross(&ddp),
        }
    }

    /// `dy/ds` of eq. 3.7.
    pub fn derivative(&self, y: &RodState) -> RodState {
        self.rate(y, &self.strains(y))
    }

    /// Directional derivative of [`Self::derivative`] at `y` along `dy` (the linearised
    /// eq. 3.7), for integrating tangents (forward sensitivities) alongside a rod.
    pub fn derivative_tangent(&self, y: &RodState, dy: &RodState) -> RodState {
        let strains = self.strains(y);
        let k = self.rate(y, &strains);
        self.tangent_rate(y, &strains, &k, dy)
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

    /// [`Self::integrate`] together with `N` tangents: on entry `tangents` hold directions
    /// `dy(0)`, on return the tip tangents `dy(l)` of the same discrete map (the exact
    /// derivative of the computed tip with respect to the start, at fixed length).
    pub fn integrate_with_tangents<const N: usize>(
        &self,
        start: &RodState,
        tangents: &mut [RodState; N],
        length_m: f64,
        steps: usize,
        mut visit: impl FnMut(f64, &RodState),
    ) -> RodState {
        let steps = steps.max(1);
        let h = length_m / steps as f64;
        let mut y = *start;
        visit(0.0, &y);
        let mut k = [RodState::zero(); STAGES];
        let mut dk = [[RodState::zero(); STAGES]; N];
        let strains = self.strains(&y);
        k[0] = self.rate(&y, &strains);
        for (dk, dy) in dk.iter_mut().zip(tangents.iter()) {
            dk[0] = self.tangent_rate(&y, &strains, &k[0], dy);
        }
        for step in 0..steps {
            for stage in 1..=STAGES {
                let coefficients = &TABLEAU[stage];
                let mut y_stage = combine(&y, h, &k, coefficients, stage);
                y_stage.force_n = y.force_n - self.distributed_force_n_per_m * (h * NODES[stage]);
                let strains = self.strains(&y_stage);
                let k_stage = self.rate(&y_stage, &strains);
                for (dk, dy) in dk.iter_mut().zip(tangents.iter_mut()) {
                    let dy_stage = combine(dy, h, dk, coefficients, stage);
                    let dk_stage = self.tangent_rate(&y_stage, &strains, &k_stage, &dy_stage);
                    if stage < STAGES {
                        dk[stage] = dk_stage;
                    } else {
                        *dy = dy_stage;
                        dk[0] = dk_stage;
                    }
                }
                if stage < STAGES {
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

/// `y + h * sum(coefficients[j] * k[j])` over the first `count` stage derivatives, except
/// the internal force: its rate is the constant `-f`, so callers set it exactly (the base
/// state at stage node `c h` has `n - f c h`; a tangent's force is constant).
#[inline(always)]
fn combine(
    y: &RodState,
    h: f64,
    k: &[RodState; STAGES],
    coefficients: &[f64; STAGES],
    count: usize,
) -> RodState {
    let mut out = *y;
    for (kj, &a) in k.iter().zip(coefficients).take(count) {
        if a != 0.0 {
            let w = h * a;
            out.position_m += kj.position_m * w;
            out.rotation += kj.rotation * w;
            out.moment_nm += kj.moment_nm * w;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `a^` of eq. 3.3.
    fn hat(a: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
    }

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

    fn clamped(force_n: Vector3<f64>, moment_nm: Vector3<f64>) -> RodState {
        RodState {
            position_m: Vector3::zeros(),
            rotation: Matrix3::identity(),
            force_n,
            moment_nm,
        }
    }

    /// Cantilever clamped at s = 0 along +z with a dead tip force: shoot on the base moment
    /// until the tip moment vanishes, ramping the load so large deflections converge.
    fn cantilever_tip(rod: &RodParams, length_m: f64, tip_force_n: Vector3<f64>) -> RodState {
        let model = RodModel::new(rod, None);
        let steps = 400;
        let mut m0 = Vector3::zeros();
        for ramp in 1..=20 {
            let f = tip_force_n * (ramp as f64 / 20.0);
            let tip_moment = |m: &Vector3<f64>| {
                model
                    .integrate(&clamped(f, *m), length_m, steps, |_, _| {})
                    .moment_nm
            };
            for _ in 0..30 {
                let r = tip_moment(&m0);
                if r.norm() < 1e-14 {
                    break;
                }
                let mut jac = Matrix3::zeros();
                let h = 1e-7 * (1.0 + m0.norm());
                for c in 0..3 {
                    let mut mp = m0;
                    mp[c] += h;
                    jac.set_column(c, &((tip_moment(&mp) - r) / h));
                }
                m0 -= jac.try_inverse().unwrap() * r;
            }
        }
        model.integrate(&clamped(tip_force_n, m0), length_m, steps, |_, _| {})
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
    fn tangents_are_the_derivative_of_the_discrete_map() {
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
        let direction = RodState {
            position_m: Vector3::new(0.2, -0.1, 0.3),
            rotation: start.rotation * hat(&Vector3::new(0.3, 0.1, -0.2)),
            force_n: Vector3::new(-0.5, 0.2, 0.7),
            moment_nm: Vector3::new(0.01, -0.03, 0.02),
        };
        let mut tangents = [direction];
        let tip = model.integrate_with_tangents(&start, &mut tangents, 0.3, 14, |_, _| {});
        assert_eq!(tip, model.integrate(&start, 0.3, 14, |_, _| {}));
        let eps = 1e-6;
        let plus = model.integrate(&start.add_scaled(&direction, eps), 0.3, 14, |_, _| {});
        let minus = model.integrate(&start.add_scaled(&direction, -eps), 0.3, 14, |_, _| {});
        let fd = plus.add_scaled(&minus, -1.0);
        let t = &tangents[0];
        assert_relative_eq!(
            t.position_m,
            fd.position_m / (2.0 * eps),
            max_relative = 1e-6
        );
        assert_relative_eq!(t.rotation, fd.rotation / (2.0 * eps), max_relative = 1e-6);
        assert_relative_eq!(t.moment_nm, fd.moment_nm / (2.0 * eps), max_relative = 1e-6);
        assert_relative_eq!(t.force_n, direction.force_n, max_relative = 1e-12);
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
