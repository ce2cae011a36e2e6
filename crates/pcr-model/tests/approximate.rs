//! The approximate inverse models of Sec. 4.2.1 against their formulas and against the
//! Cosserat inverse near home.
#![allow(clippy::unwrap_used)]
mod support;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};
use pcr_model::approximate::{
    ApproximateError, ApproximateKind, ApproximateModel, RIGID_18_OUTER_FRACTION,
};
use pcr_model::scenario::cold_inverse;
use pcr_model::{retract_pose, BaseConfig, Formulation, Robot, RobotState, Solver, SolverOptions};
use proptest::prelude::*;

/// The gripper, its solved home state and an `F_gw` solver at tight tolerances.
fn at_home() -> (Robot, RobotState, Solver) {
    let robot = Robot::new(support::gripper_pcr()).unwrap();
    let home = support::solve_home(&robot);
    let mut inverse = Solver::new(
        robot.clone(),
        Formulation::InverseGW,
        SolverOptions::default(),
    );
    let (home, _) = cold_inverse(&mut inverse, home.pose).unwrap();
    (robot, home, inverse)
}

/// The Cosserat inverse's `q` at `target`, warm-started from `home`.
fn cosserat_q(solver: &mut Solver, home: &RobotState, target: Isometry3<f64>) -> [f64; 6] {
    solver.reset();
    let mut state = home.clone();
    state.pose = target;
    solver.solve(&mut state).unwrap();
    std::array::from_fn(|i| state.legs[i].q_m)
}

fn model_q(model: &mut ApproximateModel, target: &Isometry3<f64>) -> [f64; 6] {
    let mut q = [f64::NAN; 6];
    model.inverse(target, &mut q);
    q
}

fn models(robot: &Robot, home: &RobotState) -> Vec<ApproximateModel> {
    ApproximateKind::ALL
        .iter()
        .map(|&kind| ApproximateModel::new(kind, robot, home).unwrap())
        .collect()
}

fn a_pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(1e-3, -2e-3, 40e-3),
        UnitQuaternion::from_euler_angles(0.05, -0.03, 0.1),
    )
}

#[test]
fn the_6_link_model_is_the_rigid_leg_length_formula() {
    let (robot, home, _) = at_home();
    let mut model = ApproximateModel::new(ApproximateKind::Rigid6, &robot, &home).unwrap();
    let target = a_pose();
    let q = model_q(&mut model, &target);
    let r = target.rotation.to_rotation_matrix();
    let rh = home.pose.rotation.to_rotation_matrix();
    for (i, leg) in robot.params().legs.iter().enumerate() {
        // eq. 4.7 by hand: |p + R [x_e y_e 0] - [x_b y_b 0]|, at the target minus at home.
        let (a, b) = (leg.attachment_m, leg.base_position_m);
        assert_eq!((a.z, b.z), (0.0, 0.0));
        let at = |p: Vector3<f64>, r: &Rotation3<f64>| (p + r * a - b).norm();
        let expected = at(target.translation.vector, &r) - at(home.pose.translation.vector, &rh);
        assert!(
            (q[i] - expected).abs() < 1e-15,
            "leg {i}: {} vs {expected}",
            q[i]
        );
    }
}

/// Eq. 4.8 by hand for leg `i` at `pose`: the length `L` with outer segments `l = L / 4`,
/// found by bisection on `l` (independent of the model's iteration).
fn rigid_18_by_hand(robot: &Robot, pose: &Isometry3<f64>, i: usize) -> f64 {
    let g = &robot.params().legs[i];
    let total = |l: f64| {
        let tip = pose.translation.vector + pose.rotation * (g.attachment_m - Vector3::z() * l);
        2.0 * l + (tip - (g.base_position_m + Vector3::z() * l)).norm()
    };
    let (mut lo, mut hi) = (0.0, 0.1);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid < RIGID_18_OUTER_FRACTION * total(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    total(lo)
}

#[test]
fn the_18_link_model_is_its_leg_length_formula() {
    let (robot, home, _) = at_home();
    let mut model = ApproximateModel::new(ApproximateKind::Rigid18, &robot, &home).unwrap();
    let target = a_pose();
    let q = model_q(&mut model, &target);
    for (i, q) in q.iter().enumerate() {
        let expected =
            rigid_18_by_hand(&robot, &target, i) - rigid_18_by_hand(&robot, &home.pose, i);
        assert!((q - expected).abs() < 1e-12, "leg {i}: {q} vs {expected}");
    }
}

#[test]
fn every_model_gives_home_at_home() {
    let (robot, home, _) = at_home();
    assert!(home.legs.iter().all(|l| l.q_m.abs() < 1e-9));
    for mut model in models(&robot, &home) {
        let q = model_q(&mut model, &home.pose);
        assert!(
            q.iter().all(|x| x.abs() < 1e-15),
            "{:?}: {q:?}",
            model.kind()
        );
    }
}

/// Leg rates per unit twist `xi` at home by central differences (step 1e-5 m or rad):
/// the Cosserat inverse's and each model's.
fn rates(xi: &Vector6<f64>) -> ([f64; 6], Vec<(ApproximateKind, [f64; 6])>) {
    let (robot, home, mut solver) = at_home();
    let h = 1e-5;
    let plus = retract_pose(&home.pose, &(xi * h));
    let minus = retract_pose(&home.pose, &(xi * -h));
    let rate = |a: [f64; 6], b: [f64; 6]| std::array::from_fn(|i| (a[i] - b[i]) / (2.0 * h));
    let cosserat = rate(
        cosserat_q(&mut solver, &home, plus),
        cosserat_q(&mut solver, &home, minus),
    );
    let approximate = models(&robot, &home)
        .into_iter()
        .map(|mut m| {
            let r = rate(model_q(&mut m, &plus), model_q(&mut m, &minus));
            (m.kind(), r)
        })
        .collect();
    (cosserat, approximate)
}

fn largest_difference(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Near home the constant Jacobian is the Cosserat inverse to first order; the rigid
/// models are first-order approximations with errors of their own (measured: 0.05 % and
/// 0.2 % of the leg rates along z, 9 % and 20 % in a tilt, 23 % and 53 % sideways with a
/// twist, for the 6- and 18-link models), and each moves every leg whose rate is at least
/// a fifth of the largest the way the Cosserat model does (in a tilt the 18-link model
/// moves two legs at 13 % of it the other way).
#[test]
fn near_home_the_models_follow_the_cosserat_inverse_to_first_order() {
    // Translation along z, a tilt about x, a sideways move with a twist about z, each
    // with the rigid models' allowed relative rate error.
    for (xi, rigid_allowed) in [
        (Vector6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0), 1e-2),
        (Vector6::new(0.0, 0.0, 0.0, 1.0, 0.0, 0.0), 0.3),
        (Vector6::new(0.3, -0.2, 0.0, 0.0, 0.0, 0.005), 0.6),
    ] {
        let (cosserat, approximate) = rates(&xi);
        let scale = cosserat.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        for (kind, rate) in approximate {
            let error = largest_difference(&rate, &cosserat) / scale;
            // The constant Jacobian is the Cosserat derivative itself, up to the finite
            // differences.
            let allowed = match kind {
                ApproximateKind::ConstantJacobian => 1e-4,
                _ => rigid_allowed,
            };
            assert!(
                error < allowed,
                "{kind:?} along {xi:?}: relative rate error {error:.2e}\n{rate:?}\n{cosserat:?}"
            );
            for (r, c) in rate.iter().zip(&cosserat) {
                assert!(
                    c.abs() < 0.2 * scale || r.signum() == c.signum(),
                    "{kind:?} along {xi:?}: {rate:?} against {cosserat:?}"
                );
            }
        }
    }
}

#[test]
fn the_18_link_model_needs_a_base_plate() {
    let mut params = support::gripper_pcr();
    params.base = BaseConfig::NoBasePlate;
    let robot = Robot::new(params).unwrap();
    let home = robot.straight_guess(Isometry3::translation(0.0, 0.0, 42e-3), &[0.0; 6]);
    assert_eq!(
        ApproximateModel::new(ApproximateKind::Rigid18, &robot, &home).unwrap_err(),
        ApproximateError::NeedsBasePlate
    );
}

fn twist_near_home() -> impl Strategy<Value = Vector6<f64>> {
    (
        proptest::array::uniform3(-3e-3..3e-3_f64),
        proptest::array::uniform3(-0.2..0.2_f64),
    )
        .prop_map(|(v, w)| Vector6::new(v[0], v[1], v[2], w[0], w[1], w[2]))
}

/// A home of the gripper's rigid models: upright, 1 mm below the nominal length.
fn rigid_home(robot: &Robot) -> RobotState {
    robot.straight_guess(Isometry3::translation(0.0, 0.0, 41e-3), &[0.0; 6])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The 6-link legs are Lipschitz in the pose: no leg changes by more than its
    /// attachment point moves (triangle inequality).
    #[test]
    fn rigid_6_legs_move_no_more_than_their_attachments(
        a in twist_near_home(), b in twist_near_home()
    ) {
        let robot = Robot::new(support::gripper_pcr()).unwrap();
        let home = rigid_home(&robot);
        let mut model = ApproximateModel::new(ApproximateKind::Rigid6, &robot, &home).unwrap();
        let (ta, tb) = (retract_pose(&home.pose, &a), retract_pose(&home.pose, &b));
        let (qa, qb) = (model_q(&mut model, &ta), model_q(&mut model, &tb));
        for (i, leg) in robot.params().legs.iter().enumerate() {
            let p = Point3::from(leg.attachment_m);
            let moved = ((ta * p) - (tb * p)).norm();
            prop_assert!((qa[i] - qb[i]).abs() <= moved + 1e-15);
        }
    }

    /// The gripper is symmetric under a 120 deg turn about the base axis (leg i to leg
    /// i + 2): both rigid models map the turned target to the same legs, turned.
    #[test]
    fn rigid_models_keep_the_three_fold_symmetry(xi in twist_near_home()) {
        let robot = Robot::new(support::gripper_pcr()).unwrap();
        let home = rigid_home(&robot);
        let turn = Isometry3::rotation(Vector3::z() * 120_f64.to_radians());
        let target = retract_pose(&home.pose, &xi);
        let turned = turn * target * turn.inverse();
        for kind in [ApproximateKind::Rigid6, ApproximateKind::Rigid18] {
            let mut model = ApproximateModel::new(kind, &robot, &home).unwrap();
            let (q, qt) = (model_q(&mut model, &target), model_q(&mut model, &turned));
            for i in 0..6 {
                prop_assert!((qt[(i + 2) % 6] - q[i]).abs() < 1e-12, "{:?} leg {}", kind, i);
            }
        }
    }
}
