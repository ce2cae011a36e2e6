//! Every formulation of Table 3.3 on the seed robots, under- and over-determined cases,
#![allow(clippy::unwrap_used)]
//! failures as values, strain and centrelines, and the integration grid.
mod support;

use nalgebra::{DMatrix, DVector, Vector6};
use pcr_model::residual::{self, Var};
use pcr_model::{
    FailureKind, Formulation, LegGeometry, Quantity, Robot, RobotParams, RobotState, Solver,
    SolverOptions,
};
use proptest::prelude::*;
use support::*;

fn solver(robot: &Robot, formulation: Formulation, anchor: &RobotState) -> Solver {
    let mut s = Solver::new(robot.clone(), formulation, SolverOptions::default());
    s.set_anchor(anchor);
    s
}

/// A loaded, actuated forward solution away from home.
fn loaded_state(robot: &Robot, home: &RobotState) -> RobotState {
    let l = robot.params().nominal_length_m;
    let f = robot.characteristic(Quantity::Force);
    let mut state = home.clone();
    state.legs[0].q_m += 0.01 * l;
    let last = state.legs.len() - 1;
    state.legs[last].q_m -= 0.005 * l;
    state.wrench = Vector6::new(0.3 * f, -0.2 * f, -0.5 * f, 0.0, 0.0, 0.01 * f * l);
    solver(robot, Formulation::ForwardQW, home)
        .solve(&mut state)
        .unwrap();
    state
}

fn assert_same_solution(name: &str, a: &RobotState, b: &RobotState, robot: &Robot) {
    let l = robot.params().nominal_length_m;
    let f = robot.characteristic(Quantity::Force);
    let twist = body_twist(&a.pose, &b.pose);
    assert!(
        twist.fixed_rows::<3>(0).amax() < 1e-9,
        "{name}: pose {twist}"
    );
    assert!(
        twist.fixed_rows::<3>(3).amax() < 1e-9,
        "{name}: pose {twist}"
    );
    for (x, y) in a.legs.iter().zip(&b.legs) {
        assert!(
            (x.q_m - y.q_m).abs() < 1e-9,
            "{name}: q {} {}",
            x.q_m,
            y.q_m
        );
        assert!(
            (x.tau_n - y.tau_n).abs() < 1e-6 * f,
            "{name}: tau {} {}",
            x.tau_n,
            y.tau_n
        );
    }
    let dw = a.wrench - b.wrench;
    assert!(
        dw.fixed_rows::<3>(0).amax() < 1e-6 * f,
        "{name}: wrench {dw}"
    );
    assert!(
        dw.fixed_rows::<3>(3).amax() < 1e-6 * f * l,
        "{name}: wrench {dw}"
    );
}

#[test]
fn every_formulation_recovers_the_forward_solution() {
    for (name, params) in all_robots() {
        let robot = Robot::new(params).unwrap();
        let home = solve_home(&robot);
        let truth = loaded_state(&robot, &home);
        for formulation in Formulation::ALL {
            // Start from home for the unknowns, keep the truth's knowns.
            let mut state = home.clone();
            state.pose = truth.pose;
            state.wrench = truth.wrench;
            for (leg, t) in state.legs.iter_mut().zip(&truth.legs) {
                leg.q_m = t.q_m;
                leg.tau_n = t.tau_n;
            }
            let mut s = solver(&robot, formulation, &home);
            // The solver only reads its knowns: scramble the unknowns' start from home.
            let stats = s.solve(&mut state);
            assert!(stats.is_ok(), "{name} {formulation:?}: {stats:?}");
            if formulation == Formulation::ForceTauW {
                // A family of solutions (see the test below): converged, knowns kept.
                assert!(stats.unwrap().residual_norm <= 1.0, "{name}");
                assert_eq!(state.wrench, truth.wrench, "{name}");
                continue;
            }
            assert_same_solution(&format!("{name} {formulation:?}"), &state, &truth, &robot);
        }
    }
}

/// Scaled unknowns of `formulation` at `state` relative to `from` (pose as a body twist),
/// in the solver's variables: each divided by its characteristic magnitude.
fn scaled_change(
    robot: &Robot,
    vars: &[Var],
    from: &RobotState,
    state: &RobotState,
) -> DVector<f64> {
    let twist = body_twist(&from.pose, &state.pose);
    DVector::from_iterator(
        vars.len(),
        vars.iter().map(|&var| {
            let delta = match var {
                Var::Gamma(i, k) => state.legs[i].gamma[k] - from.legs[i].gamma[k],
                Var::Tau(i) => state.legs[i].tau_n - from.legs[i].tau_n,
                Var::Q(i) => state.legs[i].q_m - from.legs[i].q_m,
                Var::Pose(j) => twist[j],
                Var::Wrench(j) => state.wrench[j] - from.wrench[j],
            };
            delta / robot.characteristic(var.quantity(robot))
        }),
    )
}

/// Unit null vector of the scaled Jacobian of `formulation` at the solved `state`.
fn null_direction(robot: &Robot, vars: &[Var], state: &RobotState) -> DVector<f64> {
    let mut tips: Vec<_> = (0..robot.leg_count())
        .map(|i| robot.rod_tip(i, &state.legs[i]))
        .collect();
    residual::integrate_all(robot, state, &mut tips);
    let rows = residual::residual_len(robot);
    let mut j = DMatrix::zeros(rows, vars.len());
    let (mut plus, mut minus) = (
        vec![0.0; robot.rows_per_rod()],
        vec![0.0; robot.rows_per_rod()],
    );
    residual::jacobian(robot, state, &tips, vars, &mut j, &mut plus, &mut minus);
    let options = SolverOptions::default();
    for (c, var) in vars.iter().enumerate() {
        let scale = robot.characteristic(var.quantity(robot));
        for r in 0..rows {
            j[(r, c)] *= scale / options.tolerance(residual::row_quantity(robot, r));
        }
    }
    let svd = j.svd(false, true);
    let v_t = svd.v_t.unwrap();
    let smallest = svd.singular_values.imin();
    let largest = svd.singular_values.max();
    assert!(
        svd.singular_values[smallest] < 1e-9 * largest,
        "not rank-deficient"
    );
    v_t.row(smallest).transpose()
}

#[test]
fn force_controlled_forward_takes_the_nearest_member_of_its_family() {
    for (name, params) in all_robots() {
        let robot = Robot::new(params).unwrap();
        let l = robot.params().nominal_length_m;
        let home = solve_home(&robot);
        let start = loaded_state(&robot, &home);
        // Actuator forces the robot does produce: F_qw at a slightly different actuation.
        let mut moved = start.clone();
        for (i, leg) in moved.legs.iter_mut().enumerate() {
            leg.q_m += 1e-4 * l * (i as f64 - 2.0);
        }
        solver(&robot, Formulation::ForwardQW, &start)
            .solve(&mut moved)
            .unwrap();
        let mut state = start.clone();
        for (leg, m) in state.legs.iter_mut().zip(&moved.legs) {
            leg.tau_n = m.tau_n;
        }
        let stats = solver(&robot, Formulation::ForceTauW, &start)
            .solve(&mut state)
            .unwrap();
        assert!(stats.residual_norm <= 1.0, "{name}: {stats:?}");
        for (leg, m) in state.legs.iter().zip(&moved.legs) {
            assert_eq!(leg.tau_n, m.tau_n, "{name}: a known changed");
        }
        let vars = Formulation::ForceTauW.unknowns(&robot);
        let free = null_direction(&robot, &vars, &state);
        // The smallest change from the warm start: nothing along the free direction...
        let change = scaled_change(&robot, &vars, &start, &state);
        assert!(change.norm() > 1e-6, "{name}: nothing moved");
        let along = change.dot(&free).abs() / change.norm();
        assert!(
            along < 1e-3,
            "{name}: {along:e} of the change is along the free direction"
        );
        // ...and the F_qw state it came from is another member: they differ along it only.
        let offset = scaled_change(&robot, &vars, &moved, &state);
        if offset.norm() > 1e-9 {
            let along = offset.dot(&free).abs() / offset.norm();
            assert!(along > 0.99, "{name}: {along} (offset {})", offset.norm());
        }
    }
}

#[test]
fn cold_solves_reach_the_loaded_solution() {
    for (name, params) in all_robots() {
        let robot = Robot::new(params).unwrap();
        let truth = loaded_state(&robot, &solve_home(&robot));
        for formulation in [Formulation::ForwardQW, Formulation::InverseGW] {
            let mut s = Solver::new(robot.clone(), formulation, SolverOptions::default());
            let (state, _) = s.solve_cold(&truth).unwrap();
            assert_same_solution(
                &format!("{name} cold {formulation:?}"),
                &state,
                &truth,
                &robot,
            );
        }
    }
}

fn with_legs(mut params: RobotParams, count: usize) -> RobotParams {
    // `count` legs evenly spread, end-effector holes alternately 20 deg ahead of and behind
    // their base holes (a Stewart-like crossing, stiff in twist).
    let r = params.legs[0].base_position_m.norm();
    let stroke = params.legs[0].stroke;
    params.legs = (0..count)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / count as f64;
            let offset = if i % 2 == 0 { 20f64 } else { -20f64 }.to_radians();
            LegGeometry::on_circles(r, a, r, a + offset, stroke)
        })
        .collect();
    params
}

#[test]
fn three_legged_robot_forward() {
    let robot = Robot::new(with_legs(gripper_pcr(), 3)).unwrap();
    let home = solve_home(&robot);
    let truth = loaded_state(&robot, &home);
    assert!(truth.pose.translation.vector.z > 0.03);
    // And back through the inverse problem (square for n = 3? 7n = 21 = 6n + 3: no, 21 vs 24
    // rows: over-determined, a 3-legged robot cannot reach arbitrary poses).
    let (unknowns, equations) = Solver::new(
        robot.clone(),
        Formulation::InverseGW,
        SolverOptions::default(),
    )
    .dimensions();
    assert_eq!((unknowns, equations), (21, 24));
    let mut state = home.clone();
    state.pose = truth.pose;
    state.wrench = truth.wrench;
    // A pose the robot does reach: consistent over-determined data, exact solution.
    solver(&robot, Formulation::InverseGW, &home)
        .solve(&mut state)
        .unwrap();
    assert_same_solution("tripod", &state, &truth, &robot);
}

#[test]
fn over_determined_wrench_sensing_with_seven_legs() {
    // The seven-legged gripper's cold home solve does not converge (see the report); the
    // torsionless and the no-base-plate robots cover both proximal configurations.
    for (name, params) in [
        ("prototype-406", prototype_406()),
        ("sensing-145", sensing_145()),
    ] {
        let robot = Robot::new(with_legs(params, 7)).unwrap();
        let home = solve_home(&robot);
        let truth = loaded_state(&robot, &home);
        let mut s = solver(&robot, Formulation::SensingQTau, &home);
        let (unknowns, equations) = s.dimensions();
        assert_eq!(equations, unknowns + 1, "{name}");
        // As when sensing along a trajectory: warm from the unloaded solution at this q.
        let mut state = home.clone();
        for (leg, t) in state.legs.iter_mut().zip(&truth.legs) {
            leg.q_m = t.q_m;
        }
        solver(&robot, Formulation::ForwardQW, &home)
            .solve(&mut state)
            .unwrap();
        for (leg, t) in state.legs.iter_mut().zip(&truth.legs) {
            leg.tau_n = t.tau_n;
        }
        // Consistent data: the exact wrench.
        let mut exact = state.clone();
        let stats = s.solve(&mut exact).unwrap();
        assert!(stats.residual_norm <= 1.0, "{name}");
        assert_same_solution(&format!("{name} heptapod sensing"), &exact, &truth, &robot);
        // One load cell off: the least-squares point, close to the truth, with a residual
        // that reports the inconsistency.
        let f = robot.characteristic(Quantity::Force);
        let mut noisy = state.clone();
        noisy.legs[1].tau_n += 0.01 * f;
        let stats = s.solve(&mut noisy).unwrap();
        assert!(stats.residual_norm > 1.0, "{name}: {stats:?}");
        let df = (noisy.wrench - truth.wrench).fixed_rows::<3>(0).norm();
        assert!(df > 1e-6 * f && df < 0.05 * f, "{name}: {df} vs {f}");
    }
}

#[test]
fn under_determined_inverse_with_eight_legs_takes_minimum_norm_steps() {
    let robot = Robot::new(with_legs(sensing_145(), 8)).unwrap();
    let home = solve_home(&robot);
    let mut s = solver(&robot, Formulation::InverseGW, &home);
    let (unknowns, equations) = s.dimensions();
    assert!(unknowns > equations);
    // Already a solution: nothing moves.
    let mut state = home.clone();
    let stats = s.solve(&mut state).unwrap();
    assert_eq!(stats.iterations, 0);
    assert_eq!(state, home);
    // A new pose: converges; the symmetric start and target give a symmetric q (min-norm
    // keeps the redundancy unexcited): a pure lift moves all legs equally.
    let mut lifted = home.clone();
    lifted.pose.translation.vector.z += 0.002;
    s.solve(&mut lifted).unwrap();
    let dq: Vec<f64> = lifted
        .legs
        .iter()
        .zip(&home.legs)
        .map(|(a, b)| a.q_m - b.q_m)
        .collect();
    let mean = dq.iter().sum::<f64>() / dq.len() as f64;
    assert!(mean > 0.0019 && mean < 0.0021, "{dq:?}");
    assert!(dq.iter().all(|x| (x - mean).abs() < 1e-6), "{dq:?}");
}

#[test]
fn unreachable_pose_is_an_error_and_changes_nothing() {
    let robot = Robot::new(prototype_406()).unwrap();
    let home = solve_home(&robot);
    let mut s = Solver::new(
        robot.clone(),
        Formulation::InverseGW,
        SolverOptions {
            max_iterations: 20,
            ..SolverOptions::default()
        },
    );
    let mut state = home.clone();
    // Sideways by three leg lengths at the base plate's height: no free length reaches it.
    state.pose = pose([1.2, 0.0, 0.0], [0.0, 0.0, 0.0]);
    let before = state.clone();
    let err = s.solve(&mut state).unwrap_err();
    assert_ne!(err.kind, FailureKind::InvalidInput);
    assert!(err.stats.residual_norm > 1.0);
    assert_eq!(state, before);
    // Wrong leg count and NaN inputs are rejected up front.
    let mut short = home.clone();
    short.legs.pop();
    assert_eq!(
        s.solve(&mut short).unwrap_err().kind,
        FailureKind::InvalidInput
    );
    let mut nan = home.clone();
    nan.legs[0].q_m = f64::NAN;
    assert_eq!(
        s.solve(&mut nan).unwrap_err().kind,
        FailureKind::InvalidInput
    );
}

#[test]
fn strain_and_centreline() {
    let robot = Robot::new(gripper_pcr()).unwrap();
    let state = loaded_state(&robot, &solve_home(&robot));
    let rod = robot.rod_model();
    for i in 0..robot.leg_count() {
        let mut points = Vec::new();
        let strain = robot.leg_strain(i, &state.legs[i], Some(&mut points));
        assert_eq!(points.len(), robot.params().integration_steps + 1);
        let g = &robot.params().legs[i];
        assert!((points[0] - g.base_position_m).norm() < 1e-15);
        let attach = state.pose * nalgebra::Point3::from(g.attachment_m);
        assert!((points[points.len() - 1] - attach.coords).norm() < 1e-9);
        // Fixed ends: the base strain from gamma's moments is one of the samples.
        let (start, _) = robot.rod_start(i, &state.legs[i]);
        let tip = robot.rod_tip(i, &state.legs[i]);
        assert!(strain >= rod.bending_strain(&start) && strain >= rod.bending_strain(&tip));
        assert!(strain > 1e-4 && strain < 0.05, "{strain}");
    }
    assert_eq!(robot.strains(&state).len(), 6);
}

#[test]
fn default_grid_is_converged_to_a_micrometre() {
    for (name, params) in all_robots() {
        let l = params.nominal_length_m;
        let mut targets = vec![
            pose([0.03 * l, -0.02 * l, 0.97 * l], [0.05, -0.04, 0.1]),
            pose([0.1 * l, 0.0, 0.95 * l], [0.0, 0.2, 0.0]),
            pose([0.0, 0.0, l], [0.0, 0.0, 0.3]),
        ];
        if name == "prototype-406" {
            // The far end of the published benchmark's path: 580 mm legs.
            targets.push(pose([0.0, 0.120, 0.580], [0.0; 3]));
        }
        let solve = |steps: usize, target| {
            let mut p = params.clone();
            p.integration_steps = steps;
            let robot = Robot::new(p).unwrap();
            let home = solve_home(&robot);
            let mut state = home.clone();
            state.pose = target;
            solver(&robot, Formulation::InverseGW, &home)
                .solve(&mut state)
                .unwrap();
            state
        };
        for target in targets {
            let coarse = solve(pcr_model::DEFAULT_INTEGRATION_STEPS, target);
            let fine = solve(10 * pcr_model::DEFAULT_INTEGRATION_STEPS, target);
            for (a, b) in coarse.legs.iter().zip(&fine.legs) {
                let dq = (a.q_m - b.q_m).abs();
                assert!(dq < 1e-6, "{name}: {dq:e} at {target}");
            }
        }
    }
}

/// forward(inverse(target)) = target wherever the inverse exists. Some targets of the
/// sampled box lie past a fold of the inverse map (proptest found one on the gripper: 8.4
/// deg of tilt and 2.7 mm off axis; along the straight path to it one leg's extension
/// grows without bound and the continuation stalls 5 % short): those are rejected, not
/// passed, so a solver that failed everywhere would fail the test on too many rejects.
fn round_trip(
    robot: &Robot,
    home: &RobotState,
    target: nalgebra::Isometry3<f64>,
) -> Result<(), TestCaseError> {
    let mut inverse = home.clone();
    inverse.pose = target;
    if let Err(e) = solver(robot, Formulation::InverseGW, home).solve(&mut inverse) {
        return Err(TestCaseError::reject(format!("no inverse: {:?}", e.kind)));
    }
    // Forward from home with the inverse's actuation, along its own continuation path.
    let mut forward = home.clone();
    for (leg, inv) in forward.legs.iter_mut().zip(&inverse.legs) {
        leg.q_m = inv.q_m;
    }
    solver(robot, Formulation::ForwardQW, home)
        .solve(&mut forward)
        .unwrap();
    let twist = body_twist(&target, &forward.pose);
    assert!(twist.fixed_rows::<3>(0).amax() < 1e-9, "position {twist}");
    assert!(twist.fixed_rows::<3>(3).amax() < 1e-9, "rotation {twist}");
    Ok(())
}

fn pose_strategy(l: f64, reach: f64, tilt: f64) -> impl Strategy<Value = nalgebra::Isometry3<f64>> {
    (
        prop::array::uniform3(-reach..reach),
        prop::array::uniform3(-tilt..tilt),
    )
        .prop_map(move |(p, r)| pose([p[0] * l, p[1] * l, (0.98 + p[2]) * l], r))
}

macro_rules! round_trip_proptest {
    ($name:ident, $params:expr, $reach:expr, $tilt:expr) => {
        proptest! {
            #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]
            #[test]
            fn $name(target in pose_strategy($params.nominal_length_m, $reach, $tilt)) {
                thread_local! {
                    static ROBOT: (Robot, RobotState) = {
                        let robot = Robot::new($params).unwrap();
                        let home = solve_home(&robot);
                        (robot, home)
                    };
                }
                ROBOT.with(|(robot, home)| round_trip(robot, home, target))?;
            }
        }
    };
}

round_trip_proptest!(
    forward_inverse_round_trip_prototype,
    prototype_406(),
    0.05,
    0.1
);
round_trip_proptest!(forward_inverse_round_trip_gripper, gripper_pcr(), 0.05, 0.1);
round_trip_proptest!(forward_inverse_round_trip_sensing, sensing_145(), 0.05, 0.1);

#[test]
fn gripper_forward_warm_started_from_an_inverse_state_nearby() {
    // The state of an F_gw solve 0.8 mm to the side, then F_qw back at home actuation.
    let robot = Robot::new(gripper_pcr()).unwrap();
    let home = solve_home(&robot);
    let options = pcr_model::scenario::benchmark_options();
    let mut inverse = Solver::new(robot.clone(), Formulation::InverseGW, options);
    inverse.set_anchor(&home);
    let mut beside = home.clone();
    beside.pose = nalgebra::Translation3::new(0.8e-3, 0.0, 0.0) * home.pose;
    inverse.solve(&mut beside).unwrap();
    let back_home = |state: &RobotState| {
        let mut s = state.clone();
        s.legs.iter_mut().for_each(|leg| leg.q_m = 0.0);
        s
    };
    // Directly, without any history (damped steps), at the benchmark's accuracy...
    let mut direct = back_home(&beside);
    Solver::new(robot.clone(), Formulation::ForwardQW, options)
        .solve(&mut direct)
        .unwrap();
    assert!(
        body_twist(&home.pose, &direct.pose).amax() < 1e-7,
        "{}",
        direct.pose
    );
    // ...and at full accuracy by continuation from the given state declared as anchor.
    let mut forward = Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    forward.set_anchor(&beside);
    let mut continued = back_home(&beside);
    forward.solve(&mut continued).unwrap();
    assert!(body_twist(&home.pose, &continued.pose).amax() < 1e-9);
}

#[test]
fn a_coarser_continuation_gives_up_after_fewer_iterations() {
    let robot = Robot::new(prototype_406()).unwrap();
    let home = solve_home(&robot);
    let iterations_to_fail = |min_continuation_step: f64| {
        let options = SolverOptions {
            max_iterations: 20,
            min_continuation_step,
            ..SolverOptions::default()
        };
        let mut s = Solver::new(robot.clone(), Formulation::InverseGW, options);
        s.set_anchor(&home);
        let mut state = home.clone();
        state.pose = pose([1.2, 0.0, 0.0], [0.0, 0.0, 0.0]);
        s.solve(&mut state).unwrap_err().stats.iterations
    };
    let fine = iterations_to_fail(pcr_model::solver::DEFAULT_MIN_CONTINUATION_STEP);
    let coarse = iterations_to_fail(1.0 / 8.0);
    // Direct solve, then 0.5, 0.25, 0.125: at most four more tries of 20 iterations.
    assert!(coarse <= 5 * 20, "{coarse}");
    assert!(coarse < fine, "{coarse} against {fine}");
}
