//! The fluid node as its own executable: `fluid-node --run ID --role fluid --scene FILE`.
//! `cosim node fluid ...` runs the same code from inside the cosim binary.

/// As in the cosim binary: the stages' per-sub-step vectors stay with the process instead of
/// being faulted in again each time.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    let code = match schemas::services::NodeArgs::parse(std::env::args().skip(1)) {
        Ok(args) => fluid_node::node::run(&args),
        Err(e) => {
            eprintln!("fluid-node: {e}");
            2
        }
    };
    std::process::exit(code);
}
