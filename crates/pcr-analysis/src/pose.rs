//! The kinetostatic analysis at one solved pose (seed Sec. 4.3, 4.5): the sub-blocks of
//! J, C and W the seed analyses, their indices and ellipsoids, the force-application table
//! (Table 4.2), the output stiffness and the force capacity.

use nalgebra::{DMatrix, Matrix3, UnitQuaternion};
use pcr_model::KinetostaticMatrices;
use serde::Serialize;

use crate::indices::{isotropy, manipulability, Ellipsoid};

const MM: f64 = 1e-3;

/// A sub-block the seed analyses (Sec. 4.3, Table 4.1), for `n` legs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Block {
    /// `J_p`: rows 0-2 of `J` (3 x n), body-frame translational velocity per unit actuator
    /// velocity, m/m.
    PositionJacobian,
    /// `J_r`: rows 3-5 of `J` (3 x n), body-frame angular velocity per unit actuator
    /// velocity, rad/m (Table 4.1: deg/mm).
    RotationJacobian,
    /// `C_f`: rows 0-2, columns 0-2 of `C` (3 x 3), body-frame displacement per unit
    /// global tip force, m/N (the displacement/force block of Sec. 4.3).
    ForceCompliance,
    /// `W_f`: columns 0-2 of `W`, transposed (3 x n): the change of each actuator force per
    /// unit global tip force, N/N, one row per tip-force axis (the seed's "upper 3x6
    /// block"; transposed so that `mu` of eq. 4.10 is not identically zero).
    ForceReflectivity,
}

impl Block {
    /// All four, in the seed's order.
    pub const ALL: [Block; 4] = [
        Block::PositionJacobian,
        Block::RotationJacobian,
        Block::ForceCompliance,
        Block::ForceReflectivity,
    ];

    /// The seed's symbol.
    pub fn symbol(self) -> &'static str {
        match self {
            Block::PositionJacobian => "J_p",
            Block::RotationJacobian => "J_r",
            Block::ForceCompliance => "C_f",
            Block::ForceReflectivity => "W_f",
        }
    }

    /// Units of the entries in SI.
    pub fn units_si(self) -> &'static str {
        match self {
            Block::PositionJacobian => "m/m",
            Block::RotationJacobian => "rad/m",
            Block::ForceCompliance => "m/N",
            Block::ForceReflectivity => "N/N",
        }
    }

    /// Units of the entries in which the seed's Table 4.1 is computed: read off its
    /// magnitudes (its `mu(J_r)` = 0.27 is the printed Jacobian of Sec. 3.7.2 in deg/mm,
    /// its `mu(C_f)` = 9.25e-12 is m/N; in mm/N it would be near 1e-2).
    pub fn units_table(self) -> &'static str {
        match self {
            Block::RotationJacobian => "deg/mm",
            Block::PositionJacobian => "mm/mm",
            other => other.units_si(),
        }
    }

    /// Factor from the SI entries to those in [`Self::units_table`].
    pub fn table_scale(self) -> f64 {
        match self {
            Block::RotationJacobian => 1f64.to_degrees() * MM,
            _ => 1.0,
        }
    }

    /// The block of `m`.
    pub fn of(self, m: &KinetostaticMatrices) -> DMatrix<f64> {
        match self {
            Block::PositionJacobian => m.jacobian.rows(0, 3).into_owned(),
            Block::RotationJacobian => m.jacobian.rows(3, 3).into_owned(),
            Block::ForceCompliance => DMatrix::from_fn(3, 3, |i, j| m.compliance[(i, j)]),
            Block::ForceReflectivity => m.wrench_reflectivity.columns(0, 3).transpose(),
        }
    }
}

/// One sub-block with its indices and ellipsoid.
#[derive(Debug, Clone, Serialize)]
pub struct BlockAnalysis {
    /// Which block.
    pub block: Block,
    /// The seed's symbol (`J_p`, ...).
    pub symbol: &'static str,
    /// Units of the entries, SI.
    pub units_si: &'static str,
    /// The block, row-major, SI.
    pub matrix_si: Vec<Vec<f64>>,
    /// Singular values, largest first, SI.
    pub singular_values_si: Vec<f64>,
    /// `mu = sqrt(det(A A^T))` (eq. 4.10) in SI: units `units_si` cubed.
    pub mu_si: f64,
    /// Units of the entries in which [`Self::mu_table`] is computed (the seed's Table 4.1).
    pub units_table: &'static str,
    /// `mu` with the entries in `units_table`: `units_table` cubed.
    pub mu_table: f64,
    /// `beta = sigma_min / sigma_max`, unit-free.
    pub beta: f64,
    /// The ellipsoid `{A x : |x| = 1}` in SI; `None` for fewer than 3 columns.
    pub ellipsoid_si: Option<Ellipsoid>,
}

impl BlockAnalysis {
    /// Indices and ellipsoid of `block` of `m`.
    pub fn of(block: Block, m: &KinetostaticMatrices) -> Self {
        let a = block.of(m);
        let mut sigma: Vec<f64> = a.singular_values().iter().copied().collect();
        sigma.sort_by(|x, y| y.total_cmp(x));
        Self {
            block,
            symbol: block.symbol(),
            units_si: block.units_si(),
            matrix_si: rows(&a),
            singular_values_si: sigma,
            mu_si: manipulability(&a),
            units_table: block.units_table(),
            mu_table: manipulability(&(&a * block.table_scale())),
            beta: isotropy(&a),
            ellipsoid_si: Ellipsoid::of(&a),
        }
    }
}

/// Force capacity from the output stiffness's singular values: the force per unit
/// displacement in the softest and the stiffest direction (end-effector frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ForceCapacity {
    /// Smallest singular value of the output stiffness, N/m: the force every direction can
    /// take per metre of displacement (the guaranteed capacity).
    pub min_n_per_m: f64,
    /// Its displacement direction (unit vector, end-effector frame).
    pub min_direction: [f64; 3],
    /// Largest singular value of the output stiffness, N/m.
    pub max_n_per_m: f64,
    /// Its displacement direction (unit vector, end-effector frame).
    pub max_direction: [f64; 3],
}

/// The whole analysis at a pose.
#[derive(Debug, Clone, Serialize)]
pub struct PoseAnalysis {
    /// `J_p`, `J_r`, `C_f`, `W_f` in that order.
    pub blocks: Vec<BlockAnalysis>,
    /// Output stiffness `(C_f R)^-1` (3 x 3, N/m), row-major: end-effector force per
    /// end-effector displacement, both in the end-effector frame, the platform free to
    /// rotate; symmetric (reciprocity). At `R = I` it is `C_f^-1`.
    pub output_stiffness_n_per_m: Vec<Vec<f64>>,
    /// Table 4.2: row `i` is the force `[Fx, Fy, Fz]` (N, end-effector frame) that
    /// displaces the end effector by 1 mm along its axis `i` (x, y, z), i.e. column `i` of
    /// the output stiffness times 1 mm.
    pub force_table_n_per_mm: Vec<[f64; 3]>,
    /// The minimum-singular-value force capacity and its opposite.
    pub force_capacity: ForceCapacity,
}

/// Why a pose cannot be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    /// `C_f` has no inverse: the end effector has a direction of zero stiffness.
    #[error("the force compliance C_f is singular: no output stiffness at this pose")]
    SingularCompliance,
}

/// Analyses the matrices `m` of a solved state whose end effector has orientation
/// `rotation` (needed to express force and displacement in the same frame).
pub fn analyze(
    m: &KinetostaticMatrices,
    rotation: &UnitQuaternion<f64>,
) -> Result<PoseAnalysis, AnalysisError> {
    let stiffness = output_stiffness(m, rotation).ok_or(AnalysisError::SingularCompliance)?;
    let stiffness_rows = rows(&DMatrix::from_fn(3, 3, |i, j| stiffness[(i, j)]));
    Ok(PoseAnalysis {
        blocks: Block::ALL
            .iter()
            .map(|&b| BlockAnalysis::of(b, m))
            .collect(),
        force_table_n_per_mm: (0..3)
            .map(|i| [0, 1, 2].map(|k| stiffness[(k, i)] * MM))
            .collect(),
        output_stiffness_n_per_m: stiffness_rows,
        force_capacity: force_capacity(&stiffness),
    })
}

/// `(C_f R)^-1`: body-frame force per body-frame displacement (`C` maps a global wrench to
/// a body twist, and a body-frame force `f` is the global force `R f`).
fn output_stiffness(
    m: &KinetostaticMatrices,
    rotation: &UnitQuaternion<f64>,
) -> Option<Matrix3<f64>> {
    let r = rotation.to_rotation_matrix().into_inner();
    let c_f = m.compliance.fixed_view::<3, 3>(0, 0).into_owned();
    let k = (c_f * r).try_inverse()?;
    k.iter().all(|x| x.is_finite()).then_some(k)
}

fn force_capacity(stiffness: &Matrix3<f64>) -> ForceCapacity {
    let svd = stiffness.svd(false, true);
    let (mut min, mut max) = (0, 0);
    for k in 1..3 {
        if svd.singular_values[k] < svd.singular_values[min] {
            min = k;
        }
        if svd.singular_values[k] > svd.singular_values[max] {
            max = k;
        }
    }
    let direction = |k: usize| {
        svd.v_t
            .map_or([0.0; 3], |v_t| [v_t[(k, 0)], v_t[(k, 1)], v_t[(k, 2)]])
    };
    ForceCapacity {
        min_n_per_m: svd.singular_values[min],
        min_direction: direction(min),
        max_n_per_m: svd.singular_values[max],
        max_direction: direction(max),
    }
}

/// A matrix as rows.
pub fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter()
        .map(|row| row.iter().copied().collect())
        .collect()
}
