//! A drop of MPS liquid at rest on a floor under a prescribed, static surface membrane (the
//! fluid half of "a drop at rest settles to the same shape with MPS and with the hydrostatic
//! model"): the parabola eta = H (1 - (x - xc)^2 / R^2) on |x - xc| < R, 0 elsewhere, filled
//! by an `under_membrane` block. The membrane is held still (`set_interface` with the static
//! eta and eta_t = 0 every step). After settling, the time-mean pressure loads f_p at the wet
//! nodes must be hydrostatic, p0 + rho g . (x, eta(x)), up to the constant p0 (the membrane's
//! multiplier takes up the level of a sealed fluid), for gravity straight down and tilted (a
//! slope) and reversed (a drop hanging from a ceiling); the loads at the dry nodes are exactly
//! 0 and boundary particles away from the liquid carry no pressure; no fluid particle is ever
//! above the membrane or below the floor; the particle count is constant. The same for a drop
//! with near-vertical edges (slope 16 over one element), which needs the columns' side walls
//! (without them it blows up within 20 steps). Then both shapes prescribed sliding at a
//! constant speed: the liquid follows and stays sealed while nodes wet and dry.

use fluid_node::node::interface_of;
use fluid_node::{build_coupled, load_scene, FluidSolver, Kind};

const H: f64 = 0.3;
const R: f64 = 0.5;
const XC: f64 = 1.0;
const L: f64 = 2.0;
/// Settle for T_END / 2, average over the second half.
const T_END: f64 = 10.0;

/// The membrane's height over the particle column that holds x: eta at the column's centre,
/// where the membrane's particles stand (the boundary the fluid sees is that staircase, not
/// the interpolant between column centres, which differ by a few spacings on a steep edge).
fn column_eta(spec: &fluid_node::boundary::InterfaceSpec, eta: &[f64], l0: f64, x: f64) -> f64 {
    spec.interpolate(eta, ((x / l0).floor() + 0.5) * l0).0
}

/// Nodes on the floor (eta <= 0) get exactly zero loads: the membrane holds them there.
fn assert_dry_nodes_unloaded(f: &dyn FluidSolver, eta: &[f64], when: &str) {
    let (fp, fv) = f.loads();
    for i in (0..eta.len()).filter(|&i| eta[i] <= 0.0) {
        assert!(
            fp[i] == 0.0 && fv[i] == 0.0,
            "{when}: dry node {i} has loads {} {}",
            fp[i],
            fv[i]
        );
    }
}

/// The parabola drop.
fn parabola() -> String {
    format!("max(0, {H}*(1-((x-{XC})/{R})^2))")
}

/// A drop with near-vertical edges: height H_STEEP on |x - xc| < R_STEEP, falling to 0 over
/// one element of the 160-element membrane (slope 16, 86 degrees).
const H_STEEP: f64 = 0.2;
const R_STEEP: f64 = 0.4;
fn steep() -> String {
    // clamp(t, 0, 1) = (|t| - |t - 1| + 1) / 2 with t = (R - |x - xc|) / h
    let t = format!("(({R_STEEP}-abs(x-{XC}))/0.0125)");
    format!("{}*(abs({t}) - abs({t}-1) + 1)", 0.5 * H_STEEP)
}

fn scene(solver: &str, eta0: &str, gravity: [f64; 2], elements: usize, spacing: f64) -> String {
    format!(
        r#"
[time]
dt = 5e-3
t_end = {T_END}
[membrane]
solver = "dmf-surface"
length = {L}
elements = {elements}
boundary = "fixed"
eta0 = "{eta0}"
[fluid]
solver = "{solver}"
spacing = {spacing}
rho = 1.0
mu = 0.02
adaptive_dt = true
gravity = [{}, {}]
[[fluid.blocks]]
x = [0.0, {L}]
y = [0.0, {H}]
under_membrane = true
[[fluid.walls]]
box = [0.0, {L}, 0.0, 0.5]
"#,
        gravity[0], gravity[1]
    )
}

/// What a settled run measured.
struct Settled {
    /// RMS and largest |f_p - p_hydrostatic - p0| over the judged wet nodes, in rho |g| H.
    rms: f64,
    max: f64,
    /// The loads' noise in time: the RMS over the judged nodes of each node's standard
    /// deviation over the averaging window, in rho |g| H (reported, not judged).
    noise: f64,
    /// Nodes judged, and the wet nodes left out next to the contact lines.
    judged: usize,
    /// The largest height of a fluid particle above eta at its x, and depth below the floor
    /// (negative: none), in spacings, over every step.
    above: f64,
    below: f64,
    fluid: usize,
    area: f64,
    volume: f64,
}

/// Hold the membrane at eta0 for T_END; `height` scales the errors (rho |g| height); `skip`
/// wet nodes are left out next to each contact line.
fn run(solver: &str, eta0: &str, height: f64, gravity: [f64; 2], elements: usize, skip: usize) -> Settled {
    let text = scene(solver, eta0, gravity, elements, 0.025);
    let scene = load_scene("drop.toml", &text, &[]).unwrap_or_else(|e| panic!("{e}"));
    let mut spec = interface_of(&scene).unwrap().expect("coupled");
    // A dry node is exactly 0, as the membrane solver gives it (the formula leaves round-off).
    for e in spec.eta0.iter_mut().filter(|e| e.abs() < 1e-12) {
        *e = 0.0;
    }
    let eta = spec.eta0.clone();
    let zeros = vec![0.0; eta.len()];
    let mut f = build_coupled(&scene.fluid, scene.time.dt, Some(spec.clone())).unwrap_or_else(|e| panic!("{e}"));
    let fluid_of = |f: &dyn FluidSolver| f.particles().kind.iter().filter(|k| k.is_fluid()).count();
    let count = (f.particles().len(), fluid_of(f.as_ref()));
    let l0 = f.spacing();
    let h = L / elements as f64;
    let x: Vec<f64> = (0..eta.len()).map(|i| i as f64 * h).collect();
    let (mut sum, mut sum2, mut samples) = (vec![0.0; eta.len()], vec![0.0; eta.len()], 0usize);
    let (mut above, mut below) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for _ in 0..scene.steps() {
        f.set_interface(&eta, &zeros).unwrap();
        f.step(scene.time.dt)
            .unwrap_or_else(|e| panic!("{solver} g = {gravity:?}: {e}"));
        let p = f.particles();
        // Only boundary particles near the liquid carry a pressure (the Laplacian radius, plus
        // half a spacing for the motion within the step), not the dry floor or membrane.
        let reach = (scene.fluid.r_e_laplacian + 0.5) * l0;
        let fluid_pos: Vec<[f64; 2]> = (0..p.len())
            .filter(|&i| p.kind[i].is_fluid())
            .map(|i| p.position[i])
            .collect();
        let far = (0..p.len()).filter(|&i| p.kind[i].is_boundary()).filter(|&i| {
            !fluid_pos
                .iter()
                .any(|q| (q[0] - p.position[i][0]).hypot(q[1] - p.position[i][1]) < reach)
        });
        for i in far {
            assert!(
                p.pressure[i] == 0.0,
                "{:?} particle {i} at {:?}, away from the liquid, carries the pressure {}",
                p.kind[i],
                p.position[i],
                p.pressure[i]
            );
        }
        assert_eq!(
            (p.len(), fluid_of(f.as_ref())),
            count,
            "particle count changed at t = {}",
            f.time()
        );
        for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid) {
            let [px, py] = p.position[i];
            above = above.max((py - column_eta(&spec, &eta, l0, px)) / l0);
            below = below.max(-py / l0);
        }
        let (fp, _) = f.loads();
        assert_dry_nodes_unloaded(f.as_ref(), &eta, &format!("t = {}", f.time()));
        if f.time() > 0.5 * T_END {
            for ((s, s2), v) in sum.iter_mut().zip(sum2.iter_mut()).zip(fp) {
                *s += v;
                *s2 += v * v;
            }
            samples += 1;
        }
    }
    let wet: Vec<usize> = (0..eta.len()).filter(|&i| eta[i] > 0.0).collect();
    let judged: Vec<usize> = wet[skip..wet.len() - skip].to_vec();
    let rho = scene.fluid.rho;
    let g = (gravity[0].powi(2) + gravity[1].powi(2)).sqrt();
    let diff: Vec<f64> = judged
        .iter()
        .map(|&i| sum[i] / samples as f64 - rho * (gravity[0] * x[i] + gravity[1] * eta[i]))
        .collect();
    let p0 = diff.iter().sum::<f64>() / diff.len() as f64;
    let err: Vec<f64> = diff.iter().map(|d| (d - p0) / (rho * g * height)).collect();
    for &i in &wet {
        let e = (sum[i] / samples as f64 - rho * (gravity[0] * x[i] + gravity[1] * eta[i]) - p0) / (rho * g * height);
        let left_out = if judged.contains(&i) { "" } else { " (left out)" };
        println!("node {i:4} x = {:.4} eta = {:.4} err = {e:+.4}{left_out}", x[i], eta[i]);
    }
    let volume: f64 = (0..eta.len())
        .map(|i| eta[i] * if i == 0 || i == elements { 0.5 * h } else { h })
        .sum();
    let noise = (judged
        .iter()
        .map(|&i| (sum2[i] / samples as f64 - (sum[i] / samples as f64).powi(2)).max(0.0))
        .sum::<f64>()
        / judged.len() as f64)
        .sqrt()
        / (rho * g * height);
    Settled {
        noise,
        rms: (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64).sqrt(),
        max: err.iter().fold(0.0f64, |m, e| m.max(e.abs())),
        judged: judged.len(),
        above,
        below,
        fluid: count.1,
        area: count.1 as f64 * l0 * l0,
        volume,
    }
}

/// `max_bound`: the bound on the largest error (the RMS bound is 2 % throughout).
fn check(solver: &str, eta0: &str, height: f64, gravity: [f64; 2], elements: usize, max_bound: f64) {
    let s = run(solver, eta0, height, gravity, elements, 2);
    println!(
        "{solver}, eta0 = {eta0}, {elements} elements, g = {gravity:?}: hydrostatic load error RMS {:.4}, max {:.4} rho|g|H over {} wet nodes (2 left out \
         at each contact line); fluid {} particles, area {:.5} vs membrane volume {:.5}; highest fluid particle {:.3} \
         spacings above eta, lowest {:.3} below the floor; load noise in time {:.4} rho|g|H",
        s.rms, s.max, s.judged, s.fluid, s.area, s.volume, s.above, s.below, s.noise
    );
    assert!(
        s.rms < 0.02 && s.max < max_bound,
        "{solver} g = {gravity:?}: RMS {} max {}",
        s.rms,
        s.max
    );
    assert!(
        s.above < 0.0,
        "a fluid particle rose {} spacings above the membrane",
        s.above
    );
    assert!(
        s.below < 0.0,
        "a fluid particle sank {} spacings below the floor",
        s.below
    );
}

#[test]
fn drop_at_rest_under_gravity_has_hydrostatic_loads_and_dry_nodes_carry_none() {
    check("mps-hs-hl", &parabola(), H, [0.0, -1.0], 80, 0.02);
}

#[test]
fn drop_at_rest_under_tilted_gravity_has_hydrostatic_loads_and_dry_nodes_carry_none() {
    check("mps-hs-hl", &parabola(), H, [0.3, -0.95], 80, 0.02);
}

#[test]
fn drop_hanging_from_a_ceiling_has_hydrostatic_loads_and_dry_nodes_carry_none() {
    // The floor is the ceiling: gravity points away from it. Measured: RMS 1.2 %, max 2.1 %
    // at the third node from each contact line (the loads there run high): a weaker bound on
    // the largest error than for a drop standing on its floor.
    check("mps-hs-hl", &parabola(), H, [0.0, 1.0], 80, 0.03);
}

#[test]
fn drop_with_near_vertical_edges_stays_sealed_and_has_hydrostatic_loads() {
    check("mps-hs-hl", &steep(), H_STEEP, [0.3, -0.95], 160, 0.02);
}

/// A fixed membrane whose ends lie on the floor (rim height 0): the tank's side walls are cut
/// down to the floor, the lids stand on the floor's corners, a dry column's membrane particle
/// stands one spacing above the floor's wall row, and no two boundary particles are closer than
/// a spacing (no overlap to spoil a number density).
#[test]
fn a_dry_membrane_on_the_floor_and_its_lids_leave_a_regular_boundary_lattice() {
    let text = scene("mps-hs-hl", &parabola(), [0.0, -1.0], 80, 0.025);
    let scene = load_scene("drop.toml", &text, &[]).unwrap_or_else(|e| panic!("{e}"));
    let spec = interface_of(&scene).unwrap().expect("coupled");
    let f = build_coupled(&scene.fluid, scene.time.dt, Some(spec)).unwrap_or_else(|e| panic!("{e}"));
    let (p, l0) = (f.particles(), f.spacing());
    let boundary: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i].is_boundary()).collect();
    for &i in &boundary {
        let [x, y] = p.position[i];
        assert!(
            p.kind[i] != Kind::Wall || y < 0.0,
            "a wall particle above the floor at ({x}, {y})"
        );
        for &j in boundary.iter().filter(|&&j| j > i) {
            let r = (p.position[j][0] - x).hypot(p.position[j][1] - y);
            assert!(
                r > 0.999 * l0,
                "boundary particles {i} and {j} are {} spacings apart",
                r / l0
            );
        }
    }
    let at = |x: f64, y: f64| {
        boundary
            .iter()
            .find(|&&i| (p.position[i][0] - x).hypot(p.position[i][1] - y) < 1e-9)
    };
    // The first (dry) column: membrane particle at 0.5 l0 over the wall row at -0.5 l0.
    let m = at(0.5 * l0, 0.5 * l0).expect("the first column's membrane particle");
    assert_eq!(p.kind[*m], Kind::Membrane);
    assert_eq!(at(0.5 * l0, -0.5 * l0).map(|&i| p.kind[i]), Some(Kind::Wall));
    // The lids: dummies beyond both ends, on the floor.
    for x in [-0.5 * l0, L + 0.5 * l0] {
        assert_eq!(
            at(x, 0.5 * l0).map(|&i| p.kind[i]),
            Some(Kind::Dummy),
            "no lid at x = {x}"
        );
        assert!(at(x, -0.5 * l0).is_some(), "no floor corner under the lid at x = {x}");
    }
}

/// The membrane prescribed as a drop's shape sliding in +x at speed U (eta_t = -U eta_x), as
/// a drop does down a slope: the contact lines move, nodes wet and dry. The fluid must
/// follow, stay sealed, keep its particles, give exactly zero loads at the dry nodes, and
/// travel with the shape. Sealed here means never above the membrane particle of its column
/// (half a spacing above eta at the column's centre) or below the floor's wall row (half a
/// spacing below the floor): in the moving wedges at the contact lines a particle may poke a
/// little past the interface line itself (measured: see the tests). `shape(x - xc - U t)` is
/// (eta, eta_x).
fn slide(solver: &str, eta0: &str, gravity: [f64; 2], elements: usize, shape: impl Fn(f64) -> (f64, f64)) {
    const U: f64 = 0.1;
    const T: f64 = 3.0;
    let text = scene(solver, eta0, gravity, elements, 0.025);
    let scene = load_scene("drop.toml", &text, &[]).unwrap_or_else(|e| panic!("{e}"));
    let spec = interface_of(&scene).unwrap().expect("coupled");
    let mut f = build_coupled(&scene.fluid, scene.time.dt, Some(spec.clone())).unwrap_or_else(|e| panic!("{e}"));
    let dt = scene.time.dt;
    let h = L / elements as f64;
    let at = |t: f64| -> (Vec<f64>, Vec<f64>) {
        (0..=elements)
            .map(|i| {
                let (eta, slope) = shape(i as f64 * h - XC - U * t);
                (eta, -U * slope)
            })
            .unzip()
    };
    let fluid: Vec<usize> = f.particles().fluid_indices();
    let mean_x =
        |f: &dyn FluidSolver| fluid.iter().map(|&i| f.particles().position[i][0]).sum::<f64>() / fluid.len() as f64;
    let (x0, count) = (mean_x(f.as_ref()), f.particles().len());
    let l0 = f.spacing();
    let (mut above, mut below) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    let steps = (T / dt).round() as usize;
    for n in 1..=steps {
        let (eta, eta_t) = at(n as f64 * dt);
        f.set_interface(&eta, &eta_t).unwrap();
        f.step(dt).unwrap_or_else(|e| panic!("{e}"));
        let p = f.particles();
        assert_eq!(p.len(), count);
        assert!(fluid.iter().all(|&i| p.kind[i] == Kind::Fluid));
        for &i in &fluid {
            let [px, py] = p.position[i];
            above = above.max((py - column_eta(&spec, &eta, l0, px)) / l0);
            below = below.max(-py / l0);
        }
        assert_dry_nodes_unloaded(f.as_ref(), &eta, &format!("step {n}"));
    }
    let moved = mean_x(f.as_ref()) - x0;
    println!(
        "sliding {eta0}, g = {gravity:?}: the liquid's centroid moved {moved:.4} (the shape {:.4}); highest fluid \
         particle {above:.3} spacings above its column's eta, lowest {below:.3} below the floor",
        U * T
    );
    assert!(
        above < 0.5,
        "a fluid particle rose {above} spacings above eta, past the membrane's particles"
    );
    assert!(
        below < 0.5,
        "a fluid particle sank {below} spacings below the floor, past its wall row"
    );
    assert!(
        (moved - U * T).abs() < 0.05 * U * T,
        "the liquid moved {moved}, the shape {}",
        U * T
    );
}

/// Measured: centroid 0.298 of 0.3; highest particle 0.14 spacings above its column's eta
/// (a column is one spacing wide on a slope of up to 1.2), lowest 0.009 below the floor.
#[test]
fn liquid_follows_a_sliding_drop_shape_and_stays_sealed() {
    slide("mps-hs-hl", &parabola(), [0.0, -1.0], 80, |d| {
        let s = d / R;
        if s.abs() < 1.0 {
            (H * (1.0 - s * s), -2.0 * H * s / R)
        } else {
            (0.0, 0.0)
        }
    });
}

/// Measured: centroid 0.2995 of 0.3; highest particle 0.017 spacings below its column's eta,
/// lowest 0.14 above the floor. Tilted gravity presses the liquid into the front edge.
#[test]
fn liquid_follows_a_sliding_drop_with_near_vertical_edges_and_stays_sealed() {
    slide("mps-hs-hl", &steep(), [0.3, -0.95], 160, |d| {
        let q = (R_STEEP - d.abs()) / 0.0125;
        if q <= 0.0 {
            (0.0, 0.0)
        } else if q >= 1.0 {
            (H_STEEP, 0.0)
        } else {
            (H_STEEP * q, -H_STEEP / 0.0125 * d.signum())
        }
    });
}

/// The liquid's area (particles times spacing squared) is the membrane's volume to within half
/// a particle: the membrane keeps its volume, the liquid cannot be squeezed, so they must agree
/// from the start (every centre under a curved eta0 would be about 1.5 % more).
#[test]
fn the_liquid_under_a_drop_membrane_has_the_membrane_volume() {
    for eta0 in [parabola(), steep()] {
        let text = scene("mps-hs-hl", &eta0, [0.0, -1.0], 160, 0.025);
        let scene = load_scene("drop.toml", &text, &[]).unwrap_or_else(|e| panic!("{e}"));
        let spec = interface_of(&scene).unwrap().expect("coupled");
        let hx = L / 160.0;
        let n = spec.eta0.len();
        let volume: f64 = (0..n)
            .map(|i| if i == 0 || i + 1 == n { 0.5 } else { 1.0 } * hx * spec.eta0[i])
            .sum();
        let f = build_coupled(&scene.fluid, scene.time.dt, Some(spec)).unwrap_or_else(|e| panic!("{e}"));
        let l0 = f.spacing();
        let area = f.particles().kind.iter().filter(|k| k.is_fluid()).count() as f64 * l0 * l0;
        assert!(
            (area - volume).abs() <= 0.5 * l0 * l0 + 1e-3 * volume,
            "{eta0}: liquid area {area}, membrane volume {volume}"
        );
    }
}

/// The loads answer a change of the boundary smoothly, down to rounding: after the drop has
/// settled for a while, one step from the same state with eta moved by eps sin(3x) on the
/// wet nodes (eta_t unchanged) changes the loads in proportion to eps, from eps = 1e-12 to
/// 1e-7. Implicit coupling iterates on exactly this map. A kernel that jumps at its cutoff,
/// where boundary particles stand a whole number of spacings apart (`r_e_laplacian = 4`),
/// would let a change of 1e-14 in eta move the loads by 1e-3 of their size, and no step of
/// the drop would converge.
#[test]
fn the_loads_follow_a_small_change_of_the_boundary_in_proportion() {
    for solver in ["mps-hs-hl", "mps"] {
        let text = scene(solver, &parabola(), [0.6, -0.8], 160, 0.025);
        let scene = load_scene("drop.toml", &text, &[]).unwrap_or_else(|e| panic!("{e}"));
        let spec = interface_of(&scene).unwrap().unwrap();
        let (dt, eta0) = (scene.time.dt, spec.eta0.clone());
        let mut f = build_coupled(&scene.fluid, dt, Some(spec.clone())).unwrap_or_else(|e| panic!("{e}"));
        let still = vec![0.0; eta0.len()];
        for _ in 0..20 {
            f.set_interface(&eta0, &still).unwrap();
            f.step(dt).unwrap();
        }
        let saved = f.save();
        let h = spec.length / spec.elements as f64;
        let mut response = |eps: f64| -> Vec<f64> {
            let eta: Vec<f64> = eta0
                .iter()
                .enumerate()
                .map(|(i, &e)| if e > 0.0 { e + eps * (3.0 * i as f64 * h).sin() } else { e })
                .collect();
            f.restore(&saved);
            f.set_interface(&eta, &still).unwrap();
            f.step(dt).unwrap();
            let (fp, fv) = f.loads();
            fp.iter().chain(fv).copied().collect()
        };
        let base = response(0.0);
        let norm = base.iter().map(|v| v * v).sum::<f64>().sqrt();
        let gain: Vec<f64> = [1e-12, 1e-10, 1e-7]
            .iter()
            .map(|&eps| {
                let moved = response(eps);
                moved.iter().zip(&base).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt() / (norm * eps)
            })
            .collect();
        eprintln!("{solver}: |dH| / (|H| eps) = {gain:?}");
        assert!(gain[2] > 0.0, "{solver}: the loads do not depend on eta");
        for g in &gain[..2] {
            assert!((g / gain[2] - 1.0).abs() < 0.01, "{solver}: |dH| / (|H| eps) = {gain:?}, not proportional");
        }
    }
}
