//! The connected regions of the pressure equation's unknowns: where the pressure of a fluid
//! without a free surface is fixed only up to a constant, and where a fluid with one would be
//! left undetermined.

use super::csr::Csr;

const NONE: u32 = u32::MAX;

/// Each unknown's region (numbered by their smallest unknown) and the number of regions.
#[derive(Debug, Clone, PartialEq)]
pub struct Regions {
    pub of: Vec<u32>,
    pub count: usize,
}

/// The connected components of the matrix graph (an edge per stored entry).
pub fn connected_components(a: &Csr) -> Regions {
    let n = a.n();
    let mut of = vec![NONE; n];
    let mut count = 0usize;
    let mut stack = Vec::new();
    for s in 0..n {
        if of[s] != NONE {
            continue;
        }
        of[s] = count as u32;
        stack.push(s);
        while let Some(u) = stack.pop() {
            for e in a.row(u) {
                let v = a.cols()[e] as usize;
                if of[v] == NONE {
                    of[v] = count as u32;
                    stack.push(v);
                }
            }
        }
        count += 1;
    }
    Regions { of, count }
}

/// The unknowns of the regions none of whose rows `touches` the free surface, in order: with no
/// compressibility their pressure is fixed only up to a constant.
pub fn undetermined(a: &Csr, touches: &[bool]) -> Vec<usize> {
    let r = connected_components(a);
    let mut reached = vec![false; r.count];
    for (u, &t) in touches.iter().enumerate() {
        reached[r.of[u] as usize] |= t;
    }
    (0..a.n()).filter(|&u| !reached[r.of[u] as usize]).collect()
}

/// Make the system of an enclosed fluid (no free surface) regular: per connected region,
/// remove the mean of the source (the compatibility condition of the Neumann problem: the
/// enclosure's volume is fixed, so the fluid cannot compress as a whole) and pin the unknown
/// of the smallest `id` to zero, as a Dirichlet row that keeps the matrix symmetric. With the
/// mean removed, the pinned row's equation is implied by the others, so the pin only picks the
/// constant.
pub fn seal(a: &mut Csr, b: &mut [f64], id: impl Fn(usize) -> u32) -> Regions {
    let regions = connected_components(a);
    let (region, count) = (&regions.of, regions.count);
    let n = a.n();
    let (mut sum, mut cnt) = (vec![0.0; count], vec![0usize; count]);
    let mut pin = vec![usize::MAX; count];
    for u in 0..n {
        let r = region[u] as usize;
        sum[r] += b[u];
        cnt[r] += 1;
        if pin[r] == usize::MAX || id(u) < id(pin[r]) {
            pin[r] = u;
        }
    }
    let mut pinned = vec![false; n];
    for &u in &pin {
        pinned[u] = true;
    }
    for u in 0..n {
        b[u] = if pinned[u] {
            0.0
        } else {
            b[u] - sum[region[u] as usize] / cnt[region[u] as usize] as f64
        };
        for e in a.row(u) {
            let v = a.cols()[e] as usize;
            if v != u && (pinned[u] || pinned[v]) {
                a.vals_mut()[e] = 0.0;
            }
        }
    }
    regions
}

/// Shift `p` to zero mean in each region.
pub fn zero_mean(p: &mut [f64], regions: &Regions) {
    let (mut sum, mut cnt) = (vec![0.0; regions.count], vec![0usize; regions.count]);
    for (u, &r) in regions.of.iter().enumerate() {
        sum[r as usize] += p[u];
        cnt[r as usize] += 1;
    }
    for (u, &r) in regions.of.iter().enumerate() {
        let r = r as usize;
        p[u] -= sum[r] / cnt[r] as f64;
    }
}
