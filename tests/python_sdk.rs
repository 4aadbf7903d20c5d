//! Outside nodes written with the Python SDK (python/, examples/python/): the numpy port of
//! `dmf-exact` reproduces the built-in solver's logged states, alone and coupled to the
//! fluid (explicitly and implicitly, where steps are repeated from the save), and a Python
//! node exits when its orchestrator dies.

use std::path::{Path, PathBuf};
use std::time::Duration;

mod common;
use common::*;

/// `membrane.command` running `script` (from the repository root) with the tests' Python.
fn python_node(script: &str) -> String {
    let script = repo_root().join(script);
    format!(
        "membrane.command=[\"{}\", \"{}\"]",
        python_exe().display(),
        script.display()
    )
}

/// Run `scene` with `sets`, once with the built-in membrane and once with the Python
/// `dmf-exact`; the two logs.
fn both(scene: &str, name: &str, sets: &[&str]) -> (PathBuf, PathBuf) {
    let node = python_node("examples/python/membrane_dmf.py");
    let logs = (out_file(&format!("{name}-built-in")), out_file(&format!("{name}-python")));
    run_ok(&run_args(scene, &logs.0, sets));
    run_ok(&run_args(scene, &logs.1, &[sets, &[node.as_str()]].concat()));
    logs
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Every `/membrane/state` of `python` equals `built_in`'s: the same steps, and eta, eta_t,
/// volume and lambda to 1e-12 relative (arrays in their largest value; lambda in its largest
/// over the run, as the string's lambda is round-off about zero).
fn assert_same_states(built_in: &Path, python: &Path, what: &str) {
    let (a, b): (Vec<MembraneStateMsg>, Vec<MembraneStateMsg>) =
        (decode(built_in, "/membrane/state"), decode(python, "/membrane/state"));
    assert!(a.len() > 10, "{what}: only {} states logged", a.len());
    assert_eq!(a.len(), b.len(), "{what}: as many states");
    let lambda_scale = a.iter().fold(f64::MIN_POSITIVE, |m, s| m.max(s.lambda.abs()));
    let mut worst = [0.0f64; 4];
    for (s, p) in a.iter().zip(&b) {
        assert_eq!((s.step, s.x.len()), (p.step, p.x.len()), "{what}");
        let diff = |x: &[f64], y: &[f64]| x.iter().zip(y).fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
        let rel = [
            diff(&s.eta, &p.eta) / max_abs(&s.eta),
            diff(&s.eta_t, &p.eta_t) / max_abs(&s.eta_t).max(f64::MIN_POSITIVE),
            (s.volume - p.volume).abs() / s.volume,
            (s.lambda - p.lambda).abs() / lambda_scale,
        ];
        for (w, r) in worst.iter_mut().zip(rel) {
            *w = w.max(r);
        }
    }
    eprintln!("{what}: largest relative differences eta, eta_t, volume, lambda: {worst:?}");
    for (q, w) in ["eta", "eta_t", "volume", "lambda"].iter().zip(worst) {
        assert!(w <= 1e-12, "{what}: {q} differs by {w:e} relative");
    }
}

#[test]
fn the_python_dmf_node_reproduces_the_built_in_string_with_fixed_and_periodic_ends() {
    let (a, b) = both("string", "string", &["time.t_end=2"]);
    assert_same_states(&a, &b, "string");
    let (a, b) = both("string", "string-periodic", &["time.t_end=2", "membrane.boundary=periodic"]);
    assert_same_states(&a, &b, "string, periodic");
}

#[test]
fn the_python_dmf_node_reproduces_the_built_in_glass_coupled_to_the_fluid() {
    let (a, b) = both("glass", "glass", &["time.t_end=0.4"]);
    assert_same_states(&a, &b, "glass");
}

#[derive(Clone, PartialEq, prost::Message)]
struct CouplingMsg {
    #[prost(uint32, tag = "4")]
    iterations: u32,
}

#[test]
fn implicitly_coupled_the_python_node_repeats_steps_from_its_save_as_the_built_in_one() {
    let (a, b) = both("glass", "glass-implicit", &["time.t_end=0.2", "coupling.scheme=implicit"]);
    assert_same_states(&a, &b, "glass, implicit");
    let passes: Vec<CouplingMsg> = decode(&b, "/coupling");
    assert!(
        passes.iter().all(|c| c.iterations >= 2),
        "every implicit step repeats the membrane's step at least once"
    );
}

#[test]
fn a_python_node_exits_when_its_orchestrator_is_killed() {
    let out = out_file("orchestrator-killed");
    let node = python_node("examples/python/membrane_dmf.py");
    let mut run = cosim()
        .args(run_args("string", &out, &["time.t_end=100000", &node]))
        .spawn()
        .unwrap();
    let pid = first_child(run.id());
    // Long enough for the node to be stepping (it exits as well at any earlier stage).
    std::thread::sleep(Duration::from_secs(2));
    run.kill().unwrap();
    run.wait().unwrap();
    assert_exits(pid, Duration::from_secs(5), "the Python node of a killed orchestrator");
}

/// The SDK's names of the payload scalars are the wire's, in the wire's order.
#[test]
fn the_sdk_lays_out_payloads_as_the_wire_does() {
    use schemas::wire::layout::{FluidHello, FluidScalars, MembraneScalars, PARTICLE_FIELDS};
    let out = python()
        .current_dir(repo_root())
        .args([
            "-c",
            "from cosim_node import wire\n\
             for names in (wire.MEMBRANE_SCALARS, wire.FLUID_HELLO, wire.FLUID_SCALARS, wire.PARTICLE_FIELDS):\n\
             \x20   print(' '.join(names))\n\
             print(wire.PROTOCOL_VERSION, wire.fluid_out_len(3, 1, 2), wire.membrane_out_len(3))",
        ])
        .output()
        .expect("python starts");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    let want = [
        MembraneScalars::NAMES.join(" "),
        FluidHello::NAMES.join(" "),
        FluidScalars::NAMES.join(" "),
        PARTICLE_FIELDS.join(" "),
        format!(
            "{} {} {}",
            schemas::wire::PROTOCOL_VERSION,
            schemas::wire::layout::fluid_out_len(3, 1, Some(2)),
            schemas::wire::layout::membrane_out_len(3)
        ),
    ];
    assert_eq!(lines, want.iter().map(String::as_str).collect::<Vec<_>>());
}
