//! Stopping a long computation from outside it (Ctrl-C), inside one configuration too.
//!
//! The batch driver asks its caller between chunks; a single configuration can take seconds
//! (a loaded 200-segment Newton solve, a long arm's Hessian), so the loops inside it call
//! [`poll`], which at most every 50 ms of a thread's work asks a hook the binding layer
//! installs (Python's signal handlers there). A stop once requested holds for every
//! computation in flight until the call that saw it [`clear`]s it.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::error::{Error, Result};

static HOOK: OnceLock<fn() -> bool> = OnceLock::new();
static STOP: AtomicBool = AtomicBool::new(false);

thread_local! {
    static LAST_ASKED: Cell<Option<Instant>> = const { Cell::new(None) };
}

/// How often a thread's loops ask the hook.
const EVERY: Duration = Duration::from_millis(50);

/// Install the hook that says whether to go on (`false` requests a stop); the first one stays.
pub fn set_hook(hook: fn() -> bool) {
    let _ = HOOK.set(hook);
}

/// Request a stop of every computation in flight.
pub fn request_stop() {
    STOP.store(true, Ordering::Relaxed);
}

/// Whether a stop has been requested and not yet cleared.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Forget a stop request (the call that reported the interruption does this).
pub fn clear() {
    STOP.store(false, Ordering::Relaxed);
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
    fn a_requested_stop_is_reported_until_cleared() {
        assert!(poll().is_ok());
        request_stop();
        assert_eq!(poll(), Err(Error::Interrupted));
        clear();
        assert!(poll().is_ok());
    }
}
