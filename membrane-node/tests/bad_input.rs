//! Every kind of bad input is a specific error, never a panic, for every solver.

mod common;

use common::{nodes, params, KINDS};
use membrane_node::{bench, build, Boundary, DescentOptions, MembraneParams, SolverError};
use schemas::scene::MembraneSolverKind;

fn good() -> MembraneParams {
    params(1.0, 8, 1.0, 1.0, Boundary::Fixed, 0.01)
}

fn try_build(
    kind: &str,
    p: &MembraneParams,
    eta0: &[f64],
) -> Result<Box<dyn membrane_node::MembraneSolver>, SolverError> {
    let zero = vec![0.0; eta0.len()];
    build(&MembraneSolverKind::from_name(kind), p, DescentOptions::default(), eta0, &zero, &zero)
}

fn expect_invalid(result: Result<impl Sized, SolverError>, needle: &str) {
    match result {
        Err(SolverError::Invalid(message)) => {
            assert!(
                message.contains(needle),
                "message `{message}` should mention `{needle}`"
            )
        }
        Err(other) => panic!("expected Invalid mentioning `{needle}`, got {other:?}"),
        Ok(_) => panic!("expected Invalid mentioning `{needle}`, got Ok"),
    }
}

#[test]
fn non_positive_or_non_finite_parameters_are_rejected_by_name() {
    let eta0 = vec![1.0; 9];
    for kind in KINDS {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            expect_invalid(
                try_build(kind, &MembraneParams { sigma: bad, ..good() }, &eta0),
                "`sigma`",
            );
            expect_invalid(
                try_build(kind, &MembraneParams { gamma: bad, ..good() }, &eta0),
                "`gamma`",
            );
            expect_invalid(try_build(kind, &MembraneParams { dt: bad, ..good() }, &eta0), "`dt`");
            expect_invalid(
                try_build(kind, &MembraneParams { length: bad, ..good() }, &eta0),
                "`length`",
            );
        }
        for elements in [0, 1] {
            let p = MembraneParams { elements, ..good() };
            expect_invalid(try_build(kind, &p, &vec![1.0; elements + 1]), "`elements`");
        }
    }
}

#[test]
fn initial_shapes_without_positive_volume_or_of_wrong_length_are_rejected() {
    for kind in KINDS {
        expect_invalid(try_build(kind, &good(), &[0.0; 9]), "positive volume");
        expect_invalid(try_build(kind, &good(), &[-1.0; 9]), "positive volume");
        expect_invalid(try_build(kind, &good(), &[1.0; 8]), "eta0 has 8 values");
        let mut nan = vec![1.0; 9];
        nan[3] = f64::NAN;
        expect_invalid(try_build(kind, &good(), &nan), "eta0 is not finite at node 3");
        let p = params(1.0, 8, 1.0, 1.0, Boundary::Periodic, 0.01);
        expect_invalid(try_build(kind, &p, &[1.0; 9]), "eta0 has 9 values");
    }
}

#[test]
fn descent_needs_positive_free_volume() {
    // High rim, interior below the floor: positive total volume, negative free volume.
    let mut eta0 = vec![-0.1; 9];
    eta0[0] = 10.0;
    eta0[8] = 10.0;
    expect_invalid(try_build("dmf-descent", &good(), &eta0), "positive volume");
    assert!(try_build("dmf-exact", &good(), &eta0).is_ok());
}

#[test]
fn wrong_load_length_and_non_finite_load_are_step_errors() {
    let p = good();
    let x = nodes(&p);
    let eta0: Vec<f64> = x.iter().map(|x| 1.0 + 0.1 * (3.0 * x).sin()).collect();
    for kind in KINDS {
        let mut membrane = try_build(kind, &p, &eta0).unwrap();
        expect_invalid(membrane.step(&[0.0; 8]), "load has 8 values");
        expect_invalid(membrane.step(&[0.0; 10]), "load has 10 values");
        let mut load = vec![0.0; 9];
        load[4] = f64::NAN;
        match membrane.step(&load) {
            Err(SolverError::NonFinite {
                step: 1,
                node: 4,
                quantity: "load",
                x,
            }) => assert_eq!(x, 0.5),
            other => panic!("{kind}: expected NonFinite load at node 4, got {other:?}"),
        }
        // Nothing was advanced by the failed steps.
        assert_eq!(membrane.history().step, 0);
        assert!(membrane.step(&[0.0; 9]).is_ok());
    }
}

#[test]
fn a_blown_up_history_is_a_non_finite_eta_error() {
    let p = good();
    for kind in KINDS {
        let mut membrane = try_build(kind, &p, &[1.0; 9]).unwrap();
        let mut history = membrane.history().clone();
        history.eta[2] = f64::INFINITY;
        membrane.set_history(history);
        match membrane.step(&[0.0; 9]) {
            Err(SolverError::NonFinite {
                step: 1,
                quantity: "eta",
                ..
            }) => {}
            other => panic!("{kind}: expected NonFinite eta, got {other:?}"),
        }
        let mut history = membrane.history().clone();
        history.eta_prev.pop();
        membrane.set_history(history);
        expect_invalid(membrane.step(&[0.0; 9]), "history eta_prev has 8 values");
    }
}

#[test]
fn unknown_solver_names_are_rejected_with_the_alternatives() {
    expect_invalid(
        try_build("dmf-magic", &good(), &[1.0; 9]),
        "unknown membrane solver `dmf-magic`; expected one of dmf-descent, dmf-exact, dmf-newmark",
    );
    expect_invalid(
        bench::run("dmf-magic", 8, 0.01, 5),
        "unknown membrane solver `dmf-magic`",
    );
    expect_invalid(bench::run("dmf-exact", 8, 0.01, 0), "`steps`");
    expect_invalid(bench::run("dmf-exact", 1, 0.01, 5), "`elements`");
}

#[test]
fn descent_reports_non_convergence_and_bad_options() {
    let p = good();
    let x = nodes(&p);
    let eta0: Vec<f64> = x.iter().map(|x| 1.0 + 0.1 * (3.0 * x).sin()).collect();
    let zero = vec![0.0; x.len()];
    let options = DescentOptions {
        tolerance: 1e-14,
        max_iterations: 1,
    };
    let mut membrane = build(&MembraneSolverKind::DmfDescent, &p, options, &eta0, &zero, &zero).unwrap();
    match membrane.step(&zero) {
        Err(SolverError::NotConverged {
            step: 1,
            solver: "dmf-descent",
            iterations: 1,
            residual,
            tolerance,
        }) => {
            assert!(residual > tolerance)
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
    let bad = DescentOptions {
        tolerance: -1.0,
        max_iterations: 10,
    };
    expect_invalid(build(&MembraneSolverKind::DmfDescent, &p, bad, &eta0, &zero, &zero), "`tolerance`");
}
