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
        for r in k + 1..n {
            let factor = a[(r, k)] / pivot;
            a[(r, k)] = factor;
            if factor != 0.0 {
                for c in k + 1..n {
                    let u = a[(k, c)];
                    a[(r, c)] -= factor * u;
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
    for r in 0..n {
        let mut s = b[r];
        for c in 0..r {
            s -= lu[(r, c)] * b[c];
        }
        b[r] = s;
    }
    for r in (0..n).rev() {
        let mut s = b[r];
        for c in r + 1..n {
            s -= lu[(r, c)] * b[c];
        }
        b[r] = s / lu[(r, r)];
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

/// Buffers for [`PseudoInverse::compute`], sized once.
#[derive(Debug, Clone)]
pub struct PseudoInverse {
    square: DMatrix<f64>,
    pivots: Vec<usize>,
    householder: Householder,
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
            column: vec![0.0; tall],
        }
    }

    /// Write into `h` (`cols x rows`) the inverse of the `rows x cols` matrix `a` when square
    /// (LU), the least-squares inverse `(A^T A)^-1 A^T` when over-determined (rows > cols)
    /// and the minimum-norm inverse `A^T (A A^T)^-1` when under-determined, both by
    /// Householder QR (no squaring of the condition number). False if (numerically)
    /// singular or rank-deficient.
    pub fn compute(&mut self, a: &DMatrix<f64>, h: &mut DMatrix<f64>) -> bool {
        let (m, k) = a.shape();
        if m == k {
            self.square.copy_from(a);
            if !lu_factor(&mut self.square, &mut self.pivots) {
                return false;
            }
            for j in 0..m {
                let rhs = &mut self.column[..k];
                rhs.fill(0.0);
                rhs[j] = 1.0;
                lu_solve(&self.square, &self.pivots, rhs);
                for (r, x) in rhs.iter().enumerate() {
                    h[(r, j)] = *x;
                }
            }
        } else if m > k {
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
