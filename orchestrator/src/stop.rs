//! Stopping a run by a signal, as a terminal's Ctrl-C, a `kill` or a closed terminal do:
//! SIGINT, SIGTERM or SIGHUP ends the run after the step under way (the nodes are told to
//! finish, the log gets its summary); a second one ends it at once, the log still closed.

use std::sync::atomic::{AtomicI32, AtomicUsize, Ordering};

static SIGNAL: AtomicI32 = AtomicI32::new(0);
static COUNT: AtomicUsize = AtomicUsize::new(0);

/// The signals that stop a run.
pub const SIGNALS: [i32; 3] = [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM, signal_hook::consts::SIGHUP];

/// Catch [`SIGNALS`] from now on, for the whole process (a thread takes them as they come).
pub fn install() -> std::io::Result<()> {
    let mut signals = signal_hook::iterator::Signals::new(SIGNALS)?;
    std::thread::spawn(move || {
        for signal in signals.forever() {
            SIGNAL.store(signal, Ordering::SeqCst);
            COUNT.fetch_add(1, Ordering::SeqCst);
        }
    });
    Ok(())
}

/// The signal that asked the run to stop, if one did.
pub fn requested() -> Option<i32> {
    (COUNT.load(Ordering::SeqCst) > 0).then(|| SIGNAL.load(Ordering::SeqCst))
}

/// Whether a second signal came: stop now, without waiting for the step.
pub fn urgent() -> bool {
    COUNT.load(Ordering::SeqCst) >= 2
}

/// The signal's name, for messages.
pub fn name(signal: i32) -> String {
    signal_hook::low_level::signal_name(signal).map_or_else(|| format!("signal {signal}"), str::to_string)
}
