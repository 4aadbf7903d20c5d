//! A fingerprint of a run's physics: a 64-bit FNV-1a hash over every message on the state
//! topics of an MCAP log (topic, log time and payload; no timings, no diagnostics), to show
//! that a change to the code leaves a scene's results bit for bit the same.
//!
//! ```sh
//! cosim run dam-break --quiet --set time.t_end=0.3 --out dam.mcap
//! cargo run --release -p orchestrator --example state_hash -- dam.mcap
//! ```

use schemas::topics;
use std::process::ExitCode;

const STATE: [&str; 6] = [
    topics::MEMBRANE_STATE,
    topics::FLUID_PARTICLES,
    topics::FLUID_LOADS,
    topics::DROPLET,
    topics::FLUID_FLUX,
    topics::FLUID_MARKED,
];

struct Fnv(u64);

impl Fnv {
    fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
}

fn hash(path: &str) -> Result<(usize, u64), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    let mut count = 0;
    for message in mcap::MessageStream::new(&bytes).map_err(|e| format!("{path}: {e}"))? {
        let m = message.map_err(|e| format!("{path}: {e}"))?;
        if STATE.contains(&m.channel.topic.as_str()) {
            h.update(m.channel.topic.as_bytes());
            h.update(&m.log_time.to_le_bytes());
            h.update(&m.data);
            count += 1;
        }
    }
    Ok((count, h.0))
}

fn main() -> ExitCode {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        eprintln!("usage: state_hash LOG.mcap [LOG.mcap ...]");
        return ExitCode::from(2);
    }
    for path in &paths {
        match hash(path) {
            Ok((count, h)) => println!("{path}  {count} messages  {h:016x}"),
            Err(e) => {
                eprintln!("state_hash: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    ExitCode::SUCCESS
}
