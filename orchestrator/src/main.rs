//! `cosim`: the orchestrator's command line. It parses the arguments, calls the library
//! ([`cosim`]), prints what it returns, and maps an error to its exit code in one place.

mod cli;
mod study_cmd;

use clap::Parser;
use cli::{BenchWhat, Cli, Cmd};
use cosim::Error;
use std::process::ExitCode;

/// The built-in nodes run in this binary (`cosim node ...`), and the fluid's stages allocate
/// and free vectors of the particle count every sub-step: the system allocator hands those
/// pages back to the kernel and faults them in again (about a fifth of a small dam break's
/// CPU time), mimalloc keeps them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    match dispatch(Cli::parse().command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("cosim: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

fn dispatch(command: Cmd) -> Result<ExitCode, Error> {
    match command {
        Cmd::Run {
            scene,
            out,
            overrides,
            quiet,
            live,
            realtime,
        } => run(&scene, out, &overrides, quiet, live, realtime)?,
        Cmd::Serve { log, addr, speed, once } => {
            cosim::stop::install().map_err(|e| Error::io(format!("cannot catch signals: {e}")))?;
            let options = cosim::live::ServeOptions { addr, speed, once };
            let served = cosim::live::serve(&log, &options, |addr, n, (t0, t1)| {
                eprintln!(
                    "cosim: serving {} on ws://{addr} ({n} messages, t = {} to {} s, {speed} x real time from the first subscription)",
                    log.display(),
                    t0 as f64 / 1e9,
                    t1 as f64 / 1e9
                )
            })?;
            eprintln!("cosim: served {} messages of {}", served.sent, served.messages);
        }
        Cmd::Resume {
            checkpoint,
            out,
            overrides,
            quiet,
            in_process,
        } => {
            let mut options = cosim::RunOptions::new(out.unwrap_or_else(|| cosim::default_resume_out(&checkpoint)));
            options.quiet = quiet;
            options.label = Some(checkpoint.display().to_string());
            if in_process {
                options = options.in_process();
            }
            cosim::stop::install().map_err(|e| Error::io(format!("cannot catch signals: {e}")))?;
            let summary = cosim::resume(&checkpoint, &overrides, &options)?;
            if !quiet {
                println!("{}: {}", checkpoint.display(), summary.paragraph(&options.out));
            }
        }
        Cmd::Validate { scene, overrides } => {
            let s = cosim::load_scene(&scene, &overrides)?;
            println!("{}: ok ({})", cosim::scenes::source_name(&scene), cosim::describe(&s));
        }
        Cmd::Scenes { show: None } => {
            for (name, title) in cosim::scenes::titles() {
                println!("{name:20} {title}");
            }
        }
        Cmd::Scenes { show: Some(name) } => print!("{}", cosim::scenes::show(&name)?),
        Cmd::Render {
            file,
            out,
            times,
            width,
            height,
            track,
            animate,
            fps,
            every,
        } => {
            let out = animate.clone().or(out).unwrap_or_else(|| file.with_extension("png"));
            let request = cosim::render::Request {
                times,
                width,
                height,
                track,
                animate: animate.map(|_| cosim::render::Animation { fps, every: every as usize }),
            };
            render(&file, &out, &request)?
        }
        Cmd::Replay {
            log,
            role,
            overrides,
            out,
            quiet,
        } => {
            let options = cosim::ReplayOptions {
                overrides,
                out,
                quiet,
                ..cosim::ReplayOptions::new(role)
            };
            println!("{}", cosim::replay(&log, &options)?);
        }
        Cmd::Repair { log } => match cosim::repair(&log)? {
            cosim::Repaired::Finished => println!("{}: complete already, left as it was", log.display()),
            cosim::Repaired::Ended { kept, cut } => println!(
                "{}: ended after its last complete record ({kept} bytes kept, {cut} cut)",
                log.display()
            ),
        },
        Cmd::Bench { what } => bench(what)?,
        Cmd::Study {
            study,
            list,
            print,
            dry_run,
            jobs,
            out,
            keep_logs,
            plan,
            collect,
            run_point,
        } => {
            let args = study_cmd::Args {
                study,
                list,
                print,
                dry_run,
                jobs: jobs as usize,
                out,
                keep_logs,
                plan,
                collect,
                run_point,
            };
            return study_cmd::main(args);
        }
        Cmd::Node {
            role,
            run,
            scene,
            role_flag,
        } => return node(role, run, scene, role_flag),
    }
    Ok(ExitCode::SUCCESS)
}

fn run(
    scene: &str,
    out: Option<std::path::PathBuf>,
    overrides: &[String],
    quiet: bool,
    live: Option<std::net::SocketAddr>,
    realtime: Option<f64>,
) -> Result<(), Error> {
    let s = cosim::load_scene(scene, overrides)?;
    cosim::stop::install().map_err(|e| Error::io(format!("cannot catch signals: {e}")))?;
    let source = cosim::scenes::source_name(scene);
    let mut options = cosim::RunOptions::new(out.unwrap_or_else(|| cosim::default_out(scene)));
    options.quiet = quiet;
    options.label = Some(source.clone());
    (options.live, options.realtime) = (live, realtime);
    let summary = cosim::run(&s, &options)?;
    if !quiet {
        println!("{source}: {}", summary.paragraph(&options.out));
    }
    Ok(())
}

fn render(file: &std::path::Path, out: &std::path::Path, request: &cosim::render::Request) -> Result<(), Error> {
    let picture = cosim::render::render(file, out, request)?;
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
    let labels = if picture.labelled {
        ""
    } else {
        " (no font found: panels unlabelled)"
    };
    let (w, h, n) = (request.width, request.height, picture.panels.len());
    match request.animate {
        Some(a) => println!("{}: {n} frames at {} per second, {w}x{h}{labels}", out.display(), a.fps),
        None => {
            for panel in &picture.panels {
                println!("{panel}");
            }
            println!("{}: {n} panels, {w}x{h}{labels}", out.display());
        }
    }
    Ok(())
}

/// Run a benchmark; its rows go to stdout as they are measured.
fn bench(what: BenchWhat) -> Result<(), Error> {
    use cosim::bench;
    let outcome = match what {
        BenchWhat::Fluid { resolutions, full } => bench::fluid(&resolutions, full),
        BenchWhat::Coupling { t_end, tolerance } => bench::coupling(t_end, tolerance),
        BenchWhat::Pump {
            scene,
            amplitudes,
            spacings,
            schemes,
            t_end,
        } => bench::pump(&scene, &amplitudes, &spacings, &schemes, t_end),
        BenchWhat::Droplet => bench::droplet(),
        BenchWhat::Membrane { steps } => bench::membrane(steps),
    }?;
    outcome.result()
}

/// Run as a node process; its exit code is the node's own.
fn node(role: String, run: String, scene: std::path::PathBuf, role_flag: Option<String>) -> Result<ExitCode, Error> {
    if let Some(flag) = role_flag.filter(|r| *r != role) {
        return Err(Error::bad_input(format!(
            "node role `{role}` and --role `{flag}` differ"
        )));
    }
    let args = schemas::services::NodeArgs {
        run,
        role: role.clone(),
        scene,
    };
    match role.as_str() {
        "membrane" => Ok(ExitCode::from(membrane_node::node::run(&args) as u8)),
        "fluid" => Ok(ExitCode::from(fluid_node::node::run(&args) as u8)),
        other => Err(Error::bad_input(format!(
            "no built-in node for role `{other}` (built-in: membrane, fluid)"
        ))),
    }
}
