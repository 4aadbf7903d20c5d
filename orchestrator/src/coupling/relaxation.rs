//! Constant under-relaxation: x_{k+1} = x_k + omega (H(x_k) - x_k).

use super::Acceleration;

pub struct Constant {
    pub omega: f64,
}

impl Acceleration for Constant {
    fn next(&mut self, x: &[f64], hx: &[f64], next: &mut [f64]) {
        for ((n, a), b) in next.iter_mut().zip(x).zip(hx) {
            *n = a + self.omega * (b - a);
        }
    }

    fn end_step(&mut self) {}

    fn relaxation(&self) -> f64 {
        self.omega
    }

    fn memory(&self) -> super::Memory {
        super::Memory::None
    }

    fn recall(&mut self, memory: super::Memory) -> Result<(), String> {
        match memory {
            super::Memory::None => Ok(()),
            m => Err(m.mismatch("constant")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coupling::test_problem::iterations;

    #[test]
    fn plain_iteration_diverges_and_small_relaxation_converges() {
        // H has eigenvalues near -2: omega = 1 diverges, omega < 2/3 contracts.
        assert_eq!(iterations(&mut Constant { omega: 1.0 }, 20, 2.0, 200), None);
        assert!(iterations(&mut Constant { omega: 0.3 }, 20, 2.0, 200).is_some());
    }
}
