//! Bad scenes and arguments: each is a clear message naming the file and key, exit code 2,
//! and never a panic.

use std::process::Command;

const BASE: &str = r#"
[time]
dt = 0.01
t_end = 1.0
[membrane]
solver = "dmf-exact"
elements = 16
eta0 = "1"
"#;

fn cosim(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cosim"))
        .args(args)
        .output()
        .expect("cosim starts");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "cosim panicked: {stderr}");
    (out.status.code().unwrap_or(-1), stderr)
}

/// Validate `text` (written to a file) with `overrides`; expect exit 2 and all of `needles`.
fn rejects(name: &str, text: &str, overrides: &[&str], needles: &[&str]) {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bad_input-{name}"));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text).unwrap();
    let f = file.display().to_string();
    for verb in ["validate", "run"] {
        let mut args = vec![verb, f.as_str()];
        for o in overrides {
            args.extend(["--set", o]);
        }
        let (code, stderr) = cosim(&args);
        assert_eq!(code, 2, "{name} ({verb}): expected exit 2, got {code}: {stderr}");
        assert!(
            stderr.contains(&f),
            "{name} ({verb}): message does not name the file: {stderr}"
        );
        for n in needles {
            assert!(stderr.contains(n), "{name} ({verb}): message lacks `{n}`: {stderr}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unknown_key_is_named() {
    rejects("unknown", &format!("{BASE}sigmaa = 2\n"), &[], &["membrane.sigmaa"]);
}

#[test]
fn unknown_section_is_named() {
    rejects("section", &format!("{BASE}[membrame]\nsigma = 2\n"), &[], &["membrame"]);
}

#[test]
fn wrong_type_is_named() {
    rejects("type", BASE, &["membrane.sigma=\"heavy\""], &["sigma"]);
    rejects("type-int", BASE, &["membrane.elements=2.5"], &["elements"]);
    // A number where a formula (a string) belongs: the key is named, not the number.
    rejects(
        "type-formula",
        BASE,
        &["membrane.eta0=1"],
        &["key `membrane.eta0`", "expected a string"],
    );
}

#[test]
fn non_positive_material_and_mesh_are_rejected() {
    rejects("sigma", BASE, &["membrane.sigma=-1"], &["membrane.sigma", "positive"]);
    rejects("gamma", BASE, &["membrane.gamma=0"], &["membrane.gamma", "positive"]);
    rejects("elements", BASE, &["membrane.elements=0"], &["membrane.elements"]);
    rejects("length", BASE, &["membrane.length=0"], &["membrane.length"]);
}

#[test]
fn bad_time_is_rejected() {
    rejects("dt", BASE, &["time.dt=0"], &["time.dt", "positive"]);
    rejects("dt-neg", BASE, &["time.dt=-0.1"], &["time.dt"]);
    rejects("t_end", BASE, &["time.t_end=0.001"], &["time.t_end", "time.dt"]);
}

/// Durations every process turns into a `Duration`: too long a wait is refused by key, not a
/// panic converting it (1e308 s, 2e19 s) or a node's overflow.
#[test]
fn out_of_range_durations_are_rejected() {
    for (name, set) in [("timeout-huge", "run.timeout=1e308"), ("timeout-2e19", "run.timeout=2e19"), ("timeout-day", "run.timeout=86401")] {
        rejects(name, BASE, &[set], &["run.timeout", "at most 86400"]);
    }
    rejects("timeout-zero", BASE, &["run.timeout=0"], &["run.timeout"]);
    rejects("spin", BASE, &["run.spin_us=2000000"], &["run.spin_us", "at most 1000000"]);
}

#[test]
fn bad_formulas_are_rejected() {
    rejects(
        "parse",
        BASE,
        &["membrane.eta0=\"1 + sin(\""],
        &["membrane.eta0", "parse"],
    );
    rejects(
        "variable",
        BASE,
        &["membrane.force=\"y*t\""],
        &["membrane.force", "`y`"],
    );
    rejects(
        "nan",
        BASE,
        &["membrane.force=\"sqrt(x - 2)\""],
        &["membrane.force", "NaN"],
    );
    rejects("inf", BASE, &["membrane.eta_t0=\"1/(x-x)\""], &["membrane.eta_t0"]);
}

#[test]
fn non_positive_volume_is_rejected() {
    rejects(
        "volume",
        BASE,
        &["membrane.eta0=\"sin(2*pi*x/L)\""],
        &["membrane.eta0", "volume"],
    );
    rejects(
        "volume-neg",
        BASE,
        &["membrane.eta0=\"-1\""],
        &["membrane.eta0", "volume"],
    );
}

#[test]
fn too_many_elements_is_rejected() {
    rejects(
        "huge",
        BASE,
        &["membrane.elements=1000000000000"],
        &["membrane.elements"],
    );
}

#[test]
fn unknown_solver_is_named() {
    rejects(
        "solver",
        BASE,
        &["membrane.solver=dmf-magic"],
        &["membrane.solver", "dmf-magic", "dmf-exact"],
    );
}

#[test]
fn unknown_preconditioner_is_named_with_the_choices() {
    let fluid = format!("{BASE}\n[fluid]\nsolver = \"mps\"\n");
    rejects(
        "preconditioner",
        &fluid,
        &["fluid.preconditioner=jacobi"],
        &["fluid.preconditioner", "jacobi", "gauss-seidel", "ic0"],
    );
}

#[test]
fn missing_file_is_named() {
    let (code, stderr) = cosim(&["validate", "/nonexistent/scene.toml"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("/nonexistent/scene.toml"), "{stderr}");
}

#[test]
fn malformed_override_is_named() {
    rejects(
        "override",
        BASE,
        &["membrane.sigma"],
        &["membrane.sigma", "section.key=value"],
    );
}

#[test]
fn built_in_scenes_validate() {
    let out = Command::new(env!("CARGO_BIN_EXE_cosim"))
        .arg("scenes")
        .output()
        .unwrap();
    let list = String::from_utf8_lossy(&out.stdout).into_owned();
    let names: Vec<&str> = list.lines().filter_map(|l| l.split_whitespace().next()).collect();
    assert!(names.contains(&"string") && names.contains(&"glass-membrane"), "{list}");
    for name in names {
        let (code, stderr) = cosim(&["validate", name]);
        assert_eq!(code, 0, "{name}: {stderr}");
        let shown = Command::new(env!("CARGO_BIN_EXE_cosim"))
            .args(["scenes", "--show", name])
            .output()
            .unwrap();
        assert!(String::from_utf8_lossy(&shown.stdout).contains("[time]"));
    }
}

const GLASS: &str = include_str!("../orchestrator/src/scenes/glass.toml");

#[test]
fn a_coupled_scene_that_cannot_fit_the_membrane_is_refused_by_key() {
    rejects(
        "spacing",
        GLASS,
        &["fluid.spacing=0.03"],
        &["fluid.spacing", "must divide membrane.length"],
    );
    rejects(
        "above",
        GLASS,
        &["membrane.eta0=\"0.9\""],
        &["fluid.blocks[0]", "reaches above the membrane"],
    );
    rejects(
        "periodic",
        GLASS,
        &["membrane.boundary=\"periodic\""],
        &["fluid.periodic_x", "periodic membrane"],
    );
    rejects(
        "periodic-fluid",
        GLASS,
        &["fluid.periodic_x=[0.0, 1.0]"],
        &["fluid.periodic_x", "fixed ends"],
    );
    rejects(
        "tolerance",
        GLASS,
        &["coupling.tolerance=0"],
        &["coupling.tolerance", "positive"],
    );
    rejects(
        "relaxation",
        GLASS,
        &["coupling.relaxation=1.5"],
        &["coupling.relaxation", "(0, 1]"],
    );
    rejects("scheme", GLASS, &["coupling.scheme=\"semi\""], &["coupling.scheme"]);
    rejects(
        "acceleration",
        GLASS,
        &["coupling.acceleration=\"broyden\""],
        &["coupling.acceleration"],
    );
}

const DROP: &str = r#"
[time]
dt = 0.02
t_end = 0.1
[membrane]
solver = "dmf-surface"
length = 2.0
elements = 200
eta0 = "max(0, 0.2*(1 - ((x - 1)/0.4)^2))"
[fluid]
solver = "hydrostatic"
"#;

#[test]
fn a_droplet_scene_with_impossible_surface_keys_is_refused_by_key() {
    rejects(
        "drop-periodic",
        DROP,
        &["membrane.boundary=\"periodic\""],
        &["membrane.boundary", "dry floor"],
    );
    rejects(
        "drop-angle",
        DROP,
        &["membrane.surface.contact_angle=\"120\""],
        &["membrane.surface.contact_angle", "(0, 90]"],
    );
    rejects(
        "drop-angle-in-time",
        DROP,
        &["membrane.surface.contact_angle=\"60 + t\""],
        &["membrane.surface.contact_angle", "unknown variable `t`"],
    );
    rejects(
        "drop-wetted-angle",
        DROP,
        &["membrane.surface.contact_angle_wetted=\"0\""],
        &["membrane.surface.contact_angle_wetted", "(0, 90]"],
    );
    rejects(
        "drop-negative",
        DROP,
        &["membrane.eta0=\"0.2*(1 - ((x - 1)/0.9)^2)\""],
        &["membrane.eta0", ">= 0 everywhere"],
    );
    rejects(
        "drop-eps",
        DROP,
        &["membrane.surface.eps=-1"],
        &["membrane.surface.eps", "positive"],
    );
    rejects(
        "drop-alpha",
        DROP,
        &["membrane.surface.alpha=-1"],
        &["membrane.surface.alpha", "non-negative"],
    );
    rejects(
        "hydrostatic-alone",
        DROP,
        &["membrane.solver=\"none\""],
        &["fluid.solver", "hydrostatic"],
    );
    rejects("hydrostatic-rho", DROP, &["fluid.rho=0"], &["fluid.rho", "positive"]);
}

/// A log that cannot be made: the message names the path that is not a directory (not
/// "File exists"), and does not point at a log that was never written.
#[test]
fn an_out_path_under_a_file_is_named_and_no_log_is_claimed() {
    let (code, stderr) = cosim(&["run", "string", "--set", "time.t_end=0.1", "--out", "/dev/full/x.mcap"]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("/dev/full is not a directory"), "{stderr}");
    assert!(!stderr.contains("File exists") && !stderr.contains("the log up to"), "{stderr}");
}
