//! The inverse of a bordered block-diagonal ("arrowhead") matrix through the Schur
//! complement of its border, the form of the residual Jacobian when every rod has as many
//! unknowns of its own as distal rows (forward kinetostatics, the force-controlled problem,
//! deflection-based sensing):
//!
//! ```text
//!     [ A_1             B_1 ]        rod 1's distal rows
//!     [      A_2        B_2 ]        rod 2's
//! J = [           ...   ... ]
//!     [             A_n B_n ]
//!     [ C_1 C_2 ... C_n  D  ]        the platform's equilibrium rows
//!       rod 1 ...  rod n  shared (pose or wrench)
//! ```
//!
//! Rod `i`'s rows depend on its own unknowns (`A_i`) and the shared ones (`B_i`); the
//! equilibrium rows on all. With `E_i = A_i^-1 B_i`, `F_i = C_i A_i^-1` and the Schur
//! complement `S = D - sum_i C_i E_i`, the inverse is
//!
//! ```text
//! H_ij = delta_ij A_i^-1 + E_i S^-1 F_j,   H_i* = -E_i S^-1,   H_*j = -S^-1 F_j,   H_** = S^-1
//! ```
//!
//! which costs `n` small LUs and products of `block x border` matrices instead of a dense LU
//! inverse: on the six-legged robots (42 x 42, blocks of 6) about a sixth of the flops.

use nalgebra::DMatrix;

use crate::linalg::{lu_factor, lu_solve, pivot_ratio, RANK_DEFICIENT_PIVOT_RATIO};

/// The shape of an arrowhead matrix: `blocks` diagonal blocks of `block x block`, then
/// `border` shared rows and columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Arrowhead {
    /// Rows (and columns) of each diagonal block.
    pub block: usize,
    /// Number of diagonal blocks.
    pub blocks: usize,
    /// Rows (and columns) of the border.
    pub border: usize,
}

impl Arrowhead {
    /// Rows (and columns) of the whole matrix.
    pub fn size(&self) -> usize {
        self.block * self.blocks + self.border
    }

    /// Whether `a` is square of this size and zero outside the diagonal blocks and the
    /// border (exactly: the Jacobian's structural zeros are never written).
    pub fn fits(&self, a: &DMatrix<f64>) -> bool {
        let (n, b) = (self.size(), self.block);
        let body = b * self.blocks;
        a.shape() == (n, n)
            && (0..body).all(|c| {
                let column = &a.as_slice()[c * n..c * n + body];
                let own = (c / b) * b..(c / b + 1) * b;
                column
                    .iter()
                    .enumerate()
                    .all(|(r, x)| *x == 0.0 || own.contains(&r))
            })
    }
}

/// Buffers for [`ArrowheadInverse::compute`], sized once (no allocation per inverse).
#[derive(Debug, Clone)]
pub struct ArrowheadInverse {
    layout: Arrowhead,
    /// One diagonal block, then its LU factors.
    factors: DMatrix<f64>,
    pivots: Vec<usize>,
    /// `A_i^-1` of every block, side by side (`block x block * blocks`).
    block_inverses: DMatrix<f64>,
    /// `E_i = A_i^-1 B_i`, stacked (`block * blocks x border`).
    e: DMatrix<f64>,
    /// `F_i = C_i A_i^-1`, side by side (`border x block * blocks`).
    f: DMatrix<f64>,
    /// The Schur complement, then its LU factors.
    schur: DMatrix<f64>,
    schur_pivots: Vec<usize>,
    schur_inverse: DMatrix<f64>,
    column: Vec<f64>,
}

impl ArrowheadInverse {
    /// Buffers for matrices of `layout`.
    pub fn new(layout: Arrowhead) -> Self {
        let (b, s) = (layout.block, layout.border);
        let body = b * layout.blocks;
        ArrowheadInverse {
            layout,
            factors: DMatrix::zeros(b, b),
            pivots: vec![0; b],
            block_inverses: DMatrix::zeros(b, body),
            e: DMatrix::zeros(body, s),
            f: DMatrix::zeros(s, body),
            schur: DMatrix::zeros(s, s),
            schur_pivots: vec![0; s],
            schur_inverse: DMatrix::zeros(s, s),
            column: vec![0.0; b.max(s)],
        }
    }

    /// Write the inverse of `a` into `h`. False, with `h` unspecified, when `a` does not
    /// have the layout's zeros ([`Arrowhead::fits`]), a diagonal block or the Schur
    /// complement is (numerically) singular, or the inverse is not finite: the caller then
    /// inverts `a` densely, which also handles rank deficiency.
    pub fn compute(&mut self, a: &DMatrix<f64>, h: &mut DMatrix<f64>) -> bool {
        if !self.layout.fits(a) || h.shape() != a.shape() {
            return false;
        }
        let Arrowhead { block, blocks, .. } = self.layout;
        for i in 0..blocks {
            if !self.eliminate_block(a, i * block) {
                return false;
            }
        }
        self.schur_complement(a) && self.assemble(h)
    }

    /// LU of the block at `(at, at)`, its inverse, `E_i` and `F_i`; false if singular.
    fn eliminate_block(&mut self, a: &DMatrix<f64>, at: usize) -> bool {
        let Arrowhead { block, border, .. } = self.layout;
        let edge = self.layout.size() - border;
        self.factors.copy_from(&a.view((at, at), (block, block)));
        let (factors, pivots, unit) = (&mut self.factors, &mut self.pivots, &mut self.column);
        if !invert_into(factors, pivots, unit, &mut self.block_inverses, at) {
            return false;
        }
        // E_i = A_i^-1 B_i and F_i = C_i A_i^-1, column by column (contiguous axpys).
        let n = self.layout.size();
        let (a, g) = (a.as_slice(), &self.block_inverses.as_slice()[at * block..]);
        let e = self.e.as_mut_slice();
        for c in 0..border {
            let column = &mut e[c * edge + at..c * edge + at + block];
            column.fill(0.0);
            for k in 0..block {
                axpy(
                    column,
                    a[(edge + c) * n + at + k],
                    &g[k * block..(k + 1) * block],
                );
            }
        }
        let f = self.f.as_mut_slice();
        for c in 0..block {
            let column = &mut f[(at + c) * border..(at + c + 1) * border];
            column.fill(0.0);
            for k in 0..block {
                let c_column = &a[(at + k) * n + edge..(at + k + 1) * n];
                axpy(column, g[c * block + k], c_column);
            }
        }
        true
    }

    /// `S = D - sum_i C_i E_i`, its LU and inverse; false if singular.
    fn schur_complement(&mut self, a: &DMatrix<f64>) -> bool {
        let border = self.layout.border;
        let n = self.layout.size();
        let edge = n - border;
        let (a, e) = (a.as_slice(), self.e.as_slice());
        let schur = self.schur.as_mut_slice();
        for c in 0..border {
            let column = &mut schur[c * border..(c + 1) * border];
            column.copy_from_slice(&a[(edge + c) * n + edge..(edge + c + 1) * n]);
            for k in 0..edge {
                axpy(column, -e[c * edge + k], &a[k * n + edge..(k + 1) * n]);
            }
        }
        let (schur, pivots, unit) = (&mut self.schur, &mut self.schur_pivots, &mut self.column);
        invert_into(schur, pivots, unit, &mut self.schur_inverse, 0)
    }

    /// The inverse's blocks from `A_i^-1`, `E_i`, `F_i` and `S^-1`; false if not finite.
    fn assemble(&mut self, h: &mut DMatrix<f64>) -> bool {
        let Arrowhead { block, border, .. } = self.layout;
        let n = self.layout.size();
        let edge = n - border;
        let (e, f, g) = (
            self.e.as_slice(),
            self.f.as_slice(),
            self.block_inverses.as_slice(),
        );
        let s_inverse = self.schur_inverse.as_slice();
        let h = h.as_mut_slice();
        let (body, shared) = h.split_at_mut(edge * n);
        // The shared columns: -E S^-1 over the body rows, S^-1 below.
        for c in 0..border {
            let column = &mut shared[c * n..(c + 1) * n];
            column[..edge].fill(0.0);
            for k in 0..border {
                axpy(
                    &mut column[..edge],
                    -s_inverse[c * border + k],
                    &e[k * edge..(k + 1) * edge],
                );
            }
            column[edge..].copy_from_slice(&s_inverse[c * border..(c + 1) * border]);
        }
        // The body columns: delta_ij A_i^-1 + E_i S^-1 F_j = delta_ij A_i^-1 - H_i* F_j over
        // the body rows, -S^-1 F_j below.
        for c in 0..edge {
            let column = &mut body[c * n..(c + 1) * n];
            column.fill(0.0);
            let own = (c / block) * block;
            column[own..own + block].copy_from_slice(&g[c * block..(c + 1) * block]);
            let f_column = &f[c * border..(c + 1) * border];
            for (k, &x) in f_column.iter().enumerate() {
                let h_shared = &shared[k * n..(k + 1) * n];
                axpy(&mut column[..edge], -x, &h_shared[..edge]);
                axpy(
                    &mut column[edge..],
                    -x,
                    &s_inverse[k * border..(k + 1) * border],
                );
            }
        }
        h.iter().all(|x| x.is_finite())
    }
}

/// Factor the square `m` in place (LU) and write its inverse into the columns of `out`
/// from `at` on; false if it is (numerically) singular. `unit` holds at least a column.
fn invert_into(
    m: &mut DMatrix<f64>,
    pivots: &mut [usize],
    unit: &mut [f64],
    out: &mut DMatrix<f64>,
    at: usize,
) -> bool {
    let size = m.nrows();
    if !(lu_factor(m, pivots) && pivot_ratio(m) > RANK_DEFICIENT_PIVOT_RATIO) {
        return false;
    }
    let unit = &mut unit[..size];
    for j in 0..size {
        unit.fill(0.0);
        unit[j] = 1.0;
        lu_solve(m, pivots, unit);
        out.column_mut(at + j).copy_from_slice(unit);
    }
    true
}

/// `y += alpha x`.
fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += alpha * x;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::{Inversion, PseudoInverse};
    use proptest::prelude::*;

    const LAYOUT: Arrowhead = Arrowhead {
        block: 3,
        blocks: 4,
        border: 2,
    };

    /// An arrowhead matrix of `layout` whose free entries come from `values` (cycled).
    fn arrowhead(layout: Arrowhead, values: &[f64]) -> DMatrix<f64> {
        let (n, b) = (layout.size(), layout.block);
        let edge = b * layout.blocks;
        let mut next = values.iter().cycle();
        DMatrix::from_fn(n, n, |r, c| {
            let free = r >= edge || c >= edge || r / b == c / b;
            match free {
                true => *next.next().unwrap_or(&1.0),
                false => 0.0,
            }
        })
    }

    /// `count` values in `[-1, 1)` from a linear congruential generator.
    fn pseudo_random(count: usize) -> Vec<f64> {
        let mut state: u64 = 0x2545_f491_4f6c_dd1d;
        (0..count)
            .map(|_| {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1);
                (state >> 11) as f64 / (1_u64 << 52) as f64 - 1.0
            })
            .collect()
    }

    fn dense_inverse(a: &DMatrix<f64>) -> (Option<Inversion>, DMatrix<f64>) {
        let n = a.nrows();
        let mut h = DMatrix::zeros(n, n);
        let inversion = PseudoInverse::new(n, n).compute_minimum_norm(a, &mut h);
        (inversion, h)
    }

    #[test]
    fn the_inverse_of_an_arrowhead_is_the_dense_one() {
        let values = pseudo_random(97);
        let a = arrowhead(LAYOUT, &values);
        let mut h = DMatrix::zeros(14, 14);
        assert!(ArrowheadInverse::new(LAYOUT).compute(&a, &mut h));
        let (inversion, dense) = dense_inverse(&a);
        assert_eq!(inversion, Some(Inversion::Exact));
        assert!((&h - &dense).norm() < 1e-10 * dense.norm());
        assert!((&a * &h - DMatrix::identity(14, 14)).norm() < 1e-10);
    }

    #[test]
    fn a_nonzero_outside_the_layout_is_refused() {
        let values: Vec<f64> = (1..50).map(f64::from).collect();
        let mut a = arrowhead(LAYOUT, &values);
        assert!(LAYOUT.fits(&a));
        a[(0, 3)] = 1e-300;
        assert!(!LAYOUT.fits(&a));
        let mut h = DMatrix::zeros(14, 14);
        assert!(!ArrowheadInverse::new(LAYOUT).compute(&a, &mut h));
        let wrong_size = DMatrix::identity(13, 13);
        assert!(!LAYOUT.fits(&wrong_size));
    }

    #[test]
    fn a_singular_block_or_schur_complement_is_left_to_the_dense_inverse() {
        let values = pseudo_random(97);
        let mut singular_block = arrowhead(LAYOUT, &values);
        // Block 1's first row equals its second: the block (not the matrix) is singular.
        for c in 3..6 {
            singular_block[(3, c)] = singular_block[(4, c)];
        }
        let mut h = DMatrix::zeros(14, 14);
        let mut inverse = ArrowheadInverse::new(LAYOUT);
        assert!(!inverse.compute(&singular_block, &mut h));
        // A border row of zeros: the Schur complement (and the matrix) is singular.
        let mut singular_schur = arrowhead(LAYOUT, &values);
        singular_schur.row_mut(13).fill(0.0);
        assert!(!inverse.compute(&singular_schur, &mut h));
        let dense = dense_inverse(&singular_schur).0;
        assert_eq!(dense, Some(Inversion::Truncated { dropped: 1 }));
    }

    proptest! {
        /// Diagonally dominant arrowheads of any layout: `H A = I`.
        #[test]
        fn the_inverse_inverts(
            block in 1_usize..7,
            blocks in 1_usize..7,
            border in 1_usize..7,
            values in proptest::collection::vec(-1.0_f64..1.0, 1..64),
        ) {
            let layout = Arrowhead { block, blocks, border };
            let n = layout.size();
            let mut a = arrowhead(layout, &values);
            for k in 0..n {
                a[(k, k)] += 2.0 * n as f64;
            }
            let mut h = DMatrix::zeros(n, n);
            prop_assert!(ArrowheadInverse::new(layout).compute(&a, &mut h));
            prop_assert!((&h * &a - DMatrix::identity(n, n)).norm() < 1e-12 * n as f64);
        }
    }
}
