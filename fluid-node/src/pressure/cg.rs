//! Preconditioned conjugate gradients, with the coarse level of [`super::deflation`] from
//! [`DEFLATE_MIN`] unknowns on.

use super::csr::{check_dims, dot, max_off, row_dot, Csr, DOT_CHUNK};
use super::deflation::{Deflation, STRENGTH};
use super::factor::{Factor, Preconditioner};
use super::lanes::{Lanes, Out, Start, Vectors};
use rayon::prelude::*;

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveReport {
    pub iterations: u32,
    /// Final relative residual ||b - A x|| / ||b|| (0 for b = 0).
    pub residual: f64,
    pub converged: bool,
    /// Seconds spent in the set-up: the IC(0) factorisation and the coarse level.
    pub factor_seconds: f64,
    /// Unknowns of the coarse level (0: plain IC(0)).
    pub coarse: usize,
}

/// Matrix-vector products (and the CG's two lanes) go parallel from this many stored entries,
/// dot products outside the iterations from this many unknowns: below, a parallel loop costs
/// more than it saves. Either way the chunks and so the sums are the same.
pub(super) const PAR_NNZ: usize = 50_000;

/// Run `f(chunk index, range)` over fixed chunks of 0..n, in parallel if `par`, and return the
/// per-chunk results in order.
fn chunked<T: Send>(n: usize, par: bool, f: impl Fn(usize, std::ops::Range<usize>) -> T + Sync) -> Vec<T> {
    let chunks = n.div_ceil(DOT_CHUNK);
    let range = |c: usize| c * DOT_CHUNK..((c + 1) * DOT_CHUNK).min(n);
    if par {
        (0..chunks).into_par_iter().map(|c| f(c, range(c))).collect()
    } else {
        (0..chunks).map(|c| f(c, range(c))).collect()
    }
}

/// How a pressure solve runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Stop at ||b - A x|| <= tolerance ||b||.
    pub tolerance: f64,
    pub max_iterations: u32,
    pub preconditioner: Preconditioner,
    /// The coarse level of [`crate::deflation`]: None (the default) from [`DEFLATE_MIN`]
    /// unknowns on.
    pub deflate: Option<bool>,
}

impl SolveOptions {
    /// The default preconditioner, the coarse level from [`DEFLATE_MIN`] unknowns on.
    pub fn new(tolerance: f64, max_iterations: u32) -> SolveOptions {
        SolveOptions {
            tolerance,
            max_iterations,
            preconditioner: Preconditioner::default(),
            deflate: None,
        }
    }

    pub fn preconditioner(self, preconditioner: Preconditioner) -> SolveOptions {
        SolveOptions { preconditioner, ..self }
    }

    pub fn deflate(self, deflate: bool) -> SolveOptions {
        SolveOptions {
            deflate: Some(deflate),
            ..self
        }
    }
}

/// From this many unknowns on the CG gets the coarse level (see [`super::deflation`]): below,
/// it costs about what it saves (measured in docs/fluid.md, the pressure solver).
pub const DEFLATE_MIN: usize = 1500;

/// Solve A x = b by preconditioned conjugate gradients from the initial guess in `x`, the
/// unknowns in two uncoupled parts and a separator (see [`Factor`]'s `split`; [0, 0] for
/// none): rows 0..split[0] and split[0]..split[0] + split[1] have no entries between them.
/// Panics unless b and x have the matrix's dimension and the split's parts fit in it.
pub fn pcg(a: &Csr, b: &[f64], x: &mut [f64], opts: &SolveOptions, split: [usize; 2]) -> SolveReport {
    check_dims("pcg", ("b", b.len()), ("x", x.len()), "matrix", a.n);
    assert!(
        split[0] + split[1] <= a.n,
        "pcg: the split {split:?} does not fit in the dimension {}",
        a.n
    );
    let (tol, max_iter) = (opts.tolerance, opts.max_iterations);
    let deflate = opts.deflate.unwrap_or(a.n >= DEFLATE_MIN);
    let n = a.n;
    let bnorm = dot(b, b).sqrt();
    if n == 0 || bnorm == 0.0 {
        x.iter_mut().for_each(|v| *v = 0.0);
        return SolveReport {
            iterations: 0,
            residual: 0.0,
            converged: true,
            factor_seconds: 0.0,
            coarse: 0,
        };
    }
    let t0 = std::time::Instant::now();
    let kind = opts.preconditioner;
    let max_off = if deflate || kind == Preconditioner::Ic0 {
        max_off(a)
    } else {
        Vec::new()
    };
    let (m, defl) = if deflate {
        rayon::join(
            || Factor::of(a, kind, split, &max_off),
            || Deflation::new(a, STRENGTH, &max_off),
        )
    } else {
        (Factor::of(a, kind, split, &max_off), None)
    };
    let factor_seconds = t0.elapsed().as_secs_f64();
    let coarse = defl.as_ref().map_or(0, Deflation::unknowns);
    let par_mul = a.col.len() >= PAR_NNZ;
    let row = |i: usize, v: &[f64]| -> f64 {
        let (lo, hi) = (a.row_start[i], a.row_start[i + 1]);
        row_dot(&a.col[lo..hi], &a.val[lo..hi], v)
    };
    let mut r = vec![0.0; n];
    let residual = |x: &[f64], r: &mut [f64]| {
        let out = Out(r.as_mut_ptr());
        chunked(n, par_mul, |_, rg| {
            for i in rg {
                // SAFETY: i < n = r.len(), the chunks' ranges are disjoint, and r is not read
                // until `chunked` returns.
                unsafe { out.set(i, b[i] - row(i, x)) };
            }
        });
    };
    residual(x, &mut r);
    let mut y = vec![0.0; coarse];
    if let Some(d) = &defl {
        // Start from the coarse solution's correction: Z^T r = 0 from here on.
        d.restrict(&r, &mut y);
        d.coarse_solve(&mut y);
        x.iter_mut().zip(&d.agg).for_each(|(xi, &c)| *xi += y[c as usize]);
        residual(x, &mut r);
    }
    let res = dot(&r, &r).sqrt() / bnorm;
    if res <= tol {
        return SolveReport {
            iterations: 0,
            residual: res,
            converged: true,
            factor_seconds,
            coarse,
        };
    }
    let mut z = vec![0.0; n];
    m.apply(&r, &mut z);
    let mut rz = dot(&r, &z);
    let mut p = z.clone();
    let mut g = vec![0.0; coarse];
    if let Some(d) = &defl {
        d.coarse_rhs(0..coarse, &r, &z, &mut g, &mut y);
        d.coarse_solve(&mut y);
        p.iter_mut().zip(&d.agg).for_each(|(pi, &c)| *pi += y[c as usize]);
        rz += g.iter().zip(&y).map(|(u, v)| u * v).sum::<f64>();
    }
    let mut ap = vec![0.0; n];
    // The iterations run as two lanes with fixed shares of the work (rows 0..n/2 and n/2..n
    // of the vector work, the two parts of the split in the triangular solves, the separator on
    // lane 0, the first and second half of the coarse rows), each summing its share in order
    // and the shares added in lane order: on two threads the lanes run at once, synchronised by
    // a barrier that spins briefly and then sleeps (cheaper than a parallel loop's wake-ups
    // at these sizes, and no CPU burnt for a lane that is not running), on one in
    // turn between the barriers; the arithmetic is the same either way.
    let lanes = if rayon::current_num_threads() >= 2 && a.col.len() >= PAR_NNZ {
        2
    } else {
        1
    };
    let vectors = Vectors {
        x,
        r: &mut r,
        z: &mut z,
        p: &mut p,
        ap: &mut ap,
        y: &mut y,
        g: &mut g,
    };
    let start = Start {
        rz,
        res,
        bnorm,
        tol,
        max_iter,
    };
    let shared = Lanes::new(a, &m, defl.as_ref(), vectors, start);
    let (iterations, res, converged) = if lanes == 2 {
        std::thread::scope(|s| {
            let h = s.spawn(|| shared.run(Some(1)));
            let out = shared.run(Some(0));
            let other = h.join().expect("CG lane panicked");
            debug_assert_eq!(out, other);
            out
        })
    } else {
        shared.run(None)
    };
    SolveReport {
        iterations,
        residual: res,
        converged,
        factor_seconds,
        coarse,
    }
}
