//! How fast can a step be? The pressure matrix of a square block of `side`^2 unknowns with
//! MPS's Laplacian kernel of radius `re` spacings (Dirichlet beyond the block, a small
//! compressibility shift), timed for one matrix-vector product and for the whole PCG solve
//! (set-up included) to the default tolerance 1e-9, with each preconditioner. A step cannot be faster than its solve:
//! the solve's time per unknown bounds the particle-steps per second from above.
//!
//! The iterations' fraction of the memory-bandwidth bound is printed too: the bytes they must
//! move if nothing stays in cache (`SolveReport::bytes`) at the read bandwidth measured here,
//! over their time.
//!
//! `cargo run --release --example ppe_bound -- [side] [re] [threads]` (an example of the
//! orchestrator's package, so that it shares the build of `cosim`)
//! (defaults 60, 4.0, 1: about the 3200 fluid particles of the dam break at a/40).

use fluid_node::pressure::ordering::dissect;
use fluid_node::pressure::{pcg, Csr, Parts, Preconditioner, SolveOptions};
use std::time::Instant;

fn arg<T: std::str::FromStr>(k: usize, default: T) -> T {
    std::env::args().nth(k).and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// The block's matrix renumbered by the nested dissection of its lattice points (as the fluid
/// numbers its particles), with the tree the solve's sweeps run in.
fn dissected(a: &Csr, side: usize, re: f64) -> Result<(Csr, Parts), fluid_node::pressure::CsrError> {
    let pos: Vec<[f64; 2]> = (0..a.n()).map(|k| [(k % side) as f64, (k / side) as f64]).collect();
    let all: Vec<u32> = (0..a.n() as u32).collect();
    let (order, parts) = dissect(&all, &pos, re, false);
    let mut new_of = vec![0u32; a.n()];
    for (u, &k) in order.iter().enumerate() {
        new_of[k as usize] = u as u32;
    }
    let rows = order
        .iter()
        .map(|&k| a.row(k as usize).map(|e| (new_of[a.cols()[e] as usize], a.vals()[e])).collect())
        .collect();
    Ok((Csr::from_rows(rows)?, parts))
}

/// Bytes per second the pool's threads read from an array of `bytes` (the matrix's size, so
/// from the level of the memory hierarchy the matrix lives in): sums of chunks, about 256 MB
/// read per trial, best of 5.
fn read_bandwidth(bytes: usize) -> f64 {
    use rayon::prelude::*;
    let v = vec![1.0f64; (bytes / 8).max(1 << 14)];
    let reps = ((256 << 20) / (v.len() * 8)).max(1);
    let mut best = f64::INFINITY;
    let mut total = 0.0;
    for _ in 0..5 {
        let t = Instant::now();
        for _ in 0..reps {
            total += v.par_chunks(1 << 13).map(|c| c.iter().sum::<f64>()).sum::<f64>();
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(total);
    (reps * v.len() * 8) as f64 / best
}

fn main() {
    let (side, re, threads): (i64, f64, usize) = (arg(1, 60), arg(2, 4.0), arg(3, 1));
    let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("thread pool: {e}");
            std::process::exit(1);
        }
    };
    pool.install(|| {
        let reach = re.ceil() as i64;
        let mut rows = Vec::with_capacity((side * side) as usize);
        for y in 0..side {
            for x in 0..side {
                let (mut row, mut diag) = (Vec::new(), 1e-3);
                for dy in -reach..=reach {
                    for dx in -reach..=reach {
                        let r = ((dx * dx + dy * dy) as f64).sqrt();
                        if r == 0.0 || r >= re {
                            continue;
                        }
                        let w = re / r - 1.0;
                        diag += w;
                        let (u, v) = (x + dx, y + dy);
                        if (0..side).contains(&u) && (0..side).contains(&v) {
                            row.push(((v * side + u) as u32, -w));
                        }
                    }
                }
                row.push(((y * side + x) as u32, diag));
                rows.push(row);
            }
        }
        let a = match Csr::from_rows(rows) {
            Ok(a) => a,
            Err(e) => {
                eprintln!("the block's matrix: {e}");
                std::process::exit(1);
            }
        };
        let (a, parts) = match dissected(&a, side as usize, re) {
            Ok(ap) => ap,
            Err(e) => {
                eprintln!("the block's dissected matrix: {e}");
                std::process::exit(1);
            }
        };
        let (n, nnz) = (a.n(), a.cols().len());
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut y = vec![0.0; n];
        let reps = 2000;
        let t = Instant::now();
        for _ in 0..reps {
            a.mul(&x, &mut y);
        }
        let spmv = t.elapsed().as_secs_f64() / reps as f64;
        let b: Vec<f64> = (0..n).map(|i| 1.0 + (i % 7) as f64).collect();
        let bandwidth = read_bandwidth(nnz * 12);
        for kind in [Preconditioner::GaussSeidel, Preconditioner::Ic0] {
            let opts = SolveOptions::new(1e-9, 2000).preconditioner(kind);
            let (mut best, mut iterations, mut bound) = (f64::INFINITY, 0, 0.0);
            for _ in 0..20 {
                let mut p = vec![0.0; n];
                let t = Instant::now();
                let report = pcg(&a, &b, &mut p, &opts, &parts);
                let took = t.elapsed().as_secs_f64();
                if took < best {
                    (best, bound) = (took, (report.bytes / bandwidth) / (took - report.factor_seconds));
                }
                iterations = report.iterations;
            }
            println!(
                "unknowns {n}, {:.1} entries per row, {threads} thread(s): A x {:.1} us ({:.1} GB/s of matrix); \
                 {kind:?} PCG to 1e-9: {iterations} iterations, {:.2} ms (= {:.0} products); \
                 at most {:.2e} particle-steps/s if the solve were the whole step; \
                 the iterations reach {:.0} % of the memory-bandwidth bound ({:.1} GB/s read from {:.1} MB)",
                nnz as f64 / n as f64,
                spmv * 1e6,
                (nnz * 12) as f64 / spmv / 1e9,
                best * 1e3,
                best / spmv,
                n as f64 / best,
                100.0 * bound,
                bandwidth / 1e9,
                (nnz * 12) as f64 / 1e6
            );
        }
    });
}
