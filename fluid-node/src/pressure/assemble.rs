//! The pressure equation of a particle cloud: A p = b with A = -<Lap> + rho alpha / h^2 over
//! the particles that carry a pressure and are not on the free surface.

use super::csr::{map_chunks, Csr, CsrError, PAR_N_SETUP};
use super::ordering::{dissect, Parts};
use crate::cells::CHUNK;
use crate::kernel::beyond;
use crate::mps::{Scheme, SourceInput};
use rayon::prelude::*;

/// Rows per parallel task of the assembly.
const ROWS: usize = 256;
const NONE: u32 = u32::MAX;

/// The assembled system.
pub struct System {
    pub a: Csr,
    pub b: Vec<f64>,
    /// The particle of each unknown, numbered in cell order within the parts and separators
    /// of [`dissect`].
    pub unknowns: Vec<u32>,
    /// The dissection tree the sweeps run in (see [`super::pcg`]).
    pub parts: Parts,
    /// Whether each unknown's row couples to a free-surface particle (p = 0).
    pub touches: Vec<bool>,
}

/// Why a system could not be assembled.
#[derive(Debug, thiserror::Error)]
pub enum AssembleError {
    #[error("the pressure matrix is malformed: {0}")]
    Malformed(#[from] CsrError),
    /// The source of this particle is not finite.
    #[error("the pressure source of particle {index} is not finite")]
    NonFiniteSource { index: usize },
}

/// A row's entries, its surface flag and its ghost term (see [`Scheme::ghost_dummies`]).
struct Row {
    entries: Vec<(u32, f64)>,
    touches: bool,
    ghost: f64,
}

/// Assemble over the particles with `pressured` and not `dirichlet`, in the cell order of
/// `s.nb`. Rows are built by fixed chunks of unknowns, so the matrix is the same on any number
/// of threads.
pub fn assemble<S: Scheme>(
    scheme: &S,
    s: &SourceInput,
    pressured: &[bool],
    dirichlet: &[bool],
) -> Result<System, AssembleError> {
    let n = s.kind.len();
    let candidates: Vec<u32> = s
        .nb
        .order
        .iter()
        .copied()
        .filter(|&i| pressured[i as usize] && !dirichlet[i as usize])
        .collect();
    let (unknowns, parts) = dissect(&candidates, s.pos, s.reference.re_lap, s.domain.periodic_x.is_some());
    let mut unknown_of = vec![NONE; n];
    for (u, &i) in unknowns.iter().enumerate() {
        unknown_of[i as usize] = u as u32;
    }
    /// Row lengths, columns, values, touches-the-surface flags, ghost terms of a chunk.
    type Chunk = (Vec<u32>, Vec<u32>, Vec<f64>, Vec<bool>, Vec<f64>);
    let par = unknowns.len() >= PAR_N_SETUP;
    let chunks: Vec<Chunk> = map_chunks(unknowns.len().div_ceil(ROWS), par, |c| {
            let chunk = &unknowns[c * ROWS..((c + 1) * ROWS).min(unknowns.len())];
            let cap = chunk.iter().map(|&i| s.nb.of(i as usize).len() + 1).sum();
            let (mut len, mut cols, mut vals) = (
                Vec::with_capacity(chunk.len()),
                Vec::with_capacity(cap),
                Vec::with_capacity(cap),
            );
            let (mut touches, mut ghost) = (Vec::with_capacity(chunk.len()), Vec::with_capacity(chunk.len()));
            let mut row = Row {
                entries: Vec::with_capacity(64),
                touches: false,
                ghost: 0.0,
            };
            for &i in chunk {
                fill_row(scheme, s, pressured, &unknown_of, i as usize, &mut row);
                len.push(row.entries.len() as u32);
                cols.extend(row.entries.iter().map(|e| e.0));
                vals.extend(row.entries.iter().map(|e| e.1));
                touches.push(row.touches);
                ghost.push(row.ghost);
            }
            (len, cols, vals, touches, ghost)
        });
    let nnz: usize = chunks.iter().map(|c| c.1.len()).sum();
    let (mut row_start, mut col, mut val) = (
        Vec::with_capacity(unknowns.len() + 1),
        Vec::with_capacity(nnz),
        Vec::with_capacity(nnz),
    );
    let (mut touches, mut ghost) = (Vec::with_capacity(unknowns.len()), Vec::with_capacity(unknowns.len()));
    row_start.push(0);
    for (len, cols, vals, t, g) in chunks {
        for l in len {
            let last = *row_start.last().unwrap_or(&0);
            row_start.push(last + l as usize);
        }
        col.extend_from_slice(&cols);
        val.extend_from_slice(&vals);
        touches.extend_from_slice(&t);
        ghost.extend_from_slice(&g);
    }
    let a = Csr::from_parts(unknowns.len(), row_start, col, val)?;
    let source = |(&i, &gh): (&u32, &f64)| scheme.source(i as usize, s) + gh;
    let b: Vec<f64> = if par {
        unknowns.par_iter().zip(ghost.par_iter()).with_min_len(CHUNK).map(source).collect()
    } else {
        unknowns.iter().zip(&ghost).map(source).collect()
    };
    if let Some(u) = b.iter().position(|v| !v.is_finite()) {
        return Err(AssembleError::NonFiniteSource {
            index: unknowns[u] as usize,
        });
    }
    Ok(System {
        a,
        b,
        unknowns,
        parts,
        touches,
    })
}

/// Row i of A: the diagonal (with the compressibility shift rho alpha / h^2), the pressured
/// neighbours within the Laplacian radius, sorted by column; dummies as hydrostatic ghosts if
/// the scheme has them.
fn fill_row<S: Scheme>(scheme: &S, s: &SourceInput, pressured: &[bool], unknown_of: &[u32], i: usize, row: &mut Row) {
    let (k, domain, prm) = (s.reference, s.domain, s.params);
    let ghosts = scheme.ghost_dummies();
    let g = prm.gravity;
    let rho_g = [prm.rho * g[0], prm.rho * g[1]];
    row.entries.clear();
    row.touches = false;
    row.ghost = 0.0;
    let mut diag = prm.rho * prm.compressibility / (s.dt * s.dt);
    debug_assert!(s.nb.is_wide(i), "particle {i} has a pressure row but only near neighbours");
    for &j in s.nb.of(i) {
        let j = j as usize;
        let carries = pressured[j];
        if !carries && !ghosts {
            continue;
        }
        let d = domain.delta(s.pos[i], s.pos[j]);
        let r2 = d[0] * d[0] + d[1] * d[1];
        if beyond(r2, k.re_lap) {
            continue;
        }
        let a = scheme.laplacian_weight(r2.sqrt(), k);
        if a == 0.0 {
            continue;
        }
        if !carries {
            row.ghost += a * (rho_g[0] * d[0] + rho_g[1] * d[1]);
            continue;
        }
        diag += a;
        if unknown_of[j] == NONE {
            row.touches = true;
        } else {
            row.entries.push((unknown_of[j], -a));
        }
    }
    row.entries.push((unknown_of[i], diag));
    // Nearly sorted already (neighbours come cell by cell, unknowns are numbered in cell
    // order): a cheap insertion sort.
    let e = &mut row.entries;
    for a in 1..e.len() {
        let mut b = a;
        while b > 0 && e[b - 1].0 > e[b].0 {
            e.swap(b - 1, b);
            b -= 1;
        }
    }
}
