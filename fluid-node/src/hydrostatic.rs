//! The pressure of a liquid at rest under a membrane, for scenes that need no flow
//! (`fluid.solver = "hydrostatic"`, a drop at rest or moving slowly): p = p0 + rho g . (x, y)
//! at the membrane, with p0 left to the membrane's volume multiplier. It runs in the
//! orchestrator's process: there is nothing to solve.

/// A liquid of density `rho` under gravity `gravity` (any direction: a slope is gravity tilted
/// against the floor, a ceiling is gravity pointing away from it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hydrostatic {
    pub rho: f64,
    pub gravity: [f64; 2],
}

impl Hydrostatic {
    /// f_p at each membrane node (x_i, eta_i): rho g . (x_i - x_c, eta_i) where the liquid is
    /// (eta > 0), 0 on dry floor. x_c, the liquid's centroid, only fixes p0 (which lambda
    /// absorbs); measuring from it keeps lambda the drop's own pressure wherever it slides.
    pub fn loads(&self, x: &[f64], eta: &[f64], f_p: &mut [f64]) {
        let area: f64 = eta.iter().filter(|&&e| e > 0.0).sum();
        let moment: f64 = x.iter().zip(eta).filter(|(_, &e)| e > 0.0).map(|(x, e)| x * e).sum();
        let xc = if area > 0.0 { moment / area } else { 0.0 };
        let [gx, gy] = self.gravity;
        for ((f, &xi), &e) in f_p.iter_mut().zip(x).zip(eta) {
            *f = if e > 0.0 {
                self.rho * (gx * (xi - xc) + gy * e)
            } else {
                0.0
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressure_falls_with_height_and_grows_downhill_and_is_zero_on_dry_floor() {
        let h = Hydrostatic {
            rho: 2.0,
            gravity: [0.5, -1.0],
        };
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let eta = [0.0, 1.0, 2.0, 1.0, 0.0];
        let mut f = [9.0; 5];
        h.loads(&x, &eta, &mut f);
        // centroid x_c = 2: f = 2 (0.5 (x - 2) - eta)
        assert_eq!(f, [0.0, 2.0 * (-0.5 - 1.0), 2.0 * -2.0, 2.0 * (0.5 - 1.0), 0.0]);
    }
}
