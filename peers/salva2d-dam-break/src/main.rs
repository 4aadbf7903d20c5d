//! `salva2d-dam-break`: the dam break in salva2d and in this project's `mps`, side by side.
//! See README.md.

use clap::Parser;

fn main() {
    let cli = salva2d_dam_break::cli::Cli::parse();
    if let Err(e) = salva2d_dam_break::cli::run(cli) {
        eprintln!("salva2d-dam-break: {e}");
        std::process::exit(e.exit_code());
    }
}
