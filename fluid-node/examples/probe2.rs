// TEMPORARY probe: the fluid's load response to a tiny boundary change, along a logged boundary.
use fluid_node::node::interface_of;
use fluid_node::solver::build_coupled;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (path, traj) = (&args[1], &args[2]);
    let at: Vec<usize> = args[3].split(',').map(|s| s.parse().unwrap()).collect();
    let overrides: Vec<String> = args[4..].to_vec();
    let text = std::fs::read_to_string(path).unwrap();
    let scene = schemas::scene::Scene::load(path, &text, &overrides).unwrap();
    let spec = interface_of(&scene).unwrap().unwrap();
    let dt = scene.time.dt;
    let mut f = build_coupled(&scene.fluid, dt, Some(spec.clone())).unwrap();
    let rows: Vec<(Vec<f64>, Vec<f64>)> = std::fs::read_to_string(traj).unwrap().lines().map(|l| {
        let (a, b) = l.split_once(" | ").unwrap();
        let mut a = a.split(' ');
        a.next();
        (a.map(|v| v.parse().unwrap()).collect(), b.split(' ').map(|v| v.parse().unwrap()).collect())
    }).collect();
    let n = spec.eta0.len();
    let x: Vec<f64> = (0..n).map(|i| i as f64 * spec.length / spec.elements as f64).collect();
    let bump: Vec<f64> = x.iter().map(|&x| (3.0 * x).sin()).collect();
    let mode = std::env::var("PROBE").unwrap_or_default();
    let mut step = 1;
    for &target in &at {
        while step < target {
            f.set_interface(&rows[step].0, &rows[step].1).unwrap();
            f.step(dt).unwrap();
            step += 1;
        }
        let saved = f.save();
        let (eta0, et0) = rows[step].clone();
        let mut run = |eps: f64| -> (Vec<f64>, u32) {
            f.restore(&saved);
            let eta: Vec<f64> = eta0.iter().zip(&bump).map(|(e, b)| if mode == "vel" { *e } else { e + eps * b }).collect();
            let et: Vec<f64> = et0.iter().zip(&bump).map(|(e, b)| if mode == "eta" { *e } else { e + eps * b / dt }).collect();
            f.set_interface(&eta, &et).unwrap();
            let d = f.step(dt).unwrap();
            let (p, v) = f.loads();
            (p.iter().chain(v).copied().collect(), d.substeps)
        };
        let (base, s0) = run(0.0);
        let norm = base.iter().map(|v| v * v).sum::<f64>().sqrt();
        let d = |a: &[f64]| a.iter().zip(&base).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt() / norm;
        let mut line = format!("step {target} substeps {s0}:");
        for eps in [1e-12, 1e-10, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4] {
            let (h, s) = run(eps);
            line += &format!(" {eps:.0e}:{:.2e}{}", d(&h) / eps, if s != s0 { format!("(sub {s})") } else { String::new() });
        }
        println!("{line}");
        f.restore(&saved);
    }
}
