//! Bad fluid scenes give a clear error that names the key, never a panic.

use fluid_node::{build, FluidError};
use schemas::scene::{Scene, SceneError};

const BASE: &str = r#"
[time]
dt = 1e-4
t_end = 0.1
[membrane]
solver = "none"
[fluid]
solver = "mps"
spacing = 0.01
"#;

const TANK: &str = r#"
[[fluid.walls]]
box = [0.0, 0.4, 0.0, 0.3]
"#;

/// Load, then check the fixed step the way the node does.
fn load(text: &str) -> Result<Scene, SceneError> {
    let s = Scene::load("bad.toml", text, &[])?;
    fluid_node::check_scene(&s, "bad.toml")?;
    Ok(s)
}

fn expect(text: &str, key: &str, words: &[&str]) {
    let e = load(text).expect_err("should be rejected");
    println!("{e}");
    assert_eq!(e.key, key, "{e}");
    assert_eq!(e.file, "bad.toml");
    for w in words {
        assert!(e.problem.contains(w), "`{w}` missing from: {e}");
    }
}

fn block(x: [f64; 2], y: [f64; 2]) -> String {
    format!("[[fluid.blocks]]\nx = [{}, {}]\ny = [{}, {}]\n", x[0], x[1], y[0], y[1])
}

#[test]
fn a_good_tank_loads() {
    let s = load(&format!("{BASE}{}{TANK}", block([0.0, 0.2], [0.0, 0.1]))).unwrap();
    assert!(s.has_fluid());
}

#[test]
fn overlapping_blocks_are_rejected() {
    let text = format!(
        "{BASE}{}{}{TANK}",
        block([0.0, 0.2], [0.0, 0.1]),
        block([0.1, 0.3], [0.05, 0.2])
    );
    expect(&text, "fluid.blocks[1]", &["overlaps fluid.blocks[0]"]);
}

#[test]
fn fluid_outside_the_walls_is_rejected() {
    // Beyond the right wall.
    expect(
        &format!("{BASE}{}{TANK}", block([0.2, 0.5], [0.0, 0.1])),
        "fluid.blocks[0]",
        &["outside fluid.walls[0]"],
    );
    // Below the floor.
    expect(
        &format!("{BASE}{}{TANK}", block([0.0, 0.2], [-0.1, 0.1])),
        "fluid.blocks[0]",
        &["outside fluid.walls[0]"],
    );
    // Beside a periodic range.
    let periodic = format!("{BASE}periodic_x = [0.0, 0.2]\n{}", block([0.1, 0.3], [0.0, 0.1]));
    expect(&periodic, "fluid.blocks[0]", &["periodic range"]);
}

#[test]
fn bad_spacing_is_rejected() {
    let tank = format!("{}{TANK}", block([0.0, 0.2], [0.0, 0.1]));
    for s in ["0.0", "-0.01"] {
        expect(
            &format!("{}{tank}", BASE.replace("spacing = 0.01", &format!("spacing = {s}"))),
            "fluid.spacing",
            &["positive"],
        );
    }
    expect(
        &format!("{}{tank}", BASE.replace("spacing = 0.01", "spacing = 0.15")),
        "fluid.spacing",
        &["larger than fluid.blocks[0]"],
    );
}

#[test]
fn kernel_radius_below_one_spacing_is_rejected() {
    let text = format!("{BASE}r_e = 0.8\n{}{TANK}", block([0.0, 0.2], [0.0, 0.1]));
    expect(&text, "fluid.r_e", &["more than one spacing"]);
    let text = format!("{BASE}r_e_laplacian = 1.0\n{}{TANK}", block([0.0, 0.2], [0.0, 0.1]));
    expect(&text, "fluid.r_e_laplacian", &["more than one spacing"]);
    let text = format!("{BASE}r_e_density = 0.9\n{}{TANK}", block([0.0, 0.2], [0.0, 0.1]));
    expect(&text, "fluid.r_e_density", &["more than one spacing"]);
}

#[test]
fn fixed_step_over_the_courant_limit_is_rejected_with_the_largest_allowed_dt() {
    // u = sqrt(2 g 0.1) = 1.40 m/s: dt <= 0.2 * 0.01 / 1.40 = 1.43e-3.
    let text = format!(
        "{}{}{TANK}",
        BASE.replace("dt = 1e-4", "dt = 2e-3"),
        block([0.0, 0.2], [0.0, 0.1])
    );
    expect(
        &text,
        "time.dt",
        &["Courant", "largest fixed dt that passes is 1.427e-3", "fluid.adaptive_dt = true"],
    );
    // The step the message names passes.
    assert!(load(&text.replace("dt = 2e-3", "dt = 1.427e-3")).is_ok());
    // The factory refuses it too (a scene that skipped Scene::validate), and adaptive
    // stepping accepts it.
    let ok = Scene::load("ok.toml", &text.replace("dt = 2e-3", "dt = 1e-4"), &[]).unwrap();
    match build(&ok.fluid, 2e-3) {
        Err(FluidError::Scene(e)) => assert_eq!(e.key, "time.dt"),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("accepted"),
    }
    let adaptive = format!(
        "{}adaptive_dt = true\n{}{TANK}",
        BASE.replace("dt = 1e-4", "dt = 2e-3"),
        block([0.0, 0.2], [0.0, 0.1])
    );
    assert!(load(&adaptive).is_ok());
}

#[test]
fn fixed_step_over_the_viscous_limit_is_rejected() {
    // 0.2 rho l0^2 / mu = 0.2 * 1000 * 1e-4 / 10 = 2e-3.
    let text = format!(
        "{}mu = 10.0\n{}{TANK}",
        BASE.replace("dt = 1e-4", "dt = 3e-3")
            .replace("spacing = 0.01", "spacing = 0.01\ngravity = [0.0, 0.0]"),
        block([0.0, 0.2], [0.0, 0.1])
    );
    expect(&text, "time.dt", &["viscous", "largest fixed dt that passes is 2.000e-3"]);
}

#[test]
fn a_run_that_outgrows_its_fixed_step_stops_with_a_courant_error() {
    // A free-falling block with no walls: fine at the start, too fast after about 0.1 s.
    let text = format!(
        "{}{}",
        BASE.replace("dt = 1e-4", "dt = 2e-3")
            .replace("t_end = 0.1", "t_end = 1.0"),
        block([0.0, 0.05], [0.0, 0.05])
    );
    let s = load(&text).unwrap();
    let mut f = build(&s.fluid, s.time.dt).unwrap();
    let err = (0..s.steps())
        .find_map(|_| f.step(s.time.dt).err())
        .expect("the Courant limit must stop the run");
    println!("{err}");
    match &err {
        FluidError::Courant {
            number, limit, max_dt, ..
        } => {
            assert!(number > limit && *max_dt < s.time.dt);
        }
        e => panic!("unexpected error {e}"),
    }
    assert!(err.to_string().contains("largest allowed dt"), "{err}");
}

#[test]
fn other_mistakes_are_named() {
    let good = block([0.0, 0.2], [0.0, 0.1]);
    expect(
        &format!("{}{good}{TANK}", BASE.replace("\"mps\"", "\"sph\"")),
        "fluid.solver",
        &["unknown fluid solver `sph`", "fluid.command"],
    );
    expect(BASE, "fluid.blocks", &["at least one block"]);
    expect(
        &format!("{BASE}{}", block([0.2, 0.1], [0.0, 0.1])),
        "fluid.blocks[0]",
        &["x0 < x1"],
    );
    expect(
        &format!("{BASE}beta = 1.5\n{good}{TANK}"),
        "fluid.beta",
        &["between 0 and 1"],
    );
    expect(
        &format!("{BASE}courant = 0.0\n{good}{TANK}"),
        "fluid.courant",
        &["(0, 1]"],
    );
    expect(
        &format!("{BASE}periodic_x = [0.0, 0.205]\n{good}"),
        "fluid.periodic_x",
        &["whole number of spacings"],
    );
    expect(
        &format!("{BASE}periodic_x = [0.0, 0.1]\n{}", block([0.0, 0.1], [0.0, 0.1])),
        "fluid.periodic_x",
        &["at least"],
    );
    expect(
        &format!("{BASE}{good}[[fluid.walls]]\npolyline = [[0.0, 0.0]]\n"),
        "fluid.walls[0].polyline",
        &["at least two points"],
    );
    expect(
        &format!("{BASE}{good}[[fluid.walls]]\nbox = [0.0, 0.4, 0.0, 0.3]\npolyline = [[0.0, 0.0], [1.0, 0.0]]\n"),
        "fluid.walls[0]",
        &["exactly one"],
    );
    expect(
        &format!("{BASE}{good}[[fluid.walls]]\nbox = [0.4, 0.0, 0.0, 0.3]\n"),
        "fluid.walls[0].box",
        &["x0 < x1"],
    );
    expect(
        &format!("{BASE}{good}{TANK}[fluid.collision]\nrestitution = 2.0\n"),
        "fluid.collision.restitution",
        &["[0, 1]"],
    );
    expect(
        &format!("{}{good}{TANK}", BASE.replace("spacing = 0.01", "spacing = 1e-5")),
        "fluid.spacing",
        &["more than this build allows"],
    );
    // An unknown key is caught by serde, by name.
    let e = load(&format!("{BASE}spacingg = 1.0\n{good}{TANK}")).unwrap_err();
    assert!(e.problem.contains("spacingg"), "{e}");
}

/// A drop on a floor under a membrane, filled by an `under_membrane` block.
const DROP: &str = r#"
[time]
dt = 1e-3
t_end = 0.1
[membrane]
solver = "dmf-surface"
length = 2.0
elements = 80
eta0 = "max(0, 0.3*(1-((x-1)/0.5)^2))"
[fluid]
solver = "mps"
spacing = 0.025
rho = 1.0
gravity = [0.0, -1.0]
[[fluid.walls]]
box = [0.0, 2.0, 0.0, 0.5]
"#;

#[test]
fn a_block_under_the_membrane_loads_and_fills_only_under_eta0() {
    let text = format!("{DROP}[[fluid.blocks]]\nx = [0.0, 2.0]\ny = [0.0, 0.3]\nunder_membrane = true\n");
    let scene = load(&text).unwrap_or_else(|e| panic!("{e}"));
    let spec = fluid_node::node::interface_of(&scene).unwrap().expect("coupled");
    let f = fluid_node::build_coupled(&scene.fluid, scene.time.dt, Some(spec.clone())).unwrap();
    let p = f.particles();
    let fluid: Vec<[f64; 2]> = (0..p.len())
        .filter(|&i| p.kind[i].is_fluid())
        .map(|i| p.position[i])
        .collect();
    // As many lattice points as the membrane's volume holds (to about a particle: the block
    // integrates eta0 finely, the membrane by the trapezoid rule on its 80 elements).
    let l0 = 0.025;
    let n = spec.eta0.len();
    let volume: f64 = (0..n)
        .map(|i| if i == 0 || i + 1 == n { 0.5 } else { 1.0 } * 0.025 * spec.eta0[i])
        .sum();
    let expected = volume / (l0 * l0);
    assert!(
        (fluid.len() as f64 - expected).abs() <= 1.0,
        "{} particles for a volume of {expected} particles",
        fluid.len()
    );
    assert!(fluid
        .iter()
        .all(|q| q[1] > 0.0 && q[1] < spec.interpolate(&spec.eta0, q[0]).0));
}

#[test]
fn a_block_under_the_membrane_without_a_membrane_is_rejected() {
    let text = format!("{BASE}{TANK}[[fluid.blocks]]\nx = [0.0, 0.2]\ny = [0.0, 0.1]\nunder_membrane = true\n");
    expect(&text, "fluid.blocks[0].under_membrane", &["no membrane"]);
}

#[test]
fn a_block_under_the_membrane_that_holds_no_fluid_is_rejected() {
    // The box lies beside the drop, where eta0 = 0.
    let text = format!("{DROP}[[fluid.blocks]]\nx = [1.6, 2.0]\ny = [0.0, 0.3]\nunder_membrane = true\n");
    expect(
        &text,
        "fluid.blocks[0]",
        &["under_membrane", "no lattice point", "membrane.eta0"],
    );
}

#[test]
fn a_bad_membrane_rise_is_rejected() {
    let text = format!("{DROP}[[fluid.blocks]]\nx = [0.0, 2.0]\ny = [0.0, 0.3]\nunder_membrane = true\n");
    expect(
        &text.replace("gravity = [0.0, -1.0]", "gravity = [0.0, -1.0]\nmembrane_rise = -1"),
        "fluid.membrane_rise",
        &["spacings", "-1"],
    );
    let alone = format!("{BASE}membrane_rise = 4\n{TANK}{}", block([0.0, 0.2], [0.0, 0.1]));
    expect(&alone, "fluid.membrane_rise", &["no membrane"]);
}

/// A membrane that steepens past what its particle columns were built for stops the step
/// with an error naming the key that builds taller columns, and that key lets it through.
#[test]
fn a_membrane_steeper_than_its_columns_is_an_error_naming_membrane_rise() {
    let base = format!("{DROP}[[fluid.blocks]]\nx = [0.0, 2.0]\ny = [0.0, 0.3]\nunder_membrane = true\n");
    // The parabola's steepest column step is 1.14 spacings: columns for 2.28 (3 more dummies
    // on the 4 boundary layers of `mps`, a rise of 6 spacings at most).
    // A jump of 14 spacings over one element: two column steps of 7.
    let steep: Vec<f64> = (0..=80)
        .map(|i| if (30..50).contains(&i) { 0.35 } else { 0.0 })
        .collect();
    let zeros = vec![0.0; 81];
    for (rise, ok) in [(None, false), (Some(8.0), true)] {
        let text = match rise {
            Some(r) => base.replace(
                "gravity = [0.0, -1.0]",
                &format!("gravity = [0.0, -1.0]\nmembrane_rise = {r}"),
            ),
            None => base.clone(),
        };
        let scene = load(&text).unwrap_or_else(|e| panic!("{e}"));
        let spec = fluid_node::node::interface_of(&scene).unwrap().expect("coupled");
        let mut f = fluid_node::build_coupled(&scene.fluid, scene.time.dt, Some(spec)).unwrap();
        match f.set_interface(&steep, &zeros) {
            Ok(()) => assert!(ok, "a rise of 7 spacings passed columns built for 6"),
            Err(e) => {
                println!("{e}");
                assert!(!ok, "{e}");
                let msg = e.to_string();
                assert!(
                    msg.contains("fluid.membrane_rise") && msg.contains("7.00 spacings"),
                    "{msg}"
                );
            }
        }
    }
}
