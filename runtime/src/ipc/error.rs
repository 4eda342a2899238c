//! [`IpcError`]: what can go wrong in the transport.

/// A failure of the transport, with the topic it concerns.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpcError {
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx { what: String, detail: String },
    #[error("topic {topic}: expected tick {expected}, got tick {got}")]
    WrongTick {
        topic: &'static str,
        expected: u64,
        got: u64,
    },
    #[error("stopped (asked to stop, or the launcher went away)")]
    Stopped,
    #[error("run id `{0}`: must be 1–16 characters of a–z and 0–9")]
    BadRunId(String),
    /// A directory or file of the run that is not private to this user
    /// (someone else's, a symbolic link, open to others): refused, not used.
    #[error("{path} {why}: refusing to use it")]
    NotPrivate { path: String, why: String },
}

/// An iceoryx2 error as an [`IpcError::Iceoryx`] about `what`.
pub(super) fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let what = what.into();
    move |e| IpcError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}
