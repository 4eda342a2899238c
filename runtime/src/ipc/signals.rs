//! SIGINT and SIGTERM as a flag: a process told to end returns from its
//! waits (and drops its iceoryx2 ports, which removes their files) rather
//! than dying.

use std::sync::atomic::{AtomicBool, Ordering};

static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    SIGNALLED.store(true, Ordering::SeqCst);
}

/// Turn SIGINT and SIGTERM into a flag ([`signalled`]) that every wait and
/// every blocked send checks, so a process ends by returning (and dropping its
/// iceoryx2 ports, which removes their files) rather than by dying.
pub fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
}

/// Whether SIGINT or SIGTERM arrived since [`install_signal_handlers`].
pub fn signalled() -> bool {
    SIGNALLED.load(Ordering::Relaxed)
}
