//! Collapse of a water column against Martin & Moyce (1952): column width a = 0.1 m, height
//! 2a, spacing a/20, tank 6a long (the front reaches Z = 4.11 at T = 3.33, well before the far
//! wall). Front Z = x/a (see `surge_front`) against T = t sqrt(2 g / a), RMS relative error over
//! the measured points.

mod common;
use common::*;

const A: f64 = 0.1;

fn rms_error(solver: &str) -> f64 {
    let text = format!(
        r#"
[time]
dt = 1e-3
t_end = 0.25
[membrane]
solver = "none"
[fluid]
solver = "{solver}"
spacing = {l0}
adaptive_dt = true
[[fluid.blocks]]
x = [0.0, {A}]
y = [0.0, {h}]
[[fluid.walls]]
box = [0.0, {len}, 0.0, {h2}]
"#,
        l0 = A / 20.0,
        h = 2.0 * A,
        len = 6.0 * A,
        h2 = 3.0 * A
    );
    let (scene, mut f) = fluid(&text, &[]);
    let run = fluid_node::measure::validation::dam_break_front(f.as_mut(), A, scene.time.dt, |_, _| {})
        .unwrap_or_else(|e| panic!("{solver}: {e}"));
    assert!((run.history[0].1 - 1.0).abs() < 1e-9, "the column starts at x = a");
    for &(t, z, zs) in &run.error.points {
        println!(
            "{solver}: T = {t:.2}  Z measured {z:.2}  simulated {zs:.3}  relative error {:+.3}",
            (zs - z) / z
        );
    }
    let rms = run.error.rms;
    println!(
        "{solver}: RMS relative error {rms:.4} over {} points ({} sub-steps)",
        run.error.points.len(),
        run.substeps
    );
    rms
}

#[test]
fn dam_break_surge_front_mps_within_15_percent() {
    let rms = rms_error("mps");
    assert!(rms < 0.15, "mps: RMS relative error {rms}");
}

#[test]
fn dam_break_surge_front_mps_hs_hl_within_15_percent() {
    let rms = rms_error("mps-hs-hl");
    assert!(rms < 0.15, "mps-hs-hl: RMS relative error {rms}");
}
