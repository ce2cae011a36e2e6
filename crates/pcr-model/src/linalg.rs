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

/// Smallest over largest pivot magnitude of the LU factors `lu` (from [`lu_factor`]): a
/// ratio at rounding level marks a numerically singular matrix.
pub(crate) fn pivot_ratio(lu: &DMatrix<f64>) -> f64 {
    let (small, large) = (0..lu.nrows())
        .map(|k| lu[(k, k)].abs())
        .fold((f64::INFINITY, 0.0_f64), |(s, l), x| (s.min(x), l.max(x)));
    small / large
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
        let scale = self.qr.amax();
        let (m, k) = self.qr.shape();
        for j in 0..k {
            let norm = self.qr.view((j, j), (m - j, 1)).norm();
            if !(norm > 1e-13 * scale && norm.is_finite()) {
                return false;
            }
            self.reflect_column(j, norm);
        }
        true
    }

    /// Householder QR with column pivoting of the square matrix `a` (`A P = Q R`, column
    /// `permutation[j]` of `A` is column `j` of `A P`), stopped at the numerical rank: the
    /// first `j` whose largest remaining column norm is at or below `relative_cutoff` times
    /// the first. The trailing rows of `R` are treated as zero (their reflectors are
    /// identities). Returns the rank; `None` if `a` is not finite.
    fn factor_pivoted(
        &mut self,
        a: &DMatrix<f64>,
        permutation: &mut [usize],
        relative_cutoff: f64,
    ) -> Option<usize> {
        if !a.iter().all(|x| x.is_finite()) {
            return None;
        }
        self.qr.copy_from(a);
        let (m, k) = self.qr.shape();
        permutation.iter_mut().enumerate().for_each(|(j, p)| *p = j);
        let mut first = 0.0;
        for j in 0..k {
            let (p, norm) = (j..k)
                .map(|c| (c, self.qr.view((j, c), (m - j, 1)).norm()))
                .fold((j, -1.0), |best, x| if x.1 > best.1 { x } else { best });
            if j == 0 {
                first = norm;
            }
            if norm <= relative_cutoff * first {
                for c in j..k {
                    self.qr.view_mut((c, c), (m - c, 1)).fill(0.0);
                    self.head[c] = 0.0;
                    self.diag[c] = 0.0;
                }
                return Some(j);
            }
            self.qr.swap_columns(j, p);
            permutation.swap(j, p);
            self.reflect_column(j, norm);
        }
        Some(k)
    }

    /// Factor the matrix already in `qr`, giving columns that are exactly zero from the
    /// diagonal down identity reflectors (a zero-padded matrix factors as its unpadded part).
    fn factor_skipping_zero_columns(&mut self) {
        for j in 0..self.qr.ncols() {
            let norm = self.qr.view((j, j), (self.qr.nrows() - j, 1)).norm();
            if norm > 0.0 {
                self.reflect_column(j, norm);
            } else {
                self.head[j] = 0.0;
                self.diag[j] = 0.0;
            }
        }
    }

    /// Reflect column `j` (of norm `norm` from row `j` down, > 0) onto the diagonal and apply
    /// the reflector to the columns right of it.
    fn reflect_column(&mut self, j: usize, norm: f64) {
        let (m, k) = self.qr.shape();
        let x0 = self.qr[(j, j)];
        let alpha = if x0 > 0.0 { -norm } else { norm };
        // v = x - alpha e1, normalised; stored in column j from row j down.
        self.qr[(j, j)] = x0 - alpha;
        let (left, right) = self.qr.as_mut_slice().split_at_mut((j + 1) * m);
        let v = &mut left[j * m + j..];
        let v_norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        v.iter_mut().for_each(|x| *x /= v_norm);
        for column in right.chunks_exact_mut(m).take(k - j - 1) {
            let column = &mut column[j..];
            let dot: f64 = v.iter().zip(column.iter()).map(|(a, b)| a * b).sum();
            for (x, a) in column.iter_mut().zip(v.iter()) {
                *x -= 2.0 * a * dot;
            }
        }
        self.head[j] = self.qr[(j, j)];
        self.diag[j] = alpha;
    }

    /// `y <- Q^T y` (forward) or `y <- Q y` (reverse).
    fn apply_q(&self, y: &mut [f64], transpose: bool) {
        let (m, k) = self.qr.shape();
        let data = self.qr.as_slice();
        let reflect = |j: usize, y: &mut [f64]| {
            // v = [head_j; column j below the diagonal].
            let below = &data[j * m + j + 1..(j + 1) * m];
            let (first, rest) = y[j..m].split_at_mut(1);
            let head = self.head[j];
            let dot = head * first[0]
                + below
                    .iter()
                    .zip(rest.iter())
                    .map(|(v, x)| v * x)
                    .sum::<f64>();
            first[0] -= 2.0 * head * dot;
            for (x, v) in rest.iter_mut().zip(below) {
                *x -= 2.0 * v * dot;
            }
        };
        if transpose {
            (0..k).for_each(|j| reflect(j, y));
        } else {
            (0..k).rev().for_each(|j| reflect(j, y));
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
        self.solve_leading_rt(self.diag.len(), x);
    }

    /// `x <- R_kk^-T x` on the first `k` entries (`R_kk` the leading `k x k` block of `R`).
    fn solve_leading_rt(&self, k: usize, x: &mut [f64]) {
        for r in 0..k {
            let s: f64 = (0..r).map(|c| self.r(c, r) * x[c]).sum();
            x[r] = (x[r] - s) / self.diag[r];
        }
    }
}

/// Smallest ratio of LU pivots (smallest / largest magnitude) at which a square matrix is
/// inverted by LU; below it the matrix is treated as rank-deficient and inverted by the
/// complete orthogonal decomposition. Exactly rank-deficient Jacobians (e.g. `F_tauw` with a force-free lift)
/// give ratios at rounding level, well-posed ones far above it.
pub(crate) const RANK_DEFICIENT_PIVOT_RATIO: f64 = 1e-15;

/// Directions whose pivoted-QR diagonal is at or below this fraction of the largest are
/// dropped from the minimum-norm inverse of a rank-deficient square matrix (column-pivoted
/// QR reveals the numerical rank like the singular values do).
const SINGULAR_VALUE_CUTOFF: f64 = 1e-10;

/// How [`PseudoInverse::compute`] inverted its matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inversion {
    /// Square and regular: the exact inverse (LU).
    Exact,
    /// Non-square: least-squares or minimum-norm inverse (Householder QR).
    LeastSquares,
    /// Square but rank-deficient: the minimum-norm inverse with `dropped` directions
    /// removed (complete orthogonal decomposition), so steps leave the free directions alone.
    Truncated {
        /// Number of directions treated as singular (the matrix's rank deficiency).
        dropped: usize,
    },
}

/// Buffers for [`PseudoInverse::compute`], sized once.
#[derive(Debug, Clone)]
pub struct PseudoInverse {
    square: DMatrix<f64>,
    pivots: Vec<usize>,
    householder: Householder,
    right: Householder,
    permutation: Vec<usize>,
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
            right: Householder::new(square, square),
            permutation: vec![0; square],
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
    /// minimum-norm inverse (complete orthogonal decomposition) instead of failing: Newton steps with it are the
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
            && pivot_ratio(&self.square) > RANK_DEFICIENT_PIVOT_RATIO
        {
            return self.lu_inverse(h).then_some(Inversion::Exact);
        }
        let rank = self.complete_orthogonal_inverse(a, h)?;
        h.iter()
            .all(|x| x.is_finite())
            .then_some(Inversion::Truncated { dropped: k - rank })
    }

    /// Minimum-norm inverse of a rank-deficient square `a` by the complete orthogonal
    /// decomposition (LAPACK's `xGELSY` scheme): `A P = Q [R1; 0]` by column-pivoted QR cut at
    /// the numerical rank `r`, then `R1^T = Z [S; 0]` by QR, so `A = Q [S^T 0; 0 0] Z^T P^T`
    /// and `pinv(A) = P Z [S^-T 0; 0 0] Q^T`. Returns the rank.
    fn complete_orthogonal_inverse(
        &mut self,
        a: &DMatrix<f64>,
        h: &mut DMatrix<f64>,
    ) -> Option<usize> {
        let n = a.nrows();
        let rank =
            self.householder
                .factor_pivoted(a, &mut self.permutation, SINGULAR_VALUE_CUTOFF)?;
        // R1^T (n x r), zero-padded to n x n: the padding columns get identity reflectors.
        self.square.fill(0.0);
        for i in 0..rank {
            for c in i..n {
                self.square[(c, i)] = self.householder.r(i, c);
            }
        }
        self.right.qr.copy_from(&self.square);
        self.right.factor_skipping_zero_columns();
        for j in 0..n {
            let y = &mut self.column[..n];
            y.fill(0.0);
            y[j] = 1.0;
            self.householder.apply_q(y, true);
            y[rank..].fill(0.0);
            self.right.solve_leading_rt(rank, y);
            self.right.apply_q(y, false);
            for (&row, x) in self.permutation.iter().zip(y.iter()) {
                h[(row, j)] = *x;
            }
        }
        Some(rank)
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
    fn rank_deficient_square_gets_the_minimum_norm_inverse() {
        // Rank 3 of 5: the product of a 5x3 and a 3x5 factor.
        let a = sample(5, 3) * sample(3, 5);
        let mut h = DMatrix::zeros(5, 5);
        let inversion = PseudoInverse::new(5, 5).compute_minimum_norm(&a, &mut h);
        assert_eq!(inversion, Some(Inversion::Truncated { dropped: 2 }));
        let largest = a.clone().singular_values().max();
        let reference = a.clone().pseudo_inverse(1e-12 * largest).unwrap();
        assert!((&h - &reference).norm() < 1e-10 * reference.norm());
    }

    #[test]
    fn singular_is_reported() {
        let a = DMatrix::from_element(3, 3, 1.0);
        let mut h = DMatrix::zeros(3, 3);
        assert!(!PseudoInverse::new(3, 3).compute(&a, &mut h));
    }
}
