//! Preconditioned conjugate gradients, with the coarse level of [`super::deflation`] from
//! [`DEFLATE_MIN`] unknowns on.

use super::csr::{check_dims, dot, max_off, Csr, PAR_N_SETUP};
use super::deflation::{Deflation, STRENGTH};
use super::factor::{Factor, Preconditioner};
use super::iterations::{Iterations, Start, Vectors};
use super::ordering::Parts;
use super::team::with_crew;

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
    /// The bytes the iterations must move between memory and the cores if nothing stays in
    /// cache (the matrix, the preconditioner's rows, the coarse level's and the vectors, once a
    /// pass): with the machine's memory bandwidth, a lower bound on their time.
    pub bytes: f64,
}

/// The compulsory traffic of one CG iteration (see [`SolveReport::bytes`]): A x reads A (8-byte
/// values, 4-byte columns, 8-byte row starts) and p and writes ap; the sweeps read the
/// preconditioner's rows and its per-row arrays, r, and z twice; the vector updates read and
/// write x, r, p, ap and z (and the aggregate of each unknown); the coarse right-hand side
/// reads (AZ)^T, the members, r and z.
fn iteration_bytes(a: &Csr, m: &Factor, defl: Option<&Deflation>) -> f64 {
    let n = a.n as f64;
    let matrix = |nnz: usize| 12.0 * nnz as f64 + 8.0 * n;
    let product = matrix(a.cols().len()) + 16.0 * n;
    let sweeps = m.entries().map_or(0.0, matrix) + matrix(a.cols().len()) * f64::from(m.entries().is_none()) + 24.0 * n + 32.0 * n;
    let updates = 6.0 * 8.0 * n + 3.0 * 8.0 * n;
    let coarse = defl.map_or(0.0, |d| d.rhs_bytes() + 4.0 * n);
    product + sweeps + updates + coarse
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
pub const DEFLATE_MIN: usize = 500;

/// Solve A x = b by preconditioned conjugate gradients from the initial guess in `x`, the
/// sweeps in the nodes of `parts` (see [`Parts`]; [`Parts::whole`] or any that does not fit A:
/// one part). Panics unless b and x have the matrix's dimension.
///
/// With two or more leaf parts the iterations run on min(pool threads, parts) workers of the
/// current rayon pool (see [`super::team`]); every sum is over fixed chunks or parts, added in a
/// fixed order, so the result is the same bits on any number of threads.
pub fn pcg(a: &Csr, b: &[f64], x: &mut [f64], opts: &SolveOptions, parts: &Parts) -> SolveReport {
    check_dims("pcg", ("b", b.len()), ("x", x.len()), "matrix", a.n);
    let (tol, max_iter) = (opts.tolerance, opts.max_iterations);
    let deflate = opts.deflate.unwrap_or(a.n >= DEFLATE_MIN);
    let n = a.n;
    let bnorm = dot(b, b).sqrt();
    let mut report = SolveReport {
        iterations: 0,
        residual: 0.0,
        converged: true,
        factor_seconds: 0.0,
        coarse: 0,
        bytes: 0.0,
    };
    if n == 0 || bnorm == 0.0 {
        x.iter_mut().for_each(|v| *v = 0.0);
        return report;
    }
    let t0 = std::time::Instant::now();
    let kind = opts.preconditioner;
    let max_off = if deflate || kind == Preconditioner::Ic0 {
        max_off(a)
    } else {
        Vec::new()
    };
    let (m, defl) = match (deflate, n >= PAR_N_SETUP) {
        (true, true) => rayon::join(
            || Factor::of(a, kind, parts, &max_off),
            || Deflation::new(a, STRENGTH, &max_off),
        ),
        (true, false) => (Factor::of(a, kind, parts, &max_off), Deflation::new(a, STRENGTH, &max_off)),
        (false, _) => (Factor::of(a, kind, parts, &max_off), None),
    };
    report.factor_seconds = t0.elapsed().as_secs_f64();
    report.coarse = defl.as_ref().map_or(0, Deflation::unknowns);
    let k = report.coarse;
    let mut r = vec![0.0; n];
    a.residual(b, x, &mut r);
    let mut y = vec![0.0; k];
    if let Some(d) = &defl {
        // Start from the coarse solution's correction: Z^T r = 0 from here on.
        d.restrict(&r, &mut y);
        d.coarse_solve(&mut y);
        x.iter_mut().zip(&d.agg).for_each(|(xi, &c)| *xi += y[c as usize]);
        a.residual(b, x, &mut r);
    }
    report.residual = dot(&r, &r).sqrt() / bnorm;
    if report.residual <= tol {
        return report;
    }
    let mut z = vec![0.0; n];
    m.apply(&r, &mut z);
    let mut rz = dot(&r, &z);
    let mut p = z.clone();
    let mut g = vec![0.0; k];
    if let Some(d) = &defl {
        d.coarse_rhs(0..k, &r, &z, &mut g, &mut y);
        d.coarse_solve(&mut y);
        p.iter_mut().zip(&d.agg).for_each(|(pi, &c)| *pi += y[c as usize]);
        rz += g.iter().zip(&y).map(|(u, v)| u * v).sum::<f64>();
    }
    let mut ap = vec![0.0; n];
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
        res: report.residual,
        bnorm,
        tol,
        max_iter,
    };
    // Below two leaf parts the sweeps have no parallelism, and the vector work alone is too
    // short to share: one worker (a rule on the size, so the partition and the bits are the
    // same whatever the threads).
    let leaves = m.parts.leaves();
    let workers = if leaves >= 2 {
        rayon::current_num_threads().min(leaves)
    } else {
        1
    };
    let iter = Iterations::new(a, &m, defl.as_ref(), vectors, start);
    let (iterations, res, converged) = with_crew(workers, |crew| iter.run(crew));
    report.iterations = iterations;
    report.bytes = iterations as f64 * iteration_bytes(a, &m, defl.as_ref());
    report.residual = res;
    report.converged = converged;
    report
}
