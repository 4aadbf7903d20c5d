//! `cosim`: the orchestrator. It reads a scene, starts one process per solver, owns the
//! clock and the coupling, supervises the processes and logs everything to MCAP.

mod bench;
mod cli;
mod coupling;
mod exchange;
mod launch;
mod log;
mod render;
mod report;
mod run;
mod progress;
mod scenes;
mod scratch;
mod views;

use clap::Parser;
use cli::{BenchWhat, Cli, Cmd};
use schemas::scene::Scene;
use std::process::ExitCode;

/// Exit code of a run that failed (a node died, a solver diverged, a timeout).
const FAILED: u8 = 1;
/// Exit code of bad input (scene, arguments).
const BAD_INPUT: u8 = 2;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Cmd::Run {
            scene,
            out,
            overrides,
            quiet,
        } => {
            let plan = match load(&scene, &overrides) {
                Ok((source, s)) => run::RunPlan {
                    label: source.clone(),
                    source,
                    scene: s,
                    out: out.unwrap_or_else(|| run::default_out(&scene)),
                    quiet,
                },
                Err(e) => return fail(BAD_INPUT, &e),
            };
            match run::execute(&plan) {
                Ok(summary) => {
                    if !quiet {
                        println!("{}: {}", plan.source, summary.paragraph(&plan.out));
                    }
                    ExitCode::SUCCESS
                }
                Err(run::RunError { message, log: Some(log) }) => fail(
                    FAILED,
                    &format!("{message} (the log up to the failure is in {})", log.display()),
                ),
                Err(run::RunError { message, log: None }) => fail(FAILED, &message),
            }
        }
        Cmd::Validate { scene, overrides } => match load(&scene, &overrides) {
            Ok((source, s)) => {
                let membrane = if s.has_membrane() {
                    format!("membrane {} with {} elements", s.membrane.solver, s.membrane.elements)
                } else {
                    "no membrane".to_string()
                };
                let fluid = if s.has_fluid() || s.hydrostatic() {
                    format!("fluid {}", s.fluid.solver)
                } else {
                    "no fluid".to_string()
                };
                println!(
                    "{source}: ok ({} steps of {}, {membrane}, {fluid})",
                    s.steps(),
                    s.time.dt
                );
                ExitCode::SUCCESS
            }
            Err(e) => fail(BAD_INPUT, &e),
        },
        Cmd::Scenes { show: None } => {
            for (name, text) in scenes::BUILT_IN {
                let title = text
                    .lines()
                    .find_map(|l| l.strip_prefix("title = "))
                    .unwrap_or("")
                    .trim_matches('"');
                println!("{name:20} {title}");
            }
            ExitCode::SUCCESS
        }
        Cmd::Scenes { show: Some(name) } => match scenes::built_in(&name) {
            Some(text) => {
                print!("{text}");
                ExitCode::SUCCESS
            }
            None => fail(BAD_INPUT, &format!("no built-in scene `{name}` (see `cosim scenes`)")),
        },
        Cmd::Render {
            file,
            out,
            times,
            width,
            height,
            track,
        } => {
            let out = out.unwrap_or_else(|| file.with_extension("png"));
            let request = render::Request {
                times,
                width,
                height,
                track,
            };
            match render::render(&file, &out, &request) {
                Ok(picture) => {
                    if let Some(why) = &picture.stopped_early {
                        eprintln!(
                            "cosim: warning: {}: read up to where the log breaks off: {why}",
                            file.display()
                        );
                    }
                    if !picture.untracked.is_empty() {
                        eprintln!(
                            "cosim: warning: no particle with id {:?} up to the last panel",
                            picture.untracked
                        );
                    }
                    for panel in &picture.panels {
                        println!("{panel}");
                    }
                    let labels = if picture.labelled {
                        ""
                    } else {
                        " (no font found: panels unlabelled)"
                    };
                    println!(
                        "{}: {} panels, {width}x{height}{labels}",
                        out.display(),
                        picture.panels.len()
                    );
                    ExitCode::SUCCESS
                }
                Err(render::RenderError::BadInput(e)) => fail(BAD_INPUT, &e),
                Err(render::RenderError::Failed(e)) => fail(FAILED, &e),
            }
        }
        Cmd::Bench { what } => bench(what),
        Cmd::Node {
            role,
            run,
            scene,
            role_flag,
        } => {
            if role_flag.as_deref().is_some_and(|r| r != role) {
                return fail(
                    BAD_INPUT,
                    &format!(
                        "node role `{role}` and --role `{}` differ",
                        role_flag.unwrap_or_default()
                    ),
                );
            }
            let args = schemas::services::NodeArgs {
                run,
                role: role.clone(),
                scene,
            };
            match role.as_str() {
                "membrane" => ExitCode::from(membrane_node::node::run(&args) as u8),
                "fluid" => ExitCode::from(fluid_node::node::run(&args) as u8),
                other => fail(
                    BAD_INPUT,
                    &format!("no built-in node for role `{other}` (built-in: membrane, fluid)"),
                ),
            }
        }
    }
}

/// Resolve, parse, override and validate a scene: its format, and what the built-in fluid
/// solver needs of it.
fn load(arg: &str, overrides: &[String]) -> Result<(String, Scene), String> {
    let (source, text) = scenes::resolve(arg)?;
    let scene = fluid_node::load_scene(&source, &text, overrides).map_err(|e| e.to_string())?;
    Ok((source, scene))
}

/// Run a benchmark; its rows go to stdout as they are measured. Exit 1 if any run stopped.
fn bench(what: BenchWhat) -> ExitCode {
    let outcome = match what {
        BenchWhat::Fluid { resolutions, full } => bench::fluid(&resolutions, full),
        BenchWhat::Coupling { t_end, tolerance } => bench::coupling(t_end, tolerance),
        BenchWhat::Pump {
            scene,
            amplitudes,
            spacings,
            schemes,
            t_end,
        } => match bench::pump(&scene, &amplitudes, &spacings, &schemes, t_end) {
            Err(e) => return fail(BAD_INPUT, &e),
            done => done,
        },
        BenchWhat::Droplet => bench::droplet(),
        BenchWhat::Membrane { steps } => bench::membrane(steps),
    };
    match outcome {
        Ok(o) if o.stopped == 0 => ExitCode::SUCCESS,
        Ok(o) => fail(
            FAILED,
            &format!("{} of the benchmark's {} runs stopped (their rows say why)", o.stopped, o.runs),
        ),
        Err(e) => fail(FAILED, &e),
    }
}

fn fail(code: u8, msg: &str) -> ExitCode {
    eprintln!("cosim: error: {msg}");
    ExitCode::from(code)
}
