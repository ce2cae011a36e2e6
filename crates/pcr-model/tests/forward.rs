//! Forward kinetostatics and the kinetostatic matrices on the seed robots.
#![allow(clippy::unwrap_used)]
mod support;

use nalgebra::{DMatrix, Matrix6};
use pcr_model::{
    FailureKind, Formulation, MatrixWorkspace, Robot, RobotState, Solver, SolverOptions,
};
use support::*;

#[test]
fn prototype_home_height_and_orientation() {
    let robot = Robot::new(prototype_406()).unwrap();
    let state = solve_home(&robot);
    let p = state.pose.translation.vector;
    assert!(p.xy().norm() < 1e-9, "{p}");
    // The 60 deg connection pattern bends the 406 mm legs: "about 400 mm".
    assert!(p.z > 0.395 && p.z < 0.405, "{p}");
    assert!(state.pose.rotation.angle() < 1e-9);
}

#[test]
fn prototype_nominal_jacobian_matches_seed() {
    // Sec. 3.7.2; top rows mm/mm, bottom rows deg/mm.
    let seed: DMatrix<f64> = DMatrix::from_row_slice(
        6,
        6,
        &[
            -1.62, -1.62, 1.83, -0.21, -0.21, 1.83, //
            -1.18, 1.18, -0.82, -2.00, 2.00, 0.82, //
            0.17, 0.17, 0.17, 0.17, 0.17, 0.17, //
            -0.12, 0.12, 0.24, 0.12, -0.12, -0.24, //
            -0.20, -0.20, 0.00, 0.20, 0.20, 0.00, //
            -0.65, 0.65, -0.65, 0.65, -0.65, 0.65,
        ],
    );
    let robot = Robot::new(prototype_406()).unwrap();
    let state = solve_home(&robot);
    let m = MatrixWorkspace::new(robot).compute(&state).unwrap();
    let mut j = m.jacobian.clone();
    for r in 3..6 {
        for c in 0..6 {
            j[(r, c)] = j[(r, c)].to_degrees() / 1000.0;
        }
    }
    for r in 0..6 {
        for c in 0..6 {
            let (ours, theirs) = (j[(r, c)], seed[(r, c)]);
            if theirs.abs() >= 0.1 {
                assert!(
                    (ours / theirs - 1.0).abs() <= 0.05,
                    "J[{r},{c}] {ours} vs {theirs}"
                );
            } else {
                assert!(
                    (ours - theirs).abs() <= 0.03,
                    "J[{r},{c}] {ours} vs {theirs}"
                );
            }
        }
    }
}

/// Central differences of full `F_qw` re-solves: (J, C, K, W) as in eq. 4.1.
fn resolved_matrices(
    robot: &Robot,
    home: &RobotState,
) -> (DMatrix<f64>, Matrix6<f64>, DMatrix<f64>, DMatrix<f64>) {
    let n = robot.leg_count();
    let mut solver = Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    solver.set_anchor(home);
    let mut solve = |perturb: &dyn Fn(&mut RobotState)| {
        let mut s = home.clone();
        perturb(&mut s);
        solver.solve(&mut s).unwrap();
        s
    };
    let dq = 1e-6 * robot.params().nominal_length_m;
    let df = 1e-3 * robot.characteristic(pcr_model::Quantity::Force);
    let dm = 1e-3 * robot.characteristic(pcr_model::Quantity::Moment);
    let mut j = DMatrix::zeros(6, n);
    let mut k = DMatrix::zeros(n, n);
    let mut c = Matrix6::zeros();
    let mut w = DMatrix::zeros(n, 6);
    for col in 0..n + 6 {
        let step = if col < n {
            dq
        } else if col < n + 3 {
            df
        } else {
            dm
        };
        let apply = |s: &mut RobotState, sign: f64| {
            if col < n {
                s.legs[col].q_m += sign * step;
            } else {
                s.wrench[col - n] += sign * step;
            }
        };
        let plus = solve(&|s| apply(s, 1.0));
        let minus = solve(&|s| apply(s, -1.0));
        let twist = (body_twist(&home.pose, &plus.pose) - body_twist(&home.pose, &minus.pose))
            / (2.0 * step);
        for i in 0..n {
            let dtau = (plus.legs[i].tau_n - minus.legs[i].tau_n) / (2.0 * step);
            if col < n {
                k[(i, col)] = dtau
            } else {
                w[(i, col - n)] = dtau
            }
        }
        for r in 0..6 {
            if col < n {
                j[(r, col)] = twist[r]
            } else {
                c[(r, col - n)] = twist[r]
            }
        }
    }
    (j, c, k, w)
}

fn assert_close(name: &str, ours: &DMatrix<f64>, reference: &DMatrix<f64>) {
    let scale = reference.amax();
    let err = (ours - reference).amax();
    assert!(
        err <= 1e-5 * scale,
        "{name}: max error {err:e} vs scale {scale:e}\n{ours}\n{reference}"
    );
}

#[test]
fn matrices_agree_with_resolves_on_every_robot() {
    for (name, mut params) in all_robots() {
        // The rod tangents are the derivative of the rod to the integrator's order, not of
        // the discrete map that the re-solves differentiate: on the default grid the two
        // differ by its truncation error (up to 3e-5 of C's scale here). Twice as fine a
        // grid makes that 30 times smaller, well below the tolerance.
        params.integration_steps *= 2;
        let robot = Robot::new(params).unwrap();
        // Away from the symmetric home pose: a pushed leg and a side load.
        let home = solve_home(&robot);
        let mut state = home.clone();
        state.legs[2].q_m += 0.02 * robot.params().nominal_length_m;
        state.wrench[0] = 0.5 * robot.characteristic(pcr_model::Quantity::Force);
        let mut solver = Solver::new(
            robot.clone(),
            Formulation::ForwardQW,
            SolverOptions::default(),
        );
        solver.set_anchor(&home);
        solver.solve(&mut state).unwrap();
        let m = MatrixWorkspace::new(robot.clone()).compute(&state).unwrap();
        let (j, c, k, w) = resolved_matrices(&robot, &state);
        assert_close(&format!("{name} J"), &m.jacobian, &j);
        assert_close(&format!("{name} K"), &m.input_stiffness, &k);
        assert_close(&format!("{name} W"), &m.wrench_reflectivity, &w);
        let to_d = |x: &Matrix6<f64>| DMatrix::from_column_slice(6, 6, x.as_slice());
        assert_close(&format!("{name} C"), &to_d(&m.compliance), &to_d(&c));
    }
}

#[test]
fn prototype_output_stiffness_is_reported() {
    // The seed prints diag(17, 17, 122) N/mm; not reproducible from its parameters (see
    // issue 2). This pins what this model gives, symmetric and diagonal by symmetry.
    let robot = Robot::new(prototype_406()).unwrap();
    let state = solve_home(&robot);
    let k = MatrixWorkspace::new(robot)
        .compute(&state)
        .unwrap()
        .output_stiffness()
        .unwrap()
        / 1000.0;
    assert!((k[(0, 0)] - k[(1, 1)]).abs() < 1e-4 * k[(0, 0)], "{k}");
    assert!(k[(0, 1)].abs() < 1e-3 && k[(0, 2)].abs() < 1e-3, "{k}");
    assert!(k[(0, 0)] > 1.0 && k[(0, 0)] < 1.2, "{k}");
    assert!(k[(2, 2)] > 75.0 && k[(2, 2)] < 85.0, "{k}");
}

#[test]
fn gripper_output_stiffness_matches_seed() {
    // Sec. 3.8.3 prints diag(1.9, 1.9, 525) N/mm for the neutral configuration.
    let robot = Robot::new(gripper_pcr()).unwrap();
    let state = solve_home(&robot);
    let k = MatrixWorkspace::new(robot)
        .compute(&state)
        .unwrap()
        .output_stiffness()
        .unwrap()
        / 1000.0;
    for (axis, seed) in [(0, 1.9), (1, 1.9), (2, 525.0)] {
        assert!((k[(axis, axis)] / seed - 1.0).abs() < 0.03, "{k}");
    }
    assert!(
        k[(0, 1)].abs() < 0.05 && k[(0, 2)].abs() < 0.05 && k[(1, 2)].abs() < 0.05,
        "{k}"
    );
}

#[test]
fn prototype_bending_configuration_stiffness() {
    // Table 3.4 rows 13-14 ("bending": legs 4, 5 extended, 1, 2 retracted). The seed prints
    // [[12.7, 0, 12.8], [0, 0.5, 0], [12.8, 0, 14.5]] N/mm for its bending case; like the
    // straight case it does not reproduce (see issue 2). What must hold: reciprocity
    // (symmetric in the base frame), the x-z coupling of a tilted platform, and a y stiffness
    // far below the straight configuration's.
    let robot = Robot::new(prototype_406()).unwrap();
    let home = solve_home(&robot);
    let mut workspace = MatrixWorkspace::new(robot.clone());
    let straight = workspace
        .compute(&home)
        .unwrap()
        .output_stiffness()
        .unwrap();
    let mut solver = Solver::new(robot, Formulation::ForwardQW, SolverOptions::default());
    solver.set_anchor(&home);
    for lengths_mm in [
        [386.0, 386.0, 406.0, 426.0, 426.0, 406.0],
        [366.0, 366.0, 406.0, 446.0, 446.0, 406.0],
    ] {
        let mut state = home.clone();
        for (leg, l) in state.legs.iter_mut().zip(lengths_mm) {
            leg.q_m = (l - 406.0) * 1e-3;
        }
        solver.solve(&mut state).unwrap();
        // Bends towards +x, tilting about +y.
        assert!(state.pose.translation.vector.x > 0.05);
        assert!(state.pose.rotation.scaled_axis().y > 0.25);
        let k = workspace
            .compute(&state)
            .unwrap()
            .output_stiffness_in_base(&state.pose.rotation)
            .unwrap();
        assert!((k - k.transpose()).amax() < 1e-3 * k.amax(), "{k}");
        assert!(k[(0, 2)] > 0.1 * k[(2, 2)], "{k}");
        assert!(k[(1, 1)] < 0.25 * straight[(1, 1)], "{k}");
    }
}

#[test]
fn torsion_gauge_is_fixed_and_harmless() {
    // Torsionless at both ends: each rod's spin is a free gauge. The model drops it (4 gamma
    // entries, 5 distal rows per rod) and the physics must not depend on its value.
    let params = prototype_406();
    let robot = Robot::new(params.clone()).unwrap();
    assert!(robot.is_torsion_free());
    assert_eq!((robot.gamma_len(), robot.rows_per_rod()), (4, 5));
    let reference = solve_home(&robot);
    let mut spun = params;
    for (i, leg) in spun.legs.iter_mut().enumerate() {
        leg.base_twist_rad = 0.7 * i as f64 - 1.0;
    }
    let robot = Robot::new(spun).unwrap();
    let state = solve_home(&robot);
    let twist = body_twist(&reference.pose, &state.pose);
    assert!(twist.amax() < 1e-10, "{twist}");
    for (a, b) in state.legs.iter().zip(&reference.legs) {
        assert!((a.tau_n - b.tau_n).abs() < 1e-9);
    }
    // A robot with a fixed end keeps the spin unknown and the torsion row.
    let gripper = Robot::new(gripper_pcr()).unwrap();
    assert!(!gripper.is_torsion_free());
    assert_eq!((gripper.gamma_len(), gripper.rows_per_rod()), (5, 6));
}

#[test]
fn torsion_behind_the_base_plate_follows_eq_3_15() {
    // Fixed proximal joints with a base plate: the straight section of length b - q behind
    // the plate twists by (b - q) m_z / GJ, so the rod leaves the plate rotated by that much.
    let params = gripper_pcr();
    let b = match params.base {
        pcr_model::BaseConfig::BasePlate {
            straight_length_behind_plate_m,
        } => straight_length_behind_plate_m,
        pcr_model::BaseConfig::NoBasePlate => unreachable!("gripper-pcr has a base plate"),
    };
    let gj = params.rod.stiffness().bending_torsion_nm2.z;
    let robot = Robot::new(params.clone()).unwrap();
    let home = solve_home(&robot);
    let mut twisted = home.clone();
    twisted.wrench[5] = 2e-3; // N*m about z
    twisted.legs[0].q_m += 5e-4;
    let mut solver = Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    solver.set_anchor(&home);
    solver.solve(&mut twisted).unwrap();
    for (i, leg) in twisted.legs.iter().enumerate() {
        let (start, _) = robot.rod_start(i, leg);
        let angle = start.rotation[(1, 0)].atan2(start.rotation[(0, 0)]);
        let m_z = leg.gamma[4];
        assert!(m_z.abs() > 1e-5, "leg {i} carries torsion");
        let expected = robot.params().legs[i].base_twist_rad + (b - leg.q_m) * m_z / gj;
        assert!(
            (angle - expected).abs() < 1e-12,
            "leg {i}: {angle} vs {expected}"
        );
    }
    // The behind-plate length matters for fixed joints: a longer section is softer in twist.
    let mut longer = params;
    longer.base = pcr_model::BaseConfig::BasePlate {
        straight_length_behind_plate_m: 2.0 * b,
    };
    let robot_longer = Robot::new(longer).unwrap();
    let home_longer = solve_home(&robot_longer);
    let mut twisted_longer = home_longer.clone();
    twisted_longer.wrench[5] = 2e-3;
    twisted_longer.legs[0].q_m += 5e-4;
    let mut solver = Solver::new(
        robot_longer,
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    solver.set_anchor(&home_longer);
    solver.solve(&mut twisted_longer).unwrap();
    let spin = |s: &RobotState, h: &RobotState| body_twist(&h.pose, &s.pose)[5];
    let (short, long) = (spin(&twisted, &home), spin(&twisted_longer, &home_longer));
    assert!(long.abs() > 1.02 * short.abs(), "{long} vs {short}");
}

/// The soak found the teleoperation gate passing this pose of the gripper PCR (strain
/// 1.3 %, every leg in its stroke): the inverse converges, but with the legs held the
/// equilibrium is past a limit point (its lateral stiffness is negative), so the forward
/// solve of legs 0.1 mm away has no nearby solution. On the straight path from home the
/// softest direction's compliance grows without bound before it.
#[test]
fn the_stability_margin_grows_without_bound_toward_a_snap_through() {
    use pcr_model::stability_margin;
    let robot = Robot::new(gripper_pcr()).unwrap();
    let home = solve_home(&robot);
    let mut inverse = Solver::new(
        robot.clone(),
        Formulation::InverseGW,
        SolverOptions::default(),
    );
    let mut workspace = MatrixWorkspace::new(robot.clone());
    let margin_at = |state: &RobotState, workspace: &mut MatrixWorkspace| {
        stability_margin(&workspace.compliance(state).unwrap(), &state.pose.rotation)
    };
    let at_home = margin_at(&home, &mut workspace);
    // The softest direction at home: 0.52 mm/N laterally.
    assert!((at_home - 0.517e-3).abs() < 0.01e-3, "{at_home}");
    let far = [-7.7389e-3, -3.0760e-3, 43.2074e-3];
    let far_rotation = [
        3.60f64.to_radians(),
        4.78f64.to_radians(),
        (-0.125f64).to_radians(),
    ];
    let start = home.pose.translation.vector;
    let mut state = home.clone();
    let mut margins = Vec::new();
    for k in 1..=20 {
        let t = f64::from(k) / 20.0;
        let p = [0, 1, 2].map(|i| start[i] + (far[i] - start[i]) * t);
        state.pose = pose(p, far_rotation.map(|r| r * t));
        inverse.solve(&mut state).unwrap();
        margins.push(margin_at(&state, &mut workspace));
    }
    let (before, at_far) = margins.split_at(19);
    assert!(before.windows(2).all(|w| w[1] > w[0]), "{margins:?}");
    assert!(before[18] > 10.0 * at_home, "{margins:?}");
    assert!(before.iter().all(|m| m.is_finite()));
    assert_eq!(
        at_far[0],
        f64::INFINITY,
        "past the limit point: {margins:?}"
    );
}

#[test]
fn a_longer_rod_is_the_nominal_leg_pushed_out_by_as_much() {
    // With a base plate a rod `d` longer has a free length longer by `d` at every
    // actuation: the robot with offsets at `q` is the nominal one at `q + d` (what the
    // emulated tracker's true robot and the joint tip-marker calibration take it to be),
    // and it does move: the twist is that sensitive. The cold solve reaches it (its
    // reference problem pulls each rod back by its offset).
    let offsets = [50e-6, -40e-6, 30e-6, -60e-6, 10e-6, 40e-6];
    let nominal = gripper_pcr();
    let mut longer = nominal.clone();
    for (leg, d) in longer.legs.iter_mut().zip(offsets) {
        leg.length_offset_m = d;
    }
    let q = [0.2e-3, 0.21e-3, 0.19e-3, 0.2e-3, 0.22e-3, 0.18e-3];
    let solve = |params: pcr_model::RobotParams, q: &[f64]| {
        let robot = Robot::new(params).unwrap();
        let mut solver = Solver::new(robot, Formulation::ForwardQW, SolverOptions::default());
        let mut knowns = solver
            .robot()
            .straight_guess(nalgebra::Isometry3::identity(), &[]);
        for (leg, q) in knowns.legs.iter_mut().zip(q) {
            leg.q_m = *q;
        }
        solver.solve_cold(&knowns).unwrap().0.pose
    };
    let pushed: Vec<f64> = q.iter().zip(offsets).map(|(q, d)| q + d).collect();
    let with_offsets = solve(longer, &q);
    let as_pushed = solve(nominal.clone(), &pushed);
    let as_nominal = solve(nominal, &q);
    let apart = (
        (with_offsets.translation.vector - as_pushed.translation.vector).norm(),
        with_offsets.rotation.angle_to(&as_pushed.rotation),
    );
    // Not exactly: the straight length behind the plate is set by the actuator's tab, not
    // by the rod, so the pushed-out nominal rod has `d` less of it to twist (eq. 3.15),
    // some 1e-6 rad here.
    assert!(apart.0 < 1e-9 && apart.1 < 2e-6, "{apart:?}");
    assert!(with_offsets.rotation.angle_to(&as_nominal.rotation) > 1f64.to_radians());
}

#[test]
fn a_rod_offset_that_is_not_finite_leaves_no_rod_or_has_no_plate_is_refused() {
    let mut params = gripper_pcr();
    params.legs[3].length_offset_m = -params.nominal_length_m;
    let error = params.validate().unwrap_err();
    assert_eq!(
        (error.field, error.leg),
        (pcr_model::Field::LengthOffset, Some(3))
    );
    params.legs[3].length_offset_m = f64::NAN;
    assert_eq!(
        params.validate().unwrap_err().field,
        pcr_model::Field::LengthOffset
    );
}

/// The gripper's forward problem is ill-conditioned near home (its platform is soft in
/// twist): the residual-norm line search rejects Newton steps that head to the solution,
/// so a 0.1 mm leg step from home converges only linearly and runs out of iterations,
/// while the natural monotonicity test takes them and converges in a few. Both reach the
/// same equilibrium (the one a continuation from home finds).
#[test]
fn the_natural_step_test_solves_the_gripper_where_the_residual_one_crawls() {
    use pcr_model::{scenario::benchmark_options, StepTest};
    let robot = Robot::new(gripper_pcr()).unwrap();
    let home = solve_home(&robot);
    let mut moved = home.clone();
    moved.legs[0].q_m += 0.1e-3;
    let solve_with = |test: StepTest| {
        let mut solver = Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options());
        solver.set_step_test(test);
        let mut state = moved.clone();
        solver.solve(&mut state).map(|stats| (stats, state))
    };
    let crawled = solve_with(StepTest::Residual).unwrap_err();
    assert_eq!(crawled.kind, FailureKind::MaxIterations, "{crawled:?}");
    let (stats, natural) = solve_with(StepTest::Natural).unwrap();
    assert!(stats.iterations <= 8, "{stats:?}");

    let mut continued = Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options());
    continued.set_anchor(&home);
    let mut reference = moved.clone();
    continued.solve(&mut reference).unwrap();
    let twist = body_twist(&reference.pose, &natural.pose);
    assert!(twist.fixed_rows::<3>(0).amax() < 2e-6, "{twist}");
    assert!(twist.fixed_rows::<3>(3).amax() < 1e-4, "{twist}");
    // And the step moved the platform: this is not a zero step solved twice.
    assert!(body_twist(&home.pose, &natural.pose).amax() > 1e-3);
}
