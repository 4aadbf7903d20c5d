//! The pressure Poisson system: a sparse symmetric positive definite matrix in CSR, and its
//! solution by preconditioned conjugate gradients ([`pcg`]): symmetric Gauss-Seidel or IC(0)
//! ([`Preconditioner`], `fluid.preconditioner`), from [`DEFLATE_MIN`] unknowns on with a
//! coarse-level correction over aggregates of particles ([`deflation`]), which keeps the
//! iteration count from growing with the resolution.
//!
//! Deterministic whatever the thread count: matrix-vector products are row-parallel (each row
//! summed in column order), and dot products sum fixed-size chunks, then the chunk sums in
//! order. The CG iterations run as two lanes with fixed shares of the work (see [`Lanes`]):
//! on two or more threads a second OS thread takes lane 1 and the lanes meet at a barrier that
//! spins for microseconds, then sleeps (rayon's wake-ups cost more than the work at these
//! sizes; a lane that is not running gets the CPU), on one thread the lanes run in
//! turn; the dot products p.Ap, r.r and r.z are fused into the passes that produce them. The
//! IC(0) factor is taken of A without its weakest couplings (see [`IC_DROP`]); with
//! the unknowns numbered by one level of nested dissection (two uncoupled halves, then the
//! separator: see [`pcg`]) the halves are factorised and swept in parallel, the
//! separator after them; the arithmetic is the same on any number of threads.
//!
//! Module by module: [`csr`] the matrix, [`assemble`] the matrix of a particle cloud, [`ordering`]
//! the numbering of the unknowns, [`regions`] the connected regions of a sealed fluid, [`factor`]
//! the preconditioners, [`deflation`] the coarse level, [`cg`] and [`lanes`] the iterations.
//! The tuning constants and their measurements are in docs/fluid.md (the pressure solver).

pub mod assemble;
pub mod cg;
pub mod csr;
pub mod deflation;
pub mod factor;
mod iterations;
pub mod ordering;
pub mod regions;
mod team;

pub use cg::{pcg, SolveOptions, SolveReport, DEFLATE_MIN};
pub use csr::{dot, max_off, Csr, CsrError};
pub use factor::{Factor, Preconditioner, IC_DROP};
pub use ordering::Parts;

#[cfg(test)]
mod tests;
