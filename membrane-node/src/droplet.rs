//! What a droplet's shape says: contact lines, contact angles, centroid (the quantities the
//! droplet scenes log and their tests check), measured from nodal heights alone.
//!
//! The surface membrane reaches the floor through a foot of height eps (the ramp of
//! chi_eps); the drop's macroscopic shape is what lies above it. Each side's contact line and
//! slope are therefore those of a least-squares parabola through that side's nodes between
//! heights 1.5 eps and 80 % of the drop's height, extrapolated to the floor: exact for the
//! parabola of a drop at rest, and a local fit for a moving drop's skewed shape. The angle is
//! the inverse of the small-slope Young law (37): s = 2 sin(theta / 2).

use nalgebra::{Matrix3, Vector3};

/// One contact line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLine {
    /// Where the side's fitted parabola meets the floor.
    pub x: f64,
    /// |d eta / dx| of the fit there.
    pub slope: f64,
    /// The contact angle in degrees, from `slope` by s = 2 sin(theta / 2).
    pub angle_deg: f64,
}

/// A drop's shape at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropShape {
    /// The rear (smaller x) and front contact lines.
    pub left: ContactLine,
    pub right: ContactLine,
    /// Centre of the enclosed area, int x eta / int eta.
    pub centroid: f64,
    /// Greatest height.
    pub height: f64,
    /// Length of the set eta > 0 (node resolution).
    pub wetted_length: f64,
}

/// The angle whose small-slope Young slope 2 sin(theta / 2) is `slope` (90 degrees at most).
pub fn angle_of_slope(slope: f64) -> f64 {
    2.0 * (0.5 * slope).min(std::f64::consts::FRAC_1_SQRT_2).asin().to_degrees()
}

/// The small-slope Young slope s = sqrt(2 (1 - cos theta)) of an angle in degrees.
pub fn slope_of_angle(theta_deg: f64) -> f64 {
    2.0 * (0.5 * theta_deg.to_radians()).sin()
}

/// Measure a drop on a uniform mesh `x` (nodes) with heights `eta`; None when the drop is too
/// thin or too coarsely resolved for a fit (fewer than three nodes per side above the foot).
pub fn measure(x: &[f64], eta: &[f64], eps: f64) -> Option<DropShape> {
    let (apex, &height) = eta.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    let hx = x.get(1)? - x[0];
    let wet: Vec<usize> = (0..eta.len()).filter(|&i| eta[i] > 0.0).collect();
    let area: f64 = eta.iter().sum::<f64>() * hx;
    if area <= 0.0 {
        return None;
    }
    let centroid = x.iter().zip(eta).map(|(a, b)| a * b).sum::<f64>() * hx / area;
    let band = |i: &usize| eta[*i] >= 1.5 * eps && eta[*i] <= 0.8 * height;
    let left_nodes: Vec<usize> = (0..=apex).filter(band).collect();
    let right_nodes: Vec<usize> = (apex..eta.len()).filter(band).collect();
    let left = side(x, eta, &left_nodes, -1.0)?;
    let right = side(x, eta, &right_nodes, 1.0)?;
    Some(DropShape {
        left,
        right,
        centroid,
        height,
        wetted_length: wet.len() as f64 * hx,
    })
}

/// Fit eta = c0 + c1 u + c2 u^2 (u = x - the band's mean) over `nodes` and follow it to the
/// floor on the side `dir` (-1 rear, +1 front).
fn side(x: &[f64], eta: &[f64], nodes: &[usize], dir: f64) -> Option<ContactLine> {
    if nodes.len() < 3 {
        return None;
    }
    let x0 = nodes.iter().map(|&i| x[i]).sum::<f64>() / nodes.len() as f64;
    let (mut a, mut b) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
    for &i in nodes {
        let u = x[i] - x0;
        let phi = Vector3::new(1.0, u, u * u);
        a += phi * phi.transpose();
        b += phi * eta[i];
    }
    let c = a.lu().solve(&b)?;
    // The root of the fit on the outer side of the band: the larger root going forward.
    let (c0, c1, c2) = (c[0], c[1], c[2]);
    let u = if c2.abs() < 1e-14 * c1.abs().max(1e-300) {
        -c0 / c1
    } else {
        let disc = c1 * c1 - 4.0 * c2 * c0;
        if disc < 0.0 {
            return None;
        }
        let r = disc.sqrt();
        let (u1, u2) = ((-c1 - r) / (2.0 * c2), (-c1 + r) / (2.0 * c2));
        let (near, far) = (u1.min(u2), u1.max(u2));
        // A concave fit (a cap) meets the floor at its outer root; a convex one at the first
        // root met going outwards.
        match (dir > 0.0, c2 < 0.0) {
            (true, true) | (false, false) => far,
            _ => near,
        }
    };
    let slope = (c1 + 2.0 * c2 * u).abs();
    Some(ContactLine {
        x: x0 + u,
        slope,
        angle_deg: angle_of_slope(slope),
    })
}
