//! Ctrl-C (SIGINT) and SIGTERM.
//!
//! In `run` and `compare` the first signal asks the simulation to stop at its next sample: the
//! samples up to there are written as after a solver failure (the message names the time
//! reached) and the command exits with an error. The second signal, or the first in any other
//! command, exits at once with code 130 after removing this process's temporary files from the
//! output folders in use, so that nothing half-written is left behind (a sweep's journal keeps
//! every finished case; the study resumes where it stopped).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

static REQUESTED: AtomicBool = AtomicBool::new(false);
static GRACEFUL: AtomicBool = AtomicBool::new(false);
static FOLDERS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Install the handler (once, at start).
pub fn install() {
    // Without a handler (e.g. no signal support) the default action stays: the process ends.
    let _ = ctrlc::set_handler(|| {
        let again = REQUESTED.swap(true, Ordering::SeqCst);
        if again || !GRACEFUL.load(Ordering::SeqCst) {
            for dir in FOLDERS.lock().unwrap_or_else(|p| p.into_inner()).iter() {
                boomdyn::io::output::remove_own_temporaries(dir);
            }
            eprintln!("\ninterrupted");
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: stopping at the next sample (again to quit at once)");
    });
}

/// The running command stops its simulation at the next sample on the first signal.
pub fn stop_gracefully() {
    GRACEFUL.store(true, Ordering::SeqCst);
}

/// A signal exits at once again (the simulation is over).
pub fn stop_at_once() {
    GRACEFUL.store(false, Ordering::SeqCst);
}

/// Whether a stop was asked for.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// Remember `dir` as an output folder whose temporary files a signal removes.
pub fn watch(dir: &Path) {
    FOLDERS
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push(dir.to_owned());
}
