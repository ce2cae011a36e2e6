//! Shared test bench: an analytic stand-in for the solver and a plant that follows
//! every setpoint perfectly and stops where it is on BRAKE.
#![allow(dead_code)] // each test binary uses a different part of the bench
#![allow(clippy::expect_used)] // test setup: invalid fixtures should abort the test

use std::time::Duration;

use nalgebra::{Isometry3, Point3, Vector3};
use pcr_teleop::board::{BoardCommand, LinkStatus, Setpoints, Telemetry, CABLES};
use pcr_teleop::gripper::GripperSettings;
use pcr_teleop::ik::{ForwardOutcome, IkOutcome, IkStatus, InverseKinetostatics, LEGS};
use pcr_teleop::input::{JawCommand, Motion, OperatorCommand};
use pcr_teleop::motion::Twist;
use pcr_teleop::sensing::SensedWrench;
use pcr_teleop::teleop::{Teleop, TeleopState, TickInput, TickOutput};
use pcr_teleop::TeleopSettings;

/// Nominal base-to-end-effector length at home, m (seed Sec. 3.8.1).
pub const HOME_HEIGHT_M: f64 = 0.042;
/// Radius of the hole circle, m (10 mm diameter, Sec. 3.8.1).
const HOLE_RADIUS_M: f64 = 0.005;

/// The home pose of the end effector.
pub fn home() -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, HOME_HEIGHT_M)
}

/// The 6-link Stewart-Gough approximation of the PCR (seed eq. 4.7) as the fake
/// solver: `q_i = ‖p + R e_i − b_i‖ − L_i(home)`. Holes as Sec. 3.8.1: pairs 120 deg
/// apart, 24 deg within a pair, the base pattern rotated 60 deg with pairings shifted.
///
/// Its strain is NOT mechanics, only a stand-in shaped like the seed's limits
/// (Sec. 3.8.3: about 12 mm of translation range, 25 deg of tilt, 70 deg of twist):
/// `ε_i = 0.025 · (d_i / 6 mm + tilt / 25 deg)` with `d_i` the horizontal travel of
/// platform hole i from home.
pub struct StewartGough {
    base: [Point3<f64>; LEGS],
    platform: [Point3<f64>; LEGS],
    home_lengths: [f64; LEGS],
    /// Solves so far.
    pub calls: u32,
}

impl StewartGough {
    /// The gripper robot's geometry.
    pub fn new() -> Self {
        let hole = |deg: f64| {
            let a = deg.to_radians();
            Point3::new(HOLE_RADIUS_M * a.cos(), HOLE_RADIUS_M * a.sin(), 0.0)
        };
        let platform = [78.0, 102.0, 198.0, 222.0, 318.0, 342.0].map(hole);
        let base = [42.0, 138.0, 162.0, 258.0, 282.0, 18.0].map(hole);
        let mut fake = Self {
            base,
            platform,
            home_lengths: [0.0; LEGS],
            calls: 0,
        };
        fake.home_lengths = fake.lengths(&home());
        fake
    }

    fn lengths(&self, pose: &Isometry3<f64>) -> [f64; LEGS] {
        std::array::from_fn(|i| (pose * self.platform[i] - self.base[i]).norm())
    }

    /// The fake's strain in each tube at `pose`.
    pub fn strain(&self, pose: &Isometry3<f64>) -> [f64; LEGS] {
        let tilt = (pose.rotation * Vector3::z()).angle(&Vector3::z());
        std::array::from_fn(|i| {
            let travel = pose * self.platform[i] - home() * self.platform[i];
            let horizontal = Vector3::new(travel.x, travel.y, 0.0).norm();
            0.025 * (horizontal / 0.006 + tilt / 25f64.to_radians())
        })
    }

    /// The leg displacements for `pose`.
    pub fn q(&self, pose: &Isometry3<f64>) -> [f64; LEGS] {
        let l = self.lengths(pose);
        std::array::from_fn(|i| l[i] - self.home_lengths[i])
    }

    /// The pose whose legs are `legs_m`, by Newton's method from home with a
    /// finite-difference Jacobian; `None` when it does not converge to 1e-12 m.
    pub fn pose_of(&self, legs_m: &[f64; LEGS]) -> Option<Isometry3<f64>> {
        let pose_at = |x: &nalgebra::Vector6<f64>| {
            home()
                * Isometry3::new(
                    Vector3::new(x[0], x[1], x[2]),
                    Vector3::new(x[3], x[4], x[5]),
                )
        };
        let residual = |x: &nalgebra::Vector6<f64>| {
            let q = self.q(&pose_at(x));
            nalgebra::Vector6::from_fn(|i, _| q[i] - legs_m[i])
        };
        let mut x = nalgebra::Vector6::zeros();
        for _ in 0..30 {
            let r = residual(&x);
            if !r.iter().all(|v| v.is_finite()) {
                return None;
            }
            if r.norm() < 1e-12 {
                return Some(pose_at(&x));
            }
            let h = 1e-7;
            let jacobian = nalgebra::Matrix6::from_fn(|i, j| {
                let mut dx = x;
                dx[j] += h;
                (residual(&dx)[i] - r[i]) / h
            });
            x -= jacobian.lu().solve(&r)?;
        }
        None
    }
}

impl InverseKinetostatics for StewartGough {
    fn solve(&mut self, target: &Isometry3<f64>) -> IkOutcome {
        self.calls += 1;
        IkOutcome {
            status: IkStatus::Converged,
            q_m: self.q(target),
            tau_n: [0.0; LEGS],
            max_strain: self.strain(target),
            compliance_m_per_n: 0.0005,
            iterations: 1,
            model_error: None,
        }
    }

    /// One equilibrium per legs, and the forward solve keeps no state: the same.
    fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        self.forward(legs_m)
    }

    fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        match self.pose_of(legs_m) {
            Some(pose) => ForwardOutcome {
                status: IkStatus::Converged,
                pose,
                outcome: self.solve(&pose),
            },
            None => ForwardOutcome {
                status: IkStatus::NotConverged,
                pose: home(),
                outcome: NeverConverges.solve(&home()),
            },
        }
    }
}

/// The fake Stewart-Gough platform whose inverse solves stop converging beyond
/// `x = 1 mm` (a workspace edge where the solver, not the gate, is the limit).
pub struct EdgeAtOneMillimetre(pub StewartGough);

impl InverseKinetostatics for EdgeAtOneMillimetre {
    fn solve(&mut self, target: &Isometry3<f64>) -> IkOutcome {
        let outcome = self.0.solve(target);
        match target.translation.x <= 0.001 {
            true => outcome,
            false => IkOutcome {
                status: IkStatus::NotConverged,
                ..outcome
            },
        }
    }

    fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        self.0.follow(legs_m)
    }

    fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        self.0.forward(legs_m)
    }
}

/// A solver whose inverse solves never converge; its forward solve finds home (the
/// bench's plant starts there) for legs within 1 um of zero and fails elsewhere.
pub struct NeverConverges;

impl InverseKinetostatics for NeverConverges {
    fn solve(&mut self, _target: &Isometry3<f64>) -> IkOutcome {
        IkOutcome {
            status: IkStatus::NotConverged,
            q_m: [0.0; LEGS],
            tau_n: [0.0; LEGS],
            max_strain: [0.0; LEGS],
            compliance_m_per_n: 0.0005,
            iterations: 50,
            model_error: None,
        }
    }

    /// Its inverse never passes, so no step is ever followed; were one, home alone.
    fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        self.forward(legs_m)
    }

    fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        let at_home = legs_m.iter().all(|q| q.abs() < 1e-6);
        let status = if at_home {
            IkStatus::Converged
        } else {
            IkStatus::NotConverged
        };
        ForwardOutcome {
            status,
            pose: home(),
            outcome: IkOutcome {
                status,
                q_m: *legs_m,
                ..self.solve(&home())
            },
        }
    }
}

/// A gripper as built: jaw 1's cable through legs 1 and 2, jaw 2's through 4 and 5
/// (0-based 0, 1, 3, 4), 4 mm effective pulleys.
pub fn gripper() -> GripperSettings {
    GripperSettings {
        pulley_diameter_mm: [4.0, 4.0],
        cable_legs: [0, 1, 3, 4],
        jaw_home_deg: [0.0, 0.0],
        jaw_range_deg: [[-90.0, 90.0]; 2],
        min_gap_deg: 0.0,
        max_rate_deg_s: 90.0,
    }
}

/// Tick period at the default 25 Hz.
pub const TICK: Duration = Duration::from_millis(40);

/// A core, a solver and a plant that tracks every setpoint perfectly.
pub struct Bench<S> {
    /// The core under test.
    pub core: Teleop,
    /// Its solver.
    pub solver: S,
    /// Mocked monotonic time.
    pub now: Duration,
    /// What the link task reports.
    pub link: LinkStatus,
    /// The link session the link task reports (changes with every handshake).
    pub session: u64,
    /// Whether the plant sends telemetry.
    pub telemetry_on: bool,
    /// The plant's true leg positions, m from home.
    pub plant_legs_m: [f64; LEGS],
    /// The plant's true cable positions, m from home.
    pub plant_cables_m: [f64; CABLES],
    /// The board drives its motors (the last command was SETPOINTS).
    pub driving: bool,
    /// Fault flags the plant reports.
    pub fault_flags: u32,
    /// Offset added to leg 0's measured position, m (a stuck actuator).
    pub leg0_offset_m: f64,
    /// The last setpoints sent.
    pub last: Option<Setpoints>,
    /// The board commands sent, in order.
    pub sent: Vec<BoardCommand>,
    /// The tip force the daemon senses this tick (N, base frame), if any.
    pub sensed_force_n: Option<Vector3<f64>>,
    /// How old the telemetry of that estimate is.
    pub sensed_age: Duration,
    /// The zeroed leg forces of that estimate, N.
    pub sensed_tau_n: [f64; LEGS],
}

impl<S: InverseKinetostatics> Bench<S> {
    /// A disconnected bench with default settings.
    pub fn new(solver: S) -> Self {
        Self::with_settings(TeleopSettings::with_gripper(gripper()), solver)
    }

    /// A disconnected bench.
    pub fn with_settings(settings: TeleopSettings, solver: S) -> Self {
        let core = Teleop::new(settings, home()).expect("valid settings");
        Self {
            core,
            solver,
            now: Duration::from_secs(10),
            link: LinkStatus::Down,
            session: 0,
            telemetry_on: true,
            plant_legs_m: [0.0; LEGS],
            plant_cables_m: [0.0; CABLES],
            driving: false,
            fault_flags: 0,
            leg0_offset_m: 0.0,
            last: None,
            sent: Vec::new(),
            sensed_force_n: None,
            sensed_age: Duration::ZERO,
            sensed_tau_n: [0.0; LEGS],
        }
    }

    /// One tick 40 ms after the last.
    pub fn tick(&mut self, command: OperatorCommand) -> TickOutput {
        self.now += TICK;
        let telemetry = self.telemetry();
        let input = TickInput {
            sensed: self.sensed_force_n.map(|force_n| SensedWrench {
                measured_at: self.now.saturating_sub(self.sensed_age),
                force_n,
                moment_nm: Vector3::zeros(),
                force_bound_n: Vector3::repeat(0.05),
                moment_bound_nm: Vector3::repeat(1e-3),
                tau_n: self.sensed_tau_n,
            }),
            command,
            link: self.link,
            link_session: self.session,
            telemetry,
        };
        let out = self.core.step(self.now, &input, &mut self.solver);
        self.board_obeys(out.board);
        out
    }

    /// The plant takes the tick's command: setpoints are reached at once (leg 0 off
    /// by `leg0_offset_m`), BRAKE stops it where it is.
    fn board_obeys(&mut self, command: Option<BoardCommand>) {
        let Some(command) = command else { return };
        self.sent.push(command);
        match command {
            BoardCommand::Drive(setpoints) => {
                self.last = Some(setpoints);
                self.driving = true;
                self.plant_legs_m = setpoints.legs_m;
                self.plant_legs_m[0] += self.leg0_offset_m;
                self.plant_cables_m = setpoints.cables_m;
            }
            BoardCommand::Brake => self.driving = false,
        }
    }

    fn telemetry(&self) -> Option<Telemetry> {
        if self.link != LinkStatus::Up || !self.telemetry_on {
            return None;
        }
        Some(Telemetry {
            leg_forces_n: None,
            received_at: self.now,
            legs_m: self.plant_legs_m,
            cables_m: self.plant_cables_m,
            fault_flags: self.fault_flags,
            driving: self.driving,
        })
    }

    /// Handshake, then idle with the deadman released (armed): the first telemetry
    /// seeds the commanded state from the plant, and the board rests braked there.
    pub fn connect_resting(&mut self) {
        self.link = LinkStatus::Handshaking;
        self.tick(OperatorCommand::stop());
        self.link = LinkStatus::Up;
        self.session += 1;
        self.tick(OperatorCommand::stop());
    }

    /// [`Bench::connect_resting`], then one press and release of the deadman without
    /// motion: the board holds the seeded position with its loop, the operator armed.
    pub fn connect(&mut self) {
        self.connect_resting();
        self.tick(drive([0.0; 6]));
        self.tick(OperatorCommand::stop());
    }
}

/// Checks that a deadman already held does not engage a resting bench (it stays idle,
/// braked) and that a press after a release does: the engaged tick's output.
pub fn assert_only_a_fresh_press_engages<S: InverseKinetostatics>(
    bench: &mut Bench<S>,
) -> TickOutput {
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Idle, "a held deadman is no press");
    assert_eq!(out.board, Some(BoardCommand::Brake));
    bench.tick(OperatorCommand::stop());
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Engaged);
    out
}

/// The deadman held with this twist (m/s, rad/s) and the jaws held.
pub fn drive(components: [f64; 6]) -> OperatorCommand {
    OperatorCommand {
        zero_forces: false,
        toggle_stiffness: false,
        enabled: true,
        motion: Motion::Velocity(Twist::from_components(components)),
        jaws: [JawCommand::Hold; 2],
        clear_fault: false,
        go_home: false,
    }
}

/// The deadman held without motion, jaws as given.
pub fn jaws(commands: [JawCommand; 2]) -> OperatorCommand {
    OperatorCommand {
        jaws: commands,
        ..drive([0.0; 6])
    }
}

/// The deadman released with the clear-fault request held.
pub fn clear() -> OperatorCommand {
    OperatorCommand {
        clear_fault: true,
        ..OperatorCommand::stop()
    }
}
