//! Parameter types of a parallel continuum robot, in SI units, and their validation.
//!
//! These are the types a configuration loader builds. They are plain data with public
//! fields; [`RobotParams::validate`] checks every physical constraint and returns a
//! [`ParamError`] naming the offending field ([`Field`], plus the leg index where the
//! field belongs to one leg) so the loader can point at the key that produced it.
//!
//! # Actuation variable `q`
//!
//! `q_i` is the displacement of actuator `i` from its home position, along the global
//! `+z` axis, positive when the rod is pushed towards the end effector:
//! - with a base plate the free length between plate and end effector is
//!   `l_i = nominal_length_m + q_i` (eq. 3.14 with the seed's `L_i` the nominal length),
//!   and the straight rod behind the plate is `straight_length_behind_plate_m - q_i`;
//! - without a base plate the rod length is constant (`nominal_length_m`) and the rod's
//!   proximal end sits at `base_position_m + q_i * e_z`.
//!
//! Home (`q = 0`) is wherever the configuration says the actuators' zero is (for the
//! gripper robot: mid-stroke); stroke limits are given relative to it.

use nalgebra::{Rotation3, Vector3};

/// Number of integration steps (fifth-order Dormand-Prince) per rod used when a
/// configuration does not choose one.
///
/// Chosen so that solved leg lengths change by less than 1 micrometre against a grid ten
/// times finer on every seed robot (see the `integration_grid_convergence` test).
pub const DEFAULT_INTEGRATION_STEPS: usize = 14;

/// How the shear modulus of a material is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShearSpec {
    /// Poisson's ratio `nu`; `G = E / (2 (1 + nu))`. Must lie in (-1, 0.5).
    PoissonRatio(f64),
    /// Shear modulus `G` in Pa, given directly. Must be positive.
    ShearModulusPa(f64),
}

/// Linear-elastic, isotropic rod material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Young's modulus `E` in Pa.
    pub youngs_modulus_pa: f64,
    /// Shear modulus, directly or through Poisson's ratio.
    pub shear: ShearSpec,
}

impl Material {
    /// Shear modulus `G` in Pa.
    pub fn shear_modulus_pa(&self) -> f64 {
        match self.shear {
            ShearSpec::PoissonRatio(nu) => self.youngs_modulus_pa / (2.0 * (1.0 + nu)),
            ShearSpec::ShearModulusPa(g) => g,
        }
    }
}

/// Rod cross-section (constant along the rod, radially symmetric).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CrossSection {
    /// Solid round wire.
    SolidWire {
        /// Radius in m (half the diameter).
        radius_m: f64,
    },
    /// Round tube.
    Tube {
        /// Outer radius in m (half the OD).
        outer_radius_m: f64,
        /// Inner radius in m (half the ID); must be below the outer radius.
        inner_radius_m: f64,
    },
}

impl CrossSection {
    fn radii(&self) -> (f64, f64) {
        match *self {
            CrossSection::SolidWire { radius_m } => (radius_m, 0.0),
            CrossSection::Tube {
                outer_radius_m,
                inner_radius_m,
            } => (outer_radius_m, inner_radius_m),
        }
    }

    /// Outer radius in m: the distance of the outermost fibre, used for bending strain.
    pub fn outer_radius_m(&self) -> f64 {
        self.radii().0
    }

    /// Area `A` in m^2.
    pub fn area_m2(&self) -> f64 {
        let (ro, ri) = self.radii();
        std::f64::consts::PI * (ro * ro - ri * ri)
    }

    /// Second moment of area `I` about a transverse axis, in m^4.
    pub fn second_moment_m4(&self) -> f64 {
        let (ro, ri) = self.radii();
        std::f64::consts::FRAC_PI_4 * (ro.powi(4) - ri.powi(4))
    }

    /// Polar moment of area `J = 2 I`, in m^4.
    pub fn polar_moment_m4(&self) -> f64 {
        2.0 * self.second_moment_m4()
    }
}

/// Material and cross-section of the (identical) legs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodParams {
    /// Material of the rods.
    pub material: Material,
    /// Cross-section of the rods.
    pub section: CrossSection,
}

/// Diagonal stiffness matrices of eq. 3.6: `Kse = diag(GA, GA, EA)`, `Kbt = diag(EI, EI, GJ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodStiffness {
    /// Diagonal of `Kse` in N: shear, shear, extension.
    pub shear_extension_n: Vector3<f64>,
    /// Diagonal of `Kbt` in N*m^2: bending, bending, torsion.
    pub bending_torsion_nm2: Vector3<f64>,
}

impl RodParams {
    /// Stiffness matrices of eq. 3.6 for this material and cross-section.
    pub fn stiffness(&self) -> RodStiffness {
        let e = self.material.youngs_modulus_pa;
        let g = self.material.shear_modulus_pa();
        let a = self.section.area_m2();
        let i = self.section.second_moment_m4();
        let j = self.section.polar_moment_m4();
        RodStiffness {
            shear_extension_n: Vector3::new(g * a, g * a, e * a),
            bending_torsion_nm2: Vector3::new(e * i, e * i, g * j),
        }
    }
}

/// Kind of joint between a rod end and the plate or actuator it attaches to (Tables 3.1, 3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// Rod end fixed (clamped, glued): position and full orientation imposed.
    Fixed,
    /// Rod end free to spin about its own tangent; zero torsional moment there.
    Torsionless,
    /// Ball joint: zero moment, orientation free.
    Spherical,
}

/// Proximal configuration of the legs (Sec. 3.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BaseConfig {
    /// Legs pass through holes in a base plate (Sec. 3.3.2); the arc-length origin is at the
    /// plate and the free length changes with `q`.
    ///
    /// With a spherical proximal joint the straight section behind the plate carries no
    /// moment at all, so it is modelled exactly like a torsionless one.
    BasePlate {
        /// Length of the straight rod between the actuator attachment and the plate at home
        /// (`q = 0`), in m. It shortens by `q`: `b_i = straight_length_behind_plate_m - q_i`
        /// and must stay positive over the stroke. It enters only through the torsion of that
        /// section for fixed proximal joints (eq. 3.15: `theta_z(0) = phi_i + b_i m_z / GJ`).
        straight_length_behind_plate_m: f64,
    },
    /// Legs attach directly to the actuators (Sec. 3.3.1); rod length is constant and the base
    /// of each rod moves along `z` with `q`.
    NoBasePlate,
}

/// Per-unit-length self-weight of the rods, `f = density * A * gravity` (off unless given).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistributedLoad {
    /// Rod material density in kg/m^3.
    pub density_kg_m3: f64,
    /// Gravity vector in the global (base) frame, m/s^2, e.g. `[0, 0, -9.81]`.
    pub gravity_m_s2: Vector3<f64>,
}

/// Actuator stroke limits of one leg, relative to home (`q = 0`), in m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrokeLimits {
    /// Lowest allowed `q` (most retracted), m.
    pub min_m: f64,
    /// Highest allowed `q` (most extended), m.
    pub max_m: f64,
}

impl StrokeLimits {
    /// Whether `q_m` lies inside `[min_m, max_m]`.
    pub fn contains(&self, q_m: f64) -> bool {
        q_m >= self.min_m && q_m <= self.max_m
    }
}

/// Geometry of one leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegGeometry {
    /// Proximal rod position `d_i` at home, global frame, m: the base-plate hole centre (with
    /// a base plate, normally `z = 0`) or the actuator attachment (without one).
    pub base_position_m: Vector3<f64>,
    /// Rotation `phi_i` of the rod's material frame about global `z` at the proximal end, rad
    /// (Table 3.2). For torsionless proximal joints it is the initial guess / gauge value.
    pub base_twist_rad: f64,
    /// Attachment point `rho_i` on the end effector, in the end-effector frame, m (eq. 3.9).
    pub attachment_m: Vector3<f64>,
    /// Offset rotation `R_alpha_i` between end-effector frame and rod tip frame (eq. 3.10).
    pub offset_rotation: Rotation3<f64>,
    /// Stroke limits of this leg's actuator.
    pub stroke: StrokeLimits,
    /// How much longer this leg's rod is than [`RobotParams::nominal_length_m`], m: its free
    /// length is longer by this at every actuation (with a base plate, the leg at `q` is
    /// the nominal leg at `q + length_offset_m`). Tubes are cut and set in their epoxy to
    /// some tens of micrometres, which turns the platform by degrees; `pcr calibrate
    /// tip-marker --fit-leg-offsets` measures them. Zero for the nominal robot.
    pub length_offset_m: f64,
}

impl LegGeometry {
    /// A vertical leg with its base hole on a circle of `base_radius_m` at `base_angle_rad`
    /// (in the `z = 0` plane) and its end-effector attachment on a circle of
    /// `attachment_radius_m` at `attachment_angle_rad`; `R_alpha = I`, `phi = 0`.
    pub fn on_circles(
        base_radius_m: f64,
        base_angle_rad: f64,
        attachment_radius_m: f64,
        attachment_angle_rad: f64,
        stroke: StrokeLimits,
    ) -> Self {
        let on_circle = |r: f64, a: f64| Vector3::new(r * a.cos(), r * a.sin(), 0.0);
        LegGeometry {
            base_position_m: on_circle(base_radius_m, base_angle_rad),
            base_twist_rad: 0.0,
            attachment_m: on_circle(attachment_radius_m, attachment_angle_rad),
            offset_rotation: Rotation3::identity(),
            stroke,
            length_offset_m: 0.0,
        }
    }
}

/// Every parameter of a parallel continuum robot model.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotParams {
    /// Material and cross-section shared by all legs.
    pub rod: RodParams,
    /// The legs, in the seed's numbering order (at least 3).
    pub legs: Vec<LegGeometry>,
    /// Nominal free length at home, m: between base plate and end effector with a base
    /// plate, the whole (constant) rod length without one.
    pub nominal_length_m: f64,
    /// Base plate or direct attachment.
    pub base: BaseConfig,
    /// Joint at the proximal rod ends (actuator side).
    pub proximal_joint: JointKind,
    /// Joint at the distal rod ends (end-effector side).
    pub distal_joint: JointKind,
    /// Optional self-weight; `None` means no distributed load.
    pub distributed_load: Option<DistributedLoad>,
    /// Fixed integration step count per rod (see [`DEFAULT_INTEGRATION_STEPS`]).
    pub integration_steps: usize,
}

/// A parameter field that can be wrong; the loader maps each to its configuration key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Field {
    /// [`Material::youngs_modulus_pa`].
    YoungsModulus,
    /// [`ShearSpec::PoissonRatio`].
    PoissonRatio,
    /// [`ShearSpec::ShearModulusPa`].
    ShearModulus,
    /// Outer radius of a tube or radius of a wire.
    OuterRadius,
    /// Inner radius of a tube.
    InnerRadius,
    /// [`RobotParams::legs`] (their number).
    LegCount,
    /// [`RobotParams::nominal_length_m`].
    NominalLength,
    /// [`BaseConfig::BasePlate::straight_length_behind_plate_m`].
    StraightLengthBehindPlate,
    /// [`DistributedLoad::density_kg_m3`].
    Density,
    /// [`DistributedLoad::gravity_m_s2`].
    Gravity,
    /// [`RobotParams::integration_steps`].
    IntegrationSteps,
    /// [`LegGeometry::base_position_m`].
    BasePosition,
    /// [`LegGeometry::base_twist_rad`].
    BaseTwist,
    /// [`LegGeometry::attachment_m`].
    Attachment,
    /// [`LegGeometry::offset_rotation`].
    OffsetRotation,
    /// [`StrokeLimits`] of a leg.
    Stroke,
    /// [`LegGeometry::length_offset_m`].
    LengthOffset,
}

/// A non-physical parameter value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid {field:?}{}: {reason}", leg.map(|i| format!(" of leg {i}")).unwrap_or_default())]
pub struct ParamError {
    /// The offending field.
    pub field: Field,
    /// Zero-based leg index when the field belongs to one leg.
    pub leg: Option<usize>,
    /// Human-readable explanation, with the rule that was broken.
    pub reason: String,
}

/// Fewest legs the model accepts.
pub const MIN_LEGS: usize = 3;

fn check(ok: bool, field: Field, leg: Option<usize>, reason: &str) -> Result<(), ParamError> {
    if ok {
        Ok(())
    } else {
        Err(ParamError {
            field,
            leg,
            reason: reason.to_string(),
        })
    }
}

fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

impl RobotParams {
    /// Check every physical constraint; the first violation is returned.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.validate_rod()?;
        check(
            self.legs.len() >= MIN_LEGS,
            Field::LegCount,
            None,
            "a parallel continuum robot needs at least 3 legs",
        )?;
        check(
            positive(self.nominal_length_m),
            Field::NominalLength,
            None,
            "must be a positive length",
        )?;
        check(
            self.integration_steps >= 1 && self.integration_steps <= 100_000,
            Field::IntegrationSteps,
            None,
            "must be between 1 and 100000",
        )?;
        if let Some(load) = &self.distributed_load {
            check(
                load.density_kg_m3.is_finite() && load.density_kg_m3 >= 0.0,
                Field::Density,
                None,
                "must be a finite, non-negative density",
            )?;
            check(
                load.gravity_m_s2.iter().all(|g| g.is_finite()),
                Field::Gravity,
                None,
                "must be finite",
            )?;
        }
        for (i, leg) in self.legs.iter().enumerate() {
            self.validate_leg(i, leg)?;
        }
        Ok(())
    }

    fn validate_rod(&self) -> Result<(), ParamError> {
        let m = &self.rod.material;
        check(
            positive(m.youngs_modulus_pa),
            Field::YoungsModulus,
            None,
            "must be positive",
        )?;
        match m.shear {
            ShearSpec::PoissonRatio(nu) => check(
                nu.is_finite() && nu > -1.0 && nu < 0.5,
                Field::PoissonRatio,
                None,
                "must lie in (-1, 0.5)",
            )?,
            ShearSpec::ShearModulusPa(g) => {
                check(positive(g), Field::ShearModulus, None, "must be positive")?
            }
        }
        match self.rod.section {
            CrossSection::SolidWire { radius_m } => check(
                positive(radius_m),
                Field::OuterRadius,
                None,
                "must be positive",
            ),
            CrossSection::Tube {
                outer_radius_m,
                inner_radius_m,
            } => {
                check(
                    positive(outer_radius_m),
                    Field::OuterRadius,
                    None,
                    "must be positive",
                )?;
                check(
                    inner_radius_m.is_finite() && inner_radius_m >= 0.0,
                    Field::InnerRadius,
                    None,
                    "must be non-negative",
                )?;
                check(
                    inner_radius_m < outer_radius_m,
                    Field::InnerRadius,
                    None,
                    "the inner diameter must be smaller than the outer diameter",
                )
            }
        }
    }

    fn validate_leg(&self, i: usize, leg: &LegGeometry) -> Result<(), ParamError> {
        let leg_index = Some(i);
        check(
            leg.base_position_m.iter().all(|x| x.is_finite()),
            Field::BasePosition,
            leg_index,
            "must be finite",
        )?;
        check(
            leg.base_twist_rad.is_finite(),
            Field::BaseTwist,
            leg_index,
            "must be finite",
        )?;
        check(
            leg.attachment_m.iter().all(|x| x.is_finite()),
            Field::Attachment,
            leg_index,
            "must be finite",
        )?;
        let r = leg.offset_rotation.matrix();
        let orthonormal = (r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-9
            && r.determinant() > 0.0;
        check(
            orthonormal,
            Field::OffsetRotation,
            leg_index,
            "must be a proper rotation",
        )?;
        let s = &leg.stroke;
        check(
            s.min_m.is_finite() && s.max_m.is_finite() && s.min_m <= 0.0 && s.max_m >= 0.0,
            Field::Stroke,
            leg_index,
            "limits must be finite and bracket home (min <= 0 <= max)",
        )?;
        check(
            leg.length_offset_m.is_finite(),
            Field::LengthOffset,
            leg_index,
            "must be finite",
        )?;
        check(
            leg.length_offset_m == 0.0 || matches!(self.base, BaseConfig::BasePlate { .. }),
            Field::LengthOffset,
            leg_index,
            "needs a base plate (the offsets are measured as actuation, which moves a rod's \
             free length only through a plate)",
        )?;
        check(
            self.nominal_length_m + leg.length_offset_m > 0.0,
            Field::LengthOffset,
            leg_index,
            "leaves the rod no free length at home",
        )?;
        check(
            self.nominal_length_m + leg.length_offset_m + s.min_m > 0.0,
            Field::Stroke,
            leg_index,
            "the most retracted position leaves no free rod length",
        )?;
        if let BaseConfig::BasePlate {
            straight_length_behind_plate_m: b,
        } = self.base
        {
            check(
                b.is_finite() && b - s.max_m > 0.0,
                Field::StraightLengthBehindPlate,
                None,
                "must exceed the largest stroke so rod stays behind the plate",
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn valid() -> RobotParams {
        let stroke = StrokeLimits {
            min_m: -0.005,
            max_m: 0.005,
        };
        RobotParams {
            rod: RodParams {
                material: Material {
                    youngs_modulus_pa: 58e9,
                    shear: ShearSpec::PoissonRatio(0.33),
                },
                section: CrossSection::Tube {
                    outer_radius_m: 0.3e-3,
                    inner_radius_m: 0.25e-3,
                },
            },
            legs: (0..6)
                .map(|i| LegGeometry::on_circles(0.005, i as f64, 0.005, i as f64 + 0.5, stroke))
                .collect(),
            nominal_length_m: 0.042,
            base: BaseConfig::BasePlate {
                straight_length_behind_plate_m: 0.02,
            },
            proximal_joint: JointKind::Fixed,
            distal_joint: JointKind::Fixed,
            distributed_load: None,
            integration_steps: DEFAULT_INTEGRATION_STEPS,
        }
    }

    fn error_of(change: impl FnOnce(&mut RobotParams)) -> (Field, Option<usize>) {
        let mut p = valid();
        change(&mut p);
        let e = p.validate().unwrap_err();
        assert!(!e.to_string().is_empty());
        (e.field, e.leg)
    }

    #[test]
    fn valid_parameters_pass() {
        assert_eq!(valid().validate(), Ok(()));
    }

    #[test]
    fn each_non_physical_value_names_its_field() {
        use Field::*;
        assert_eq!(error_of(|p| p.legs.truncate(2)), (LegCount, None));
        assert_eq!(
            error_of(|p| p.rod.material.youngs_modulus_pa = 0.0),
            (YoungsModulus, None)
        );
        assert_eq!(
            error_of(|p| p.rod.material.youngs_modulus_pa = -1.0),
            (YoungsModulus, None)
        );
        assert_eq!(
            error_of(|p| p.rod.material.shear = ShearSpec::PoissonRatio(0.5)),
            (PoissonRatio, None)
        );
        assert_eq!(
            error_of(|p| p.rod.material.shear = ShearSpec::ShearModulusPa(f64::NAN)),
            (ShearModulus, None)
        );
        assert_eq!(
            error_of(|p| p.rod.section = CrossSection::Tube {
                outer_radius_m: 0.25e-3,
                inner_radius_m: 0.25e-3
            }),
            (InnerRadius, None)
        );
        assert_eq!(
            error_of(|p| p.rod.section = CrossSection::SolidWire { radius_m: 0.0 }),
            (OuterRadius, None)
        );
        assert_eq!(
            error_of(|p| p.nominal_length_m = -0.1),
            (NominalLength, None)
        );
        assert_eq!(
            error_of(|p| p.integration_steps = 0),
            (IntegrationSteps, None)
        );
        assert_eq!(
            error_of(|p| p.base = BaseConfig::BasePlate {
                straight_length_behind_plate_m: 0.004
            }),
            (StraightLengthBehindPlate, None)
        );
        assert_eq!(
            error_of(|p| p.distributed_load = Some(DistributedLoad {
                density_kg_m3: -1.0,
                gravity_m_s2: Vector3::zeros()
            })),
            (Density, None)
        );
        assert_eq!(
            error_of(|p| p.legs[4].stroke.min_m = 0.001),
            (Stroke, Some(4))
        );
        assert_eq!(
            error_of(|p| p.legs[1].stroke.min_m = -0.05),
            (Stroke, Some(1))
        );
        assert_eq!(
            error_of(|p| p.legs[2].attachment_m.x = f64::INFINITY),
            (Attachment, Some(2))
        );
        assert_eq!(
            error_of(|p| p.legs[3].offset_rotation =
                Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_diagonal_element(2.0))),
            (OffsetRotation, Some(3))
        );
    }

    #[test]
    fn section_properties() {
        let tube = CrossSection::Tube {
            outer_radius_m: 2.0,
            inner_radius_m: 1.0,
        };
        let pi = std::f64::consts::PI;
        assert!((tube.area_m2() - 3.0 * pi).abs() < 1e-12);
        assert!((tube.second_moment_m4() - 15.0 * pi / 4.0).abs() < 1e-12);
        assert!((tube.polar_moment_m4() - 15.0 * pi / 2.0).abs() < 1e-12);
        let m = Material {
            youngs_modulus_pa: 260.0,
            shear: ShearSpec::PoissonRatio(0.3),
        };
        assert!((m.shear_modulus_pa() - 100.0).abs() < 1e-12);
    }
}
