//! Load cells that read what the kinetostatics model says the rods carry.
//!
//! The force-sensing robot of seed Sec. 5.1 has a load cell between each leg actuator and
//! its rod, measuring the rod's axial force at its base. The emulated board computes that
//! reading with the project's one solver: for the legs' current positions and an applied
//! tip wrench it solves the forward problem `F_qw` (warm-started from the previous sample)
//! and reports each leg's actuator force `tau_i = -n_iz(0)`. A positive force is a rod in
//! compression, pushing back against the actuator's extension, which is the sign the
//! plant's load input takes.
//!
//! [`ImperfectLoadCells`] puts a real load cell's errors on any such reading: white noise,
//! a drifting zero, and the repeatability error the seed measured (Sec. 5.1.2: returning
//! to the nominal configuration after eight other ones read 0.15 N from the mean on
//! average).

use std::sync::{Arc, Mutex};

use nalgebra::{Isometry3, Vector6};
use pcr_model::{Formulation, ParamError, Robot, RobotParams, RobotState, Solver, SolverOptions};
use rand::{RngExt, SeedableRng};
use rand_xorshift::XorShiftRng;

use crate::board::LoadCells;

/// A standard normal draw from `rng` (Box-Muller): the noise of every emulated sensor.
pub(crate) fn standard_normal(rng: &mut XorShiftRng) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>(); // (0, 1]: ln is finite
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

/// Load cells on the first `n` actuators (the legs) of a robot, in leg order.
#[derive(Debug)]
pub struct KinetostaticLoadCells {
    solver: Solver,
    state: RobotState,
    /// Actuator position (from the retracted end) at which each leg's `q` is zero, m.
    home_m: Vec<f64>,
}

impl KinetostaticLoadCells {
    /// Load cells for the robot `params` carrying `tip_wrench` (`[F; M]` in N and N*m,
    /// global frame, at the end-effector centroid). Home of each leg is where its stroke
    /// puts `q = 0` (`-stroke.min_m` from the retracted end).
    pub fn new(params: RobotParams, tip_wrench: Vector6<f64>) -> Result<Self, ParamError> {
        let home_m = params.legs.iter().map(|leg| -leg.stroke.min_m).collect();
        let robot = Robot::new(params)?;
        let home_pose = Isometry3::translation(0.0, 0.0, robot.params().nominal_length_m);
        let mut state = robot.straight_guess(home_pose, &[]);
        state.wrench = tip_wrench;
        let solver = Solver::new(robot, Formulation::ForwardQW, SolverOptions::default());
        Ok(Self {
            solver,
            state,
            home_m,
        })
    }

    /// Hangs `tip_wrench` (same frame and units as [`KinetostaticLoadCells::new`]) on the
    /// robot from the next reading on: a weight hung or taken off mid-session. A large
    /// change may need a few readings in between (the forward solve is warm-started).
    pub fn set_tip_wrench(&mut self, tip_wrench: Vector6<f64>) {
        self.state.wrench = tip_wrench;
    }
}

impl LoadCells for KinetostaticLoadCells {
    /// Leg forces for actuator `positions_m`; `None` for the cable actuators, and for every
    /// leg when the model does not converge at these positions (a load cell with no
    /// reading, rather than a made-up one).
    fn forces_n(&mut self, positions_m: &[f64]) -> Vec<Option<f64>> {
        let legs = self.home_m.len();
        let mut forces = vec![None; positions_m.len()];
        if positions_m.len() < legs {
            return forces;
        }
        for ((leg, position), home) in self
            .state
            .legs
            .iter_mut()
            .zip(positions_m)
            .zip(&self.home_m)
        {
            leg.q_m = position - home;
        }
        if self.solver.solve(&mut self.state).is_ok() {
            for (force, leg) in forces.iter_mut().zip(&self.state.legs) {
                *force = Some(leg.tau_n);
            }
        }
        forces
    }
}

/// A hand on the emulated robot: hangs a tip wrench (`[F; M]`, N and N m, global frame)
/// on a [`ScheduledWrench`] from its next reading on, ramped like a scheduled change,
/// from whatever thread holds it (`pcrd --emulate`'s scripted loads).
#[derive(Debug, Clone, Default)]
pub struct WrenchHandle(Arc<Mutex<Option<Vector6<f64>>>>);

impl WrenchHandle {
    /// Hangs `wrench` from the next reading on (the newest of several hung between two
    /// readings wins).
    pub fn hang(&self, wrench: Vector6<f64>) {
        *self.0.lock().unwrap_or_else(|p| p.into_inner()) = Some(wrench);
    }

    fn take(&self) -> Option<Vector6<f64>> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

/// How long a scheduled change of the tip wrench takes, s: a weight is hung by hand, and
/// the forward solve of each reading follows a ramp warm where a jump of newtons would
/// send it into a long continuation (the board's loop would miss its telemetry).
pub const WRENCH_RAMP_S: f64 = 0.2;

/// Load cells whose tip wrench changes at given times: a weight hung and taken off
/// mid-session (`pcr emulate --tip-wrench-at`), each change a linear ramp of
/// `WRENCH_RAMP_S` from the wrench before it. Time is counted in readings, one every
/// `period_s`, as the emulated board takes them.
#[derive(Debug)]
pub struct ScheduledWrench {
    cells: KinetostaticLoadCells,
    /// `(reading index, wrench)` in time order: from that reading on, ramping to that
    /// wrench.
    changes: Vec<(u64, Vector6<f64>)>,
    /// Readings per ramp (at least one).
    ramp: u64,
    /// The wrench before the change in progress, and that change's index.
    ramp_from: (Vector6<f64>, usize),
    applied: Vector6<f64>,
    readings: u64,
    handle: WrenchHandle,
}

impl ScheduledWrench {
    /// `cells` whose wrench becomes `wrench` at each `(at_s, wrench)` of `changes`
    /// (any order), read every `period_s`.
    pub fn new(
        cells: KinetostaticLoadCells,
        changes: &[(f64, Vector6<f64>)],
        period_s: f64,
    ) -> Self {
        let mut changes: Vec<(u64, Vector6<f64>)> = changes
            .iter()
            // A hair under: 0.07 s / 0.01 s is 7.000000000000001, still reading 7.
            .map(|(at_s, wrench)| ((at_s / period_s - 1e-9).ceil().max(0.0) as u64, *wrench))
            .collect();
        changes.sort_by_key(|(at, _)| *at);
        let initial = cells.state.wrench;
        Self {
            cells,
            changes,
            ramp: ((WRENCH_RAMP_S / period_s).round() as u64).max(1),
            ramp_from: (initial, usize::MAX),
            applied: initial,
            readings: 0,
            handle: WrenchHandle::default(),
        }
    }

    /// A handle that hangs wrenches on these cells at run time.
    pub fn handle(&self) -> WrenchHandle {
        self.handle.clone()
    }

    /// The wrench of the current reading: the last change that started, ramped.
    fn wrench_now(&mut self) -> Vector6<f64> {
        let Some(index) = self
            .changes
            .iter()
            .rposition(|(at, _)| *at <= self.readings)
        else {
            return self.applied;
        };
        if self.ramp_from.1 != index {
            self.ramp_from = (self.applied, index);
        }
        let (start, target) = self.changes[index];
        // The change's first reading still has the wrench before it; the ramp's last
        // (`ramp` readings later) has the new one.
        let done = ((self.readings - start) as f64 / self.ramp as f64).min(1.0);
        self.ramp_from.0 + (target - self.ramp_from.0) * done
    }
}

impl LoadCells for ScheduledWrench {
    fn forces_n(&mut self, positions_m: &[f64]) -> Vec<Option<f64>> {
        if let Some(hung) = self.handle.take() {
            // After every scheduled change that started: it is the newest.
            let at = self.changes.partition_point(|(at, _)| *at <= self.readings);
            self.changes.insert(at, (self.readings, hung));
        }
        let wrench = self.wrench_now();
        if wrench != self.applied {
            self.cells.set_tip_wrench(wrench);
            self.applied = wrench;
        }
        self.readings += 1;
        self.cells.forces_n(positions_m)
    }
}

/// A load cell's errors, each a 95 % figure in newtons (as the seed states its sensors').
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorErrors {
    /// White noise on every reading: its 95 % range (three standard deviations), N.
    pub noise_n: f64,
    /// Each cell's zero drifts at a rate drawn once in `-drift..=drift`, N per minute.
    pub drift_n_per_min: f64,
    /// Repeatability: a fresh offset each time the rod has moved `REVISIT_M` from where
    /// the last one was drawn, of this mean absolute value, N.
    pub repeatability_n: f64,
}

impl SensorErrors {
    /// A perfect load cell.
    pub const NONE: SensorErrors = SensorErrors {
        noise_n: 0.0,
        drift_n_per_min: 0.0,
        repeatability_n: 0.0,
    };

    /// The seed's figures: 0.1 N of noise (the range its Sec. 5.1 takes for `tau`), 0.15 N
    /// of repeatability (Sec. 5.1.2), no drift (its readings were zeroed before each set).
    pub const SEED: SensorErrors = SensorErrors {
        noise_n: 0.1,
        drift_n_per_min: 0.0,
        repeatability_n: 0.15,
    };

    /// Each figure finite and not negative, or the name of the one that is not.
    pub fn validate(&self) -> Result<(), &'static str> {
        let figures = [
            ("noise", self.noise_n),
            ("drift", self.drift_n_per_min),
            ("repeatability", self.repeatability_n),
        ];
        match figures.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            Some((name, _)) => Err(name),
            None => Ok(()),
        }
    }
}

/// How far a rod moves before its load cell reads a fresh repeatability offset, m: a
/// configuration revisited after a move of the actuators reads differently.
pub const REVISIT_M: f64 = 1e-4;

/// Load cells `C` read with [`SensorErrors`], seeded so a run replays.
#[derive(Debug)]
pub struct ImperfectLoadCells<C> {
    cells: C,
    errors: SensorErrors,
    rng: XorShiftRng,
    /// Samples taken, and the time between them, s.
    samples: u64,
    period_s: f64,
    /// Per cell: drift rate (N/s), repeatability offset (N), where it was drawn (m).
    drift_n_per_s: Vec<f64>,
    offset_n: Vec<f64>,
    drawn_at_m: Vec<Option<f64>>,
}

impl<C: LoadCells> ImperfectLoadCells<C> {
    /// `cells` read every `period_s` with `errors`, the randomness from `seed`.
    pub fn new(cells: C, errors: SensorErrors, period_s: f64, seed: u64) -> Self {
        Self {
            cells,
            errors,
            rng: XorShiftRng::seed_from_u64(seed),
            samples: 0,
            period_s,
            drift_n_per_s: Vec::new(),
            offset_n: Vec::new(),
            drawn_at_m: Vec::new(),
        }
    }

    /// The error-free cells underneath, e.g. to change the load they carry.
    pub fn cells_mut(&mut self) -> &mut C {
        &mut self.cells
    }

    /// A standard normal draw.
    fn gaussian(&mut self) -> f64 {
        standard_normal(&mut self.rng)
    }

    /// Draws the per-cell drift rates the first time `n` cells are read.
    fn grow_to(&mut self, n: usize) {
        while self.drift_n_per_s.len() < n {
            let rate = (2.0 * self.rng.random::<f64>() - 1.0) * self.errors.drift_n_per_min / 60.0;
            self.drift_n_per_s.push(rate);
            self.offset_n.push(0.0);
            self.drawn_at_m.push(None);
        }
    }

    /// Cell `i`'s repeatability offset at rod position `position_m`, redrawn after a move.
    fn offset(&mut self, i: usize, position_m: f64) -> f64 {
        let moved = self.drawn_at_m[i].is_none_or(|at| (position_m - at).abs() >= REVISIT_M);
        if moved {
            // A normal offset whose mean absolute value is `repeatability_n`.
            let sigma = self.errors.repeatability_n * (std::f64::consts::PI / 2.0).sqrt();
            self.offset_n[i] = sigma * self.gaussian();
            self.drawn_at_m[i] = Some(position_m);
        }
        self.offset_n[i]
    }
}

impl<C: LoadCells> LoadCells for ImperfectLoadCells<C> {
    /// The true forces of `C` plus noise, drift and the repeatability offset; a cell with
    /// no reading stays without one.
    fn forces_n(&mut self, positions_m: &[f64]) -> Vec<Option<f64>> {
        let truth = self.cells.forces_n(positions_m);
        self.grow_to(truth.len());
        let elapsed_s = self.samples as f64 * self.period_s;
        self.samples += 1;
        let noise_sigma = self.errors.noise_n / 3.0;
        (0..truth.len())
            .map(|i| {
                let force = truth[i]?;
                let position = positions_m.get(i).copied().unwrap_or(0.0);
                let offset = self.offset(i, position);
                let noise = noise_sigma * self.gaussian();
                Some(force + offset + self.drift_n_per_s[i] * elapsed_s + noise)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcr_model::{
        BaseConfig, CrossSection, JointKind, LegGeometry, Material, RodParams, ShearSpec,
        StrokeLimits,
    };

    /// A symmetric three-legged robot: under a central vertical load each leg carries a third.
    fn tripod() -> RobotParams {
        let stroke = StrokeLimits {
            min_m: -0.005,
            max_m: 0.005,
        };
        let legs = (0..3)
            .map(|i| {
                let angle = f64::from(i) * 2.0 * std::f64::consts::PI / 3.0;
                LegGeometry::on_circles(0.03, angle, 0.03, angle, stroke)
            })
            .collect();
        RobotParams {
            rod: RodParams {
                material: Material {
                    youngs_modulus_pa: 200e9,
                    shear: ShearSpec::PoissonRatio(0.3),
                },
                section: CrossSection::SolidWire { radius_m: 0.5e-3 },
            },
            legs,
            nominal_length_m: 0.1,
            base: BaseConfig::NoBasePlate,
            proximal_joint: JointKind::Fixed,
            distal_joint: JointKind::Fixed,
            distributed_load: None,
            integration_steps: pcr_model::DEFAULT_INTEGRATION_STEPS,
        }
    }

    #[test]
    fn a_central_load_is_shared_equally_and_cables_read_nothing() {
        let weight_n = 3.0;
        let mut cells =
            KinetostaticLoadCells::new(tripod(), Vector6::new(0.0, 0.0, -weight_n, 0.0, 0.0, 0.0))
                .unwrap();
        let home = [0.005, 0.005, 0.005, 0.025];
        let forces = cells.forces_n(&home);
        assert_eq!(forces[3], None);
        for force in &forces[..3] {
            let force = force.expect("converged at home");
            assert!((force - weight_n / 3.0).abs() < 1e-9, "{force}");
        }
    }

    /// Readings of `errors` on a constant 1 N cell, the rod at `position(k)` for sample k.
    fn readings(errors: SensorErrors, samples: usize, position: impl Fn(usize) -> f64) -> Vec<f64> {
        let truth = |_: &[f64]| vec![Some(1.0), None];
        let mut cells = ImperfectLoadCells::new(truth, errors, 0.01, 7);
        (0..samples)
            .map(|k| {
                let forces = cells.forces_n(&[position(k), 0.0]);
                assert_eq!(forces[1], None, "no cell, no reading");
                forces[0].unwrap_or(f64::NAN)
            })
            .collect()
    }

    fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len() as f64
    }

    #[test]
    fn noise_has_its_stated_range_and_no_bias() {
        let errors = SensorErrors {
            noise_n: 0.3,
            ..SensorErrors::NONE
        };
        let r = readings(errors, 20_000, |_| 0.005);
        let sd = (r.iter().map(|x| (x - 1.0).powi(2)).sum::<f64>() / r.len() as f64).sqrt();
        assert!((sd - 0.1).abs() < 0.005, "3 sd = 0.3 N: sd {sd}");
        assert!((mean(&r) - 1.0).abs() < 0.005, "{}", mean(&r));
        assert_eq!(readings(SensorErrors::NONE, 10, |_| 0.005), vec![1.0; 10]);
    }

    #[test]
    fn a_revisited_configuration_reads_the_repeatability_from_the_mean() {
        let errors = SensorErrors {
            repeatability_n: 0.15,
            ..SensorErrors::NONE
        };
        // 4000 visits of 10 samples: home, then 1 mm away, alternately.
        let r = readings(errors, 80_000, |k| {
            if (k / 10) % 2 == 0 {
                0.005
            } else {
                0.006
            }
        });
        let at_home: Vec<f64> = r
            .chunks(10)
            .step_by(2)
            .map(|visit| {
                assert!(
                    visit.iter().all(|x| *x == visit[0]),
                    "steady within a visit"
                );
                visit[0]
            })
            .collect();
        let m = mean(&at_home);
        let deviation = mean(&at_home.iter().map(|x| (x - m).abs()).collect::<Vec<_>>());
        assert!((deviation - 0.15).abs() < 0.01, "{deviation}");
        // A still rod keeps its offset.
        let still = readings(errors, 50, |_| 0.005);
        assert!(still.iter().all(|x| *x == still[0]));
    }

    #[test]
    fn the_zero_drifts_at_most_at_its_rate() {
        let errors = SensorErrors {
            drift_n_per_min: 0.6,
            ..SensorErrors::NONE
        };
        // 60 s of samples at 100 Hz: at most 0.6 N away, and moving steadily.
        let r = readings(errors, 6001, |_| 0.005);
        let drifted = r[6000] - r[0];
        assert!(drifted.abs() <= 0.6 + 1e-9 && drifted != 0.0, "{drifted}");
        assert!((r[3000] - r[0] - drifted / 2.0).abs() < 1e-9, "linear");
        assert_eq!(
            SensorErrors {
                noise_n: f64::NAN,
                ..SensorErrors::NONE
            }
            .validate(),
            Err("noise")
        );
        assert_eq!(SensorErrors::SEED.validate(), Ok(()));
    }

    #[test]
    fn forces_follow_the_legs() {
        let mut cells = KinetostaticLoadCells::new(tripod(), Vector6::zeros()).unwrap();
        let unloaded = cells.forces_n(&[0.005, 0.005, 0.005]);
        assert!(
            unloaded.iter().all(|f| f.is_some_and(|f| f.abs() < 1e-9)),
            "{unloaded:?}"
        );
        // Extending one leg of fixed-fixed rods pushes the platform up and tilts it: that leg
        // is compressed, the others pulled.
        let moved = cells.forces_n(&[0.006, 0.005, 0.005]);
        let f: Vec<f64> = moved.iter().map(|f| f.expect("converged")).collect();
        assert!(f[0] > 0.0 && f[1] < 0.0 && f[2] < 0.0, "{f:?}");
        assert!(
            (f[0] + f[1] + f[2]).abs() < 1e-6,
            "no external load: forces balance, {f:?}"
        );
    }

    #[test]
    fn a_scheduled_weight_is_hung_and_taken_off_at_its_times() {
        let home = [0.005, 0.005, 0.005];
        let cells = KinetostaticLoadCells::new(tripod(), Vector6::zeros()).unwrap();
        let weight = Vector6::new(0.0, 0.0, -2.0, 0.0, 0.0, 0.0);
        // Readings every 0.05 s: each change ramps over four of them.
        let changes = [(1.0, Vector6::zeros()), (0.2, weight)];
        let mut cells = ScheduledWrench::new(cells, &changes, 0.05);
        let totals: Vec<f64> = (0..30)
            .map(|_| {
                let forces = cells.forces_n(&home);
                forces.iter().map(|f| f.expect("converged")).sum()
            })
            .collect();
        for (k, total) in totals.iter().enumerate() {
            let expected = match k {
                0..=4 => 0.0,
                5..=8 => 0.5 * (k - 4) as f64,
                9..=20 => 2.0,
                21..=24 => 2.0 - 0.5 * (k - 20) as f64,
                _ => 0.0,
            };
            assert!(
                (total - expected).abs() < 1e-9,
                "reading {k}: {total} not {expected}"
            );
        }
        // A weight hung by hand ramps in the same way from the next reading on.
        let handle = cells.handle();
        handle.hang(Vector6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0));
        let hung: Vec<f64> = (0..6)
            .map(|_| {
                cells
                    .forces_n(&home)
                    .iter()
                    .map(|f| f.expect("converged"))
                    .sum()
            })
            .collect();
        for (k, total) in hung.iter().enumerate() {
            let expected = (0.25 * k as f64).min(1.0);
            assert!(
                (total - expected).abs() < 1e-9,
                "hung {k}: {total} not {expected}"
            );
        }
    }

    #[test]
    fn a_weight_hung_mid_session_loads_the_cells_and_taken_off_unloads_them() {
        let home = [0.005, 0.005, 0.005];
        let cells = KinetostaticLoadCells::new(tripod(), Vector6::zeros()).unwrap();
        let mut cells = ImperfectLoadCells::new(cells, SensorErrors::NONE, 0.01, 1);
        let total = |cells: &mut ImperfectLoadCells<KinetostaticLoadCells>| -> f64 {
            cells
                .forces_n(&home)
                .iter()
                .map(|f| f.expect("converged"))
                .sum()
        };
        assert!(total(&mut cells).abs() < 1e-9);
        cells
            .cells_mut()
            .set_tip_wrench(Vector6::new(0.0, 0.0, -2.0, 0.0, 0.0, 0.0));
        assert!((total(&mut cells) - 2.0).abs() < 1e-9);
        cells.cells_mut().set_tip_wrench(Vector6::zeros());
        assert!(total(&mut cells).abs() < 1e-9);
    }
}
