//! Signals: SIGINT stops a campaign between flights (what was flown is kept for `--resume`), and
//! SIGPIPE ends the process quietly when the reader of stdout has gone (`aeroscrew fly | head -1`),
//! as other command-line tools do, instead of a panic on the failed write.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// From now on SIGINT sets [`interrupted`] instead of killing the process.
pub fn catch_sigint() {
    // SAFETY: installs a handler that only stores to an atomic; no other code of this process
    // installs SIGINT handlers.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_sigint as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
}

/// Whether SIGINT arrived since [`catch_sigint`].
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// Restore the default action of SIGPIPE (terminate, silently), which the Rust runtime ignores.
pub fn default_sigpipe() {
    // SAFETY: resetting a signal to its default action has no preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
