//! Forward problems started from the inverse solution of another pose, solved through the
//! inverse (`pcr_model::through_inverse`): where the direct solve stops at its cap.
#![allow(clippy::unwrap_used)]
mod support;

use pcr_model::{Formulation, Robot, Solver, SolverOptions, ThroughInverse};
use support::*;

#[test]
fn the_direct_forward_solve_from_an_inverse_state_stops_at_its_cap() {
    // What this module is for: `F_qw` from the `F_gw` state 0.8 mm away.
    let robot = Robot::new(gripper_pcr()).unwrap();
    let (_, mut start) = home_and_inverse_at(&robot, 0.8);
    for leg in &mut start.legs {
        leg.q_m = 0.0;
    }
    let mut forward = Solver::new(robot, Formulation::ForwardQW, SolverOptions::default());
    assert!(forward.solve(&mut start).is_err());
}

#[test]
fn the_forward_solve_through_the_inverse_reaches_home_from_millimetres_away() {
    let robot = Robot::new(gripper_pcr()).unwrap();
    let mut through = ThroughInverse::new(robot.clone(), SolverOptions::default());
    for mm in [0.2, 0.8, 2.0, -1.5] {
        let (home, mut state) = home_and_inverse_at(&robot, mm);
        let stats = through.solve_forward(&mut state, &[0.0; 6]).unwrap();
        let apart = (state.pose.translation.vector - home.pose.translation.vector).norm();
        assert!(apart < 1e-9, "{mm} mm: {apart} m from home, {stats:?}");
        assert!(state.pose.rotation.angle_to(&home.pose.rotation) < 1e-9);
        assert!(state.legs.iter().all(|l| l.q_m == 0.0));
        assert!(stats.polish_iterations <= 3, "{mm} mm: {stats:?}");
        eprintln!("{mm} mm: {stats:?}");
    }
}

#[test]
fn the_sensing_solve_through_the_inverse_finds_the_applied_wrench() {
    // The legs and forces of the gripper carrying 1 N along -z and 2 mN m about z at a
    // pose 0.5 mm off home, sensed (`F_qtau`) from the unloaded inverse state 1 mm away.
    let robot = Robot::new(gripper_pcr()).unwrap();
    let (home, mut start) = home_and_inverse_at(&robot, 1.0);
    let (loaded, q, tau) = loaded_near(&robot, &home);
    let mut direct = start.clone();
    for ((leg, q), tau) in direct.legs.iter_mut().zip(&q).zip(&tau) {
        (leg.q_m, leg.tau_n) = (*q, *tau);
    }
    let mut sensing = Solver::new(
        robot.clone(),
        Formulation::SensingQTau,
        SolverOptions::default(),
    );
    let direct_result = sensing.solve(&mut direct);
    let mut through = ThroughInverse::new(robot, SolverOptions::default());
    let stats = through.solve_sensing(&mut start, &q, &tau).unwrap();
    assert!(
        (start.wrench - loaded.wrench).norm() < 1e-6,
        "{} against {}",
        start.wrench,
        loaded.wrench
    );
    assert!((start.pose.translation.vector - loaded.pose.translation.vector).norm() < 1e-9);
    eprintln!(
        "through the inverse: {stats:?}; direct: {:?}",
        direct_result.map(|s| s.iterations).map_err(|e| e.kind)
    );
}

#[test]
fn knowns_that_do_not_fit_the_robot_are_refused_and_change_nothing() {
    let robot = Robot::new(gripper_pcr()).unwrap();
    let (_, state) = home_and_inverse_at(&robot, 0.5);
    let mut through = ThroughInverse::new(robot, SolverOptions::default());
    let mut kept = state.clone();
    assert!(through.solve_forward(&mut kept, &[0.0; 5]).is_err());
    assert!(through
        .solve_sensing(&mut kept, &[0.0; 6], &[0.0; 7])
        .is_err());
    assert_eq!(kept.pose, state.pose);
    let mut kept = state.clone();
    assert!(through.solve_forward(&mut kept, &[f64::NAN; 6]).is_err());
    assert_eq!(kept.pose, state.pose);
}
