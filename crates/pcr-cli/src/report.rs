//! What `pcr solve` prints: one JSON object in SI units, or a short report in mm, deg, N.

use std::io::Write;

use nalgebra::{DMatrix, Isometry3, Matrix6};
use pcr_model::KinetostaticMatrices;
use serde::Serialize;

/// The outcome of one solve, as printed with `--json`. Solution fields are `null` when the
/// solve failed.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Which formulation of Table 3.3 was solved, e.g. `F_qw`.
    pub formulation: &'static str,
    /// Whether every residual row is within its tolerance.
    pub converged: bool,
    /// `converged`, or why not: `max_iterations`, `diverged`, `stalled`, `singular`,
    /// `invalid_input`.
    pub status: &'static str,
    /// Newton iterations taken.
    pub iterations: usize,
    /// Largest residual row relative to its tolerance (converged when <= 1).
    pub residual_norm: f64,
    /// End-effector pose.
    pub pose: Option<PoseReport>,
    /// Actuator displacements from home, m.
    pub q_m: Option<Vec<f64>>,
    /// Actuator forces `tau_i = -n_iz(0)`, N.
    pub tau_n: Option<Vec<f64>>,
    /// Tip wrench `[F; M]`, N and N*m, global frame.
    pub wrench: Option<[f64; 6]>,
    /// Largest bending strain along each leg.
    pub strain: Option<Vec<f64>>,
    /// Largest of `strain`.
    pub max_strain: Option<f64>,
    /// The strain limit the solution is checked against: the config's
    /// `[teleop.gate] strain_limit`, or the seed's 0.025 for a robot-only file.
    pub strain_limit: f64,
    /// Whether `max_strain` is within `strain_limit`.
    pub within_strain_limit: Option<bool>,
    /// Whether every leg's `q` lies inside its actuator's stroke (the model itself does not
    /// limit `q`; the daemon's gate does).
    pub within_stroke: Option<bool>,
    /// One sentence per leg outside its stroke or over the strain limit, by how much
    /// (exit 3 when there is any); empty otherwise.
    pub warnings: Vec<String>,
    /// The kinetostatic matrices at the solution, when they could be computed.
    pub matrices: Option<MatricesReport>,
}

/// A pose as position and rotation matrix.
#[derive(Debug, Clone, Serialize)]
pub struct PoseReport {
    /// Position of the end-effector frame, m.
    pub position_m: [f64; 3],
    /// Rotation matrix, as three rows.
    pub rotation: [[f64; 3]; 3],
}

impl From<&Isometry3<f64>> for PoseReport {
    fn from(pose: &Isometry3<f64>) -> Self {
        let r = pose.rotation.to_rotation_matrix();
        let m = r.matrix();
        let t = pose.translation.vector;
        Self {
            position_m: [t.x, t.y, t.z],
            rotation: [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]),
        }
    }
}

/// J, C, K, W as row-major nested arrays (SI; J and C body frame, translation rows first).
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)]
pub struct MatricesReport {
    /// Jacobian, 6 x n.
    pub J: Vec<Vec<f64>>,
    /// Compliance, 6 x 6.
    pub C: Vec<Vec<f64>>,
    /// Input stiffness, n x n.
    pub K: Vec<Vec<f64>>,
    /// Wrench reflectivity, n x 6.
    pub W: Vec<Vec<f64>>,
}

impl From<&KinetostaticMatrices> for MatricesReport {
    fn from(m: &KinetostaticMatrices) -> Self {
        Self {
            J: rows(&m.jacobian),
            C: rows(&DMatrix::from_iterator(
                6,
                6,
                Matrix6::iter(&m.compliance).copied(),
            )),
            K: rows(&m.input_stiffness),
            W: rows(&m.wrench_reflectivity),
        }
    }
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter()
        .map(|row| row.iter().copied().collect())
        .collect()
}

impl Report {
    /// The report as one line of JSON.
    pub fn to_json(&self) -> String {
        // Serialising plain numbers and strings cannot fail; NaN would become null.
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }
}

/// A short human-readable report: mm, deg, N.
pub fn print_human(out: &mut impl Write, robot: &str, report: &Report) -> std::io::Result<()> {
    writeln!(
        out,
        "{robot}: {} {} after {} iterations (residual {:.2e} of tolerance)",
        report.formulation, report.status, report.iterations, report.residual_norm
    )?;
    for warning in &report.warnings {
        writeln!(out, "  warning: {warning}")?;
    }
    let (Some(pose), Some(q), Some(tau), Some(w), Some(strain)) = (
        &report.pose,
        &report.q_m,
        &report.tau_n,
        &report.wrench,
        &report.strain,
    ) else {
        return Ok(());
    };
    let p = pose.position_m.map(|v| v * 1e3);
    let rotation =
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_fn(|i, j| {
            pose.rotation[i][j]
        }));
    let angles = rotation.scaled_axis().map(f64::to_degrees);
    writeln!(
        out,
        "  position      {:>9.3} {:>9.3} {:>9.3} mm",
        p[0], p[1], p[2]
    )?;
    writeln!(
        out,
        "  rotation vec  {:>9.3} {:>9.3} {:>9.3} deg",
        angles.x, angles.y, angles.z
    )?;
    writeln!(
        out,
        "  force         {:>9.4} {:>9.4} {:>9.4} N",
        w[0], w[1], w[2]
    )?;
    writeln!(
        out,
        "  moment        {:>9.3} {:>9.3} {:>9.3} N mm",
        w[3] * 1e3,
        w[4] * 1e3,
        w[5] * 1e3
    )?;
    writeln!(out, "  leg    q [mm]   tau [N]   strain [%]")?;
    for (i, ((q, tau), strain)) in q.iter().zip(tau).zip(strain).enumerate() {
        writeln!(
            out,
            "  {:>3} {:>9.4} {:>9.4} {:>10.3}",
            i + 1,
            q * 1e3,
            tau,
            strain * 100.0
        )?;
    }
    Ok(())
}
