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

/// The outer part of a radius, as a fraction of it, over which the kernels that do not vanish
/// at their radius are tapered to zero. 4 % leaves every lattice distance of the default radii
/// (2.1 and 4 spacings) untouched.
const TAPER_BAND: f64 = 0.04;

/// 1 within (1 - 4 %) re, 0 from re on, and a C1 smoothstep between. A kernel that jumps at
/// its radius makes the fluid's loads jump as a pair crosses it: a coupled step repeated with
/// the boundary moved by a rounding error then gets other loads, and an implicit coupling
/// iteration cycles instead of converging.
#[inline]
pub fn taper(r: f64, re: f64) -> f64 {
    let s = (re - r) / (TAPER_BAND * re);
    if s >= 1.0 {
        1.0
    } else if s <= 0.0 {
        0.0
    } else {
        s * s * (3.0 - 2.0 * s)
    }
}

/// Kernel of Khayyer & Gotoh's (2010) higher-order Laplacian in 2-D: w'' - w'/r = 3 r_e / r^3
/// for the weight above (before normalisation), tapered at its radius.
#[inline]
pub fn weight_hl(r: f64, re: f64) -> f64 {
    if r > 0.0 && r < re {
        3.0 * re / (r * r * r) * taper(r, re)
    } else {
        0.0
    }
}

/// The slope a pair adds to the density rate: the standard weight's w'(r) = -r_e / r^2,
/// tapered at its radius.
#[inline]
pub fn rate_slope(r: f64, re: f64) -> f64 {
    if r > 0.0 && r < re {
        -re / (r * r) * taper(r, re)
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
    /// The density rate's normalisation sum r w'(r) / sum r rate_slope(r) on the lattice: 1
    /// unless the taper reaches a lattice distance, and then what keeps Dn/Dt of a linear
    /// velocity the untapered one.
    pub rate_coefficient: f64,
}

impl Reference {
    /// `re` and `re_lap` in spacings.
    pub fn new(l0: f64, re: f64, re_lap: f64) -> Reference {
        let (re, re_lap) = (re * l0, re_lap * l0);
        let reach = (re.max(re_lap) / l0).ceil() as i64 + 1;
        let (mut n0, mut n0_lap, mut r2w, mut r2hl) = (0.0, 0.0, 0.0, 0.0);
        let (mut slope, mut slope_tapered) = (0.0, 0.0);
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
                if r < re {
                    slope -= re / r;
                    slope_tapered += r * rate_slope(r, re);
                }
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
            rate_coefficient: slope / slope_tapered,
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

    #[test]
    fn the_taper_leaves_the_default_radii_s_lattice_alone_and_ends_smoothly() {
        let k = Reference::new(1.0, 2.1, 4.0);
        assert_eq!(k.rate_coefficient, 1.0);
        // sum r^2 3 r_e / r^3 over the lattice points within 4 spacings (r^2 < 16), untapered
        let r2hl: f64 = (-4i32..=4)
            .flat_map(|i| (-4i32..=4).map(move |j| i * i + j * j))
            .filter(|&q| q > 0 && q < 16)
            .map(|q| 12.0 / (q as f64).sqrt())
            .sum();
        assert!((k.hl_coefficient - 4.0 / r2hl).abs() < 1e-15 * k.hl_coefficient);
        // continuous at both ends of the band, and at r_e within rounding
        let re = 4.0;
        assert_eq!(taper(0.96 * re, re), 1.0);
        assert!(taper(0.96 * re + 1e-9, re) > 1.0 - 1e-12);
        assert!(weight_hl(re * (1.0 - 1e-9), re) < 1e-12);
        assert_eq!(weight_hl(re, re), 0.0);
        // a radius whose band holds a lattice distance (3 within 3.1): the rate is renormalised
        let k = Reference::new(1.0, 3.1, 4.0);
        assert!(k.rate_coefficient > 1.0 && k.rate_coefficient < 1.05, "{}", k.rate_coefficient);
    }
}
