//! The analysis at a pose on the seed's prototype.
#![allow(clippy::unwrap_used)]

use nalgebra::{Matrix3, UnitQuaternion};
use pcr_analysis::pose::{analyze, Block};
use pcr_model::{
    Formulation, KinetostaticMatrices, MatrixWorkspace, Robot, RobotState, Solver, SolverOptions,
};

fn prototype() -> Robot {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/prototype-406.toml"
    );
    Robot::new(pcr_config::load(path).unwrap().robot.params).unwrap()
}

fn solve(robot: &Robot, q_mm: [f64; 6]) -> (RobotState, KinetostaticMatrices) {
    let mut knowns = robot.straight_guess(robot.reference_pose(), &[]);
    for (leg, q) in knowns.legs.iter_mut().zip(q_mm) {
        leg.q_m = q * 1e-3;
    }
    let mut solver = Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    let (state, _) = solver.solve_cold(&knowns).unwrap();
    let m = MatrixWorkspace::new(robot.clone()).compute(&state).unwrap();
    (state, m)
}

#[test]
fn the_force_table_is_the_inverse_force_compliance_times_one_millimetre() {
    let robot = prototype();
    let (state, m) = solve(&robot, [0.0; 6]);
    let analysis = analyze(&m, &state.pose.rotation).unwrap();
    let c_f: Matrix3<f64> = m.compliance.fixed_view::<3, 3>(0, 0).into_owned();
    let k = c_f.try_inverse().unwrap();
    for i in 0..3 {
        let unit = Matrix3::identity().column(i) * 1e-3;
        let force = k * unit;
        for axis in 0..3 {
            let table = analysis.force_table_n_per_mm[i][axis];
            assert!(
                (table - force[axis]).abs() < 1e-9 * force.norm(),
                "{i} {axis}"
            );
        }
    }
    // The seed's point (Table 4.2): at nominal, x and y are symmetric and z is far stiffer.
    let t = &analysis.force_table_n_per_mm;
    assert!((t[0][0] - t[1][1]).abs() < 1e-4 * t[0][0], "{t:?}");
    assert!(
        t[0][1].abs() < 1e-4 * t[0][0] && t[1][0].abs() < 1e-4 * t[0][0],
        "{t:?}"
    );
    assert!(t[2][2] > 50.0 * t[0][0], "{t:?}");
    // The minimum-singular-value capacity is the x/y stiffness.
    let capacity = analysis.force_capacity;
    assert!((capacity.min_n_per_m - t[0][0] * 1e3).abs() < 1e-3 * capacity.min_n_per_m);
    assert!((capacity.max_n_per_m - t[2][2] * 1e3).abs() < 1e-3 * capacity.max_n_per_m);
    assert!(capacity.max_direction[2].abs() > 0.999);
}

#[test]
fn a_rotated_pose_expresses_force_and_displacement_in_the_end_effector_frame() {
    // Bending (Table 3.4 row 13: legs 1, 2 retracted, 4, 5 extended): the platform tilts
    // about y, and the output stiffness in the end-effector frame is symmetric
    // (reciprocity) and equals (C_f R)^-1.
    let robot = prototype();
    let (state, m) = solve(&robot, [-20.0, -20.0, 0.0, 20.0, 20.0, 0.0]);
    assert!(state.pose.rotation.angle() > 0.05);
    let analysis = analyze(&m, &state.pose.rotation).unwrap();
    let k = Matrix3::from_fn(|i, j| analysis.output_stiffness_n_per_m[i][j]);
    assert!((k - k.transpose()).amax() < 1e-4 * k.amax(), "{k}");
    let r = state.pose.rotation.to_rotation_matrix().into_inner();
    let expected = (m.compliance.fixed_view::<3, 3>(0, 0).into_owned() * r)
        .try_inverse()
        .unwrap();
    assert!((k - expected).amax() < 1e-9 * k.amax());
    // Row i of the force table is the force for 1 mm along axis i: column i of k.
    for i in 0..3 {
        for axis in 0..3 {
            let table = analysis.force_table_n_per_mm[i][axis];
            assert!((table - k[(axis, i)] * 1e-3).abs() < 1e-12 * k.amax());
        }
    }
    // With R = I the same matrices would give a different (non-symmetric) table.
    let unrotated = analyze(&m, &UnitQuaternion::identity()).unwrap();
    let k0 = Matrix3::from_fn(|i, j| unrotated.output_stiffness_n_per_m[i][j]);
    assert!((k0 - k0.transpose()).amax() > 1e-3 * k0.amax(), "{k0}");
}

#[test]
fn block_indices_match_the_blocks_of_the_matrices() {
    let robot = prototype();
    let (state, m) = solve(&robot, [0.0; 6]);
    let analysis = analyze(&m, &state.pose.rotation).unwrap();
    let symbols: Vec<_> = analysis.blocks.iter().map(|b| b.symbol).collect();
    assert_eq!(symbols, ["J_p", "J_r", "C_f", "W_f"]);
    for block in &analysis.blocks {
        let a = block.block.of(&m);
        assert_eq!(a.nrows(), 3);
        let e = block.ellipsoid_si.unwrap();
        for k in 0..3 {
            assert!((e.radii[k] - block.singular_values_si[k]).abs() < 1e-12 * e.radii[0]);
        }
        // mu is the product of the singular values of a full-rank 3-row block.
        let product: f64 = block.singular_values_si[..3].iter().product();
        assert!(
            (block.mu_si / product - 1.0).abs() < 1e-9,
            "{}",
            block.symbol
        );
        let scale: f64 = block.block.table_scale();
        assert!((block.mu_table / (block.mu_si * scale.powi(3)) - 1.0).abs() < 1e-9);
        assert!(block.beta > 0.0 && block.beta <= 1.0);
    }
    // W_f is W's force columns, transposed.
    let w_f = Block::ForceReflectivity.of(&m);
    assert_eq!(w_f[(2, 4)], m.wrench_reflectivity[(4, 2)]);
}
