//! Where a point lies relative to a wall: its distance to the wall's polyline and its side
//! (the solid lies to the right of the walking direction).

use schemas::fluid_scene::WallSpec;

/// Where a point lies relative to one wall polyline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallDistance {
    /// Distance to the polyline.
    pub distance: f64,
    /// On the solid (right-hand) side.
    pub solid: bool,
    /// The nearest point is an open end of the polyline and the point lies beyond it.
    pub beyond_end: bool,
    /// Unit vector from the point towards its nearest point on the polyline (for a point on
    /// the solid side: the wall normal pointing into the fluid).
    pub toward: [f64; 2],
}

/// Distance and side of a point relative to `wall` (None for an empty wall).
pub fn locate(wall: &WallSpec, p: [f64; 2]) -> Option<WallDistance> {
    locate_on_polyline(&wall.points(), p)
}

/// Nearest-segment distance and side of `p` relative to the polyline `pts` (solid on the
/// right). At an inner vertex the side follows the sum of the two segments' normals; at an
/// open end, the end segment's line extended.
pub fn locate_on_polyline(pts: &[[f64; 2]], p: [f64; 2]) -> Option<WallDistance> {
    if pts.len() < 2 {
        return None;
    }
    let nseg = pts.len() - 1;
    // (distance^2, segment, t clamped, t raw)
    let mut best: Option<(f64, usize, f64, f64)> = None;
    for s in 0..nseg {
        let (a, b) = (pts[s], pts[s + 1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len2 = d[0] * d[0] + d[1] * d[1];
        if len2 <= 0.0 {
            continue;
        }
        let t_raw = ((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2;
        let t = t_raw.clamp(0.0, 1.0);
        let q = [a[0] + t * d[0] - p[0], a[1] + t * d[1] - p[1]];
        let dist2 = q[0] * q[0] + q[1] * q[1];
        if best.is_none_or(|(b2, ..)| dist2 < b2) {
            best = Some((dist2, s, t, t_raw));
        }
    }
    let (dist2, s, t, t_raw) = best?;
    let normal = |s: usize| {
        let (a, b) = (pts[s], pts[s + 1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let l = (d[0] * d[0] + d[1] * d[1]).sqrt();
        [d[1] / l, -d[0] / l]
    };
    let (foot, n, beyond_end) = if t <= 0.0 && s > 0 {
        let (n0, n1) = (normal(s - 1), normal(s));
        (pts[s], [n0[0] + n1[0], n0[1] + n1[1]], false)
    } else if t >= 1.0 && s + 1 < nseg {
        let (n0, n1) = (normal(s), normal(s + 1));
        (pts[s + 1], [n0[0] + n1[0], n0[1] + n1[1]], false)
    } else {
        let (a, b) = (pts[s], pts[s + 1]);
        let foot = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        (foot, normal(s), !(0.0..=1.0).contains(&t_raw))
    };
    // The side test uses the segment's line through its start for points beyond an open end.
    let rel = if beyond_end {
        [p[0] - pts[s][0], p[1] - pts[s][1]]
    } else {
        [p[0] - foot[0], p[1] - foot[1]]
    };
    let solid = rel[0] * n[0] + rel[1] * n[1] > 0.0;
    let distance = dist2.sqrt();
    let toward = if distance > 0.0 {
        [(foot[0] - p[0]) / distance, (foot[1] - p[1]) / distance]
    } else {
        let l = n[0].hypot(n[1]);
        [-n[0] / l, -n[1] / l]
    };
    Some(WallDistance {
        distance,
        solid,
        beyond_end,
        toward,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyline_sides() {
        // Floor walked in +x: the solid is below.
        let floor = [[0.0, 0.0], [1.0, 0.0]];
        let below = locate_on_polyline(&floor, [0.5, -0.1]).unwrap();
        assert!(below.solid && !below.beyond_end && (below.distance - 0.1).abs() < 1e-12);
        assert!(!locate_on_polyline(&floor, [0.5, 0.1]).unwrap().solid);
        assert!(locate_on_polyline(&floor, [1.5, 0.1]).unwrap().beyond_end);
        // Box corner: outside the tank is solid, inside is not.
        let tank = WallSpec {
            tank: Some([0.0, 1.0, 0.0, 1.0]),
            polyline: None,
        };
        assert!(locate(&tank, [-0.05, -0.05]).unwrap().solid);
        assert!(!locate(&tank, [0.05, 0.05]).unwrap().solid);
        assert!(locate(&tank, [1.05, 0.5]).unwrap().solid);
    }
}
