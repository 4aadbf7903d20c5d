//! The `cosim` command line.

use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "cosim",
    version,
    about = "Fluid-membrane co-simulation: solver processes coupled over shared memory, logged to MCAP"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Cmd,
}

#[derive(Debug, Subcommand)]
pub enum Cmd {
    /// Run a scene (a TOML file or a built-in name) and log it to an MCAP file.
    Run {
        /// Scene file or built-in scene name (see `cosim scenes`).
        #[arg(default_value = cosim::scenes::DEFAULT)]
        scene: String,
        /// MCAP output file. Default: <scene>.mcap in the current directory.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Override a scene key, e.g. `--set membrane.sigma=0.5` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// No progress bar and no summary.
        #[arg(long, short)]
        quiet: bool,
        /// Serve the run while it runs to Foxglove (its WebSocket protocol) on ADDR (default
        /// 127.0.0.1:8765; port 0: a free one), every channel the log gets. Put it after the
        /// scene: `cosim run pump --live`.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = cosim::live::DEFAULT_ADDR)]
        live: Option<std::net::SocketAddr>,
        /// With --live: at most F simulated seconds per wall second (for demonstrations).
        #[arg(long, value_name = "F", requires = "live", value_parser = positive)]
        realtime: Option<f64>,
    },
    /// Play a finished log to Foxglove over its WebSocket protocol, as `run --live` serves a
    /// run: from the first subscription on, at --speed; the viewer's playback bar pauses,
    /// plays and seeks. Serves until stopped (Ctrl-C), or to the log's end with --once.
    Serve {
        /// The MCAP log.
        log: PathBuf,
        /// Address to listen on.
        #[arg(default_value = cosim::live::DEFAULT_ADDR)]
        addr: std::net::SocketAddr,
        /// Simulated seconds per wall second.
        #[arg(long, default_value_t = 1.0, value_parser = positive)]
        speed: f64,
        /// Stop at the end of the log.
        #[arg(long)]
        once: bool,
    },
    /// Continue a run from a checkpoint (`output.checkpoint_every`) in new processes: the
    /// steps after it, to the scene's end, bit for bit as the run that wrote it.
    Resume {
        /// A `<log>.step-<N>.ckpt` file written beside a run's log.
        checkpoint: PathBuf,
        /// MCAP output file. Default: CHECKPOINT with the extension .mcap.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Change time.t_end, output.* or run.* (the physics is the checkpoint's).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// No progress bar and no summary.
        #[arg(long, short)]
        quiet: bool,
        /// Run the built-in solvers in this process instead of node processes.
        #[arg(long)]
        in_process: bool,
    },
    /// Check a scene without running it.
    Validate {
        scene: String,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// List the built-in scenes, or print one to copy and edit.
    Scenes {
        #[arg(long, value_name = "NAME")]
        show: Option<String>,
    },
    /// Draw a run from its MCAP log into a PNG: particles and membrane, one panel per instant.
    Render {
        /// The MCAP log of a run.
        file: PathBuf,
        /// PNG output file. Default: FILE with the extension .png.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Simulation times of the panels; each shows the logged messages nearest it.
        /// Default: 4 instants evenly over the run.
        #[arg(long, value_delimiter = ',')]
        times: Vec<f64>,
        /// Picture width, pixels.
        #[arg(long, default_value_t = 1600, value_parser = clap::value_parser!(u32).range(64..=16384))]
        width: u32,
        /// Picture height, pixels.
        #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u32).range(64..=16384))]
        height: u32,
        /// Particle ids (the `id` field) whose paths to draw, up to each panel's time.
        #[arg(long, value_delimiter = ',', value_name = "ID,...")]
        track: Vec<u32>,
        /// Write the run as an animated GIF to this file instead: a frame per particle
        /// snapshot (per membrane state in a log without particles).
        #[arg(long, value_name = "OUT.gif", conflicts_with_all = ["out", "times"])]
        animate: Option<PathBuf>,
        /// Frames per second of the animation.
        #[arg(long, default_value_t = 10.0, requires = "animate")]
        fps: f64,
        /// Take every N-th snapshot as a frame.
        #[arg(long, default_value_t = 1, requires = "animate", value_parser = clap::value_parser!(u64).range(1..))]
        every: u64,
    },
    /// Drive one side of a logged coupled run again with the inputs the log recorded, and
    /// compare its outputs with the logged ones: per quantity the largest and RMS deviation and
    /// the first step that differs. Exit 0 when the replay ran, whatever it found.
    Replay {
        /// The MCAP log of a coupled run.
        log: PathBuf,
        /// The side to replay: `membrane` (given the logged loads; compared on eta, eta_t,
        /// volume, lambda) or `fluid` (given the logged membrane boundary; compared on f_p, f_v).
        #[arg(long)]
        role: cosim::Role,
        /// Override a key of the logged scene, e.g. `--set membrane.solver=dmf-newmark` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Log the replay (the inputs and the replayed side's states) to this MCAP file.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// No progress on stderr.
        #[arg(long, short)]
        quiet: bool,
    },
    /// End the log a run left unfinished (killed with SIGKILL, the machine went down): cut it
    /// back to its last complete chunk and give it a valid end, for readers that need one.
    /// Refuses a log a live run is writing, and a damaged one.
    Repair {
        /// The MCAP log.
        log: PathBuf,
    },
    /// Measure solver speed.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Speed against error: run a study's points (a base scene, keys varied, error metrics),
    /// write a CSV and a PNG of error against wall time with the Pareto front.
    Study {
        /// Study file or built-in study name (see `cosim study --list`).
        #[arg(required_unless_present_any = ["list", "collect", "run_point"])]
        study: Option<String>,
        /// List the built-in studies.
        #[arg(long)]
        list: bool,
        /// Print the study's TOML (to copy and edit).
        #[arg(long)]
        print: bool,
        /// Resolve and list the points without running them.
        #[arg(long)]
        dry_run: bool,
        /// Points run at a time (1 keeps the timings comparable).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
        jobs: u32,
        /// Output directory (CSV, PNG, and the points' results, reused by a rerun).
        /// Default: study-<name> in the current directory.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Keep each point's MCAP log (points/<id>/log.mcap).
        #[arg(long)]
        keep_logs: bool,
        /// Write one job directory per point into DIR (scene, metrics, run.sh; listed in
        /// DIR/jobs.txt) for a scheduler, instead of running them.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["collect", "print", "dry_run"])]
        plan: Option<PathBuf>,
        /// Merge the results of a plan's jobs into DIR/<study>.csv and .png.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["print", "dry_run"])]
        collect: Option<PathBuf>,
        /// Run one job directory of a plan (what its run.sh calls).
        #[arg(long, value_name = "DIR", hide = true)]
        run_point: Option<PathBuf>,
    },
    /// Run as a node process (the orchestrator starts this itself).
    #[command(hide = true)]
    Node {
        /// The node's role: `membrane` or `fluid`.
        role: String,
        #[arg(long)]
        run: String,
        #[arg(long)]
        scene: PathBuf,
        /// Accepted for symmetry with outside node commands; must equal ROLE.
        #[arg(long = "role")]
        role_flag: Option<String>,
    },
}

/// A positive, finite number.
fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v > 0.0 && v.is_finite() => Ok(v),
        Ok(v) => Err(format!("{v}: give a positive number")),
        Err(e) => Err(format!("{s}: {e}")),
    }
}

#[derive(Debug, Subcommand)]
pub enum BenchWhat {
    /// The dam break at several resolutions, both MPS solvers, 1 and 2 threads: speed,
    /// stage shares and the surge-front error against Martin & Moyce; the hydrostatic
    /// bottom-pressure noise.
    Fluid {
        /// Resolutions r: particle spacing a / r for the column width a.
        #[arg(long, value_delimiter = ',', default_value = "20,40,80")]
        resolutions: Vec<usize>,
        /// Run a/80 and finer to T = 3.33 too, with their front error (by default they are
        /// timed over the first 0.02 s only: a whole a/80 run takes minutes).
        #[arg(long)]
        full: bool,
    },
    /// The coupled validation scene and the added-mass hard case with explicit coupling and
    /// each acceleration: passes per step, wall time, exchange share.
    Coupling {
        /// End time of every run.
        #[arg(long, default_value_t = 1.0)]
        t_end: f64,
        /// Implicit coupling tolerance (the same for every acceleration).
        #[arg(long, default_value_t = 1e-6)]
        tolerance: f64,
    },
    /// The pump's net flux per forcing period against the forcing amplitude, the particle
    /// spacing and the coupling scheme, with the wall time of each run (the real process set).
    Pump {
        /// The scene (a file or a built-in name); its `membrane.force` is scaled by each amplitude.
        #[arg(long, default_value = "pump")]
        scene: String,
        /// Factors on the scene's force.
        #[arg(long, value_delimiter = ',', default_value = "0.5,1,1.5,2")]
        amplitudes: Vec<f64>,
        /// Particle spacings (`fluid.spacing`); each must divide the period.
        #[arg(long, value_delimiter = ',', default_value = "0.025")]
        spacings: Vec<f64>,
        /// Coupling schemes (`coupling.scheme`): explicit, implicit.
        #[arg(long, value_delimiter = ',', default_value = "explicit")]
        schemes: Vec<String>,
        /// End time of every run (the scene's forcing period is `output.period`).
        #[arg(long, default_value_t = 20.0)]
        t_end: f64,
    },
    /// The droplet's surface membrane: contact-angle error against resolution and cost, and
    /// the sliding speed against the slope and alpha.
    Droplet,
    /// Steps per second of each membrane solver, and the exact/descent speed ratio.
    Membrane {
        /// At most 100 times this many steps per measurement (each aims for 0.3 s).
        #[arg(long, default_value_t = 1000)]
        steps: usize,
    },
}
