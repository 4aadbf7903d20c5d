//! IQN-ILS, the interface quasi-Newton method with an inverse Jacobian from a least-squares
//! model (Degroote, Bathe & Vierendeels 2009), as in preCICE: from the differences of past
//! residuals V = [Δr] and outputs W = [Δ H(x)], solve min |V α + r_k| and take
//! x_{k+1} = H(x_k) + W α. Columns from the last `reuse` converged steps are kept, and
//! columns that are nearly linearly dependent on newer ones are dropped by preCICE's QR2
//! filter: a column whose part orthogonal to the newer columns (the QR diagonal) is below
//! `filter` times its own norm. The fluid's response is noisy (particles, sub-steps), so
//! nearly dependent columns are common, and with them the least-squares model takes wild
//! steps.

use super::Acceleration;
use nalgebra::{DMatrix, DVector};
use std::collections::VecDeque;

/// The QR2 filter's limit, as preCICE's tutorials use it.
const QR2_LIMIT: f64 = 1e-2;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IqnIls {
    /// Relaxation of the first iteration when there are no columns yet.
    initial: f64,
    reuse: usize,
    filter: f64,
    /// Columns of this step, newest last: (Δr, ΔH).
    current: Vec<(Vec<f64>, Vec<f64>)>,
    /// Columns of the last `reuse` steps, newest first.
    past: VecDeque<Vec<(Vec<f64>, Vec<f64>)>>,
    last: Option<(Vec<f64>, Vec<f64>)>,
    omega: f64,
}

impl IqnIls {
    pub fn new(initial: f64, reuse: usize) -> Self {
        Self {
            initial,
            reuse,
            filter: QR2_LIMIT,
            current: Vec::new(),
            past: VecDeque::new(),
            last: None,
            omega: initial,
        }
    }
}

impl Acceleration for IqnIls {
    fn next(&mut self, x: &[f64], hx: &[f64], next: &mut [f64]) {
        let r: Vec<f64> = hx.iter().zip(x).map(|(h, a)| h - a).collect();
        if let Some((r_prev, h_prev)) = &self.last {
            let dr: Vec<f64> = r.iter().zip(r_prev).map(|(a, b)| a - b).collect();
            let dh: Vec<f64> = hx.iter().zip(h_prev).map(|(a, b)| a - b).collect();
            self.current.push((dr, dh));
        }
        self.last = Some((r.clone(), hx.to_vec()));
        // newest columns first, so the dependency filter keeps the most recent information
        let cols: Vec<&(Vec<f64>, Vec<f64>)> = self.current.iter().rev().chain(self.past.iter().flatten()).collect();
        match solve(&cols, &r, self.filter) {
            Some((alpha, kept)) => {
                next.copy_from_slice(hx);
                for (a, c) in alpha.iter().zip(kept) {
                    for (n, w) in next.iter_mut().zip(&cols[c].1) {
                        *n += a * w;
                    }
                }
                self.omega = 1.0;
            }
            None => {
                for ((n, a), ri) in next.iter_mut().zip(x).zip(&r) {
                    *n = a + self.initial * ri;
                }
                self.omega = self.initial;
            }
        }
    }

    fn end_step(&mut self) {
        if self.reuse > 0 && !self.current.is_empty() {
            self.past.push_front(std::mem::take(&mut self.current));
            self.past.truncate(self.reuse);
        }
        self.current.clear();
        self.last = None;
    }

    fn relaxation(&self) -> f64 {
        self.omega
    }

    fn restart(&mut self) {
        self.current.clear();
        self.past.clear();
        self.last = None;
    }

    fn memory(&self) -> super::Memory {
        super::Memory::IqnIls(self.clone())
    }

    fn recall(&mut self, memory: super::Memory) -> Result<(), String> {
        match memory {
            super::Memory::IqnIls(a) => {
                *self = a;
                Ok(())
            }
            m => Err(m.mismatch("iqnils")),
        }
    }
}

/// Least squares min |V α + r| over the columns that pass the QR filter; returns α and the
/// indices (into `cols`) of the columns it belongs to. None if no column is usable.
fn solve(cols: &[&(Vec<f64>, Vec<f64>)], r: &[f64], filter: f64) -> Option<(Vec<f64>, Vec<usize>)> {
    let m = r.len();
    let mut kept: Vec<usize> = (0..cols.len().min(m)).collect();
    let norms: Vec<f64> = cols.iter().map(|c| c.0.iter().map(|a| a * a).sum::<f64>().sqrt()).collect();
    loop {
        if kept.is_empty() {
            return None;
        }
        let v = DMatrix::from_fn(m, kept.len(), |i, j| cols[kept[j]].0[i]);
        let qr = v.qr();
        let rr = qr.r();
        let diag: Vec<f64> = (0..kept.len()).map(|j| rr[(j, j)].abs()).collect();
        // Drop the columns that are (nearly) dependent on the newer ones, then retry. A
        // column's diagonal depends on the newer columns only, and dropping a column can
        // only raise the older ones', so dropping them all at once keeps the set that
        // dropping the oldest one at a time would: one QR more, not one per column.
        let dependent: Vec<bool> = (0..kept.len()).map(|j| diag[j].is_nan() || diag[j] <= filter * norms[kept[j]]).collect();
        if dependent.iter().any(|&d| d) {
            kept = kept.iter().zip(&dependent).filter(|(_, &d)| !d).map(|(&c, _)| c).collect();
            continue;
        }
        let rhs = -(qr.q().transpose() * DVector::from_column_slice(r));
        let alpha = rr.solve_upper_triangular(&rhs)?;
        return Some((alpha.iter().copied().collect(), kept));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coupling::test_problem::iterations;

    #[test]
    fn iqn_ils_solves_a_linear_problem_in_about_n_iterations() {
        // a linear H in 8 unknowns: the least-squares Jacobian is exact after 8 columns; the
        // QR2 filter drops the late columns that add under 1 % of a new direction, which costs
        // a few more passes (13; with no filter at most 11)
        let its = iterations(&mut IqnIls::new(0.1, 0), 8, 4.0, 100).expect("IQN-ILS converges");
        assert!(its <= 8 + 5, "{its} iterations");
    }

    /// The filter as preCICE states it: drop the oldest dependent column, factor again,
    /// repeat. `solve` drops all at once; it must keep the same columns.
    fn kept_one_at_a_time(cols: &[&(Vec<f64>, Vec<f64>)], filter: f64) -> Vec<usize> {
        let mut kept: Vec<usize> = (0..cols.len()).collect();
        loop {
            let v = DMatrix::from_fn(cols[0].0.len(), kept.len(), |i, j| cols[kept[j]].0[i]);
            let rr = v.qr().r();
            let norm = |j: usize| cols[kept[j]].0.iter().map(|a| a * a).sum::<f64>().sqrt();
            match (0..kept.len()).rev().find(|&j| rr[(j, j)].abs() <= filter * norm(j)) {
                Some(j) => {
                    kept.remove(j);
                }
                None => return kept,
            }
        }
    }

    #[test]
    fn the_filter_drops_the_same_columns_at_once_as_one_at_a_time() {
        // 12 columns in 20 unknowns, every third nearly a combination of the two before it
        let mut seed = 7u64;
        let mut rand = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut cols: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for c in 0..12 {
            let col: Vec<f64> = if c % 3 == 2 {
                let (a, b) = (&cols[c - 1].0, &cols[c - 2].0);
                a.iter().zip(b).map(|(x, y)| 0.7 * x - 0.4 * y + 1e-3 * rand()).collect()
            } else {
                (0..20).map(|_| rand()).collect()
            };
            cols.push((col, vec![0.0; 20]));
        }
        let refs: Vec<&(Vec<f64>, Vec<f64>)> = cols.iter().collect();
        let r: Vec<f64> = (0..20).map(|_| rand()).collect();
        let (_, kept) = solve(&refs, &r, QR2_LIMIT).expect("columns left");
        assert_eq!(kept, kept_one_at_a_time(&refs, QR2_LIMIT));
        assert_eq!(kept.len(), 8, "the four dependent columns dropped: {kept:?}");
    }

    #[test]
    fn iqn_ils_reuse_speeds_up_the_next_step() {
        let mut acc = IqnIls::new(0.1, 4);
        let first = iterations(&mut acc, 30, 4.0, 200).expect("converges");
        acc.end_step();
        let second = iterations(&mut acc, 30, 4.0, 200).expect("converges");
        assert!(second < first, "reuse: {second} iterations after {first}");
    }
}
