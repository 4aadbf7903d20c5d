//! Particle count and fluid mass never change; the result does not depend on the number of
//! threads (positions, velocities and pressures equal bit for bit on 1 and 2 threads, and on 1
//! to 4 threads where the pressure solve runs in parallel parts).

mod common;
use common::*;
use fluid_node::Kind;
use schemas::fluid_scene::FluidSolverKind;

const DAM: &str = r#"
[time]
dt = 1e-3
t_end = 0.1
[membrane]
solver = "none"
[fluid]
solver = "mps"
spacing = 0.005
adaptive_dt = true
[[fluid.blocks]]
x = [0.0, 0.1]
y = [0.0, 0.2]
[[fluid.walls]]
box = [0.0, 0.6, 0.0, 0.3]
"#;

fn bits(v: &[[f64; 2]]) -> Vec<[u64; 2]> {
    v.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect()
}

fn run_on(threads: usize, solver: &str, steps: usize) -> fluid_node::FluidState {
    run_with(threads, &[&format!("fluid.solver=\"{solver}\"")], steps).0
}

/// The state after `steps` steps on `threads` threads, and the most pressure unknowns of a step.
fn run_with(threads: usize, overrides: &[&str], steps: usize) -> (fluid_node::FluidState, usize) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let (scene, mut f) = fluid(DAM, overrides);
        let mut unknowns = 0;
        for _ in 0..steps {
            let d = f.step(scene.time.dt).unwrap_or_else(|e| panic!("{overrides:?}: {e}"));
            unknowns = unknowns.max(d.unknowns);
        }
        (f.save(), unknowns)
    })
}

#[test]
fn particle_count_and_fluid_mass_never_change() {
    for solver in FluidSolverKind::PARTICLES.iter().map(FluidSolverKind::name) {
        let (scene, mut f) = fluid(DAM, &[&format!("fluid.solver=\"{solver}\"")]);
        let count = |f: &dyn fluid_node::FluidSolver| {
            let p = f.particles();
            [Kind::Fluid, Kind::Wall, Kind::Dummy].map(|k| p.count(k))
        };
        let start = count(f.as_ref());
        let mass = f.particle_mass() * start[0] as f64;
        assert_eq!(start[0], 800, "20 x 40 fluid particles");
        for _ in 0..scene.steps() {
            f.step(scene.time.dt).unwrap_or_else(|e| panic!("{solver}: {e}"));
            assert_eq!(
                count(f.as_ref()),
                start,
                "{solver}: particle counts changed at t = {}",
                f.time()
            );
            assert_eq!(f.particle_mass() * count(f.as_ref())[0] as f64, mass);
        }
        println!(
            "{solver}: {start:?} fluid/wall/dummy particles, fluid mass {mass} kg/m over {} steps",
            scene.steps()
        );
    }
}

#[test]
fn one_and_two_threads_give_identical_results() {
    for solver in FluidSolverKind::PARTICLES.iter().map(FluidSolverKind::name) {
        let a = run_on(1, solver, 60);
        let b = run_on(2, solver, 60);
        assert!(a.time > 0.059, "the run advanced");
        assert_eq!(
            bits(&a.particles.position),
            bits(&b.particles.position),
            "{solver}: positions differ"
        );
        assert_eq!(
            bits(&a.particles.velocity),
            bits(&b.particles.velocity),
            "{solver}: velocities differ"
        );
        let p = |s: &fluid_node::FluidState| s.particles.pressure.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(p(&a), p(&b), "{solver}: pressures differ");
    }
}

/// At a/50 (5000 fluid particles) the pressure system has several parts, so the solve's
/// iterations run on as many workers as the pool has: 1, 2, 3 and 4 threads give the same bits,
/// with each preconditioner.
#[test]
fn one_to_four_threads_give_identical_results_with_a_parallel_solve() {
    for pre in ["gauss-seidel", "ic0"] {
        let pre = format!("fluid.preconditioner=\"{pre}\"");
        let overrides = ["fluid.spacing=0.002", pre.as_str()];
        let (one, unknowns) = run_with(1, &overrides, 12);
        let parts = 1 << fluid_node::pressure::ordering::depth(unknowns);
        assert!(parts >= 2, "{unknowns} unknowns: one part, the solve would not be parallel");
        for threads in 2..=4 {
            let (other, _) = run_with(threads, &overrides, 12);
            assert!(other.time > 0.0119, "the run advanced");
            assert_eq!(
                bits(&one.particles.position),
                bits(&other.particles.position),
                "{pre}: positions differ on {threads} threads"
            );
            assert_eq!(one, other, "{pre}: the state differs on {threads} threads");
        }
    }
}

#[test]
fn restore_repeats_a_step_exactly() {
    let (scene, mut f) = fluid(DAM, &[]);
    for _ in 0..20 {
        f.step(scene.time.dt).unwrap();
    }
    let saved = f.save();
    f.step(scene.time.dt).unwrap();
    let once = f.save();
    f.restore(&saved);
    assert_eq!(f.time(), saved.time);
    f.step(scene.time.dt).unwrap();
    assert_eq!(f.save(), once);
}

/// The collapsing column turns potential energy into kinetic energy and loses some: the sum
/// does not rise but by the pressure's noise (0.13 % of what the column gives up),
/// and the kinetic energy is most of the potential energy given up (the potential is
/// -m g.x summed over the fluid, with g = (0, -9.81) here: m g y).
#[test]
fn a_collapsing_column_turns_its_potential_energy_into_kinetic() {
    let (scene, mut f) = fluid(DAM, &[]);
    let (mut start, mut lowest, mut rise) = (None, f64::INFINITY, 0.0f64);
    let (mut kinetic, mut potential) = (0.0, 0.0);
    for _ in 0..scene.steps() {
        let d = f.step(scene.time.dt).unwrap();
        let total = d.kinetic_energy + d.potential_energy;
        start.get_or_insert(total);
        lowest = lowest.min(total);
        rise = rise.max(total - lowest);
        (kinetic, potential) = (d.kinetic_energy, d.potential_energy);
    }
    let p = f.particles();
    let m = f.particle_mass();
    let column: f64 = (0..p.len()).filter(|&i| p.kind[i].is_fluid()).map(|i| m * 9.81 * p.position[i][1]).sum();
    assert!((potential - column).abs() <= 1e-12 * column, "potential {potential}, m g y summed {column}");
    let drop = start.unwrap() - kinetic - potential;
    let given = drop + kinetic;
    println!("potential given up {given:.4e}, kinetic {kinetic:.4e}, lost {drop:.4e}, largest rise {rise:.3e}");
    assert!(given > 0.0 && kinetic > 0.8 * given && drop >= 0.0, "kinetic {kinetic} of {given}");
    // Measured: 0.13 %. A potential of the wrong sign or size would show as a rise of the
    // order of what the column gives up.
    assert!(rise <= 1e-2 * given, "the energy rose by {rise} at most, of {given}");
}
