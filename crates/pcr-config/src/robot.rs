//! The `[robot]` section: a parallel continuum robot's parameters as a lab writes them
//! (mm, deg, GPa), checked and converted into the model's SI [`RobotParams`].

use nalgebra::{Rotation3, Vector3};
use pcr_model::params::{
    BaseConfig, CrossSection, DistributedLoad, Field, JointKind, LegGeometry, Material, ParamError,
    RobotParams, RodParams, ShearSpec, StrokeLimits, DEFAULT_INTEGRATION_STEPS,
};
use serde::Deserialize;

use crate::error::KeyError;

const MM: f64 = 1e-3;
const GPA: f64 = 1e9;

/// `[robot]`: which robot this is and how it is built.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// Short name, e.g. `gripper-pcr`.
    pub name: String,
    /// Where the numbers come from (free text).
    #[serde(default)]
    pub description: String,
    /// RK4 steps per rod; the model's default when absent.
    pub integration_steps: Option<usize>,
    /// `[robot.rod]`.
    pub rod: RodSection,
    /// `[robot.geometry]`.
    pub geometry: GeometrySection,
    /// `[robot.base]`.
    pub base: BaseSection,
    /// `[robot.actuation]`.
    pub actuation: ActuationSection,
    /// `[robot.self_weight]`; absent means no distributed load.
    pub self_weight: Option<SelfWeightSection>,
    /// `[robot.markers]`: a tracker's markers on the robot; absent without a tracker.
    pub markers: Option<crate::markers::MarkersSection>,
}

/// `[robot.rod]`: material and cross-section of the legs. Give exactly one of
/// `poissons_ratio` / `shear_modulus_gpa`, and either `wire_diameter_mm` or both
/// `outer_diameter_mm` and `inner_diameter_mm`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RodSection {
    /// Young's modulus, GPa.
    pub youngs_modulus_gpa: f64,
    /// Poisson's ratio (dimensionless).
    pub poissons_ratio: Option<f64>,
    /// Shear modulus, GPa.
    pub shear_modulus_gpa: Option<f64>,
    /// Diameter of a solid wire, mm.
    pub wire_diameter_mm: Option<f64>,
    /// Outer diameter of a tube, mm.
    pub outer_diameter_mm: Option<f64>,
    /// Inner diameter of a tube, mm.
    pub inner_diameter_mm: Option<f64>,
}

/// `[robot.geometry]`: where the legs pass through the base and attach to the end
/// effector. Angles are measured about global `z` from global `x`, one per leg, in the
/// seed's leg numbering.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySection {
    /// Radius of the base hole circle, mm.
    pub base_radius_mm: f64,
    /// Angle of each base hole, deg.
    pub base_angles_deg: Vec<f64>,
    /// Radius of the end-effector attachment circle, mm.
    pub platform_radius_mm: f64,
    /// Angle of each end-effector attachment, deg.
    pub platform_angles_deg: Vec<f64>,
    /// Free leg length at home, mm (base plate to end effector; whole rod without a plate).
    pub nominal_length_mm: f64,
    /// Offset rotation `R_alpha_i` of each rod tip relative to the end effector, as a
    /// rotation vector in deg (eq. 3.11); all zero when absent.
    pub platform_offset_rotation_deg: Option<Vec<[f64; 3]>>,
    /// Rotation `phi_i` of each rod about `z` at its proximal end, deg; zero when absent.
    pub base_twist_deg: Option<Vec<f64>>,
    /// How much longer each rod is than `nominal_length_mm`, mm (written by `pcr calibrate
    /// tip-marker --fit-leg-offsets --write`); zero when absent.
    pub rod_length_offset_mm: Option<Vec<f64>>,
}

/// `[robot.base]`: proximal configuration and joint types (Tables 3.1, 3.2).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseSection {
    /// Whether the legs pass through a base plate (Sec. 3.3.2) or attach directly to the
    /// actuators (Sec. 3.3.1).
    pub plate: bool,
    /// With a plate: straight rod between actuator and plate at home, mm.
    pub straight_length_behind_plate_mm: Option<f64>,
    /// Joint at the actuator end: `fixed`, `torsionless` or `spherical`.
    pub proximal_joint: JointName,
    /// Joint at the end-effector end: `fixed`, `torsionless` or `spherical`.
    pub distal_joint: JointName,
}

/// A joint type as written in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointName {
    /// Clamped or glued.
    Fixed,
    /// Free to spin about the rod tangent.
    Torsionless,
    /// Ball joint.
    Spherical,
}

impl From<JointName> for JointKind {
    fn from(name: JointName) -> Self {
        match name {
            JointName::Fixed => JointKind::Fixed,
            JointName::Torsionless => JointKind::Torsionless,
            JointName::Spherical => JointKind::Spherical,
        }
    }
}

/// `[robot.actuation]`: the leg actuators' stroke. Home (`q = 0`) sits
/// `home_in_stroke_mm` from the retracted end, so `q` runs over
/// `[-home_in_stroke_mm, stroke_mm - home_in_stroke_mm]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuationSection {
    /// Full stroke of each leg actuator, mm.
    pub stroke_mm: f64,
    /// Position of home within the stroke, from the retracted end, mm.
    pub home_in_stroke_mm: f64,
}

/// `[robot.self_weight]`: distributed gravity load on the rods.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelfWeightSection {
    /// Rod density, kg/m^3.
    pub density_kg_m3: f64,
    /// Gravity in the base frame, m/s^2.
    pub gravity_m_s2: [f64; 3],
}

impl RobotSection {
    /// Checks the section and builds the model's parameters, or says which key is wrong.
    pub fn to_params(&self) -> Result<RobotParams, KeyError> {
        let n = self.geometry.base_angles_deg.len();
        self.check_leg_counts(n)?;
        let params = RobotParams {
            rod: self.rod.to_params()?,
            legs: self.legs()?,
            nominal_length_m: self.geometry.nominal_length_mm * MM,
            base: self.base_config()?,
            proximal_joint: self.base.proximal_joint.into(),
            distal_joint: self.base.distal_joint.into(),
            distributed_load: self.self_weight.as_ref().map(|w| DistributedLoad {
                density_kg_m3: w.density_kg_m3,
                gravity_m_s2: Vector3::from(w.gravity_m_s2),
            }),
            integration_steps: self.integration_steps.unwrap_or(DEFAULT_INTEGRATION_STEPS),
        };
        params.validate().map_err(|e| self.key_error(e))?;
        Ok(params)
    }

    fn check_leg_counts(&self, n: usize) -> Result<(), KeyError> {
        let g = &self.geometry;
        let lengths = [
            (
                "robot.geometry.platform_angles_deg",
                Some(g.platform_angles_deg.len()),
            ),
            (
                "robot.geometry.platform_offset_rotation_deg",
                g.platform_offset_rotation_deg.as_ref().map(Vec::len),
            ),
            (
                "robot.geometry.base_twist_deg",
                g.base_twist_deg.as_ref().map(Vec::len),
            ),
            (
                "robot.geometry.rod_length_offset_mm",
                g.rod_length_offset_mm.as_ref().map(Vec::len),
            ),
        ];
        for (key, len) in lengths {
            if let Some(len) = len.filter(|&len| len != n) {
                return Err(KeyError::new(
                    key,
                    format!("has {len} entries but base_angles_deg has {n}: one per leg"),
                ));
            }
        }
        Ok(())
    }

    fn legs(&self) -> Result<Vec<LegGeometry>, KeyError> {
        let g = &self.geometry;
        let stroke = StrokeLimits {
            min_m: -self.actuation.home_in_stroke_mm * MM,
            max_m: (self.actuation.stroke_mm - self.actuation.home_in_stroke_mm) * MM,
        };
        let legs = g
            .base_angles_deg
            .iter()
            .zip(&g.platform_angles_deg)
            .enumerate();
        Ok(legs
            .map(|(i, (base_deg, platform_deg))| {
                let mut leg = LegGeometry::on_circles(
                    g.base_radius_mm * MM,
                    base_deg.to_radians(),
                    g.platform_radius_mm * MM,
                    platform_deg.to_radians(),
                    stroke,
                );
                if let Some(twists) = &g.base_twist_deg {
                    leg.base_twist_rad = twists[i].to_radians();
                }
                if let Some(offsets) = &g.rod_length_offset_mm {
                    leg.length_offset_m = offsets[i] * MM;
                }
                if let Some(offsets) = &g.platform_offset_rotation_deg {
                    let v = Vector3::from(offsets[i]).map(f64::to_radians);
                    leg.offset_rotation = Rotation3::new(v);
                }
                leg
            })
            .collect())
    }

    fn base_config(&self) -> Result<BaseConfig, KeyError> {
        let behind = self.base.straight_length_behind_plate_mm;
        match (self.base.plate, behind) {
            (true, Some(mm)) => Ok(BaseConfig::BasePlate {
                straight_length_behind_plate_m: mm * MM,
            }),
            (true, None) => Err(KeyError::new(
                "robot.base.straight_length_behind_plate_mm",
                "required when plate = true",
            )),
            (false, Some(_)) => Err(KeyError::new(
                "robot.base.straight_length_behind_plate_mm",
                "only meaningful with plate = true",
            )),
            (false, None) => Ok(BaseConfig::NoBasePlate),
        }
    }

    /// The configuration key that produced a model field.
    fn key_error(&self, error: ParamError) -> KeyError {
        let leg = error.leg.unwrap_or(0);
        let key = match error.field {
            Field::YoungsModulus => "robot.rod.youngs_modulus_gpa".to_owned(),
            Field::PoissonRatio => "robot.rod.poissons_ratio".to_owned(),
            Field::ShearModulus => "robot.rod.shear_modulus_gpa".to_owned(),
            Field::OuterRadius if self.rod.wire_diameter_mm.is_some() => {
                "robot.rod.wire_diameter_mm".to_owned()
            }
            Field::OuterRadius => "robot.rod.outer_diameter_mm".to_owned(),
            Field::InnerRadius => "robot.rod.inner_diameter_mm".to_owned(),
            Field::LegCount => "robot.geometry.base_angles_deg".to_owned(),
            Field::NominalLength => "robot.geometry.nominal_length_mm".to_owned(),
            Field::StraightLengthBehindPlate => {
                "robot.base.straight_length_behind_plate_mm".to_owned()
            }
            Field::Density => "robot.self_weight.density_kg_m3".to_owned(),
            Field::Gravity => "robot.self_weight.gravity_m_s2".to_owned(),
            Field::IntegrationSteps => "robot.integration_steps".to_owned(),
            Field::BasePosition => format!("robot.geometry.base_angles_deg[{leg}]"),
            Field::BaseTwist => format!("robot.geometry.base_twist_deg[{leg}]"),
            Field::Attachment => format!("robot.geometry.platform_angles_deg[{leg}]"),
            Field::OffsetRotation => format!("robot.geometry.platform_offset_rotation_deg[{leg}]"),
            Field::Stroke => "robot.actuation.home_in_stroke_mm".to_owned(),
            Field::LengthOffset => format!("robot.geometry.rod_length_offset_mm[{leg}]"),
        };
        KeyError::new(&key, error.reason)
    }
}

impl RodSection {
    fn to_params(&self) -> Result<RodParams, KeyError> {
        let shear = match (self.poissons_ratio, self.shear_modulus_gpa) {
            (Some(nu), None) => ShearSpec::PoissonRatio(nu),
            (None, Some(g)) => ShearSpec::ShearModulusPa(g * GPA),
            _ => {
                return Err(KeyError::new(
                    "robot.rod",
                    "give exactly one of poissons_ratio and shear_modulus_gpa",
                ))
            }
        };
        let section = match (
            self.wire_diameter_mm,
            self.outer_diameter_mm,
            self.inner_diameter_mm,
        ) {
            (Some(d), None, None) => CrossSection::SolidWire {
                radius_m: d * MM / 2.0,
            },
            (None, Some(od), Some(id)) => CrossSection::Tube {
                outer_radius_m: od * MM / 2.0,
                inner_radius_m: id * MM / 2.0,
            },
            _ => {
                return Err(KeyError::new(
                    "robot.rod",
                    "give either wire_diameter_mm, or outer_diameter_mm and inner_diameter_mm",
                ))
            }
        };
        Ok(RodParams {
            material: Material {
                youngs_modulus_pa: self.youngs_modulus_gpa * GPA,
                shear,
            },
            section,
        })
    }
}
