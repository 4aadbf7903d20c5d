//! The command line: the benchmark (the default), and `salva`, the peer's run this binary
//! starts as its own child.

use crate::rounds::{run_all, Plan, CODES};
use crate::scene::Case;
use crate::{report, salva, Error};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// The dam break to T* = 3.33 in salva2d and in this project's `mps`, in alternating rounds:
/// CPU seconds (child and descendants) against the RMS surge-front error.
#[derive(Debug, Parser)]
#[command(version)]
pub struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// Resolutions r: particle spacing a / r.
    #[arg(long, value_delimiter = ',', default_value = "20,40")]
    resolutions: Vec<usize>,
    /// Rounds per resolution (each runs salva2d, then ours).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// RAYON_NUM_THREADS of both codes' runs.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// The built `cosim` binary.
    #[arg(long, default_value = "../../target/release/cosim")]
    cosim: PathBuf,
    /// A scene override for both runs, after the benchmark's own (repeatable), e.g.
    /// `--set fluid.courant=0.3`; salva2d takes the geometry, rho, mu and gravity from it.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// salva2d's DFSPH density error, a fraction (its default 0.05).
    #[arg(long, default_value_t = salva::DEFAULT_DENSITY_ERROR)]
    salva_density_error: f64,
    /// Write the first round's fronts of both codes here (resolution, T*, salva2d, mps).
    #[arg(long)]
    csv: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// One salva2d run, its report on stdout (the benchmark starts this as its child).
    #[command(hide = true)]
    Salva {
        #[arg(long)]
        resolution: usize,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        #[arg(long, default_value_t = salva::DEFAULT_DENSITY_ERROR)]
        density_error: f64,
    },
}

/// Run what the command line asks for.
pub fn run(cli: Cli) -> Result<(), Error> {
    if let Some(Cmd::Salva {
        resolution,
        overrides,
        density_error,
    }) = &cli.cmd
    {
        check_resolutions(&[*resolution])?;
        check_density_error(*density_error)?;
        let case = Case::load(*resolution, overrides)?;
        print!("{}", salva::run(&case, *density_error)?.to_text());
        return Ok(());
    }
    let plan = plan(&cli)?;
    if let Some(csv) = &cli.csv {
        // Found unwritable now, not after the runs.
        std::fs::write(csv, "").map_err(|e| Error::BadInput(format!("--csv {}: cannot write: {e}", csv.display())))?;
    }
    println!(
        "dam break to T* = 3.33, {} rounds, {} threads each, CPU s of the child and its descendants; salva2d's density error {} %; load average {}",
        plan.rounds,
        plan.threads,
        100.0 * plan.salva_density_error,
        report::load_average()
    );
    let results = run_all(&plan, |c, round, case, r| {
        eprintln!(
            "a/{} round {round} {}: {:.2} CPU s, {:.2} wall s, RMS {:.2} % (shifted {:.2} %), load {}",
            case.resolution,
            CODES[c],
            r.cpu_seconds,
            r.wall_seconds,
            100.0 * r.front.rms,
            100.0 * r.front.rms_shifted,
            report::load_average()
        );
    })?;
    println!("{}", report::table(&results));
    println!("load average at the end {}", report::load_average());
    if let Some(csv) = &cli.csv {
        report::write_csv(csv, &results)?;
    }
    Ok(())
}

fn check_resolutions(r: &[usize]) -> Result<(), Error> {
    match r.iter().find(|&&r| r < 4) {
        Some(bad) => Err(Error::BadInput(format!(
            "--resolutions: {bad} is too coarse (a column of at least 4 particles across)"
        ))),
        None if r.is_empty() => Err(Error::BadInput("--resolutions: none given".into())),
        None => Ok(()),
    }
}

fn check_density_error(e: f64) -> Result<(), Error> {
    match e > 0.0 && e < 1.0 {
        true => Ok(()),
        false => Err(Error::BadInput(format!("--salva-density-error: {e} is not a fraction in (0, 1)"))),
    }
}

/// The checked plan of the benchmark.
fn plan(cli: &Cli) -> Result<Plan, Error> {
    check_resolutions(&cli.resolutions)?;
    check_density_error(cli.salva_density_error)?;
    if cli.rounds == 0 || cli.threads == 0 {
        return Err(Error::BadInput("--rounds and --threads must be at least 1".into()));
    }
    if !cli.cosim.is_file() {
        return Err(Error::BadInput(format!(
            "--cosim {}: no such file (build it with `cargo build --release` in the project's root, or give its path)",
            cli.cosim.display()
        )));
    }
    Ok(Plan {
        cosim: cli.cosim.clone(),
        resolutions: cli.resolutions.clone(),
        rounds: cli.rounds,
        threads: cli.threads,
        overrides: cli.overrides.clone(),
        salva_density_error: cli.salva_density_error,
    })
}
