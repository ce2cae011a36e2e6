//! The load stepper against Euler's column (Sec. 3.7.4).
#![allow(clippy::unwrap_used)]
mod support;

use nalgebra::Vector6;
use pcr_model::buckling::{step_load, LoadStepping, PathEnd};
use pcr_model::{LegGeometry, Robot};
use support::*;

/// Three vertical NiTi legs of the gripper, each clamped in the base plate's hole and in
/// the platform, the platform free to sway: each leg is a column fixed at one end and
/// guided (no rotation, free translation) at the other, whose Euler load is that of a
/// pinned-pinned column of the same length, pi^2 EI / L^2 (effective length factor 1).
/// Pushed down through the centroid the three share the load equally, so the structure's
/// critical load is 3 pi^2 EI / L^2.
#[test]
fn three_guided_columns_lose_stability_at_the_euler_load() {
    let mut params = gripper_pcr();
    let r = params.legs[0].base_position_m.norm();
    let stroke = params.legs[0].stroke;
    params.legs = (0..3)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / 3.0;
            LegGeometry::on_circles(r, a, r, a, stroke)
        })
        .collect();
    let robot = Robot::new(params.clone()).unwrap();
    let home = solve_home(&robot);
    let ei = params.rod.material.youngs_modulus_pa * params.rod.section.second_moment_m4();
    let l = params.nominal_length_m;
    let euler_n = 3.0 * std::f64::consts::PI.powi(2) * ei / (l * l);
    let stepping = LoadStepping {
        direction: Vector6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0),
        max_load_n: 1.5 * euler_n,
        step_n: euler_n / 20.0,
        refine_n: euler_n * 1e-4,
    };
    let path = step_load(&robot, &home, &stepping).unwrap();
    let lost = path.stability_lost_n.unwrap();
    let error = (lost - euler_n).abs() / euler_n;
    assert!(
        error < 0.01,
        "{lost} N against Euler's {euler_n} N ({error:.4})"
    );
    // The straight solution goes on past it (Newton follows the unstable branch), and
    // the stiffness falls on the way: detected by the eigenvalue, not by a failure.
    assert_eq!(path.end, PathEnd::MaxLoad);
    let stiffness: Vec<f64> = path
        .points
        .iter()
        .map(|p| p.min_stiffness_n_per_m)
        .collect();
    assert!(
        stiffness.windows(2).take(19).all(|w| w[1] < w[0]),
        "{stiffness:?}"
    );
    assert!(stiffness[0] > 0.0 && *stiffness.last().unwrap() < 0.0);
}

/// The seed's prototype pushed down in its configurations 1 (straight) and 4 (legs 3 and
/// 6 20 mm longer), Table 3.4 and Fig. 3.9: straight, stability is lost (the stiffness
/// crosses zero) before Newton stops following the unstable straight branch; in
/// configuration 4 the branch ends at a fold (the seed's "failed to converge just prior
/// to the buckling load"), where the stiffness has fallen to zero.
#[test]
fn the_prototype_loses_stability_straight_and_at_a_fold_when_translated() {
    use pcr_model::scenario::cold_forward;
    let robot = Robot::new(prototype_406()).unwrap();
    let stepping = LoadStepping {
        direction: Vector6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0),
        max_load_n: 80.0,
        step_n: 1.0,
        refine_n: 1e-3,
    };
    let at = |q_mm: [f64; 6]| {
        let (start, _) = cold_forward(&robot, &q_mm.map(|q| q * 1e-3)).unwrap();
        step_load(&robot, &start, &stepping).unwrap()
    };
    let straight = at([0.0; 6]);
    let PathEnd::NotConverged { load_n: newton_n } = straight.end else {
        panic!("{:?}", straight.end);
    };
    let lost = straight.stability_lost_n.unwrap();
    assert!(lost < newton_n - 1.0, "{lost} N, Newton to {newton_n} N");
    let translated = at([0.0, 0.0, 20.0, 0.0, 0.0, 20.0]);
    let PathEnd::NotConverged { load_n: fold_n } = translated.end else {
        panic!("{:?}", translated.end);
    };
    assert_eq!(translated.stability_lost_n, Some(fold_n));
    let first = translated.points[0].min_stiffness_n_per_m;
    let last = translated.points.last().unwrap().min_stiffness_n_per_m;
    assert!(last > 0.0 && last < 0.2 * first, "{last} of {first} N/m");
    assert!(
        fold_n < lost,
        "translated, it gives way earlier: {fold_n} N"
    );
}

#[test]
fn a_stepping_that_would_not_end_is_refused() {
    use pcr_model::buckling::SteppingError;
    let robot = Robot::new(gripper_pcr()).unwrap();
    let home = solve_home(&robot);
    let good = LoadStepping {
        direction: Vector6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0),
        max_load_n: 1.0,
        step_n: 0.5,
        refine_n: 1e-3,
    };
    for (bad, error) in [
        (
            LoadStepping {
                step_n: 0.0,
                ..good
            },
            SteppingError::Steps,
        ),
        (
            LoadStepping {
                max_load_n: f64::INFINITY,
                ..good
            },
            SteppingError::Steps,
        ),
        (
            LoadStepping {
                step_n: 1e-9,
                ..good
            },
            SteppingError::Steps,
        ),
        (
            LoadStepping {
                refine_n: f64::NAN,
                ..good
            },
            SteppingError::Steps,
        ),
        (
            LoadStepping {
                direction: Vector6::zeros(),
                ..good
            },
            SteppingError::Direction,
        ),
    ] {
        assert_eq!(step_load(&robot, &home, &bad), Err(error));
    }
    assert!(step_load(&robot, &home, &good).is_ok());
}
