//! A symmetric positive definite banded matrix built from 3x3 blocks, its Cholesky factor,
//! solves with it, and the band of its inverse (Takahashi's recursion), which gives the
//! posterior covariance of each frame without forming the whole inverse. Every step costs
//! `O(n p^2)` for `n` unknowns and half-bandwidth `p`: a trajectory's normal equations have
//! `p = 3 * order + 2`, so a 2000-frame bone solves in well under a millisecond per pass.

use glam::{DMat3, DVec3};

/// A symmetric `n x n` matrix whose entries vanish more than `p` places off the diagonal,
/// stored as its lower band row by row (`band[i * (p + 1) + (i - j)]` holds entry `(i, j)`).
#[derive(Debug, Clone, PartialEq)]
pub struct BandedMatrix {
    n: usize,
    p: usize,
    band: Vec<f64>,
}

/// The matrix was not positive definite: the pivot of unknown `index` was not positive.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the normal equations are not positive definite at unknown {index}")]
pub struct NotPositiveDefinite {
    /// The unknown whose pivot failed.
    pub index: usize,
}

impl BandedMatrix {
    /// The zero matrix of `blocks` 3x3 blocks with `block_bandwidth` blocks either side of
    /// the diagonal.
    pub fn zeros(blocks: usize, block_bandwidth: usize) -> Self {
        let n = 3 * blocks;
        let p = 3 * block_bandwidth + 2;
        Self {
            n,
            p,
            band: vec![0.0; n * (p + 1)],
        }
    }

    fn at(&self, i: usize, j: usize) -> f64 {
        self.band[i * (self.p + 1) + (i - j)]
    }

    fn at_mut(&mut self, i: usize, j: usize) -> &mut f64 {
        &mut self.band[i * (self.p + 1) + (i - j)]
    }

    /// Adds `m` at block `(row, col)` and its transpose at `(col, row)`; a diagonal block
    /// (`row == col`) must be symmetric and is added once. Panics when the block lies outside
    /// the band (a caller's bug, never input).
    pub fn add_block(&mut self, row: usize, col: usize, m: DMat3) {
        let (hi, lo, m) = if row >= col {
            (row, col, m)
        } else {
            (col, row, m.transpose())
        };
        assert!(3 * (hi - lo) + 2 <= self.p, "block outside the band");
        for r in 0..3 {
            for c in 0..3 {
                let (i, j) = (3 * hi + r, 3 * lo + c);
                if i >= j {
                    *self.at_mut(i, j) += m.col(c)[r];
                }
            }
        }
    }

    /// The Cholesky factor `L` (`A = L L^T`, `L` lower triangular with the same band).
    pub fn cholesky(mut self) -> Result<Cholesky, NotPositiveDefinite> {
        let p = self.p;
        for i in 0..self.n {
            let first = i.saturating_sub(p);
            for j in first..=i {
                let mut s = self.at(i, j);
                for k in first.max(j.saturating_sub(p))..j {
                    s -= self.at(i, k) * self.at(j, k);
                }
                if i == j {
                    if !(s > 0.0 && s.is_finite()) {
                        return Err(NotPositiveDefinite { index: i });
                    }
                    *self.at_mut(i, i) = s.sqrt();
                } else {
                    *self.at_mut(i, j) = s / self.at(j, j);
                }
            }
        }
        Ok(Cholesky { l: self })
    }
}

/// The Cholesky factor of a [`BandedMatrix`].
#[derive(Debug, Clone, PartialEq)]
pub struct Cholesky {
    l: BandedMatrix,
}

impl Cholesky {
    /// Solves `A x = b` in place (`b` becomes `x`); `b` has one value per unknown.
    pub fn solve(&self, b: &mut [f64]) {
        let (n, p) = (self.l.n, self.l.p);
        for i in 0..n {
            let mut s = b[i];
            let start = i.saturating_sub(p);
            for (k, &bk) in b.iter().enumerate().take(i).skip(start) {
                s -= self.l.at(i, k) * bk;
            }
            b[i] = s / self.l.at(i, i);
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for (k, &bk) in b.iter().enumerate().take((i + p + 1).min(n)).skip(i + 1) {
                s -= self.l.at(k, i) * bk;
            }
            b[i] = s / self.l.at(i, i);
        }
    }

    /// `ln det A`.
    pub fn log_det(&self) -> f64 {
        2.0 * (0..self.l.n).map(|i| self.l.at(i, i).ln()).sum::<f64>()
    }

    /// The diagonal 3x3 blocks of `A^-1`, one per block of the matrix, from the band of the
    /// inverse: with `A = L L^T`, `S = A^-1` satisfies `S = L^-T L^-1`, so going up from the
    /// last row, `S_ij = (delta_ij / L_ii - sum_{k>i} L_ki S_kj) / L_ii` needs only entries of
    /// `S` inside the band.
    pub fn inverse_diagonal_blocks(&self) -> Vec<DMat3> {
        let (n, p) = (self.l.n, self.l.p);
        let mut s = BandedMatrix {
            n,
            p,
            band: vec![0.0; self.l.band.len()],
        };
        let sym =
            |s: &BandedMatrix, a: usize, b: usize| if a >= b { s.at(a, b) } else { s.at(b, a) };
        for i in (0..n).rev() {
            let last = (i + p).min(n - 1);
            let lii = self.l.at(i, i);
            for j in (i + 1..=last).rev() {
                let mut sum = 0.0;
                for k in i + 1..=last {
                    sum += self.l.at(k, i) * sym(&s, k, j);
                }
                *s.at_mut(j, i) = -sum / lii;
            }
            let mut sum = 0.0;
            for k in i + 1..=last {
                sum += self.l.at(k, i) * s.at(k, i);
            }
            *s.at_mut(i, i) = (1.0 / lii - sum) / lii;
        }
        (0..n / 3)
            .map(|b| {
                let col = |c: usize| {
                    DVec3::new(
                        sym(&s, 3 * b, 3 * b + c),
                        sym(&s, 3 * b + 1, 3 * b + c),
                        sym(&s, 3 * b + 2, 3 * b + c),
                    )
                };
                DMat3::from_cols(col(0), col(1), col(2))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// A random-looking SPD block-banded matrix and its dense copy.
    fn sample(blocks: usize, bandwidth: usize) -> (BandedMatrix, DMatrix<f64>) {
        let mut a = BandedMatrix::zeros(blocks, bandwidth);
        let n = 3 * blocks;
        let mut dense = DMatrix::<f64>::zeros(n, n);
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for r in 0..blocks {
            for c in r.saturating_sub(bandwidth)..=r {
                let mut m = DMat3::from_cols_array(&std::array::from_fn(|_| next()));
                if r == c {
                    m = m * m.transpose() + DMat3::IDENTITY * 3.0 * (bandwidth + 1) as f64;
                }
                a.add_block(r, c, m);
                for i in 0..3 {
                    for j in 0..3 {
                        let v = m.col(j)[i];
                        dense[(3 * r + i, 3 * c + j)] += v;
                        if r != c {
                            dense[(3 * c + j, 3 * r + i)] += v;
                        }
                    }
                }
            }
        }
        (a, dense)
    }

    #[test]
    fn solve_and_inverse_blocks_match_a_dense_inverse() {
        for bandwidth in [1, 2, 3] {
            let (a, dense) = sample(9, bandwidth);
            let n = dense.nrows();
            let chol = a.cholesky().unwrap();
            let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
            let mut x = b.clone();
            chol.solve(&mut x);
            let residual = &dense * nalgebra::DVector::from_vec(x) - nalgebra::DVector::from_vec(b);
            assert!(residual.amax() < 1e-10, "{}", residual.amax());
            let det = dense.clone().determinant();
            assert!((chol.log_det() - det.ln()).abs() < 1e-9);
            let inv = dense.clone().try_inverse().unwrap();
            for (k, block) in chol.inverse_diagonal_blocks().iter().enumerate() {
                for i in 0..3 {
                    for j in 0..3 {
                        let want = inv[(3 * k + i, 3 * k + j)];
                        assert!((block.col(j)[i] - want).abs() < 1e-12, "{k} {i} {j}");
                    }
                }
            }
        }
    }

    #[test]
    fn an_indefinite_matrix_is_refused() {
        let mut a = BandedMatrix::zeros(2, 1);
        a.add_block(0, 0, DMat3::IDENTITY);
        a.add_block(1, 1, DMat3::IDENTITY);
        a.add_block(1, 0, DMat3::IDENTITY * 2.0);
        assert_eq!(a.cholesky().unwrap_err().index, 3);
    }
}
