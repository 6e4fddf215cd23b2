//! The error type of everything that moves messages over a real link.

use std::time::Duration;

use super::wire::WireError;

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The sink is between reconnect attempts; the message was dropped, not queued.
    #[error("serial link down; next reconnect attempt in {retry_in:?}")]
    Disconnected { retry_in: Duration },
    /// Nobody has the pty slave open; the message was dropped, not queued.
    #[error("no listener on the pty slave")]
    NoPeer,
    #[error("link I/O failed")]
    Io(#[from] std::io::Error),
    #[error("serial port failed")]
    Serial(#[from] serialport::Error),
}
