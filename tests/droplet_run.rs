//! Droplets (physics.md section 5) run as processes: the surface membrane node with the
//! hydrostatic liquid (no fluid process) or with MPS liquid inside, logged on /droplet.

mod common;
use common::*;

#[derive(Clone, PartialEq, prost::Message)]
struct DropletMsg {
    #[prost(double, tag = "1")]
    t: f64,
    #[prost(uint64, tag = "2")]
    step: u64,
    #[prost(double, tag = "3")]
    rear_x: f64,
    #[prost(double, tag = "4")]
    front_x: f64,
    #[prost(double, tag = "5")]
    rear_angle_deg: f64,
    #[prost(double, tag = "6")]
    front_angle_deg: f64,
    #[prost(double, tag = "7")]
    centroid: f64,
    #[prost(double, tag = "8")]
    speed: f64,
    #[prost(double, tag = "9")]
    wetted_length: f64,
    #[prost(double, tag = "10")]
    height: f64,
}

/// Run a built-in droplet scene with overrides; its /droplet records and membrane states.
fn run(scene: &str, name: &str, sets: &[&str]) -> (Vec<DropletMsg>, Vec<MembraneStateMsg>) {
    let out = out_file(name);
    let mut args = vec!["run", scene, "--quiet", "--out", out.to_str().unwrap()];
    for s in sets {
        args.extend(["--set", s]);
    }
    run_ok(&args);
    let drops: Vec<DropletMsg> = decode(&out, "/droplet");
    let states: Vec<MembraneStateMsg> = decode(&out, "/membrane/state");
    assert!(!drops.is_empty() && !states.is_empty(), "{scene}: nothing logged");
    let v0 = states[0].volume;
    for s in &states {
        assert!(s.eta.iter().all(|&e| e >= 0.0), "{scene}: eta < 0 at step {}", s.step);
        assert!(
            ((s.volume - v0) / v0).abs() < 1e-10,
            "{scene}: volume drift at step {}",
            s.step
        );
    }
    (drops, states)
}

/// Mean speed over consecutive windows of `width` time units in the run's second half.
fn windowed_speeds(drops: &[DropletMsg], width: f64) -> Vec<f64> {
    let t_end = drops.last().unwrap().t;
    let mut out = Vec::new();
    let mut t0 = 0.5 * t_end;
    while t0 + width <= t_end + 1e-9 {
        let at = |t: f64| {
            drops
                .iter()
                .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
                .unwrap()
        };
        let (a, b) = (at(t0), at(t0 + width));
        out.push((b.centroid - a.centroid) / (b.t - a.t));
        t0 += width;
    }
    out
}

fn relative_spread(v: &[f64]) -> f64 {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (hi - lo) / mean.abs()
}

fn second_half(drops: &[DropletMsg]) -> &[DropletMsg] {
    let t_end = drops.last().unwrap().t;
    let i = drops.iter().position(|d| d.t >= 0.5 * t_end).unwrap();
    &drops[i..]
}

#[test]
fn a_drop_at_rest_under_gravity_takes_the_capillary_cosh_profile() {
    // gamma eta'' = rho g eta - lambda: eta = A (1 - cosh(u / l) / cosh(R / l)) with l = 1
    // (rho = g = gamma = 1), A tanh(R) = s (Young's slope) and V = 2 A (R - tanh R).
    let (drops, states) = run("droplet-rest", "drop-rest", &[]);
    let s = 2.0 * (30f64).to_radians().sin();
    let v = states[0].volume;
    let (mut lo, mut hi) = (0.01_f64, 5.0_f64);
    for _ in 0..200 {
        let r = 0.5 * (lo + hi);
        let a = s / r.tanh();
        if 2.0 * a * (r - r.tanh()) > v {
            hi = r
        } else {
            lo = r
        }
    }
    let r = 0.5 * (lo + hi);
    let a = s / r.tanh();
    let last = states.last().unwrap();
    let d = drops.last().unwrap();
    let h = a * (1.0 - 1.0 / r.cosh());
    assert!((d.height / h - 1.0).abs() < 0.02, "height {} vs {h}", d.height);
    // The profile, away from the contact lines' foot (eps = 0.01 high).
    let (mut sq, mut count) = (0.0, 0);
    for (&x, &e) in last.x.iter().zip(&last.eta) {
        let u = x - d.centroid;
        if u.abs() < 0.9 * r {
            sq += (e - a * (1.0 - (u).cosh() / r.cosh())).powi(2);
            count += 1;
        }
    }
    let rms = (sq / count as f64).sqrt() / h;
    assert!(rms < 0.02, "profile RMS error {rms:.4} of the height");
    let half_width = 0.5 * (d.front_x - d.rear_x);
    assert!((half_width / r - 1.0).abs() < 0.02, "half-width {half_width} vs {r}");
    for angle in [d.rear_angle_deg, d.front_angle_deg] {
        assert!((angle - 60.0).abs() < 1.8, "contact angle {angle} vs 60");
    }
    // Gravity flattens the drop: lower than the zero-gravity parabola of the same area.
    assert!(h < 0.5 * s * (1.5 * v / s).sqrt());
    // The hydrostatic liquid is the orchestrator's: its loads are logged, no fluid node ran.
    let out = out_file("drop-rest");
    let topics: Vec<String> = messages(&out).into_iter().map(|(t, _, _)| t).collect();
    assert!(topics.iter().any(|t| t == "/fluid/loads"));
    assert!(!topics
        .iter()
        .any(|t| t.starts_with("/fluid/diagnostics") || t == "/fluid/particles"));
}

#[test]
fn a_drop_slides_down_a_slope_at_a_steady_speed_and_shape_and_faster_when_steeper() {
    let (steep, _) = run("droplet-slope", "drop-slope-45", &[]);
    let (gentle, _) = run("droplet-slope", "drop-slope-30", &["fluid.gravity=[0.5,-0.86603]"]);
    let mut mean = Vec::new();
    for (name, drops) in [("45", &steep), ("30", &gentle)] {
        let u = windowed_speeds(drops, 0.5);
        assert!(u.len() >= 4, "{u:?}");
        assert!(u.iter().all(|&u| u > 0.0), "slope {name}: not downhill: {u:?}");
        assert!(relative_spread(&u) < 0.10, "slope {name}: speed varies: {u:?}");
        let wet: Vec<f64> = second_half(drops).iter().map(|d| d.wetted_length).collect();
        assert!(
            relative_spread(&wet) < 0.05,
            "slope {name}: wetted length varies: {wet:?}"
        );
        mean.push(u.iter().sum::<f64>() / u.len() as f64);
    }
    assert!(
        mean[0] > 1.2 * mean[1],
        "45 degrees: {}, 30 degrees: {}",
        mean[0],
        mean[1]
    );
}

#[test]
fn a_wetted_floor_makes_the_rear_angle_smaller_and_the_drop_longer() {
    let (dry, _) = run("droplet-slope", "drop-dry", &[]);
    let (wet, _) = run("droplet-slope-wetted", "drop-wetted", &[]);
    let mean = |d: &[DropletMsg], f: fn(&DropletMsg) -> f64| d.iter().map(f).sum::<f64>() / d.len() as f64;
    let (dry, wet) = (second_half(&dry), second_half(&wet));
    let rear = (mean(dry, |d| d.rear_angle_deg), mean(wet, |d| d.rear_angle_deg));
    let front = (mean(dry, |d| d.front_angle_deg), mean(wet, |d| d.front_angle_deg));
    let length = (mean(dry, |d| d.wetted_length), mean(wet, |d| d.wetted_length));
    // The rear recedes over floor wetted to 50 degrees, the front advances over dry floor (60).
    assert!(
        rear.1 < rear.0 - 5.0,
        "rear angles: dry {:.2}, wetted {:.2}",
        rear.0,
        rear.1
    );
    assert!((rear.1 - 50.0).abs() < 2.0, "wetted rear angle {:.2}", rear.1);
    assert!(
        (front.1 - front.0).abs() < 2.0,
        "front angles: dry {:.2}, wetted {:.2}",
        front.0,
        front.1
    );
    assert!(
        length.1 > 1.02 * length.0,
        "wetted lengths: dry {:.4}, wetted {:.4}",
        length.0,
        length.1
    );
    assert!(
        wet.last().unwrap().centroid > wet[0].centroid,
        "the wetted-floor drop does not slide"
    );
}

#[test]
fn a_pendant_drop_moves_along_a_tilted_ceiling_at_a_steady_speed() {
    let (drops, _) = run("droplet-ceiling", "drop-ceiling", &[]);
    let u = windowed_speeds(&drops, 1.0);
    assert!(u.iter().all(|&u| u > 0.0), "{u:?}");
    assert!(relative_spread(&u) < 0.10, "speed varies: {u:?}");
    let wet: Vec<f64> = second_half(&drops).iter().map(|d| d.wetted_length).collect();
    assert!(relative_spread(&wet) < 0.05, "wetted length varies: {wet:?}");
}

/// The final membrane shape, resampled at `x + shift` (linear between nodes; 0 off the mesh).
fn shifted(s: &MembraneStateMsg, shift: f64, x: f64) -> f64 {
    let hx = s.x[1] - s.x[0];
    let q = (x + shift) / hx;
    let i = q.floor() as usize;
    match (s.eta.get(i), s.eta.get(i + 1)) {
        (Some(a), Some(b)) => a + (q - i as f64) * (b - a),
        _ => 0.0,
    }
}

#[test]
fn with_mps_and_with_the_hydrostatic_model_a_drop_at_rest_settles_to_the_same_shape() {
    let (mps_drops, mps) = run("droplet-rest-mps", "drop-rest-mps", &[]);
    // beta = 0: the same shape at rest, reached without the ringing of beta = 3.
    let (hyd_drops, hyd) = run(
        "droplet-rest-mps",
        "drop-rest-hyd",
        &["fluid.solver=\"hydrostatic\"", "membrane.surface.beta=0"],
    );
    let (a, b) = (mps.last().unwrap(), hyd.last().unwrap());
    let (da, db) = (mps_drops.last().unwrap(), hyd_drops.last().unwrap());
    let height = db.height;
    // Compared about each drop's own centroid: the shape, not where it came to rest.
    let shift = da.centroid - db.centroid;
    let worst =
        b.x.iter()
            .zip(&b.eta)
            .map(|(&x, &e)| (shifted(a, shift, x) - e).abs())
            .fold(0.0, f64::max);
    assert!(
        worst < 0.02 * height,
        "MPS and hydrostatic shapes differ by {} of the height",
        worst / height
    );
    // ... and the likeness is the liquid's weight, not tension alone: without gravity the same
    // drop is the parabola 2.3 % higher (H = sqrt(1.5 V) / 2 for the 60-degree slope s = 1).
    let parabola = 0.5 * (1.5 * b.volume).sqrt();
    assert!(
        (da.height - db.height).abs() < 0.25 * (da.height - parabola).abs(),
        "MPS height {}, hydrostatic {}, zero-gravity parabola {parabola}",
        da.height,
        db.height
    );
    assert!(shift.abs() < 0.01, "the drop at rest moved by {shift}");
}

/// The fluid's angular velocity about its centroid (relative to its mean velocity), from each
/// particle snapshot of the run's second half: sum (r - r_c) x (v - v_c) / sum |r - r_c|^2.
fn spins(scene: &str, name: &str) -> Vec<f64> {
    let out = out_file(name);
    run_ok(&["run", scene, "--quiet", "--out", out.to_str().unwrap()]);
    let snapshots: Vec<(u64, Vec<Particle>)> = messages(&out)
        .into_iter()
        .filter(|(t, _, _)| t == "/fluid/particles")
        .map(|(_, time, d)| (time, point_cloud(&d)))
        .collect();
    let t_end = snapshots.last().unwrap().0;
    snapshots
        .iter()
        .filter(|(t, _)| 2 * t >= t_end)
        .map(|(_, ps)| {
            let fluid: Vec<&Particle> = ps.iter().filter(|p| p.kind == 0).collect();
            let n = fluid.len() as f64;
            let mean = |f: fn(&Particle) -> f64| fluid.iter().map(|p| f(p)).sum::<f64>() / n;
            let (xc, yc, uc, vc) = (mean(|p| p.x), mean(|p| p.y), mean(|p| p.vx), mean(|p| p.vy));
            let (mut l, mut i) = (0.0, 0.0);
            for p in &fluid {
                let (dx, dy) = (p.x - xc, p.y - yc);
                l += dx * (p.vy - vc) - dy * (p.vx - uc);
                i += dx * dx + dy * dy;
            }
            l / i
        })
        .collect()
}

#[test]
fn inside_a_drop_sliding_on_mps_liquid_the_flow_rotates() {
    let sliding = spins("droplet-slope-mps", "drop-spin-slope");
    let resting = spins("droplet-rest-mps", "drop-spin-rest");
    assert!(sliding.len() >= 5 && resting.len() >= 5);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (ms, mr) = (
        mean(&sliding),
        mean(&resting.iter().map(|w| w.abs()).collect::<Vec<_>>()),
    );
    // One sense throughout, well above the resting drop's noise.
    assert!(
        sliding.iter().all(|w| w.signum() == ms.signum()),
        "the sliding drop's spin changes sense: {sliding:?}"
    );
    assert!(ms.abs() > 5.0 * mr, "spin: sliding {ms:e}, resting {mr:e}");
}

#[test]
fn a_drop_on_a_wettability_gradient_runs_towards_the_wetter_floor() {
    // gamma_s varying along the floor: Young's angle falls by 10 degrees per unit length
    // one way or the other; without gravity the drop runs towards the smaller angle.
    for (angle, sense) in [("75 - 10*x", 1.0), ("45 + 10*x", -1.0)] {
        let (drops, _) = run(
            "droplet-rest",
            "drop-gradient",
            &[
                "fluid.gravity=[0,0]",
                &format!("membrane.surface.contact_angle=\"{angle}\""),
                "time.t_end=3",
            ],
        );
        let moved = drops.last().unwrap().centroid - drops[0].centroid;
        assert!(sense * moved > 0.3, "angle {angle}: the drop moved {moved}");
    }
}
