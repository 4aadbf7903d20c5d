use super::ordering::{dissect, Node};
use super::deflation::{Deflation, STRENGTH};
use super::*;

/// A malformed matrix is an error naming what is wrong, never a `Csr`.
#[test]
fn a_malformed_matrix_is_refused_with_its_fault() {
    let ok = || (vec![0, 2, 3], vec![0u32, 1, 1], vec![2.0, -1.0, 2.0]);
    let (rs, c, v) = ok();
    assert!(Csr::from_parts(2, rs, c, v).is_ok());
    let (rs, _, v) = ok();
    let e = Csr::from_parts(2, rs, vec![0, 2, 1], v).unwrap_err();
    assert_eq!(e, CsrError::Column { row: 0, col: 2, n: 2 });
    let (rs, _, v) = ok();
    let e = Csr::from_parts(2, rs, vec![1, 0, 1], v).unwrap_err();
    assert_eq!(e, CsrError::Unsorted { row: 0, col: 0, prev: 1 });
    let (_, c, v) = ok();
    assert!(matches!(Csr::from_parts(2, vec![0, 2], c, v), Err(CsrError::RowStarts { .. })));
    let (_, c, v) = ok();
    assert!(matches!(Csr::from_parts(2, vec![0, 9, 3], c, v), Err(CsrError::RowOrder { row: 0, .. })));
    let (rs, c, _) = ok();
    assert!(matches!(Csr::from_parts(2, rs, c, vec![1.0]), Err(CsrError::Lengths { .. })));
    let dup = Csr::from_rows(vec![vec![(0, 1.0), (0, 2.0)], vec![(1, 1.0)]]).unwrap_err();
    assert!(dup.to_string().contains("columns must increase"), "{dup}");
}

#[test]
#[should_panic(expected = "Csr::mul: x has 3 and y 4 entries for a matrix of dimension 4")]
fn a_short_vector_to_mul_panics_with_the_lengths() {
    let a = laplacian(2);
    a.mul(&[1.0; 3], &mut [0.0; 4]);
}

#[test]
#[should_panic(expected = "pcg: b has 4 and x 3 entries for a matrix of dimension 4")]
fn a_short_vector_to_pcg_panics_with_the_lengths() {
    let a = laplacian(2);
    pcg(&a, &[1.0; 4], &mut [0.0; 3], &SolveOptions::new(1e-9, 10), &Parts::whole(3));
}

#[test]
#[should_panic(expected = "Factor::apply: r has 4 and z 2 entries for a factor of dimension 4")]
fn a_short_vector_to_a_factor_panics_with_the_lengths() {
    Factor::new(&laplacian(2)).apply(&[1.0; 4], &mut [0.0; 2]);
}

/// The 5-point Laplacian on an m x m grid with Dirichlet boundary, plus a shift.
fn laplacian(m: usize) -> Csr {
    let idx = |i: usize, j: usize| (i * m + j) as u32;
    let mut rows = Vec::new();
    for i in 0..m {
        for j in 0..m {
            let mut r = vec![(idx(i, j), 4.0)];
            if i > 0 {
                r.push((idx(i - 1, j), -1.0));
            }
            if i + 1 < m {
                r.push((idx(i + 1, j), -1.0));
            }
            if j > 0 {
                r.push((idx(i, j - 1), -1.0));
            }
            if j + 1 < m {
                r.push((idx(i, j + 1), -1.0));
            }
            rows.push(r);
        }
    }
    Csr::from_rows(rows).unwrap()
}

#[test]
fn iccg_solves_a_poisson_problem() {
    let a = laplacian(40);
    assert_eq!(a.asymmetry(), 0.0);
    let exact: Vec<f64> = (0..a.n).map(|k| ((k * 7919) % 101) as f64 / 101.0).collect();
    let mut b = vec![0.0; a.n];
    a.mul(&exact, &mut b);
    let mut x = vec![0.0; a.n];
    let rep = pcg(
        &a,
        &b,
        &mut x,
        &SolveOptions::new(1e-12, 500).preconditioner(Preconditioner::Ic0),
        &Parts::whole(a.n),
    );
    assert!(rep.converged, "{rep:?}");
    assert_eq!(m_pivots(&a), 0);
    let err = x.iter().zip(&exact).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
    assert!(err < 1e-9, "max error {err}");
    // IC(0) must beat plain CG by a good margin on this problem.
    assert!(rep.iterations < 60, "{} iterations", rep.iterations);
}

#[test]
fn split_iccg_solves_a_dissected_poisson_problem() {
    // 41 x 41 grid, numbered: grid rows 0..20, rows 21..41, then the separator row 20.
    let m = 41;
    let num = |i: usize, j: usize| -> u32 {
        (if i < 20 {
            i * m + j
        } else if i > 20 {
            (i - 1) * m + j
        } else {
            40 * m + j
        }) as u32
    };
    let mut rows = vec![Vec::new(); m * m];
    for i in 0..m {
        for j in 0..m {
            let mut r = vec![(num(i, j), 4.0)];
            if i > 0 {
                r.push((num(i - 1, j), -1.0));
            }
            if i + 1 < m {
                r.push((num(i + 1, j), -1.0));
            }
            if j > 0 {
                r.push((num(i, j - 1), -1.0));
            }
            if j + 1 < m {
                r.push((num(i, j + 1), -1.0));
            }
            rows[num(i, j) as usize] = r;
        }
    }
    let a = Csr::from_rows(rows).unwrap();
    let exact: Vec<f64> = (0..a.n).map(|k| ((k * 7919) % 101) as f64 / 101.0).collect();
    let mut b = vec![0.0; a.n];
    a.mul(&exact, &mut b);
    for kind in [Preconditioner::Ic0, Preconditioner::GaussSeidel] {
        let opts = SolveOptions::new(1e-12, 500).preconditioner(kind);
        for split in [20 * m, 0] {
            let mut x = vec![0.0; a.n];
            let parts = halves(split, a.n);
            assert!(parts.fits(&a));
            let rep = pcg(&a, &b, &mut x, &opts, &parts);
            assert!(rep.converged, "{kind:?}: {rep:?}");
            let err = x.iter().zip(&exact).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
            assert!(err < 1e-9, "{kind:?}, split {split:?}: max error {err}");
        }
        // A wrong split (rows of the second part coupled to the first) falls back to none.
        let mut x = vec![0.0; a.n];
        let wrong = halves(10 * m, a.n);
        assert!(!wrong.fits(&a));
        assert!(pcg(&a, &b, &mut x, &opts, &wrong).converged);
    }
}

/// Two parts of `h` unknowns each and the separator after them (one part if h = 0).
fn halves(h: usize, n: usize) -> Parts {
    if h == 0 {
        return Parts::whole(n);
    }
    let node = |sub: std::ops::Range<usize>, parent| Node {
        own: sub.clone(),
        sub,
        parent,
    };
    Parts {
        nodes: vec![
            node(0..h, Some(2)),
            node(h..2 * h, Some(2)),
            Node {
                sub: 0..n,
                own: 2 * h..n,
                parent: None,
            },
        ],
        levels: vec![0..2, 2..3],
    }
}

fn m_pivots(a: &Csr) -> usize {
    Factor::new(a).modified_pivots
}

/// An MPS-like pressure matrix on an m x m lattice: weights re/r - 1 for r < re (in
/// spacings), Dirichlet (p = 0) lattice points outside the square (their couplings stay
/// on the diagonal), plus a small shift.
fn mps_like(m: usize, re: f64) -> Csr {
    mps_like_with(m, re, true, 1e-6)
}

/// [`mps_like`], or with no Dirichlet points (a sealed box: couplings to outside dropped,
/// only the shift keeps it regular).
fn mps_like_with(m: usize, re: f64, dirichlet: bool, shift: f64) -> Csr {
    let reach = re.ceil() as i64;
    let mut rows = Vec::with_capacity(m * m);
    for i in 0..m as i64 {
        for j in 0..m as i64 {
            let mut row = Vec::new();
            let mut diag = shift;
            for di in -reach..=reach {
                for dj in -reach..=reach {
                    let r = ((di * di + dj * dj) as f64).sqrt();
                    if r == 0.0 || r >= re {
                        continue;
                    }
                    let w = re / r - 1.0;
                    let (p, q) = (i + di, j + dj);
                    if (0..m as i64).contains(&p) && (0..m as i64).contains(&q) {
                        row.push(((p * m as i64 + q) as u32, -w));
                        diag += w;
                    } else if dirichlet {
                        diag += w;
                    }
                }
            }
            row.push(((i * m as i64 + j) as u32, diag));
            rows.push(row);
        }
    }
    Csr::from_rows(rows).unwrap()
}

fn rhs(a: &Csr) -> Vec<f64> {
    (0..a.n).map(|k| 1.0 + ((k * 7919) % 101) as f64 / 101.0).collect()
}

/// The balancing preconditioner that deflated CG is equivalent to:
/// (I - Q A) M^-1 (I - A Q) r + Q r, Q = Z E^-1 Z^T.
fn balancing(a: &Csr, m: &Factor, d: &Deflation, r: &[f64]) -> Vec<f64> {
    let q = |v: &[f64]| {
        let mut y = vec![0.0; d.unknowns()];
        d.restrict(v, &mut y);
        d.coarse_solve(&mut y);
        d.agg.iter().map(|&c| y[c as usize]).collect::<Vec<f64>>()
    };
    let mut aqr = vec![0.0; a.n];
    a.mul(&q(r), &mut aqr);
    let pr: Vec<f64> = r.iter().zip(&aqr).map(|(u, v)| u - v).collect();
    let mut z = vec![0.0; a.n];
    m.apply(&pr, &mut z);
    let mut az = vec![0.0; a.n];
    a.mul(&z, &mut az);
    let qaz = q(&az);
    let qr = q(r);
    (0..a.n).map(|i| z[i] - qaz[i] + qr[i]).collect()
}

#[test]
fn the_deflated_preconditioner_is_symmetric_positive_definite() {
    let a = mps_like(40, 4.0);
    for m in [
        Factor::sparsified(&a, IC_DROP, &Parts::whole(a.n)),
        Factor::gauss_seidel(&a, &Parts::whole(a.n)),
    ] {
        balancing_is_spd(&a, &m);
    }
}

fn balancing_is_spd(a: &Csr, m: &Factor) {
    let Some(d) = Deflation::new(a, STRENGTH, &max_off(a)) else {
        panic!("no coarse level")
    };
    assert!(
        d.unknowns() > 10 && d.unknowns() < a.n / 10,
        "{} aggregates",
        d.unknowns()
    );
    for seed in 0..5usize {
        let u: Vec<f64> = (0..a.n)
            .map(|k| (((k + 13 * seed) * 7919) % 211) as f64 / 105.0 - 1.0)
            .collect();
        let v: Vec<f64> = (0..a.n)
            .map(|k| (((k + 7 * seed) * 104_729) % 97) as f64 / 48.0 - 1.0)
            .collect();
        let (mu, mv) = (balancing(a, m, &d, &u), balancing(a, m, &d, &v));
        assert!(dot(&u, &mu) > 0.0 && dot(&v, &mv) > 0.0);
        let (uv, vu) = (dot(&u, &mv), dot(&v, &mu));
        assert!(
            (uv - vu).abs() <= 1e-10 * (dot(&u, &mu) * dot(&v, &mv)).sqrt(),
            "{uv} vs {vu}"
        );
    }
}

#[test]
fn deflated_cg_converges_to_the_iccg_solution() {
    let a = mps_like(50, 4.0);
    let b = rhs(&a);
    let (mut x0, mut x1) = (vec![0.0; a.n], vec![0.0; a.n]);
    let r0 = pcg(&a, &b, &mut x0, &SolveOptions::new(1e-11, 2000).deflate(false), &Parts::whole(a.n));
    let r1 = pcg(&a, &b, &mut x1, &SolveOptions::new(1e-11, 2000).deflate(true), &Parts::whole(a.n));
    assert!(r0.converged && r1.converged && r1.coarse > 0, "{r0:?} {r1:?}");
    let big = x0.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    let err = x0.iter().zip(&x1).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
    assert!(err < 1e-8 * big, "max difference {err} of {big}");
}

#[test]
fn deflated_cg_converges_on_a_nearly_singular_sealed_box() {
    // No free surface, only a shift of 1e-11 of the diagonal (as in the periodic Poiseuille
    // test): projecting the directions alone (without the coarse correction of the
    // residual) stalls and then diverges here.
    let a = mps_like_with(40, 4.0, false, 1e-10);
    let b: Vec<f64> = rhs(&a).iter().map(|v| v - 1.5).collect();
    let (mut x0, mut x1) = (vec![0.0; a.n], vec![0.0; a.n]);
    let r0 = pcg(&a, &b, &mut x0, &SolveOptions::new(1e-9, 2000).deflate(false), &Parts::whole(a.n));
    let r1 = pcg(&a, &b, &mut x1, &SolveOptions::new(1e-9, 2000).deflate(true), &Parts::whole(a.n));
    assert!(r0.converged && r1.converged, "{r0:?} {r1:?}");
    assert!(r1.iterations < r0.iterations, "{r0:?} {r1:?}");
}

/// Iterations to 1e-9 on the m x m MPS-like matrix, one-level and deflated.
fn iterations(m: usize, kind: Preconditioner) -> [u32; 2] {
    let a = mps_like(m, 4.0);
    let b = rhs(&a);
    [false, true].map(|deflate| {
        let mut x = vec![0.0; a.n];
        let opts = SolveOptions::new(1e-9, 2000).preconditioner(kind).deflate(deflate);
        let rep = pcg(&a, &b, &mut x, &opts, &Parts::whole(a.n));
        assert!(rep.converged, "{m}: {rep:?}");
        rep.iterations
    })
}

#[test]
fn deflated_iterations_grow_slowly_with_size() {
    for kind in [Preconditioner::Ic0, Preconditioner::GaussSeidel] {
        let [one32, d32] = iterations(32, kind);
        let [one128, d128] = iterations(128, kind);
        println!("{kind:?} iterations 32^2: one level {one32}, deflated {d32}; 128^2: one level {one128}, deflated {d128}");
        // One level triples (IC(0) 16 -> 49); deflated CG 12 -> 19 (with 49 aggregates the
        // smallest grid is mostly boundary: the count levels off with size, docs/fluid.md).
        assert!(d128 as f64 <= 1.75 * d32 as f64, "{kind:?} deflated: {d32} -> {d128}");
        assert!(
            one128 as f64 > 1.75 * one32 as f64,
            "{kind:?}: one level would pass too: {one32} -> {one128}"
        );
    }
}

/// An m x m lattice matrix ([`mps_like`]) renumbered by the nested dissection of its points,
/// with its tree.
fn dissected(m: usize, re: f64) -> (Csr, Parts) {
    let a = mps_like(m, re);
    let pos: Vec<[f64; 2]> = (0..a.n).map(|k| [(k % m) as f64, (k / m) as f64]).collect();
    let all: Vec<u32> = (0..a.n as u32).collect();
    let (order, parts) = dissect(&all, &pos, re, false);
    let mut new_of = vec![0u32; a.n];
    for (u, &k) in order.iter().enumerate() {
        new_of[k as usize] = u as u32;
    }
    let rows = order
        .iter()
        .map(|&k| a.row(k as usize).map(|e| (new_of[a.col[e] as usize], a.val[e])).collect())
        .collect();
    (Csr::from_rows(rows).unwrap(), parts)
}

/// The solve on a system of several parts (8 leaves, three levels of separators) gives the same
/// bits and iterations under pools of 1, 2, 3 and 4 threads, with each preconditioner, with and
/// without the coarse level; and it solves the system.
#[test]
fn the_solve_is_the_same_on_one_to_four_threads() {
    let (a, parts) = dissected(110, 4.0);
    assert_eq!(parts.leaves(), 8);
    assert_eq!(parts.levels.len(), 4);
    assert!(parts.fits(&a));
    let b = rhs(&a);
    for kind in [Preconditioner::GaussSeidel, Preconditioner::Ic0] {
        for deflate in [true, false] {
            let opts = SolveOptions::new(1e-9, 3000).preconditioner(kind).deflate(deflate);
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
                let Ok(pool) = pool else { panic!("thread pool") };
                pool.install(|| {
                    let mut x = vec![0.0; a.n];
                    let rep = pcg(&a, &b, &mut x, &opts, &parts);
                    assert!(rep.converged, "{kind:?}, deflate {deflate}: {rep:?}");
                    (rep.iterations, x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>())
                })
            };
            let one = run(1);
            for threads in 2..=4 {
                assert!(run(threads) == one, "{kind:?}, deflate {deflate}: {threads} threads differ from 1");
            }
            let x: Vec<f64> = one.1.iter().map(|&v| f64::from_bits(v)).collect();
            let mut r = vec![0.0; a.n];
            a.residual(&b, &x, &mut r);
            assert!(dot(&r, &r).sqrt() <= 1e-9 * dot(&b, &b).sqrt() * (1.0 + 1e-6));
        }
    }
}

#[test]
fn deflated_cg_is_the_same_on_one_and_two_threads() {
    let a = mps_like(100, 4.0);
    let b = rhs(&a);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
        let Ok(pool) = pool else { panic!("thread pool") };
        pool.install(|| {
            let mut x = vec![0.0; a.n];
            let rep = pcg(&a, &b, &mut x, &SolveOptions::new(1e-9, 2000).deflate(true), &Parts::whole(a.n));
            (rep.iterations, x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>())
        })
    };
    assert!(run(1) == run(2));
}
