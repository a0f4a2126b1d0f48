//! Long work off the GIL that Ctrl-C stops and whose panics become exceptions.
//!
//! The work runs on a scoped thread of its own while the calling (Python) thread waits for it
//! without the GIL, waking every [`POLL`] to run Python's signal handlers. A KeyboardInterrupt
//! (or any exception a handler raises) sets the work's stop flag, which every run checks at
//! each output sample ([`boomdyn::study::run::Progress`]) and every study between cases; the
//! thread then waits for the work to wind down and raises the exception. A panic of the work is
//! caught on its thread and raised as `boomdyn.InternalError` with its message: no panic
//! crosses into Python.

use crate::InternalError;
use pyo3::prelude::*;
use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::time::Duration;

/// How often a waiting caller runs Python's signal handlers.
const POLL: Duration = Duration::from_millis(20);

/// The message of a caught panic.
pub fn panic_message(panic: Box<dyn Any + Send>) -> String {
    let text = panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into());
    format!("internal error in boomdyn (please report it): {text}")
}

/// `f()`, with a panic turned into `InternalError`.
pub fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f))
        .unwrap_or_else(|p| Err(InternalError::new_err(panic_message(p))))
}

/// Run `work(stop)` without the GIL on a thread of its own; Ctrl-C sets `stop` and raises
/// KeyboardInterrupt once the work has returned. A panic of the work raises InternalError.
pub fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&AtomicBool) -> T + Send,
) -> PyResult<T> {
    let stop = AtomicBool::new(false);
    let (done, mut waiting) = channel();
    std::thread::scope(|scope| {
        let stop = &stop;
        scope.spawn(move || {
            let _ = done.send(catch_unwind(AssertUnwindSafe(|| work(stop))));
        });
        // Waits without the GIL (the receiver travels with the closure and back).
        let wait = |rx: Receiver<_>, timeout: Option<Duration>| {
            py.detach(move || {
                let r = match timeout {
                    Some(t) => rx.recv_timeout(t),
                    None => rx.recv().map_err(|_| RecvTimeoutError::Disconnected),
                };
                (rx, r)
            })
        };
        loop {
            let (rx, received) = wait(waiting, Some(POLL));
            waiting = rx;
            match received {
                Ok(Ok(value)) => return Ok(value),
                Ok(Err(panic)) => return Err(InternalError::new_err(panic_message(panic))),
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(InternalError::new_err(
                        "internal error in boomdyn: the work ended without a result",
                    ))
                }
                Err(RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        stop.store(true, Ordering::Relaxed);
                        let _ = wait(waiting, None);
                        return Err(e);
                    }
                }
            }
        }
    })
}

/// The progress callback of a run that stops when `stop` is set.
pub fn until(
    stop: &AtomicBool,
) -> impl FnMut(boomdyn::study::run::Stage, f64) -> std::ops::ControlFlow<()> + '_ {
    move |_, _| {
        if stop.load(Ordering::Relaxed) {
            std::ops::ControlFlow::Break(())
        } else {
            std::ops::ControlFlow::Continue(())
        }
    }
}

/// `f` on `threads` worker threads (None: rayon's pool of all cores).
pub fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    match threads {
        None => Ok(f()),
        Some(0) => Err(pyo3::exceptions::PyValueError::new_err(
            "threads = 0: expected at least 1",
        )),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|pool| pool.install(f))
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string())),
    }
}
