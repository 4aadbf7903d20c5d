//! Aitken's dynamic under-relaxation (Irons & Tuck; Küttler & Wall 2008):
//! omega_k = -omega_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2, r = H(x) - x.
//! The first iteration of each step uses the initial factor, capped in size by the last
//! step's final one and with its sign, as preCICE does.

use super::Acceleration;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aitken {
    initial: f64,
    omega: f64,
    previous_residual: Option<Vec<f64>>,
}

impl Aitken {
    pub fn new(initial: f64) -> Self {
        Self {
            initial,
            omega: initial,
            previous_residual: None,
        }
    }
}

impl Acceleration for Aitken {
    fn next(&mut self, x: &[f64], hx: &[f64], next: &mut [f64]) {
        let r: Vec<f64> = hx.iter().zip(x).map(|(h, a)| h - a).collect();
        match &self.previous_residual {
            None => self.omega = self.initial.min(self.omega.abs()).copysign(self.omega),
            Some(prev) => {
                let (mut num, mut den) = (0.0, 0.0);
                for (ri, pi) in r.iter().zip(prev) {
                    let d = ri - pi;
                    num += pi * d;
                    den += d * d;
                }
                if den > 0.0 {
                    self.omega = -self.omega * num / den;
                }
            }
        }
        for ((n, a), ri) in next.iter_mut().zip(x).zip(&r) {
            *n = a + self.omega * ri;
        }
        self.previous_residual = Some(r);
    }

    fn end_step(&mut self) {
        self.previous_residual = None;
    }

    fn relaxation(&self) -> f64 {
        self.omega
    }

    fn memory(&self) -> super::Memory {
        super::Memory::Aitken(self.clone())
    }

    fn recall(&mut self, memory: super::Memory) -> Result<(), String> {
        match memory {
            super::Memory::Aitken(a) => {
                *self = a;
                Ok(())
            }
            m => Err(m.mismatch("aitken")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coupling::test_problem::iterations;

    #[test]
    fn aitken_converges_where_plain_iteration_diverges() {
        let its = iterations(&mut Aitken::new(0.5), 20, 4.0, 200).expect("Aitken converges");
        assert!(its < 60, "{its} iterations");
    }
}
