//! The residual Jacobians of the seed robots have the bordered block-diagonal form the
//! solver inverts through the border's Schur complement, and that inverse is the dense one.
#![allow(clippy::unwrap_used)]
mod support;

use nalgebra::DMatrix;
use pcr_model::arrowhead::ArrowheadInverse;
use pcr_model::linalg::{Inversion, PseudoInverse};
use pcr_model::residual::{integrate_all, jacobian, jacobian_layout, residual_len};
use pcr_model::{Formulation, Robot};
use support::*;

#[test]
fn every_square_rod_block_formulation_has_an_arrowhead_jacobian_inverted_like_the_dense_one() {
    for (name, params) in all_robots() {
        let robot = Robot::new(params).unwrap();
        let home = solve_home(&robot);
        let (state, _, _) = loaded_near(&robot, &home);
        let mut tips = vec![robot.rod_tip(0, &state.legs[0]); robot.leg_count()];
        integrate_all(&robot, &state, &mut tips);
        let n = residual_len(&robot);
        for formulation in Formulation::ALL {
            let vars = formulation.unknowns(&robot);
            let layout = jacobian_layout(&robot, &vars);
            // The rod's own unknowns are as many as its distal rows where exactly one of
            // tau and q is unknown besides gamma, and the shared ones are pose or wrench.
            let expected = !matches!(
                formulation,
                Formulation::InverseGW | Formulation::SensingQTau
            );
            assert_eq!(layout.is_some(), expected, "{name} {formulation:?}");
            let Some(layout) = layout else { continue };
            let mut j = DMatrix::zeros(n, vars.len());
            let mut plus = vec![0.0; n];
            let mut minus = vec![0.0; robot.rows_per_rod()];
            jacobian(&robot, &state, &tips, &vars, &mut j, &mut plus, &mut minus);
            assert!(layout.fits(&j), "{name} {formulation:?}");
            let mut dense = DMatrix::zeros(n, n);
            let inversion = PseudoInverse::new(n, n).compute_minimum_norm(&j, &mut dense);
            let mut h = DMatrix::zeros(n, n);
            let structured = ArrowheadInverse::new(layout).compute(&j, &mut h);
            if let Some(Inversion::Truncated { .. }) = inversion {
                // A family of solutions (the force-controlled problem of a robot whose lift
                // is force-free): rank-deficient, left to the dense minimum-norm inverse.
                assert!(!structured, "{name} {formulation:?}");
                continue;
            }
            assert_eq!(inversion, Some(Inversion::Exact), "{name} {formulation:?}");
            assert!(structured, "{name} {formulation:?}");
            let error = (&h - &dense).norm() / dense.norm();
            assert!(error < 1e-8, "{name} {formulation:?}: {error:e}");
        }
    }
}
