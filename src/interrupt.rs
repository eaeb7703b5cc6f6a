//! Stopping a long computation from outside it (Ctrl-C), inside one configuration too.
//!
//! Each call that can be interrupted runs in a [`Scope`] with a stop flag of its own; the
//! batch driver carries the caller's flag to its worker threads ([`enter`]). Loops inside
//! one configuration (a loaded 200-segment Newton solve, a long arm's Hessian) call [`poll`],
//! which reads the flag and, at most every 50 ms of the thread's work, asks a hook the
//! binding layer installs (Python's signal handlers, on the calling thread only). Another
//! call, in another thread, has its own flag and runs on.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use crate::error::{Error, Result};

/// One call's stop flag.
pub type Token = Arc<AtomicBool>;

static HOOK: OnceLock<fn() -> bool> = OnceLock::new();

thread_local! {
    static CURRENT: RefCell<Option<Token>> = const { RefCell::new(None) };
    static LAST_ASKED: Cell<Option<Instant>> = const { Cell::new(None) };
}

/// How often a thread's loops ask the hook.
const EVERY: Duration = Duration::from_millis(50);

/// Install the hook that says whether to go on (`false` requests a stop); the first one stays.
pub fn set_hook(hook: fn() -> bool) {
    let _ = HOOK.set(hook);
}

/// While alive, this thread's work answers to `token`; the previous one comes back on drop.
pub struct Scope {
    previous: Option<Token>,
}

impl Drop for Scope {
    fn drop(&mut self) {
        let previous = self.previous.take();
        CURRENT.with(|current| *current.borrow_mut() = previous);
    }
}

/// Run this thread's work under `token` (a worker taking a caller's chunk).
pub fn enter(token: Option<Token>) -> Scope {
    let previous = CURRENT.with(|current| std::mem::replace(&mut *current.borrow_mut(), token));
    Scope { previous }
}

/// A fresh flag for a new call on this thread.
pub fn begin() -> Scope {
    enter(Some(Arc::new(AtomicBool::new(false))))
}

/// This thread's flag, to hand to workers.
pub fn current() -> Option<Token> {
    CURRENT.with(|current| current.borrow().clone())
}

/// Request a stop of this thread's call (and its workers').
pub fn request_stop() {
    CURRENT.with(|current| {
        if let Some(token) = current.borrow().as_ref() {
            token.store(true, Ordering::Relaxed);
        }
    });
}

/// Whether this thread's call was asked to stop.
pub fn stop_requested() -> bool {
    CURRENT.with(|current| {
        current
            .borrow()
            .as_ref()
            .is_some_and(|token| token.load(Ordering::Relaxed))
    })
}

/// [`Error::Interrupted`] once a stop is requested; asks the hook when this thread last asked
/// 50 ms ago or more (a clock read otherwise).
pub fn poll() -> Result<()> {
    if stop_requested() {
        return Err(Error::Interrupted);
    }
    let Some(hook) = HOOK.get() else {
        return Ok(());
    };
    let now = Instant::now();
    let due = LAST_ASKED.with(|last| match last.get() {
        Some(then) if now.duration_since(then) < EVERY => false,
        _ => {
            last.set(Some(now));
            true
        }
    });
    if due && !hook() {
        request_stop();
        return Err(Error::Interrupted);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_requested_stop_holds_for_its_call_and_its_workers_only() {
        let _call = begin();
        assert!(poll().is_ok());
        request_stop();
        assert_eq!(poll(), Err(Error::Interrupted));
        let token = current();
        let worker = std::thread::spawn(move || {
            let _work = enter(token);
            poll()
        });
        assert_eq!(worker.join().unwrap(), Err(Error::Interrupted));
        // Another call, on another thread, has its own flag.
        let other = std::thread::spawn(|| {
            let _call = begin();
            poll()
        });
        assert!(other.join().unwrap().is_ok());
    }
}
