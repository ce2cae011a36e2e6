//! Allocation-free dense linear algebra on preallocated buffers.
//!
//! nalgebra's dynamic decompositions take their matrix by value and allocate their results,
//! which the solver workspace must not do per solve; this is a plain LU with partial pivoting
//! working in place, and the (pseudo-)inverses built from it.

use nalgebra::DMatrix;

/// Factor the square matrix `a` in place (`PA = LU`, unit lower `L`); `pivots[k]` is the row
/// swapped into row `k`. Returns false if a pivot is exactly zero or not finite.
pub fn lu_factor(a: &mut DMatrix<f64>, pivots: &mut [usize]) -> bool {
    let n = a.nrows();
    for k in 0..n {
        let (p, max) = (k..n)
            .map(|r| (r, a[(r, k)].abs()))
            .fold((k, -1.0), |best, x| if x.1 > best.1 { x } else { best });
        if !(max > 0.0 && max.is_finite()) {
            return false;
        }
        pivots[k] = p;
        if p != k {
            a.swap_rows(k, p);
        }
        let pivot = a[(k, k)];
        // Column-oriented elimination on contiguous columns (column-major storage).
        let data = a.as_mut_slice();
        let (left, right) = data.split_at_mut((k + 1) * n);
        let multipliers = &mut left[k * n + k + 1..];
        multipliers.iter_mut().for_each(|x| *x /= pivot);
        for column in right.chunks_exact_mut(n) {
            let u = column[k];
            if u != 0.0 {
                for (x, l) in column[k + 1..].iter_mut().zip(multipliers.iter()) {
                    *x -= l * u;
                }
            }
        }
    }
    true
}

/// Solve `A x = b` in place given the factors from [`lu_factor`].
pub fn lu_solve(lu: &DMatrix<f64>, pivots: &[usize], b: &mut [f64]) {
    let n = lu.nrows();
    for (k, &p) in pivots.iter().enumerate() {
        b.swap(k, p);
    }
    // Column-oriented substitutions on contiguous columns (column-major storage).
    let data = lu.as_slice();
    for c in 0..n {
        let x = b[c];
        if x != 0.0 {
            let column = &data[c * n..(c + 1) * n];
            for (value, l) in b[c + 1..].iter_mut().zip(&column[c + 1..]) {
                *value -= l * x;
            }
        }
    }
    for c in (0..n).rev() {
        let column = &data[c * n..(c + 1) * n];
        b[c] /= column[c];
        let x = b[c];
        if x != 0.0 {
            for (value, u) in b[..c].iter_mut().zip(&column[..c]) {
                *value -= u * x;
            }
        }
    }
}

/// `out = A^T A`, column by column (matrix-vector products allocate no packing buffers,
/// unlike nalgebra's matrix-matrix products).
pub fn normal_product(a: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    for c in 0..a.ncols() {
        a.tr_mul_to(&a.column(c), &mut out.column_mut(c));
    }
}

/// Householder QR of a tall `m x k` matrix (m >= k), in place on preallocated buffers:
/// `A = Q R`, reflectors in the lower part of `qr` (with their leading entries in `head`),
/// `R` in the upper part and `diag`.
#[derive(Debug, Clone)]
struct Householder {
    qr: DMatrix<f64>,
    head: Vec<f64>,
    diag: Vec<f64>,
}

impl Householder {
    fn new(m: usize, k: usize) -> Self {
        Householder {
            qr: DMatrix::zeros(m, k),
            head: vec![0.0; k],
            diag: vec![0.0; k],
        }
    }

    /// Factor `a` (or its transpose) into the buffers. False if rank-deficient.
    fn factor(&mut self, a: &DMatrix<f64>, transposed: bool) -> bool {
        if transposed {
            self.qr.tr_copy_from(a);
        } else {
            self.qr.copy_from(a);
        }
        let (m, k) = self.qr.shape();
        let scale = self.qr.amax();
        for j in 0..k {
            let norm = self.qr.view((j, j), (m - j, 1)).norm();
            if !(norm > 1e-13 * scale && norm.is_finite()) {
                return false;
            }
            let x0 = self.qr[(j, j)];
            let alpha = if x0 > 0.0 { -norm } else { norm };
            // v = x - alpha e1, normalised; stored in column j from row j down.
            self.qr[(j, j)] = x0 - alpha;
            let v_norm = self.qr.view((j, j), (m - j, 1)).norm();
            for r in j..m {
                self.qr[(r, j)] /= v_norm;
            }
            for c in j + 1..k {
                let dot: f64 = (j..m).map(|r| self.qr[(r, j)] * self.qr[(r, c)]).sum();
                for r in j..m {
                    let v = self.qr[(r, j)];
                    self.qr[(r, c)] -= 2.0 * v * dot;
                }
            }
            self.head[j] = self.qr[(j, j)];
            self.diag[j] = alpha;
        }
        true
    }

    /// `y <- Q^T y` (forward) or `y <- Q y` (reverse).
    fn apply_q(&self, y: &mut [f64], transpose: bool) {
        let (m, k) = self.qr.shape();
        let mut reflect = |j: usize| {
            let v = |r: usize| {
                if r == j {
                    self.head[j]
                } else {
                    self.qr[(r, j)]
                }
            };
            let dot: f64 = (j..m).map(|r| v(r) * y[r]).sum();
            for (r, value) in y.iter_mut().enumerate().take(m).skip(j) {
                *value -= 2.0 * v(r) * dot;
            }
        };
        if transpose {
            (0..k).for_each(&mut reflect);
        } else {
            (0..k).rev().for_each(&mut reflect);
        }
    }

    fn r(&self, row: usize, col: usize) -> f64 {
        if row == col {
            self.diag[row]
        } else {
            self.qr[(row, col)]
        }
    }

    /// `x <- R^-1 x` on the first k entries.
    fn solve_r(&self, x: &mut [f64]) {
        let k = self.diag.len();
        for r in (0..k).rev() {
            let s: f64 = (r + 1..k).map(|c| self.r(r, c) * x[c]).sum();
            x[r] = (x[r] - s) / self.diag[r];
        }
    }

    /// `x <- R^-T x` on the first k entries.
    fn solve_rt(&self, x: &mut [f64]) {
        let k = self.diag.len();
        for r in 0..k {
            let s: f64 = (0..r).map(|c| self.r(c, r) * x[c]).sum();
            x[r] = (x[r] - s) / self.diag[r];
        }
    }
}

/// One-sided (Hestenes) Jacobi SVD of a square matrix on preallocated buffers: plane
/// rotations orthogonalise the columns of `scaled` (`A V = U S`, column `j` holding
/// `s_j u_j`) while `v` accumulates them. Accurate for the small singular values that
/// decide the rank, which is all it is used for.
#[derive(Debug, Clone)]
struct JacobiSvd {
    scaled: DMatrix<f64>,
    v: DMatrix<f64>,
}

/// Cosine between two columns below which the Jacobi SVD treats them as orthogonal: the
/// singular values then carry errors of about this fraction of the largest, far below
/// [`SINGULAR_VALUE_CUTOFF`], which is all the rank decision needs.
const JACOBI_ORTHOGONALITY: f64 = 1e-13;

/// Columns `p < q` of a column-major matrix as two mutable slices.
fn column_pair(m: &mut DMatrix<f64>, p: usize, q: usize) -> (&mut [f64], &mut [f64]) {
    let rows = m.nrows();
    let (left, right) = m.as_mut_slice().split_at_mut(q * rows);
    (&mut left[p * rows..(p + 1) * rows], &mut right[..rows])
}

/// The plane rotation `(x, y) <- (c x - s y, s x + c y)` of two columns.
fn rotate(x: &mut [f64], y: &mut [f64], c: f64, s: f64) {
    for (a, b) in x.iter_mut().zip(y.iter_mut()) {
        let (u, w) = (*a, *b);
        *a = c * u - s * w;
        *b = s * u + c * w;
    }
}

/// Sweeps after which the Jacobi SVD stops even if not fully converged (it converges
/// quadratically; a few sweeps suffice for the solver's matrices).
const JACOBI_MAX_SWEEPS: usize = 40;

impl JacobiSvd {
    fn new(n: usize) -> Self {
        JacobiSvd {
            scaled: DMatrix::zeros(n, n),
            v: DMatrix::zeros(n, n),
        }
    }

    /// Decompose `a`. False if it holds non-finite values.
    fn factor(&mut self, a: &DMatrix<f64>) -> bool {
        if !a.iter().all(|x| x.is_finite()) {
            return false;
        }
        self.scaled.copy_from(a);
        self.v.fill_with_identity();
        let n = a.ncols();
        for _ in 0..JACOBI_MAX_SWEEPS {
            let mut rotated = false;
            for p in 0..n {
                for q in p + 1..n {
                    rotated |= self.orthogonalise(p, q);
                }
            }
            if !rotated {
                break;
            }
        }
        true
    }

    /// Rotate columns `p < q` so that they become orthogonal; false if they already are.
    fn orthogonalise(&mut self, p: usize, q: usize) -> bool {
        let (cp, cq) = column_pair(&mut self.scaled, p, q);
        let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
        for (x, y) in cp.iter().zip(cq.iter()) {
            alpha += x * x;
            beta += y * y;
            gamma += x * y;
        }
        if gamma.abs() <= JACOBI_ORTHOGONALITY * (alpha * beta).sqrt() {
            return false;
        }
        let zeta = (beta - alpha) / (2.0 * gamma);
        // (1 + zeta^2) may overflow to infinity for nearly orthogonal columns: t -> 0, fine.
        let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
        let c = 1.0 / (1.0 + t * t).sqrt();
        let s = c * t;
        rotate(cp, cq, c, s);
        let (vp, vq) = column_pair(&mut self.v, p, q);
        rotate(vp, vq, c, s);
        true
    }

    /// Write the truncated pseudo-inverse `sum_j v_j u_j^T / s_j` over the singular values
    /// above `relative_cutoff * s_max` into `h`; the number of singular values dropped.
    fn truncated_inverse(&self, relative_cutoff: f64, h: &mut DMatrix<f64>) -> usize {
        let n = self.scaled.ncols();
        let largest = (0..n)
            .map(|j| self.scaled.column(j).norm())
            .fold(0.0, f64::max);
        h.fill(0.0);
        let mut dropped = 0;
        for j in 0..n {
            let s_squared = self.scaled.column(j).norm_squared();
            if s_squared.sqrt() <= relative_cutoff * largest {
                dropped += 1;
                continue;
            }
            // v_j u_j^T / s_j = v_j (s_j u_j)^T / s_j^2.
            h.ger(
                1.0 / s_squared,
                &self.v.column(j),
                &self.scaled.column(j),
                1.0,
            );
        }
        dropped
    }
}

/// Smallest ratio of LU pivots (smallest / largest magnitude) at which a square matrix is
/// inverted by LU; below it the matrix is treated as rank-deficient and inverted by the
/// truncated SVD. Exactly rank-deficient Jacobians (e.g. `F_tauw` with a force-free lift)
/// give ratios at rounding level, well-posed ones far above it.
const RANK_DEFICIENT_PIVOT_RATIO: f64 = 1e-15;

/// Singular values at or below this fraction of the largest are dropped from the
/// minimum-norm inverse of a rank-deficient square matrix.
const SINGULAR_VALUE_CUTOFF: f64 = 1e-10;

/// How [`PseudoInverse::compute`] inverted its matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inversion {
    /// Square and regular: the exact inverse (LU).
    Exact,
    /// Non-square: least-squares or minimum-norm inverse (Householder QR).
    LeastSquares,
    /// Square but rank-deficient: the minimum-norm inverse with `dropped` singular
    /// directions removed (truncated SVD), so steps leave the free directions alone.
    Truncated {
        /// Number of singular values treated as zero.
        dropped: usize,
    },
}

/// Buffers for [`PseudoInverse::compute`], sized once.
#[derive(Debug, Clone)]
pub struct PseudoInverse {
    square: DMatrix<f64>,
    pivots: Vec<usize>,
    householder: Householder,
    svd: JacobiSvd,
    column: Vec<f64>,
}

impl PseudoInverse {
    /// Buffers for `rows x cols` matrices.
    pub fn new(rows: usize, cols: usize) -> Self {
        let (tall, narrow) = (rows.max(cols), rows.min(cols));
        let square = if rows == cols { rows } else { 0 };
        PseudoInverse {
            square: DMatrix::zeros(square, square),
            pivots: vec![0; square],
            householder: Householder::new(tall, narrow),
            svd: JacobiSvd::new(square),
            column: vec![0.0; tall],
        }
    }

    /// Write into `h` (`cols x rows`) the inverse of the `rows x cols` matrix `a` when square
    /// (LU), the least-squares inverse `(A^T A)^-1 A^T` when over-determined (rows > cols)
    /// and the minimum-norm inverse `A^T (A A^T)^-1` when under-determined, both by
    /// Householder QR (no squaring of the condition number). False if (numerically)
    /// singular or rank-deficient; see [`Self::compute_minimum_norm`] for square matrices
    /// that may be rank-deficient.
    pub fn compute(&mut self, a: &DMatrix<f64>, h: &mut DMatrix<f64>) -> bool {
        matches!(
            self.compute_minimum_norm(a, h),
            Some(Inversion::Exact | Inversion::LeastSquares)
        )
    }

    /// [`Self::compute`], except that a rank-deficient square matrix gets its truncated
    /// minimum-norm inverse (Jacobi SVD) instead of failing: Newton steps with it are the
    /// smallest that remove the residual's reachable part, so a solve converges to the
    /// solution nearest its start within the family of solutions. `None` if non-finite or
    /// (non-square) rank-deficient.
    pub fn compute_minimum_norm(
        &mut self,
        a: &DMatrix<f64>,
        h: &mut DMatrix<f64>,
    ) -> Option<Inversion> {
        let (m, k) = a.shape();
        if m != k {
            return self
                .rectangular_inverse(a, h)
                .then_some(Inversion::LeastSquares);
        }
        self.square.copy_from(a);
        if lu_factor(&mut self.square, &mut self.pivots)
            && self.pivot_ratio() > RANK_DEFICIENT_PIVOT_RATIO
        {
            return self.lu_inverse(h).then_some(Inversion::Exact);
        }
        if !self.svd.factor(a) {
            return None;
        }
        let dropped = self.svd.truncated_inverse(SINGULAR_VALUE_CUTOFF, h);
        h.iter()
            .all(|x| x.is_finite())
            .then_some(Inversion::Truncated { dropped })
    }

    /// Smallest over largest pivot magnitude of the LU factors in `square`.
    fn pivot_ratio(&self) -> f64 {
        let (small, large) = (0..self.square.nrows())
            .map(|k| self.square[(k, k)].abs())
            .fold((f64::INFINITY, 0.0_f64), |(s, l), x| (s.min(x), l.max(x)));
        small / large
    }

    /// Columns of the inverse from the LU factors in `square`.
    fn lu_inverse(&mut self, h: &mut DMatrix<f64>) -> bool {
        let m = self.square.nrows();
        for j in 0..m {
            let rhs = &mut self.column[..m];
            rhs.fill(0.0);
            rhs[j] = 1.0;
            lu_solve(&self.square, &self.pivots, rhs);
            for (r, x) in rhs.iter().enumerate() {
                h[(r, j)] = *x;
            }
        }
        h.iter().all(|x| x.is_finite())
    }

    /// Least-squares (tall) or minimum-norm (wide) inverse by Householder QR.
    fn rectangular_inverse(&mut self, a: &DMatrix<f64>, h: &mut DMatrix<f64>) -> bool {
        let (m, k) = a.shape();
        if m > k {
            // A = QR: column j of h is R^-1 (Q^T e_j)[..k].
            if !self.householder.factor(a, false) {
                return false;
            }
            for j in 0..m {
                let y = &mut self.column[..m];
                y.fill(0.0);
                y[j] = 1.0;
                self.householder.apply_q(y, true);
                self.householder.solve_r(y);
                for (r, x) in y.iter().take(k).enumerate() {
                    h[(r, j)] = *x;
                }
            }
        } else {
            // A^T = QR, A = R^T Q^T: column j of h is Q [R^-T e_j; 0].
            if !self.householder.factor(a, true) {
                return false;
            }
            for j in 0..m {
                let y = &mut self.column[..k];
                y.fill(0.0);
                y[j] = 1.0;
                self.householder.solve_rt(y);
                self.householder.apply_q(y, false);
                for (r, x) in y.iter().enumerate() {
                    h[(r, j)] = *x;
                }
            }
        }
        h.iter().all(|x| x.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(rows: usize, cols: usize) -> DMatrix<f64> {
        DMatrix::from_fn(rows, cols, |r, c| {
            ((r * 7 + c * 3) % 11) as f64 + if r == c { 5.0 } else { 0.0 }
        })
    }

    #[test]
    fn square_inverse() {
        let a = sample(5, 5);
        let mut h = DMatrix::zeros(5, 5);
        assert!(PseudoInverse::new(5, 5).compute(&a, &mut h));
        assert!((&a * &h - DMatrix::identity(5, 5)).norm() < 1e-12);
    }

    #[test]
    fn least_squares_and_minimum_norm() {
        let tall = sample(7, 4);
        let mut h = DMatrix::zeros(4, 7);
        assert!(PseudoInverse::new(7, 4).compute(&tall, &mut h));
        let reference = tall.clone().pseudo_inverse(1e-14).unwrap();
        assert!((&h - &reference).norm() < 1e-10);

        let wide = sample(3, 6);
        let mut h = DMatrix::zeros(6, 3);
        assert!(PseudoInverse::new(3, 6).compute(&wide, &mut h));
        let reference = wide.clone().pseudo_inverse(1e-14).unwrap();
        assert!((&h - &reference).norm() < 1e-10);
    }

    #[test]
    fn singular_is_reported() {
        let a = DMatrix::from_element(3, 3, 1.0);
        let mut h = DMatrix::zeros(3, 3);
        assert!(!PseudoInverse::new(3, 3).compute(&a, &mut h));
    }
}
