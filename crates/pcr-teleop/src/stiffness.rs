//! Passive stiffness mode (seed Sec. 5.2), the parts without a model: the
//! `[teleop.stiffness]` settings, the gain the daemon designs for them, and the outer
//! loop that moves the leg setpoints with the sensed leg forces.
//!
//! The control law is eq. 5.5, `tau = tau_d - K_p (q - q_d)`, solved for the legs since
//! the L12s take positions: `q_law = q_d - K_p^-1 (tau - tau_d)`, with `q_d`, `tau_d` the
//! inverse solution of the commanded pose at zero load and `K_p` from eq. 5.11 for the
//! desired compliance `C_d` (pcr-analysis `gain_for_compliance`). Where the plain law
//! would not converge the damped form of eq. 5.12 blends it with the last setpoints:
//! `q = alpha q_law + (1 - alpha) q_old`. The gain, `q_d` and `tau_d` need the Cosserat
//! model: the daemon designs them on its IK thread ([`StiffnessGain`], asked for by
//! [`crate::search::Job::Stiffness`]) when the mode is switched on, and refuses a gain
//! whose loop (the forward model at the tick rate, with the force filter's lag) would
//! diverge. Each tick [`StiffnessLoop::next_legs`] takes the filtered, zeroed leg forces
//! and gives the next setpoints, clamped per leg to `max_offset_mm` from `q_d` and to
//! `max_offset_rate_mm_s`; the core gates them as it gates every step.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::ik::LEGS;
use crate::settings_error::{check_range, SettingsError};

/// Smallest compliance scale: the controller is passive, it only makes the robot softer
/// (seed Sec. 5.2), and a scale near 1 asks for a gain near infinity (`C_d - C` singular).
pub const COMPLIANCE_SCALE_MIN: f64 = 1.05;

/// Largest compliance scale: the seed's simulations went to `C_d = 8C`.
pub const COMPLIANCE_SCALE_MAX: f64 = 10.0;

/// Largest offset of a leg from `q_d` a configuration may allow, mm: a few tracking
/// limits, well inside an L12's stroke.
pub const OFFSET_MAX_MM: f64 = 5.0;

/// Largest spectral radius of the loop a gain may have, below the 1 at which it
/// diverges: at 0.95 an error decays to 5 % in about 60 ticks (2.4 s at 25 Hz), slower
/// than an operator would call compliant.
pub const LOOP_RADIUS_MAX: f64 = 0.95;

/// The damping of eq. 5.12 (`[teleop.stiffness] damping`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Damping {
    /// A fixed `alpha` in (0, 1]; 1 is the plain law of eq. 5.5.
    Alpha(f64),
    /// `"auto"`: the plain law where it converges, else the `alpha` with the fastest
    /// loop (pcr-analysis `damping_for_filtered`).
    Word(DampingWord),
}

/// The word a damping may be instead of a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DampingWord {
    /// Chosen for the gain at the pose.
    Auto,
}

impl Default for Damping {
    fn default() -> Self {
        Self::Word(DampingWord::Auto)
    }
}

/// The `[teleop.stiffness]` section: the desired compliance, the damping and the
/// mode's own limits. Present, the mode exists (off until switched on, unless
/// `start_on`); it needs `[teleop.sensing]` with a source.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessSettings {
    /// The desired compliance as a multiple of the robot's own at the pose,
    /// `C_d = compliance_scale C`, in [[`COMPLIANCE_SCALE_MIN`],
    /// [`COMPLIANCE_SCALE_MAX`]]. One of this and `compliance_matrix_si` is required.
    #[serde(default)]
    pub compliance_scale: Option<f64>,
    /// The desired compliance as a 6x6 matrix, rows, in SI (m/N, m/(N m), rad/N,
    /// rad/(N m)) and in the model's convention for `C` (pcr-model
    /// `KinetostaticMatrices::compliance`: the end effector's body twist per unit
    /// base-frame wrench `[F; M]`).
    #[serde(default)]
    pub compliance_matrix_si: Option<[[f64; 6]; 6]>,
    /// The damping `alpha` of eq. 5.12, or `"auto"` (default).
    #[serde(default)]
    pub damping: Damping,
    /// Farthest a leg setpoint may be from `q_d`, mm. Default 1.
    #[serde(default = "default_max_offset_mm")]
    pub max_offset_mm: f64,
    /// Fastest a leg setpoint may move under the loop, mm/s; at most the legs' speed
    /// limit (`[teleop.actuators]`). Default 0.5.
    #[serde(default = "default_max_offset_rate_mm_s")]
    pub max_offset_rate_mm_s: f64,
    /// Switch the mode on at the first rest after start-up (else the operator switches
    /// it). Default false.
    #[serde(default)]
    pub start_on: bool,
}

fn default_max_offset_mm() -> f64 {
    1.0
}
fn default_max_offset_rate_mm_s() -> f64 {
    0.5
}

/// The desired compliance, as the model takes it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // made once per gain design, never stored
pub enum DesiredCompliance {
    /// `C_d = s C` at the pose.
    Scale(f64),
    /// `C_d` itself, SI.
    Matrix([[f64; 6]; 6]),
}

impl StiffnessSettings {
    /// Checks every value; `leg_speed_mm_s` is the legs' speed limit, which the loop's
    /// rate may not exceed.
    pub fn validate(&self, leg_speed_mm_s: f64) -> Result<(), SettingsError> {
        match (self.compliance_scale, &self.compliance_matrix_si) {
            (None, None) => {
                // Named at the section itself (a key left out has no line).
                return Err(SettingsError::new(
                    "",
                    "the stiffness mode needs a desired compliance: \
                              `compliance_scale` (a multiple of the robot's own) or \
                              `compliance_matrix_si`"
                        .into(),
                ));
            }
            (Some(_), Some(_)) => {
                return Err(SettingsError::new(
                    "compliance_matrix_si",
                    "give `compliance_scale` or `compliance_matrix_si`, not both".into(),
                ))
            }
            (Some(scale), None) => check_range(
                "compliance_scale",
                scale,
                COMPLIANCE_SCALE_MIN,
                COMPLIANCE_SCALE_MAX,
                &format!(
                    "a scale in [{COMPLIANCE_SCALE_MIN}, {COMPLIANCE_SCALE_MAX}] (the mode \
                     only makes the robot softer)"
                ),
            )?,
            (None, Some(matrix)) => {
                if !matrix.iter().flatten().all(|v| v.is_finite()) {
                    return Err(SettingsError::new(
                        "compliance_matrix_si",
                        "every entry must be a finite number".into(),
                    ));
                }
            }
        }
        if let Damping::Alpha(alpha) = self.damping {
            if !(alpha.is_finite() && alpha > 0.0 && alpha <= 1.0) {
                return Err(SettingsError::new(
                    "damping",
                    format!("{alpha} is not an alpha in (0, 1] or \"auto\""),
                ));
            }
        }
        check_range(
            "max_offset_mm",
            self.max_offset_mm,
            0.01,
            OFFSET_MAX_MM,
            &format!("an offset in [0.01, {OFFSET_MAX_MM}] mm"),
        )?;
        check_range(
            "max_offset_rate_mm_s",
            self.max_offset_rate_mm_s,
            0.01,
            leg_speed_mm_s,
            &format!("a rate in [0.01, {leg_speed_mm_s}] mm/s (the legs' speed limit)"),
        )
    }

    /// The desired compliance (validated settings have one).
    pub fn desired(&self) -> DesiredCompliance {
        match (self.compliance_scale, self.compliance_matrix_si) {
            (_, Some(matrix)) => DesiredCompliance::Matrix(matrix),
            (scale, None) => DesiredCompliance::Scale(scale.unwrap_or(f64::NAN)),
        }
    }

    /// The key the desired compliance is written at (for an error about the gain).
    pub fn compliance_key(&self) -> &'static str {
        match self.compliance_matrix_si {
            Some(_) => "compliance_matrix_si",
            None => "compliance_scale",
        }
    }
}

/// The gain the daemon designed at a commanded pose: what the loop needs each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessGain {
    /// The commanded pose `g_d` it was designed at.
    pub pose: Isometry3<f64>,
    /// The legs of the zero-load inverse solution there, m.
    pub q_d_m: [f64; LEGS],
    /// Its actuator forces, N.
    pub tau_d_n: [f64; LEGS],
    /// `K_p^-1`, rows, m/N.
    pub k_p_inv_m_per_n: [[f64; LEGS]; LEGS],
    /// The damping `alpha` of eq. 5.12 in use.
    pub alpha: f64,
    /// The spectral radius of the loop with it (below [`LOOP_RADIUS_MAX`]).
    pub loop_radius: f64,
}

/// Why a gain was refused (the mode stays off).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
pub enum StiffnessRefusal {
    /// The solver has no model to design a gain with.
    #[error("no model to design the gain with")]
    NoModel,
    /// The session has no `[teleop.stiffness]`.
    #[error("the session has no [teleop.stiffness]")]
    NotConfigured,
    /// The zero-load inverse solve at the pose did not converge.
    #[error("the zero-load inverse solve at the pose did not converge")]
    InverseFailed,
    /// `J`, `W`, `C_d - C` or the bracket of eq. 5.11 is singular at the pose.
    #[error("eq. 5.11 has no gain here (J, W, C_d - C or K_p singular)")]
    Singular,
    /// The loop with the gain, the damping and the filter would not settle.
    #[error(
        "the loop would not settle: spectral radius {radius:.3} with damping {alpha:.3} \
         (at most {LOOP_RADIUS_MAX}; a softer compliance or \"auto\" damping may do)"
    )]
    Unstable {
        /// The loop's spectral radius (the best damping's with `"auto"`).
        radius: f64,
        /// The damping it was computed with.
        alpha: f64,
    },
}

/// One tick of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopStep {
    /// The leg setpoints, m.
    pub legs_m: [f64; LEGS],
    /// Whether a leg was cut to its offset limit or its rate.
    pub clamped: bool,
}

/// The outer loop of the stiffness mode: the next leg setpoints from the last ones and
/// the sensed leg forces (sans-IO: the gain comes from the daemon's model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessLoop {
    /// Farthest a setpoint may be from `q_d`, m.
    max_offset_m: f64,
    /// Farthest a setpoint may move in one tick, m.
    max_step_m: f64,
}

impl StiffnessLoop {
    /// The loop of `settings` at `tick_hz`.
    pub fn new(settings: &StiffnessSettings, tick_hz: f64) -> Self {
        Self {
            max_offset_m: settings.max_offset_mm * 1e-3,
            max_step_m: settings.max_offset_rate_mm_s * 1e-3 / tick_hz,
        }
    }

    /// The setpoints after `commanded_m` (the last sent) with the leg forces `tau_n`
    /// (filtered, zeroed): eq. 5.12 solved for the legs, each leg then cut to
    /// `q_d +- max_offset` and to a tick's rate from `commanded_m`. A force that is not
    /// finite holds the legs.
    pub fn next_legs(
        &self,
        gain: &StiffnessGain,
        commanded_m: &[f64; LEGS],
        tau_n: &[f64; LEGS],
    ) -> LoopStep {
        if !tau_n.iter().all(|t| t.is_finite()) {
            return LoopStep {
                legs_m: *commanded_m,
                clamped: false,
            };
        }
        let error_n: [f64; LEGS] = std::array::from_fn(|i| tau_n[i] - gain.tau_d_n[i]);
        let mut clamped = false;
        let legs_m = std::array::from_fn(|i| {
            let correction: f64 = gain.k_p_inv_m_per_n[i]
                .iter()
                .zip(&error_n)
                .map(|(k, e)| k * e)
                .sum();
            let law = gain.q_d_m[i] - correction;
            let blended = gain.alpha * law + (1.0 - gain.alpha) * commanded_m[i];
            let (q, cut) = clamp_leg(blended, gain.q_d_m[i], self.max_offset_m);
            let (q, slowed) = clamp_leg(q, commanded_m[i], self.max_step_m);
            clamped |= cut || slowed;
            q
        });
        LoopStep { legs_m, clamped }
    }
}

/// `value` within `centre +- half_width`, and whether it had to be moved.
fn clamp_leg(value: f64, centre: f64, half_width: f64) -> (f64, bool) {
    let clamped = value.clamp(centre - half_width, centre + half_width);
    (clamped, clamped != value)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn settings() -> StiffnessSettings {
        StiffnessSettings {
            compliance_scale: Some(3.0),
            compliance_matrix_si: None,
            damping: Damping::default(),
            max_offset_mm: 1.0,
            max_offset_rate_mm_s: 0.5,
            start_on: false,
        }
    }

    /// A linear robot about `q_d` (eq. 4.1 at zero load there): `tau - tau_d = K dq +
    /// W w`, `dx = J dq + C w`, coupled so no matrix is diagonal.
    struct Plant {
        j: DMatrix<f64>,
        k: DMatrix<f64>,
        w: DMatrix<f64>,
        c: DMatrix<f64>,
    }

    impl Plant {
        fn new() -> Self {
            let coupled = |d: f64, off: f64| {
                DMatrix::from_fn(6, 6, |r, c| {
                    if r == c {
                        d
                    } else {
                        off / (1.0 + (r + c) as f64)
                    }
                })
            };
            Self {
                j: coupled(0.8, 0.05),
                k: coupled(30.0, 0.5),
                w: coupled(-0.3, 0.02),
                c: coupled(1e-3, 5e-5),
            }
        }

        /// `K_p` of eq. 5.11 (sign as pcr-analysis has it) for `C_d`.
        fn gain(&self, c_d: &DMatrix<f64>) -> DMatrix<f64> {
            let j_inv = self.j.clone().try_inverse().unwrap();
            let w_inv = self.w.clone().try_inverse().unwrap();
            let bracket = j_inv * (c_d - &self.c) * w_inv;
            -bracket.try_inverse().unwrap() - &self.k
        }

        fn stiffness_gain(&self, c_d: &DMatrix<f64>, alpha: f64) -> StiffnessGain {
            let inv = self.gain(c_d).try_inverse().unwrap();
            StiffnessGain {
                pose: Isometry3::identity(),
                q_d_m: [0.01; LEGS],
                tau_d_n: [2.0; LEGS],
                k_p_inv_m_per_n: std::array::from_fn(|r| std::array::from_fn(|c| inv[(r, c)])),
                alpha,
                loop_radius: 0.0,
            }
        }

        /// The forces at legs `q` under wrench `w` (plant about `q_d` = 0.01).
        fn tau(&self, q: &[f64; LEGS], w: &DVector<f64>) -> [f64; LEGS] {
            let dq = DVector::from_iterator(6, q.iter().map(|v| v - 0.01));
            let t = &self.k * dq + &self.w * w;
            std::array::from_fn(|i| 2.0 + t[i])
        }

        fn displacement(&self, q: &[f64; LEGS], w: &DVector<f64>) -> DVector<f64> {
            let dq = DVector::from_iterator(6, q.iter().map(|v| v - 0.01));
            &self.j * dq + &self.c * w
        }
    }

    /// Runs the loop `ticks` times on the plant with a wide-open limit; the legs each tick.
    fn run(
        plant: &Plant,
        gain: &StiffnessGain,
        w: &DVector<f64>,
        ticks: usize,
    ) -> Vec<[f64; LEGS]> {
        let lp = StiffnessLoop {
            max_offset_m: 1.0,
            max_step_m: 1.0,
        };
        let mut q = gain.q_d_m;
        let mut trace = Vec::new();
        for _ in 0..ticks {
            q = lp.next_legs(gain, &q, &plant.tau(&q, w)).legs_m;
            trace.push(q);
        }
        trace
    }

    #[test]
    fn the_loop_settles_at_the_desired_compliance_on_a_linear_plant() {
        let plant = Plant::new();
        let c_d = &plant.c * 3.0;
        let gain = plant.stiffness_gain(&c_d, 1.0);
        let w = DVector::from_vec(vec![0.0, 0.0, -2.94, 0.0, 0.0, 0.0]);
        let trace = run(&plant, &gain, &w, 200);
        let last = trace.last().copied().unwrap_or([f64::NAN; LEGS]);
        let reached = plant.displacement(&last, &w);
        let wanted = &c_d * &w;
        assert!(
            (&reached - &wanted).norm() < 1e-9 * wanted.norm().max(1.0),
            "{reached} vs {wanted}"
        );
        // 3C: three times the passive displacement (the legs at q_d).
        let passive = plant.displacement(&gain.q_d_m, &w);
        assert!(
            (reached[2] / passive[2] - 3.0).abs() < 1e-6,
            "{} {}",
            reached[2],
            passive[2]
        );
    }

    #[test]
    fn damping_makes_a_diverging_loop_settle() {
        let plant = Plant::new();
        // Scalar view (the coupling aside): K_p = -k - j w / (c_d - c) = -30 + 240 / 6
        // = 10 for C_d = 7C, so g = k / K_p = 3 and each tick multiplies the error by
        // 1 - alpha (1 + g): -3 for the plain law, 0 with alpha = 0.25.
        let c_d = &plant.c * 7.0;
        let w = DVector::from_vec(vec![0.0, 0.0, -1.0, 0.0, 0.0, 0.0]);
        let plain = run(&plant, &plant.stiffness_gain(&c_d, 1.0), &w, 60);
        let growth = |t: &[[f64; LEGS]]| (t[t.len() - 1][2] - t[t.len() - 2][2]).abs();
        assert!(
            growth(&plain) > 1e-3,
            "the plain law diverges: {}",
            growth(&plain)
        );
        let damped = run(&plant, &plant.stiffness_gain(&c_d, 0.25), &w, 400);
        assert!(growth(&damped) < 1e-12, "{}", growth(&damped));
        let reached = plant.displacement(&damped[damped.len() - 1], &w);
        let wanted = &c_d * &w;
        assert!((&reached - &wanted).norm() < 1e-9, "{reached} vs {wanted}");
    }

    #[test]
    fn each_leg_is_cut_to_its_offset_and_its_rate() {
        let plant = Plant::new();
        let gain = plant.stiffness_gain(&(&plant.c * 3.0), 1.0);
        let lp = StiffnessLoop::new(&settings(), 25.0); // 1 mm, 20 um a tick
        let w = DVector::from_vec(vec![0.0, 0.0, -50.0, 0.0, 0.0, 0.0]);
        let mut q = gain.q_d_m;
        let first = lp.next_legs(&gain, &q, &plant.tau(&q, &w));
        assert!(first.clamped);
        for (next, old) in first.legs_m.iter().zip(&q) {
            assert!((next - old).abs() <= 20e-6 + 1e-15, "{next} {old}");
        }
        let mut any_at_limit = false;
        for _ in 0..500 {
            q = lp.next_legs(&gain, &q, &plant.tau(&q, &w)).legs_m;
            for (qi, qd) in q.iter().zip(&gain.q_d_m) {
                assert!((qi - qd).abs() <= 1e-3 + 1e-15, "{qi}");
                any_at_limit |= (qi - qd).abs() > 1e-3 - 1e-12;
            }
        }
        assert!(any_at_limit, "a 50 N load drives a leg to its limit");
    }

    #[test]
    fn a_force_that_is_not_finite_holds_the_legs() {
        let plant = Plant::new();
        let gain = plant.stiffness_gain(&(&plant.c * 3.0), 1.0);
        let lp = StiffnessLoop::new(&settings(), 25.0);
        let q = [0.0105; LEGS];
        let mut tau = [2.0; LEGS];
        tau[3] = f64::NAN;
        assert_eq!(
            lp.next_legs(&gain, &q, &tau),
            LoopStep {
                legs_m: q,
                clamped: false
            }
        );
    }

    #[test]
    fn settings_name_the_key_that_is_wrong() {
        let ok = settings();
        assert_eq!(ok.validate(1.0), Ok(()));
        let key = |s: StiffnessSettings| s.validate(1.0).unwrap_err().key;
        assert_eq!(
            key(StiffnessSettings {
                compliance_scale: None,
                ..ok
            }),
            ""
        );
        assert_eq!(
            key(StiffnessSettings {
                compliance_scale: Some(1.0),
                ..ok
            }),
            "compliance_scale"
        );
        assert_eq!(
            key(StiffnessSettings {
                compliance_scale: Some(f64::NAN),
                ..ok
            }),
            "compliance_scale"
        );
        let matrix = Some([[0.0; 6]; 6]);
        assert_eq!(
            key(StiffnessSettings {
                compliance_matrix_si: matrix,
                ..ok
            }),
            "compliance_matrix_si"
        );
        let mut bad = [[1e-3; 6]; 6];
        bad[2][4] = f64::INFINITY;
        let only_matrix = StiffnessSettings {
            compliance_scale: None,
            compliance_matrix_si: Some(bad),
            ..ok
        };
        assert_eq!(key(only_matrix), "compliance_matrix_si");
        assert_eq!(
            key(StiffnessSettings {
                damping: Damping::Alpha(0.0),
                ..ok
            }),
            "damping"
        );
        assert_eq!(
            key(StiffnessSettings {
                damping: Damping::Alpha(1.5),
                ..ok
            }),
            "damping"
        );
        assert_eq!(
            key(StiffnessSettings {
                max_offset_mm: 6.0,
                ..ok
            }),
            "max_offset_mm"
        );
        assert_eq!(
            key(StiffnessSettings {
                max_offset_mm: f64::INFINITY,
                ..ok
            }),
            "max_offset_mm"
        );
        // Faster than the legs may go.
        assert_eq!(
            key(StiffnessSettings {
                max_offset_rate_mm_s: 1.5,
                ..ok
            }),
            "max_offset_rate_mm_s"
        );
        assert_eq!(ok.compliance_key(), "compliance_scale");
        assert_eq!(ok.desired(), DesiredCompliance::Scale(3.0));
    }
}
