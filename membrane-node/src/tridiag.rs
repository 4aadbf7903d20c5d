//! Tridiagonal solves: factorise once, solve many (the step matrix is constant while dt is).
//!
//! The Thomas algorithm does no pivoting; it is stable for the diagonally dominant or
//! symmetric positive definite matrices the membrane solvers build. The cyclic variant
//! (periodic ends) reduces to two Thomas solves by Sherman–Morrison, one of them done at
//! factorisation time.

use thiserror::Error;

/// A pivot this small relative to the terms it came from is round-off, i.e. zero.
const CANCELLATION: f64 = 64.0 * f64::EPSILON;

/// A zero (or non-finite) pivot: the matrix is singular or not suited to elimination without pivoting.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[error("tridiagonal matrix is singular: pivot {pivot} at row {row}")]
pub struct Singular {
    pub row: usize,
    pub pivot: f64,
}

/// LU factors of a tridiagonal matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Thomas {
    /// A[i+1][i].
    sub: Vec<f64>,
    /// U[i][i+1] / U[i][i] (the scaled superdiagonal of the unit-upper factor).
    sup_scaled: Vec<f64>,
    /// 1 / U[i][i].
    inv_pivot: Vec<f64>,
}

impl Thomas {
    /// `sub[i] = A[i+1][i]`, `diag[i] = A[i][i]`, `sup[i] = A[i][i+1]`; sub and sup have n - 1 entries.
    pub fn new(sub: &[f64], diag: &[f64], sup: &[f64]) -> Result<Self, Singular> {
        let mut me = Self {
            sub: Vec::new(),
            sup_scaled: Vec::new(),
            inv_pivot: Vec::new(),
        };
        me.refactor(sub, diag, sup)?;
        Ok(me)
    }

    /// Factorise another matrix in the storage of this one (solvers that change the matrix
    /// every iteration need no allocation).
    pub fn refactor(&mut self, sub: &[f64], diag: &[f64], sup: &[f64]) -> Result<(), Singular> {
        let n = diag.len();
        assert!(
            sub.len() + 1 == n.max(1) && sup.len() + 1 == n.max(1),
            "tridiagonal bands must have n - 1 entries"
        );
        let (sup_scaled, inv_pivot) = (&mut self.sup_scaled, &mut self.inv_pivot);
        sup_scaled.clear();
        sup_scaled.resize(n.saturating_sub(1), 0.0);
        inv_pivot.clear();
        inv_pivot.resize(n, 0.0);
        for i in 0..n {
            let pivot = if i == 0 {
                diag[0]
            } else {
                diag[i] - sub[i - 1] * sup_scaled[i - 1]
            };
            let scale = if i == 0 {
                diag[0].abs()
            } else {
                diag[i].abs() + (sub[i - 1] * sup_scaled[i - 1]).abs()
            };
            if !pivot.is_finite() || pivot.abs() <= CANCELLATION * scale {
                return Err(Singular { row: i, pivot });
            }
            inv_pivot[i] = 1.0 / pivot;
            if i + 1 < n {
                sup_scaled[i] = sup[i] * inv_pivot[i];
            }
        }
        self.sub.clear();
        self.sub.extend_from_slice(sub);
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.inv_pivot.len()
    }

    pub fn is_empty(&self) -> bool {
        self.inv_pivot.is_empty()
    }

    /// Overwrites `rhs` with A^{-1} rhs.
    pub fn solve_in_place(&self, rhs: &mut [f64]) {
        let n = self.len();
        assert_eq!(rhs.len(), n, "right-hand side length must match the matrix");
        if n == 0 {
            return;
        }
        rhs[0] *= self.inv_pivot[0];
        for i in 1..n {
            rhs[i] = (rhs[i] - self.sub[i - 1] * rhs[i - 1]) * self.inv_pivot[i];
        }
        for i in (0..n - 1).rev() {
            rhs[i] -= self.sup_scaled[i] * rhs[i + 1];
        }
    }
}

/// Factors of a cyclic tridiagonal matrix: the bands plus the corners `A[0][n-1]`, `A[n-1][0]`.
///
/// Writes A = T + u v^T with u = (g, 0, .., 0, bottom_left), v = (1, 0, .., 0, top_right / g),
/// g = `-A[0][0]`, so T is tridiagonal and stays diagonally dominant when A is;
/// then A^{-1} r = y - q (v^T y) / (1 + v^T q) with y = T^{-1} r, q = T^{-1} u.
#[derive(Debug, Clone, PartialEq)]
pub struct CyclicThomas {
    inner: Thomas,
    /// T^{-1} u.
    q: Vec<f64>,
    /// The last entry of v (its first is 1).
    v_last: f64,
    /// 1 + v^T q.
    denominator: f64,
}

impl CyclicThomas {
    /// Bands as for [`Thomas::new`]; the corners add to them (for n = 2 they fall on the bands).
    pub fn new(sub: &[f64], diag: &[f64], sup: &[f64], top_right: f64, bottom_left: f64) -> Result<Self, Singular> {
        let n = diag.len();
        assert!(n >= 2, "a cyclic tridiagonal matrix needs at least 2 rows");
        let g = if diag[0] == 0.0 { -1.0 } else { -diag[0] };
        let mut t_diag = diag.to_vec();
        t_diag[0] -= g;
        t_diag[n - 1] -= bottom_left * top_right / g;
        let inner = Thomas::new(sub, &t_diag, sup)?;
        let mut q = vec![0.0; n];
        q[0] = g;
        q[n - 1] = bottom_left;
        inner.solve_in_place(&mut q);
        let v_last = top_right / g;
        let denominator = 1.0 + q[0] + v_last * q[n - 1];
        let scale = 1.0 + q[0].abs() + (v_last * q[n - 1]).abs();
        if !denominator.is_finite() || denominator.abs() <= CANCELLATION * scale {
            return Err(Singular {
                row: n - 1,
                pivot: denominator,
            });
        }
        Ok(Self {
            inner,
            q,
            v_last,
            denominator,
        })
    }

    pub fn len(&self) -> usize {
        self.inner.len()
    }

    pub fn is_empty(&self) -> bool {
        self.inner.is_empty()
    }

    /// Overwrites `rhs` with A^{-1} rhs.
    pub fn solve_in_place(&self, rhs: &mut [f64]) {
        self.inner.solve_in_place(rhs);
        let n = rhs.len();
        let factor = (rhs[0] + self.v_last * rhs[n - 1]) / self.denominator;
        for (r, q) in rhs.iter_mut().zip(&self.q) {
            *r -= factor * q;
        }
    }
}

/// Either kind of factorisation, so a solver need not care which boundary it has.
#[derive(Debug, Clone, PartialEq)]
pub enum Factor {
    Plain(Thomas),
    Cyclic(CyclicThomas),
}

impl Factor {
    /// Factorise the symmetric tridiagonal Toeplitz matrix with `diag` on the diagonal and `off`
    /// beside it, cyclic (corners = `off`) if asked.
    pub fn symmetric_toeplitz(n: usize, diag: f64, off: f64, cyclic: bool) -> Result<Self, Singular> {
        let d = vec![diag; n];
        let o = vec![off; n.saturating_sub(1)];
        if cyclic {
            CyclicThomas::new(&o, &d, &o, off, off).map(Factor::Cyclic)
        } else {
            Thomas::new(&o, &d, &o).map(Factor::Plain)
        }
    }

    pub fn solve_in_place(&self, rhs: &mut [f64]) {
        match self {
            Factor::Plain(f) => f.solve_in_place(rhs),
            Factor::Cyclic(f) => f.solve_in_place(rhs),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic values in [-1, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// Gaussian elimination with partial pivoting on a dense copy.
    fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
        let n = b.len();
        for k in 0..n {
            let p = (k..n).max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs())).unwrap();
            a.swap(k, p);
            b.swap(k, p);
            let (top, bottom) = a.split_at_mut(k + 1);
            let pivot_row = &top[k];
            for (offset, row) in bottom.iter_mut().enumerate() {
                let m = row[k] / pivot_row[k];
                for (x, y) in row[k..].iter_mut().zip(&pivot_row[k..]) {
                    *x -= m * y;
                }
                b[k + 1 + offset] -= m * b[k];
            }
        }
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            let s: f64 = (i + 1..n).map(|j| a[i][j] * x[j]).sum();
            x[i] = (b[i] - s) / a[i][i];
        }
        x
    }

    fn bands(rng: &mut Lcg, n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let sub: Vec<f64> = (0..n - 1).map(|_| rng.next()).collect();
        let sup: Vec<f64> = (0..n - 1).map(|_| rng.next()).collect();
        // Diagonally dominant, not symmetric.
        let diag: Vec<f64> = (0..n).map(|_| 3.0 + rng.next()).collect();
        (sub, diag, sup)
    }

    fn dense(sub: &[f64], diag: &[f64], sup: &[f64], corners: Option<(f64, f64)>) -> Vec<Vec<f64>> {
        let n = diag.len();
        let mut a = vec![vec![0.0; n]; n];
        for i in 0..n {
            a[i][i] = diag[i];
            if i + 1 < n {
                a[i + 1][i] = sub[i];
                a[i][i + 1] = sup[i];
            }
        }
        if let Some((top_right, bottom_left)) = corners {
            a[0][n - 1] += top_right;
            a[n - 1][0] += bottom_left;
        }
        a
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn thomas_matches_dense_solve() {
        let mut rng = Lcg(7);
        for n in [1, 2, 3, 10, 57] {
            let (sub, diag, sup) = bands(&mut rng, n);
            let b: Vec<f64> = (0..n).map(|_| rng.next()).collect();
            let f = Thomas::new(&sub, &diag, &sup).unwrap();
            let mut x = b.clone();
            f.solve_in_place(&mut x);
            let reference = dense_solve(dense(&sub, &diag, &sup, None), b);
            assert!(max_diff(&x, &reference) < 1e-13, "n = {n}");
        }
    }

    #[test]
    fn cyclic_matches_dense_solve() {
        let mut rng = Lcg(11);
        for n in [2, 3, 4, 31] {
            let (sub, diag, sup) = bands(&mut rng, n);
            let (top_right, bottom_left) = (rng.next(), rng.next());
            let b: Vec<f64> = (0..n).map(|_| rng.next()).collect();
            let f = CyclicThomas::new(&sub, &diag, &sup, top_right, bottom_left).unwrap();
            let mut x = b.clone();
            f.solve_in_place(&mut x);
            let reference = dense_solve(dense(&sub, &diag, &sup, Some((top_right, bottom_left))), b);
            assert!(max_diff(&x, &reference) < 1e-13, "n = {n}");
        }
    }

    #[test]
    fn one_factorisation_serves_many_right_hand_sides() {
        let mut rng = Lcg(3);
        let n = 20;
        let f = Factor::symmetric_toeplitz(n, 2.5, -1.0, true).unwrap();
        let a = dense(
            &vec![-1.0; n - 1],
            &vec![2.5; n],
            &vec![-1.0; n - 1],
            Some((-1.0, -1.0)),
        );
        for _ in 0..5 {
            let b: Vec<f64> = (0..n).map(|_| rng.next()).collect();
            let mut x = b.clone();
            f.solve_in_place(&mut x);
            assert!(max_diff(&x, &dense_solve(a.clone(), b)) < 1e-13);
        }
    }

    #[test]
    fn singular_matrices_are_reported() {
        // [[1, 1], [1, 1]]
        assert!(Thomas::new(&[1.0], &[1.0, 1.0], &[1.0]).is_err());
        // The cyclic Laplacian has the constants in its kernel.
        assert!(Factor::symmetric_toeplitz(8, 2.0, -1.0, true).is_err());
    }
}
