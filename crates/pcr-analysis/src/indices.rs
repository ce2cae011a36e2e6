//! Matrix indices and ellipsoids of Sec. 4.3: manipulability `mu` (eq. 4.10), isotropy
//! `beta`, and the ellipsoid a matrix maps the unit sphere to.

use nalgebra::{DMatrix, Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};
use serde::Serialize;

/// Manipulability `mu = sqrt(det(A A^T))` (eq. 4.10): the volume spanned by the rows'
/// image of the unit sphere, `|det A|` for a square `A`, zero for a singular one. It is in
/// the units of `A`'s entries to the power of its row count. A tall `A` (more rows than
/// columns) has `det(A A^T) = 0`: its `mu` is 0, as the formula says.
pub fn manipulability(a: &DMatrix<f64>) -> f64 {
    let gram = a * a.transpose();
    // Rounding can leave a singular Gram matrix a hair below zero.
    gram.determinant().max(0.0).sqrt()
}

/// Isotropy `beta = sigma_min / sigma_max` of `A`'s singular values: 1 for a sphere,
/// 0 for a singular matrix (and for a zero one). Unit-free.
pub fn isotropy(a: &DMatrix<f64>) -> f64 {
    let sigma = a.singular_values();
    let max = sigma.max();
    match max > 0.0 {
        true => sigma.min() / max,
        false => 0.0,
    }
}

/// The ellipsoid `{A x : |x| = 1}` of a 3-row matrix `A` (3 x m, m >= 3): its principal
/// radii are `A`'s singular values and its principal axes the left singular vectors, in
/// the space of `A`'s rows (e.g. body-frame velocity for `J_p`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ellipsoid {
    /// Principal radii, largest first, in the units of `A`'s entries.
    pub radii: [f64; 3],
    /// Principal axes as unit vectors, `axes[k]` along `radii[k]`.
    pub axes: [[f64; 3]; 3],
}

impl Ellipsoid {
    /// The ellipsoid of `a`; `None` unless `a` has 3 rows and at least 3 columns (a
    /// 3-row matrix of fewer columns maps the sphere onto a flat disc, not an ellipsoid).
    pub fn of(a: &DMatrix<f64>) -> Option<Self> {
        if a.nrows() != 3 || a.ncols() < 3 {
            return None;
        }
        let svd = a.clone().svd(true, false);
        let u = svd.u?;
        let mut order = [0usize, 1, 2];
        order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
        Some(Self {
            radii: order.map(|k| svd.singular_values[k]),
            axes: order.map(|k| [u[(0, k)], u[(1, k)], u[(2, k)]]),
        })
    }

    /// The matrix `U Sigma` whose image of the unit sphere is this ellipsoid.
    fn principal(&self) -> Matrix3<f64> {
        Matrix3::from_columns(&[0, 1, 2].map(|k| Vector3::from(self.axes[k]) * self.radii[k]))
    }

    /// The outline of the ellipsoid's orthogonal projection onto the plane of coordinates
    /// `(i, j)` (0 = x, 1 = y, 2 = z), `samples` points around it. The projection of an
    /// ellipsoid is the ellipse `{M c : |c| = 1}` of the 2 x 2 matrix `M` with
    /// `M M^T = P U Sigma^2 U^T P^T` (`P` picks the two coordinates).
    pub fn outline(&self, (i, j): (usize, usize), samples: usize) -> Vec<[f64; 2]> {
        let e = self.principal();
        let rows = Matrix2x3::from_rows(&[e.row(i), e.row(j)]);
        let m = symmetric_sqrt(&(rows * rows.transpose()));
        (0..=samples)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / samples.max(1) as f64;
                let p = m * Vector2::new(t.cos(), t.sin());
                [p.x, p.y]
            })
            .collect()
    }

    /// The principal semi-axes projected onto the plane of coordinates `(i, j)`: three
    /// segments from the centre, `radii[k] * axes[k]` each.
    pub fn projected_axes(&self, (i, j): (usize, usize)) -> [[f64; 2]; 3] {
        [0, 1, 2].map(|k| {
            let r = self.radii[k];
            [self.axes[k][i] * r, self.axes[k][j] * r]
        })
    }
}

/// The symmetric positive semi-definite square root of a symmetric 2 x 2 matrix.
fn symmetric_sqrt(m: &Matrix2<f64>) -> Matrix2<f64> {
    let eigen = m.symmetric_eigen();
    let root = eigen.eigenvalues.map(|l| l.max(0.0).sqrt());
    eigen.eigenvectors * Matrix2::from_diagonal(&root) * eigen.eigenvectors.transpose()
}
