//! How fast can a step be? The pressure matrix of a square block of `side`^2 unknowns with
//! MPS's Laplacian kernel of radius `re` spacings (Dirichlet beyond the block, a small
//! compressibility shift), timed for one matrix-vector product and for the whole PCG solve
//! (set-up included) to the default tolerance 1e-9, with each preconditioner. A step cannot be faster than its solve:
//! the solve's time per unknown bounds the particle-steps per second from above.
//!
//! `cargo run --release --example ppe_bound -- [side] [re] [threads]` (an example of the
//! orchestrator's package, so that it shares the build of `cosim`)
//! (defaults 60, 4.0, 1: about the 3200 fluid particles of the dam break at a/40).

use fluid_node::pressure::{pcg, Csr, Preconditioner, SolveOptions};
use std::time::Instant;

fn arg<T: std::str::FromStr>(k: usize, default: T) -> T {
    std::env::args().nth(k).and_then(|s| s.parse().ok()).unwrap_or(default)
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
        for kind in [Preconditioner::GaussSeidel, Preconditioner::Ic0] {
            let opts = SolveOptions::new(1e-9, 2000).preconditioner(kind);
            let (mut best, mut iterations) = (f64::INFINITY, 0);
            for _ in 0..20 {
                let mut p = vec![0.0; n];
                let t = Instant::now();
                let report = pcg(&a, &b, &mut p, &opts, &parts);
                best = best.min(t.elapsed().as_secs_f64());
                iterations = report.iterations;
            }
            println!(
                "unknowns {n}, {:.1} entries per row, {threads} thread(s): A x {:.1} us ({:.1} GB/s of matrix); \
                 {kind:?} PCG to 1e-9: {iterations} iterations, {:.2} ms (= {:.0} products); \
                 at most {:.2e} particle-steps/s if the solve were the whole step",
                nnz as f64 / n as f64,
                spmv * 1e6,
                (nnz * 12) as f64 / spmv / 1e9,
                best * 1e3,
                best / spmv,
                n as f64 / best
            );
        }
    });
}
