//! mu, beta and ellipsoids against hand-computed values.
#![allow(clippy::unwrap_used)]

use nalgebra::DMatrix;
use pcr_analysis::indices::{isotropy, manipulability, Ellipsoid};

#[test]
fn mu_and_beta_of_small_matrices_match_hand_values() {
    // A A^T = diag(4, 9): mu = 6; singular values 3, 2: beta = 2/3.
    let wide = DMatrix::from_row_slice(2, 3, &[2.0, 0.0, 0.0, 0.0, 3.0, 0.0]);
    assert!((manipulability(&wide) - 6.0).abs() < 1e-12);
    assert!((isotropy(&wide) - 2.0 / 3.0).abs() < 1e-12);
    // Square: mu = |det| = 2; the 2 x 2 shear block has singular values sqrt(2) +- 1,
    // the third is 2: beta = (sqrt(2) - 1) / (sqrt(2) + 1) = 3 - 2 sqrt(2).
    let square = DMatrix::from_row_slice(3, 3, &[1.0, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -2.0]);
    assert!((manipulability(&square) - 2.0).abs() < 1e-12);
    assert!((isotropy(&square) - (3.0 - 2.0 * 2f64.sqrt())).abs() < 1e-12);
    // A tall matrix has det(A A^T) = 0; a zero matrix has beta 0; a rotation is a sphere.
    assert_eq!(manipulability(&wide.transpose()), 0.0);
    assert_eq!(isotropy(&DMatrix::zeros(3, 3)), 0.0);
    let rotation = DMatrix::from_row_slice(2, 2, &[0.6, -0.8, 0.8, 0.6]);
    assert!((isotropy(&rotation) - 1.0).abs() < 1e-12);
    assert!((manipulability(&rotation) - 1.0).abs() < 1e-12);
}

#[test]
fn ellipsoid_radii_are_the_singular_values_and_axes_their_directions() {
    let a = DMatrix::from_row_slice(
        3,
        4,
        &[
            1.0, 0.5, -2.0, 0.3, 0.2, 3.0, 0.1, -1.0, 0.7, -0.4, 0.9, 2.0,
        ],
    );
    let e = Ellipsoid::of(&a).unwrap();
    let mut sigma: Vec<f64> = a.singular_values().iter().copied().collect();
    sigma.sort_by(|x, y| y.total_cmp(x));
    let gram = &a * a.transpose();
    for k in 0..3 {
        assert!(
            (e.radii[k] - sigma[k]).abs() < 1e-12,
            "{:?} {sigma:?}",
            e.radii
        );
        // Each axis is an eigenvector of A A^T with eigenvalue radius^2.
        let axis = nalgebra::DVector::from_row_slice(&e.axes[k]);
        let image = &gram * &axis;
        assert!((image - &axis * sigma[k].powi(2)).norm() < 1e-10);
        assert!((axis.norm() - 1.0).abs() < 1e-12);
    }
    assert!(Ellipsoid::of(&DMatrix::zeros(2, 3)).is_none());
}

#[test]
fn the_projected_outline_of_an_axis_aligned_ellipsoid_spans_its_radii() {
    let a = DMatrix::from_row_slice(3, 3, &[3.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0]);
    let e = Ellipsoid::of(&a).unwrap();
    for ((i, j), (ri, rj)) in [
        ((0, 1), (3.0, 1.0)),
        ((0, 2), (3.0, 2.0)),
        ((1, 2), (1.0, 2.0)),
    ] {
        let outline = e.outline((i, j), 360);
        let max_i = outline.iter().map(|p| p[0].abs()).fold(0.0, f64::max);
        let max_j = outline.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
        assert!(
            (max_i - ri).abs() < 1e-3 && (max_j - rj).abs() < 1e-3,
            "{max_i} {max_j}"
        );
        // Every outline point lies on the ellipse (x/ri)^2 + (y/rj)^2 = 1.
        for p in &outline {
            assert!(((p[0] / ri).powi(2) + (p[1] / rj).powi(2) - 1.0).abs() < 1e-9);
        }
    }
}
