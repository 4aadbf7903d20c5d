//! Neighbour search on a cell list, rebuilt each step: periodic-aware and deterministic
//! (a particle's neighbours come in a fixed order whatever the thread count).

use rayon::prelude::*;

/// The particle search radius is the largest kernel radius plus this skin, in spacings.
pub const NEIGHBOUR_SKIN: f64 = 0.5;

/// Particles handled per parallel task; fixed, so the work split never depends on threads.
pub const CHUNK: usize = 512;

/// Below this many particles a stage's loop runs on one thread. Its work is then well under a
/// millisecond, about what handing half of it to another worker costs on a busy machine,
/// where that worker may wait a scheduler slice for a core (two threads would be slower than
/// one). The results are the same bits either way: each particle's value is its own, and
/// every reduction is a maximum.
pub const PAR_MIN: usize = 4096;

/// The smallest share of a parallel loop over `n` particles: [`CHUNK`], or all of them
/// below [`PAR_MIN`].
pub fn task_len(n: usize) -> usize {
    if n < PAR_MIN {
        n.max(1)
    } else {
        CHUNK
    }
}

/// The domain's topology: open, or periodic in x over `[x0, x1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    pub periodic_x: Option<[f64; 2]>,
}

impl Domain {
    /// `to - from`, with the minimum image in a periodic x.
    #[inline]
    pub fn delta(&self, from: [f64; 2], to: [f64; 2]) -> [f64; 2] {
        let mut dx = to[0] - from[0];
        if let Some([x0, x1]) = self.periodic_x {
            let l = x1 - x0;
            if dx > 0.5 * l {
                dx -= l;
            } else if dx < -0.5 * l {
                dx += l;
            }
        }
        [dx, to[1] - from[1]]
    }

    /// Put a position back into the periodic range.
    #[inline]
    pub fn wrap(&self, p: &mut [f64; 2]) {
        if let Some([x0, x1]) = self.periodic_x {
            let l = x1 - x0;
            if p[0] < x0 || p[0] >= x1 {
                p[0] = x0 + (p[0] - x0).rem_euclid(l);
                if p[0] >= x1 {
                    p[0] = x0; // rem_euclid can round up to l
                }
            }
        }
    }
}

/// Neighbour lists: for each particle, every other particle within `radius` at build time
/// (within `near_radius` for the particles built narrow, see [`Neighbours::rebuild`]).
#[derive(Debug, Clone, Default)]
pub struct Neighbours {
    /// The lists of the particles of each fixed chunk of `CHUNK` (kept, with their capacity,
    /// when the lists are rebuilt).
    chunks: Vec<ChunkLists>,
    /// Particle indices in cell order (row by row of cells, by index within a cell).
    pub order: Vec<u32>,
    pub radius: f64,
    pub near_radius: f64,
    /// Positions at build time, to tell when the lists go stale.
    pub anchor: Vec<[f64; 2]>,
    /// The particles whose lists reach only `near_radius`.
    narrow: Vec<bool>,
}

/// The neighbour lists of one chunk of particles: particle lo + k has the neighbours
/// `list[end[k - 1]..end[k]]` (from 0 for k = 0), and within the near radius at build time the
/// sub-list `near[near_end[k - 1]..near_end[k]]`, in the same order.
#[derive(Debug, Clone, Default)]
struct ChunkLists {
    end: Vec<u32>,
    list: Vec<u32>,
    near_end: Vec<u32>,
    near: Vec<u32>,
}

/// Why a neighbour search could not run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SearchError {
    /// Particle with a non-finite position.
    NotFinite(usize),
    /// The particles spread over more cells than a 64-bit cell key holds.
    TooSpread,
}

impl Neighbours {
    /// Build the lists for positions `pos` (the near lists equal to the full ones).
    pub fn build(pos: &[[f64; 2]], domain: &Domain, radius: f64) -> Result<Neighbours, SearchError> {
        Neighbours::build_with_near(pos, domain, radius, radius)
    }

    /// Whether [`Neighbours::of`] of particle i reaches the full radius.
    #[inline]
    pub fn is_wide(&self, i: usize) -> bool {
        self.narrow.get(i) != Some(&true)
    }

    /// Build the lists for positions `pos`, with near lists within `near_radius` <= `radius`.
    pub fn build_with_near(
        pos: &[[f64; 2]],
        domain: &Domain,
        radius: f64,
        near_radius: f64,
    ) -> Result<Neighbours, SearchError> {
        let mut nb = Neighbours::default();
        nb.rebuild(pos, domain, radius, near_radius, |_| true)?;
        Ok(nb)
    }

    /// [`Neighbours::build_with_near`] in place, reusing the buffers of `self`. The particles
    /// that are not `wide` get only their near lists (`of` equals `near`): the dummy wall
    /// layers need no more, and they are a third of a walled scene's particles.
    pub fn rebuild(
        &mut self,
        pos: &[[f64; 2]],
        domain: &Domain,
        radius: f64,
        near_radius: f64,
        wide: impl Fn(usize) -> bool + Sync,
    ) -> Result<(), SearchError> {
        let n = pos.len();
        if let Some(i) = pos.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(SearchError::NotFinite(i));
        }
        let (mut xmin, mut xmax, mut ymin, mut ymax) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for p in pos {
            xmin = xmin.min(p[0]);
            xmax = xmax.max(p[0]);
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
        }
        self.radius = radius;
        self.near_radius = near_radius;
        self.anchor.clear();
        self.anchor.extend_from_slice(pos);
        self.narrow.clear();
        self.narrow.extend((0..n).map(|i| !wide(i)));
        if n == 0 {
            self.chunks.clear();
            self.order.clear();
            return Ok(());
        }
        // Cell sizes: at least half the radius (so the neighbours lie within two cells, and the
        // rows of cells scanned hug the circle); in a periodic x a whole number of cells per
        // period.
        let csy = 0.5 * radius;
        let (x_origin, csx, ncx) = match domain.periodic_x {
            Some([x0, x1]) => {
                let m = ((x1 - x0) / csy).floor().max(1.0);
                (x0, (x1 - x0) / m, m as u64)
            }
            None => {
                let m = ((xmax - xmin) / csy).floor() + 1.0;
                (xmin, csy, m as u64)
            }
        };
        let ncy_f = ((ymax - ymin) / csy).floor() + 1.0;
        if (ncx as f64) * ncy_f > 1e18 {
            return Err(SearchError::TooSpread);
        }
        let ncy = ncy_f as u64;
        let cell = |p: [f64; 2]| -> (u64, u64) {
            let rel = match domain.periodic_x {
                Some([x0, x1]) => (p[0] - x0).rem_euclid(x1 - x0),
                None => p[0] - x_origin,
            };
            let cx = ((rel / csx).floor().max(0.0) as u64).min(ncx - 1);
            let cy = (((p[1] - ymin) / csy).floor().max(0.0) as u64).min(ncy - 1);
            (cx, cy)
        };
        let keys: Vec<u64> = pos
            .par_iter()
            .with_min_len(task_len(n))
            .map(|&p| {
                let (cx, cy) = cell(p);
                cy * ncx + cx
            })
            .collect();
        let mut order = std::mem::take(&mut self.order);
        order.clear();
        order.extend(0..n as u32);
        // Stable either way: (key, index) order.
        if n < PAR_MIN {
            order.sort_by_key(|&i| keys[i as usize]);
        } else {
            order.par_sort_by_key(|&i| keys[i as usize]);
        }
        let mut cell_key = Vec::new();
        let mut cell_start = Vec::new();
        for (k, &i) in order.iter().enumerate() {
            let key = keys[i as usize];
            if cell_key.last() != Some(&key) {
                cell_key.push(key);
                cell_start.push(k);
            }
        }
        cell_start.push(n);
        let spos: Vec<[f64; 2]> = order.iter().map(|&i| pos[i as usize]).collect();
        let r2 = radius * radius;
        let periodic = domain.periodic_x.is_some();
        let near_r2 = near_radius * near_radius;
        let narrow = &self.narrow;
        self.chunks.resize_with(n.div_ceil(CHUNK), ChunkLists::default);
        let per_task = if n < PAR_MIN { self.chunks.len().max(1) } else { 1 };
        self.chunks.par_iter_mut().with_min_len(per_task).enumerate().for_each(|(c, ch)| {
            let lo = c * CHUNK;
            let hi = (lo + CHUNK).min(n);
            let ChunkLists {
                end,
                list,
                near_end,
                near,
            } = ch;
            end.clear();
            list.clear();
            near_end.clear();
            near.clear();
            for (i, &pi) in pos.iter().enumerate().take(hi).skip(lo) {
                let (cx, cy) = cell(pi);
                let (radius, r2) = if narrow[i] { (near_radius, near_r2) } else { (radius, r2) };
                // A margin over rounding for the trimmed rows and columns.
                let margin = 1e-9 * (radius + pi[0].abs() + pi[1].abs() + x_origin.abs() + ymin.abs());
                for dy in -2i64..=2 {
                    let y = cy as i64 + dy;
                    if y < 0 || y >= ncy as i64 {
                        continue;
                    }
                    // The gap from pi up or down to the row: the row is skipped if it is a
                    // radius away, else only the columns within the chord are scanned.
                    let gap = match dy {
                        0 => 0.0,
                        _ if dy > 0 => ymin + y as f64 * csy - pi[1],
                        _ => pi[1] - (ymin + (y + 1) as f64 * csy),
                    } - margin;
                    if gap >= radius {
                        continue;
                    }
                    let reach = if gap > 0.0 {
                        (radius * radius - gap * gap).sqrt()
                    } else {
                        radius
                    } + margin;
                    let row = y as u64 * ncx;
                    // The cells' particles, cell by cell in increasing x: in an open x (or
                    // away from the period's ends) the cells of a row are adjacent
                    // in the cell order, so one contiguous range.
                    let mut scan = |a: usize, b: usize| {
                        for k in a..b {
                            // SAFETY: k < n = order.len() = spos.len().
                            let (j, pj) = unsafe { (*order.get_unchecked(k), *spos.get_unchecked(k)) };
                            if j as usize == i {
                                continue;
                            }
                            let d = domain.delta(pi, pj);
                            let d2 = d[0] * d[0] + d[1] * d[1];
                            if d2 < r2 {
                                list.push(j);
                                if d2 < near_r2 {
                                    near.push(j);
                                }
                            }
                        }
                    };
                    if !periodic || (cx >= 2 && cx + 2 < ncx) {
                        let (mut x0, mut x1) = (cx.saturating_sub(2), (cx + 2).min(ncx - 1));
                        if !periodic {
                            let lo = ((pi[0] - reach - x_origin) / csx).floor();
                            let hi = ((pi[0] + reach - x_origin) / csx).floor();
                            if lo > x0 as f64 {
                                x0 = lo as u64;
                            }
                            if hi < x1 as f64 {
                                x1 = hi.max(0.0) as u64;
                            }
                        }
                        let c0 = cell_key.partition_point(|&k| k < row + x0);
                        let c1 = c0 + cell_key[c0..].partition_point(|&k| k <= row + x1);
                        scan(cell_start[c0], cell_start[c1]);
                        continue;
                    }
                    let mut cols = [0i64; 5];
                    for (k, dx) in (-2i64..=2).enumerate() {
                        let x = (cx as i64 + dx).rem_euclid(ncx as i64);
                        // With fewer than five cells per period a column comes round twice.
                        cols[k] = if cols[..k].contains(&x) { -1 } else { x };
                    }
                    for x in cols {
                        if x < 0 {
                            continue;
                        }
                        let key = row + x as u64;
                        let Ok(c) = cell_key.binary_search(&key) else { continue };
                        scan(cell_start[c], cell_start[c + 1]);
                    }
                }
                end.push(list.len() as u32);
                near_end.push(near.len() as u32);
            }
        });
        self.order = order;
        Ok(())
    }

    /// The neighbours of particle i.
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        let (c, k) = (&self.chunks[i / CHUNK], i % CHUNK);
        let lo = if k == 0 { 0 } else { c.end[k - 1] as usize };
        &c.list[lo..c.end[k] as usize]
    }

    /// The neighbours of particle i within `near_radius` at build time (a sub-list of `of(i)`,
    /// same order).
    #[inline]
    pub fn near(&self, i: usize) -> &[u32] {
        let (c, k) = (&self.chunks[i / CHUNK], i % CHUNK);
        let lo = if k == 0 { 0 } else { c.near_end[k - 1] as usize };
        &c.near[lo..c.near_end[k] as usize]
    }

    /// The largest distance a particle moved since the lists were built.
    pub fn max_drift(&self, pos: &[[f64; 2]], domain: &Domain) -> f64 {
        pos.par_iter()
            .zip(self.anchor.par_iter())
            .with_min_len(task_len(pos.len()))
            .map(|(&p, &a)| {
                let d = domain.delta(a, p);
                (d[0] * d[0] + d[1] * d[1]).sqrt()
            })
            .reduce(|| 0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(pos: &[[f64; 2]], d: &Domain, r: f64, i: usize) -> Vec<u32> {
        let mut v: Vec<u32> = (0..pos.len())
            .filter(|&j| {
                j != i && {
                    let q = d.delta(pos[i], pos[j]);
                    q[0] * q[0] + q[1] * q[1] < r * r
                }
            })
            .map(|j| j as u32)
            .collect();
        v.sort();
        v
    }

    #[test]
    fn matches_brute_force_open_and_periodic() {
        let mut pos = Vec::new();
        let mut s = 12345u64;
        for _ in 0..700 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let x = (s >> 11) as f64 / (1u64 << 53) as f64;
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let y = (s >> 11) as f64 / (1u64 << 53) as f64;
            pos.push([x * 2.0, y]);
        }
        for d in [
            Domain { periodic_x: None },
            Domain {
                periodic_x: Some([0.0, 2.0]),
            },
        ] {
            let nb = Neighbours::build_with_near(&pos, &d, 0.13, 0.07).unwrap();
            for i in 0..pos.len() {
                let mut got = nb.of(i).to_vec();
                got.sort();
                assert_eq!(got, brute(&pos, &d, 0.13, i), "particle {i}, {d:?}");
                let near: Vec<u32> = nb
                    .of(i)
                    .iter()
                    .copied()
                    .filter(|&j| brute(&pos, &d, 0.07, i).contains(&j))
                    .collect();
                assert_eq!(nb.near(i), &near[..], "near list of particle {i}, {d:?}");
            }
            // Every third particle narrow: its list is its near list, the others' are whole.
            let mut part = Neighbours::default();
            part.rebuild(&pos, &d, 0.13, 0.07, |i| i % 3 != 0).unwrap();
            for i in 0..pos.len() {
                let radius = if i % 3 == 0 { 0.07 } else { 0.13 };
                let mut got = part.of(i).to_vec();
                got.sort();
                assert_eq!(got, brute(&pos, &d, radius, i), "particle {i}, {d:?}");
                assert_eq!(part.near(i), nb.near(i), "near list of particle {i}, {d:?}");
                assert_eq!(part.is_wide(i), i % 3 != 0);
            }
        }
    }
}
