//! The model side of the passive stiffness mode (`[teleop.stiffness]`, seed Sec. 5.2):
//! designing the gain at a commanded pose on the IK thread, and refusing at start-up a
//! configuration whose gain would not settle at the robot's home pose.
//!
//! [`StiffnessDesigner::design`] solves the zero-load inverse at the pose (`F_gw`, warm
//! from the configuration last commanded, with a solver of its own so the steps' warm
//! start does not move), takes the kinetostatic matrices there, the gain of eq. 5.11 for
//! the desired compliance (pcr-analysis `gain_for_compliance`), and the damping: the
//! configured `alpha`, or with `"auto"` the plain law where the loop converges, else the
//! `alpha` of the fastest loop (`damping_for_filtered`). The loop is judged as the
//! daemon runs it: the forward model as the plant, a step a tick, the forces read through
//! the `[teleop.sensing]` Butterworth filter (`loop_radius_filtered`); a radius above
//! [`LOOP_RADIUS_MAX`] is refused with the radius.

use std::path::Path;

use nalgebra::{DMatrix, Isometry3, Matrix6, Vector6};
use pcr_analysis::stiffness::{
    damping_for_filtered, gain_for_compliance, loop_radius_filtered, SampledFilter,
};
use pcr_model::params::RobotParams;
use pcr_model::scenario::{benchmark_options, cold_inverse};
use pcr_model::{Formulation, KinetostaticMatrices, MatrixWorkspace, Robot, RobotState, Solver};
use pcr_teleop::ik::LEGS;
use pcr_teleop::sensing::{LowPass, SensingSettings};
use pcr_teleop::stiffness::{
    Damping, DesiredCompliance, StiffnessGain, StiffnessRefusal, StiffnessSettings, LOOP_RADIUS_MAX,
};
use pcr_teleop::TeleopSettings;

use crate::ik::{forward_home, solve_warm_or_cold, IkSetupError};

/// Designs the stiffness mode's gain at commanded poses.
#[derive(Debug, Clone)]
pub struct StiffnessDesigner {
    inverse: Solver,
    matrices: MatrixWorkspace,
    settings: StiffnessSettings,
    filter: SampledFilter,
}

impl StiffnessDesigner {
    /// A designer for `robot` with `settings`, judging the loop with the force filter of
    /// `sensing` at `tick_hz`.
    pub fn new(
        robot: &Robot,
        settings: &StiffnessSettings,
        sensing: &SensingSettings,
        tick_hz: f64,
    ) -> Result<Self, IkSetupError> {
        let low_pass =
            LowPass::butterworth(sensing.filter_order, sensing.filter_cutoff_hz, tick_hz)
                .ok_or_else(|| {
                    IkSetupError::Sensing(format!(
                        "no Butterworth filter of order {} at {} Hz for {tick_hz} Hz",
                        sensing.filter_order, sensing.filter_cutoff_hz
                    ))
                })?;
        Ok(Self {
            inverse: Solver::new(robot.clone(), Formulation::InverseGW, benchmark_options()),
            matrices: MatrixWorkspace::new(robot.clone()),
            settings: *settings,
            filter: SampledFilter::from_sections(&low_pass.sections()),
        })
    }

    /// The designer of a session's `[teleop.stiffness]`, none without the section.
    pub fn for_session(
        robot: &Robot,
        teleop: &TeleopSettings,
    ) -> Result<Option<Self>, IkSetupError> {
        teleop
            .stiffness
            .map(|s| Self::new(robot, &s, &teleop.sensing, teleop.tick_hz))
            .transpose()
    }

    /// The gain at `pose`, the zero-load inverse solved warm from `warm` (cold when that
    /// fails), or why there is none.
    pub fn design(
        &mut self,
        warm: &RobotState,
        pose: &Isometry3<f64>,
    ) -> Result<StiffnessGain, StiffnessRefusal> {
        let desired = self.zero_load_inverse(warm, pose)?;
        let m = self
            .matrices
            .compute(&desired)
            .ok_or(StiffnessRefusal::Singular)?;
        let c_d = desired_compliance(&m, self.settings.desired());
        let k_p = gain_for_compliance(&m, &c_d).ok_or(StiffnessRefusal::Singular)?;
        let (alpha, loop_radius) = self.damping(&m, &k_p)?;
        if loop_radius > LOOP_RADIUS_MAX {
            return Err(StiffnessRefusal::Unstable {
                radius: loop_radius,
                alpha,
            });
        }
        let k_p_inv = k_p.try_inverse().ok_or(StiffnessRefusal::Singular)?;
        Ok(StiffnessGain {
            pose: *pose,
            q_d_m: std::array::from_fn(|i| desired.legs[i].q_m),
            tau_d_n: std::array::from_fn(|i| desired.legs[i].tau_n),
            k_p_inv_m_per_n: std::array::from_fn(|r| std::array::from_fn(|c| k_p_inv[(r, c)])),
            alpha,
            loop_radius,
        })
    }

    /// The inverse solution at `pose` with no tip load.
    fn zero_load_inverse(
        &mut self,
        warm: &RobotState,
        pose: &Isometry3<f64>,
    ) -> Result<RobotState, StiffnessRefusal> {
        let mut trial = warm.clone();
        trial.pose = *pose;
        trial.wrench = Vector6::zeros();
        solve_warm_or_cold(&mut self.inverse, warm, trial)
            .filter(|s| s.legs.len() == LEGS)
            .ok_or(StiffnessRefusal::InverseFailed)
    }

    /// The configured damping with its loop radius, or `"auto"`'s choice (the plain
    /// law's radius when no damping makes the loop converge, for the refusal).
    fn damping(
        &self,
        m: &KinetostaticMatrices,
        k_p: &DMatrix<f64>,
    ) -> Result<(f64, f64), StiffnessRefusal> {
        let radius = |alpha| {
            loop_radius_filtered(m, k_p, alpha, &self.filter).ok_or(StiffnessRefusal::Singular)
        };
        match self.settings.damping {
            Damping::Alpha(alpha) => Ok((alpha, radius(alpha)?)),
            Damping::Word(_) => match damping_for_filtered(m, k_p, &self.filter) {
                Some(chosen) => Ok(chosen),
                None => Ok((1.0, radius(1.0)?)),
            },
        }
    }
}

/// `C_d` at the pose of `m`.
fn desired_compliance(m: &KinetostaticMatrices, desired: DesiredCompliance) -> Matrix6<f64> {
    match desired {
        DesiredCompliance::Scale(scale) => m.compliance * scale,
        DesiredCompliance::Matrix(rows) => Matrix6::from_fn(|r, c| rows[r][c]),
    }
}

/// The gain of `teleop`'s `[teleop.stiffness]` at the robot's home pose (legs at zero,
/// no load), for the start-up check; `Ok(None)` without the section, `Err` with the
/// refusal or what kept the model from being set up.
pub fn design_at_home(
    params: &RobotParams,
    teleop: &TeleopSettings,
) -> Result<Option<Result<StiffnessGain, StiffnessRefusal>>, IkSetupError> {
    let robot = Robot::new(params.clone())?;
    let Some(mut designer) = StiffnessDesigner::for_session(&robot, teleop)? else {
        return Ok(None);
    };
    let home = forward_home(&robot)?;
    let mut cold = Solver::new(robot, Formulation::InverseGW, benchmark_options());
    let (state, _) = cold_inverse(&mut cold, home)?;
    Ok(Some(designer.design(&state, &home)))
}

/// The start-up check: a `[teleop.stiffness]` whose gain is refused at home is a
/// configuration error at the key of its desired compliance in `config`.
pub fn check_at_home(
    config: &Path,
    params: &RobotParams,
    teleop: &TeleopSettings,
) -> Result<(), String> {
    let Some(stiffness) = teleop.stiffness else {
        return Ok(());
    };
    let designed = design_at_home(params, teleop).map_err(|e| e.to_string())?;
    match designed {
        Some(Ok(gain)) => {
            tracing::info!(
                alpha = gain.alpha,
                loop_radius = gain.loop_radius,
                "stiffness mode: the gain at home settles"
            );
            Ok(())
        }
        Some(Err(why)) => {
            // A fixed damping is what a refused loop has to change first.
            let key = match stiffness.damping {
                Damping::Alpha(_) => "damping",
                Damping::Word(_) => stiffness.compliance_key(),
            };
            let key = format!("teleop.stiffness.{key}");
            let message = format!("at the home pose, {why}");
            let located = match pcr_config::read_text(config) {
                Ok(text) => pcr_config::error::locate(
                    config,
                    &text,
                    pcr_config::KeyError::new(&key, message),
                )
                .to_string(),
                Err(e) => format!("{}: key `{key}`: {message} ({e})", config.display()),
            };
            Err(located)
        }
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcr_teleop::sensing::LoadCellSource;

    /// The shipped gripper session with load cells and the mode at `scale`.
    fn gripper_with(scale: f64) -> (RobotParams, TeleopSettings) {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
        let (config, session) = pcr_config::load_session(path).unwrap();
        let mut teleop = session.teleop;
        teleop.sensing.source = LoadCellSource::Board;
        teleop.stiffness = Some(StiffnessSettings {
            compliance_scale: Some(scale),
            compliance_matrix_si: None,
            damping: Damping::default(),
            max_offset_mm: 1.0,
            max_offset_rate_mm_s: 0.5,
            start_on: false,
        });
        (config.robot.params, teleop)
    }

    #[test]
    fn the_gain_at_home_settles_and_gives_the_desired_compliance() {
        let (params, teleop) = gripper_with(3.0);
        let gain = design_at_home(&params, &teleop).unwrap().unwrap().unwrap();
        // The plain law, slowed by the 2 Hz filter's poles (docs/analysis.md: 0.71-0.74
        // on sensing-145 for 3C-8C).
        assert_eq!(gain.alpha, 1.0);
        assert!(
            gain.loop_radius > 0.5 && gain.loop_radius < 0.9,
            "{}",
            gain.loop_radius
        );
        // Eq. 5.10 with the gain's inverse gives 3C back at home.
        let robot = Robot::new(params).unwrap();
        let home = forward_home(&robot).unwrap();
        let mut cold = Solver::new(robot.clone(), Formulation::InverseGW, benchmark_options());
        let (state, _) = cold_inverse(&mut cold, home).unwrap();
        let m = MatrixWorkspace::new(robot).compute(&state).unwrap();
        let k_p_inv = DMatrix::from_fn(LEGS, LEGS, |r, c| gain.k_p_inv_m_per_n[r][c]);
        let k_p = k_p_inv.try_inverse().unwrap();
        let c_d = pcr_analysis::stiffness::closed_loop_compliance(&m, &k_p).unwrap();
        let relative = (c_d - m.compliance * 3.0).norm() / (m.compliance * 3.0).norm();
        assert!(relative < 1e-6, "{relative}");
        for (q, leg) in gain.q_d_m.iter().zip(&state.legs) {
            assert!(
                (q - leg.q_m).abs() < 1e-6,
                "q_d is the zero-load inverse at home"
            );
        }
    }

    #[test]
    fn a_gain_whose_loop_would_not_settle_is_refused_at_start_up_at_its_key() {
        let dir = std::env::temp_dir().join(format!("pcrd-stiffness-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("slow.toml");
        let base = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml"),
        )
        .unwrap();
        let text = format!(
            "{base}\n[teleop.sensing]\nsource = \"board\"\n\n[teleop.stiffness]\n\
             compliance_scale = 3.0\ndamping = 0.02\n"
        );
        std::fs::write(&path, &text).unwrap();
        let (params, mut teleop) = gripper_with(3.0);
        // alpha = 0.02 leaves 98 % of the error each tick: radius 0.98, slower than the
        // 0.95 allowed.
        if let Some(s) = teleop.stiffness.as_mut() {
            s.damping = Damping::Alpha(0.02);
        }
        let error = check_at_home(&path, &params, &teleop).unwrap_err();
        let line = text.lines().position(|l| l == "damping = 0.02").unwrap() + 1;
        // The column of the value.
        let at = format!(
            "{}:{line}:11: key `teleop.stiffness.damping`",
            path.display()
        );
        assert!(error.starts_with(&at), "{error}");
        assert!(
            error.contains("would not settle: spectral radius 0.98"),
            "{error}"
        );
        // With "auto" the same compliance passes.
        teleop.stiffness = gripper_with(3.0).1.stiffness;
        assert_eq!(check_at_home(&path, &params, &teleop), Ok(()));
    }
}
