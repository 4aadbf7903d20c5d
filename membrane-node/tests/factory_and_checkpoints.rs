//! The factory builds each named solver; a cloned history is a checkpoint a step can be
//! repeated from bit for bit (what implicit coupling relies on); the benchmark runs.

mod common;

use common::{lumpy, nodes, params, solver, KINDS};
use membrane_node::{bench, Boundary};
use schemas::scene::MembraneSolverKind;

#[test]
fn factory_builds_every_named_solver() {
    let kinds = MembraneSolverKind::WAVE_SOLVERS;
    let names: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
    assert_eq!(names, KINDS);
    let p = params(1.0, 8, 1.0, 1.0, Boundary::Periodic, 0.01);
    let x = nodes(&p);
    let eta0: Vec<f64> = x.iter().map(|&x| lumpy(x)).collect();
    let zero = vec![0.0; x.len()];
    for kind in &names {
        let membrane = solver(kind, &p, &eta0, &zero, &zero);
        assert_eq!(membrane.name(), *kind);
        assert_eq!(membrane.x(), x.as_slice());
        assert_eq!(membrane.history().eta, eta0);
    }
}

#[test]
fn repeating_a_step_from_a_checkpoint_is_bit_for_bit() {
    let p = params(1.0, 16, 1.0, 1.0, Boundary::Fixed, 0.01);
    let x = nodes(&p);
    let eta0: Vec<f64> = x.iter().map(|&x| lumpy(x)).collect();
    let zero = vec![0.0; x.len()];
    let load: Vec<f64> = x.iter().map(|&x| 0.5 - x).collect();
    for kind in KINDS {
        let mut membrane = solver(kind, &p, &eta0, &zero, &zero);
        membrane.step(&load).unwrap();
        let checkpoint = membrane.history().clone();
        let first = membrane.step(&load).unwrap();
        let after = membrane.history().clone();
        // A different trial load, then restore and redo.
        membrane.set_history(checkpoint.clone());
        membrane.step(&zero).unwrap();
        assert_ne!(membrane.history(), &after);
        membrane.set_history(checkpoint);
        let again = membrane.step(&load).unwrap();
        assert_eq!(membrane.history(), &after, "{kind}");
        assert_eq!(first, again, "{kind}");
        assert_eq!(after.step, 2);
    }
}

#[test]
fn bench_counts_steps_and_iterations() {
    for kind in KINDS {
        let row = bench::run(kind, 16, 0.01, 5).unwrap();
        assert_eq!(
            (row.solver.as_str(), row.elements, row.steps, row.dt),
            (kind, 16, 5, 0.01)
        );
        assert!(row.seconds >= 0.0 && row.steps_per_second > 0.0);
        if kind == "dmf-descent" {
            assert!(row.mean_iterations >= 1.0);
        } else {
            assert_eq!(row.mean_iterations, 1.0);
        }
    }
}
