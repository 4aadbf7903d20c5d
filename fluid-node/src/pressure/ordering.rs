//! The numbering of the unknowns: one level of nested dissection, for parallel sweeps.

/// Below this many unknowns the pressure system is not split (one sequential factor).
const DISSECT_MIN: usize = 512;

/// One level of nested dissection of the unknowns `cand` (particle indices, in cell order) for
/// parallel triangular sweeps: split along the longer extent of the cloud (along y only if periodic in
/// x) at the median coordinate; particles within `reach` / 2 of the cut form the separator, so
/// that no particle of one half is within `reach` (the Laplacian radius: no matrix entry) of
/// one of the other. Returns the unknowns ordered [half 0, half 1, separator], each in cell
/// order, and the halves' sizes. Depends on the positions only, never on threads.
pub fn dissect(cand: &[u32], pos: &[[f64; 2]], reach: f64, periodic_x: bool) -> (Vec<u32>, [usize; 2]) {
    if cand.len() < DISSECT_MIN {
        return (cand.to_vec(), [0, 0]);
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for &i in cand {
        let p = pos[i as usize];
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let axis = if !periodic_x && hi[0] - lo[0] > hi[1] - lo[1] {
        0
    } else {
        1
    };
    let mut c: Vec<f64> = cand.iter().map(|&i| pos[i as usize][axis]).collect();
    let mid = c.len() / 2;
    let (_, &mut cut, _) = c.select_nth_unstable_by(mid, f64::total_cmp);
    let half = 0.5 * reach * (1.0 + 1e-6); // a margin over rounding (the split is checked too)
    let (mut h0, mut h1, mut sep) = (Vec::new(), Vec::new(), Vec::new());
    for &i in cand {
        let x = pos[i as usize][axis];
        if x <= cut - half {
            h0.push(i);
        } else if x >= cut + half {
            h1.push(i);
        } else {
            sep.push(i);
        }
    }
    let split = [h0.len(), h1.len()];
    h0.extend_from_slice(&h1);
    h0.extend_from_slice(&sep);
    (h0, split)
}
