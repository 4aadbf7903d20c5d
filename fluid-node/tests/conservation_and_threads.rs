//! Particle count and fluid mass never change; the result does not depend on the number of
//! threads (positions, velocities and pressures equal bit for bit on 1 and 2 threads).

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
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let (scene, mut f) = fluid(DAM, &[&format!("fluid.solver=\"{solver}\"")]);
        for _ in 0..steps {
            f.step(scene.time.dt).unwrap_or_else(|e| panic!("{solver}: {e}"));
        }
        f.save()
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
