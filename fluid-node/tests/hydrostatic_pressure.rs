//! Water at rest in a tank: after settling, the time-mean pressure of the fluid particles in
//! the bottom layer matches rho g (H - y) at their own height y; no particle leaves the tank;
//! the particles stay nearly at rest (bounds on the largest and the rms fluid speed, as
//! fractions of sqrt(2 g H) = 1.98 m/s, the speed of a free fall over the depth).

mod common;
use common::*;

const W: f64 = 0.1;
const H: f64 = 0.2;

fn scene(solver: &str) -> String {
    format!(
        r#"
[time]
dt = 5e-4
t_end = 1.0
[membrane]
solver = "none"
[fluid]
solver = "{solver}"
spacing = 0.005
[[fluid.blocks]]
x = [0.0, {W}]
y = [0.0, {H}]
[[fluid.walls]]
box = [0.0, {W}, 0.0, 0.3]
"#
    )
}

/// Runs 1 s (40 layers, dt = 5e-4); averages over t in [0.5, 1] s, after about 3.5 settling
/// times sqrt(H/g). Returns (time-mean bottom pressure / rho g (H - y), max speed, rms speed).
fn run(solver: &str) -> (f64, f64, f64) {
    let (scene, mut f) = fluid(&scene(solver), &[]);
    let (l0, rho, dt) = (f.spacing(), scene.fluid.rho, scene.time.dt);
    let (mut p_sum, mut ref_sum, mut u_max, mut e_sum, mut e_n) = (0.0, 0.0, 0.0f64, 0.0, 0usize);
    for _ in 0..scene.steps() {
        let d = f.step(dt).unwrap_or_else(|e| panic!("{solver}: {e}"));
        let p = f.particles();
        for i in fluid_indices(p) {
            let [x, y] = p.position[i];
            assert!(
                x > 0.0 && x < W && y > 0.0,
                "{solver}: particle {i} left the tank at ({x}, {y}), step {}",
                d.step
            );
            if f.time() > 0.5 {
                e_sum += p.velocity[i][0].powi(2) + p.velocity[i][1].powi(2);
                e_n += 1;
            }
        }
        if f.time() > 0.5 {
            let (ps, rs, _) = fluid_node::measure::validation::bottom_pressure(p, l0, rho, G, H);
            p_sum += ps;
            ref_sum += rs;
        }
        u_max = u_max.max(d.max_speed);
    }
    (p_sum / ref_sum, u_max, (e_sum / e_n as f64).sqrt())
}

fn check(solver: &str, tolerance: f64, speed_bound: f64, rms_bound: f64) {
    let (ratio, u_max, u_rms) = run(solver);
    let scale = (2.0 * G * H).sqrt();
    println!(
        "{solver}: bottom pressure / rho g (H - y) = {ratio:.4} (tolerance {tolerance}); max speed {u_max:.3} m/s = \
         {:.3} sqrt(2gH) (bound {speed_bound}); rms speed {u_rms:.4} m/s = {:.4} sqrt(2gH) (bound {rms_bound})",
        u_max / scale,
        u_rms / scale
    );
    assert!(
        (ratio - 1.0).abs() < tolerance,
        "{solver}: bottom pressure ratio {ratio}"
    );
    assert!(u_max < speed_bound * scale, "{solver}: max speed {u_max}");
    assert!(u_rms < rms_bound * scale, "{solver}: rms speed {u_rms}");
}

#[test]
fn hydrostatic_pressure_mps_hs_hl_within_2_percent() {
    check("mps-hs-hl", 0.02, 0.2, 0.02);
}

/// Standard MPS, with its number density (source and free-surface test) over 3.1 spacings as
/// MPS-Basic's: with the gradient's 2.1 instead (`fluid.r_e_density = 2.1`) its pressure noise
/// is four times larger, clipped at 0 on the surface layers, and the bottom reads 2.6 % high.
#[test]
fn hydrostatic_pressure_mps_within_2_percent() {
    check("mps", 0.02, 0.4, 0.1);
}

/// The point of the second solver is a quieter pressure. Time std of the bottom layer's mean
/// pressure over rho g H in this tank, every step over t in [0.5, 1] s (`bench::hydrostatic`):
/// `mps` 0.096, `mps-hs-hl` 0.037; the issue quotes 0.068 for MPS-Basic's standard MPS. With
/// the surface test over 2.1 spacings `mps-hs-hl` read 0.149 (it would fail both bounds).
#[test]
fn low_noise_solver_is_at_least_twice_as_quiet_as_standard_mps() {
    use schemas::fluid_scene::FluidSolverKind;
    let noise = |solver: FluidSolverKind| match fluid_node::measure::bench::hydrostatic(solver.clone()) {
        Ok(n) => n.std_over_rho_g_h,
        Err(e) => panic!("{solver}: {e}"),
    };
    let (standard, low) = (noise(FluidSolverKind::Mps), noise(FluidSolverKind::MpsHsHl));
    println!("bottom-pressure noise / rho g H: mps {standard:.4}, mps-hs-hl {low:.4}");
    assert!(low < 0.5 * standard, "mps-hs-hl {low} against mps {standard}");
    assert!(low < 0.068, "mps-hs-hl {low}: not below MPS-Basic's standard MPS (0.068)");
}
