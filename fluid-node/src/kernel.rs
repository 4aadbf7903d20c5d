//! The MPS weight functions and the reference values of a uniform particle lattice.

/// The standard MPS weight w(r) = r_e / r - 1 for 0 < r < r_e, else 0.
#[inline]
pub fn weight(r: f64, re: f64) -> f64 {
    if r < re && r > 0.0 {
        re / r - 1.0
    } else {
        0.0
    }
}

/// Whether a pair at squared distance r2 is surely outside radius re (whatever the rounding of
/// sqrt(r2)): a test before the square root, which the weights then repeat exactly, so that a
/// loop may skip the far pairs of its neighbour list without changing a bit.
#[inline]
pub fn beyond(r2: f64, re: f64) -> bool {
    r2 > re * re * (1.0 + 1e-12)
}

/// How near the cutoff (relative to r_e) a pair counts as outside it.
const CUTOFF_TIE: f64 = 1e-9;

/// Whether a pair at distance r is inside the radius re of a kernel that does not vanish
/// there (the higher-order Laplacian's, the density rate's). A pair at re within rounding is
/// outside, whatever the last bits of its coordinates: boundary particles stand on the lattice
/// or a column above the membrane, so a radius of whole spacings (`r_e_laplacian = 4`) puts
/// pairs exactly on it, and a kernel's jump there would follow the rounding of eta.
#[inline]
pub fn within_cutoff(r: f64, re: f64) -> bool {
    r > 0.0 && r < re * (1.0 - CUTOFF_TIE)
}

/// Kernel of Khayyer & Gotoh's (2010) higher-order Laplacian in 2-D: w'' - w'/r = 3 r_e / r^3
/// for the weight above (before normalisation).
#[inline]
pub fn weight_hl(r: f64, re: f64) -> f64 {
    if within_cutoff(r, re) {
        3.0 * re / (r * r * r)
    } else {
        0.0
    }
}

/// Reference constants from a particle at the origin of a full square lattice of spacing l0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Spacing l0.
    pub l0: f64,
    /// Radius for number density and gradient (absolute).
    pub re: f64,
    /// Radius for the Laplacians (absolute).
    pub re_lap: f64,
    /// n0 = sum w(r_j, re).
    pub n0: f64,
    /// n0 with the Laplacian radius.
    pub n0_lap: f64,
    /// lambda = sum r_j^2 w(r_j, re_lap) / sum w(r_j, re_lap).
    pub lambda: f64,
    /// Standard Laplacian coefficient 2d / (lambda n0_lap): Lap phi = c sum (phi_j - phi_i) w.
    pub lap_coefficient: f64,
    /// Higher-order Laplacian coefficient: Lap phi = c sum (phi_j - phi_i) weight_hl, with c
    /// chosen like the standard one, so that the lattice sum is exact for |x|^2 (2d / sum r^2 w_hl).
    pub hl_coefficient: f64,
}

impl Reference {
    /// `re` and `re_lap` in spacings.
    pub fn new(l0: f64, re: f64, re_lap: f64) -> Reference {
        let (re, re_lap) = (re * l0, re_lap * l0);
        let reach = (re.max(re_lap) / l0).ceil() as i64 + 1;
        let (mut n0, mut n0_lap, mut r2w, mut r2hl) = (0.0, 0.0, 0.0, 0.0);
        for i in -reach..=reach {
            for j in -reach..=reach {
                if i == 0 && j == 0 {
                    continue;
                }
                let (x, y) = (i as f64 * l0, j as f64 * l0);
                let r = (x * x + y * y).sqrt();
                n0 += weight(r, re);
                n0_lap += weight(r, re_lap);
                r2w += r * r * weight(r, re_lap);
                r2hl += r * r * weight_hl(r, re_lap);
            }
        }
        let lambda = r2w / n0_lap;
        const D: f64 = 2.0;
        Reference {
            l0,
            re,
            re_lap,
            n0,
            n0_lap,
            lambda,
            lap_coefficient: 2.0 * D / (lambda * n0_lap),
            hl_coefficient: 2.0 * D / r2hl,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_constants_for_r_e_2_1() {
        let r = Reference::new(1.0, 2.1, 2.1);
        // 4 (1.1) + 4 (2.1/sqrt2 - 1) + 4 (0.05)
        let n0 = 4.0 * 1.1 + 4.0 * (2.1 / 2f64.sqrt() - 1.0) + 4.0 * 0.05;
        assert!((r.n0 - n0).abs() < 1e-12);
        assert!(r.lambda > 1.0 && r.lambda < 2.1 * 2.1);
    }
}
