//! The production sink: a serial port that survives unplugging.
//!
//! On any write error the port is closed and forgotten; messages sent while
//! it is down are dropped (never queued), and reopening is retried with
//! exponential backoff so a missing adapter costs one `open` per interval.

use std::io::Write;
use std::time::Duration;

use serialport::{ClearBuffer, SerialPort};

use super::error::LinkError;
use super::frame::{encode_frame, MAX_FRAME_LEN};
use super::message::Message;
use super::sink::CellSink;
use crate::backoff::Backoff;
use crate::clock::{Clock, MonotonicClock};

/// How to (re)open the port; tests substitute their own.
pub trait PortOpener {
    fn open(&mut self) -> serialport::Result<Box<dyn SerialPort>>;
}

impl<F: FnMut() -> serialport::Result<Box<dyn SerialPort>>> PortOpener for F {
    fn open(&mut self) -> serialport::Result<Box<dyn SerialPort>> {
        self()
    }
}

/// Opens a device path such as `/dev/ttyUSB0` at a fixed baud rate.
#[derive(Debug, Clone)]
pub struct SystemPort {
    pub path: String,
    pub baud: u32,
    /// Longest a write may wait for room; past it the link counts as broken.
    pub write_timeout: Duration,
}

impl SystemPort {
    pub fn new(path: impl Into<String>, baud: u32) -> SystemPort {
        SystemPort {
            path: path.into(),
            baud,
            write_timeout: Duration::from_millis(50),
        }
    }
}

impl PortOpener for SystemPort {
    fn open(&mut self) -> serialport::Result<Box<dyn SerialPort>> {
        serialport::new(&self.path, self.baud)
            .timeout(self.write_timeout)
            .open()
    }
}

/// Frames to a serial port, reopened with [`Backoff`] after any failure.
/// `is_connected` is what the status message's `serial_ok` should report.
pub struct SerialSink<O: PortOpener = SystemPort, C: Clock = MonotonicClock> {
    opener: O,
    backoff: Backoff,
    clock: C,
    port: Option<Box<dyn SerialPort>>,
}

impl SerialSink<SystemPort> {
    /// A sink for `path`; the port is opened lazily by the first `send`.
    pub fn new(path: impl Into<String>, baud: u32) -> SerialSink<SystemPort> {
        SerialSink::with_opener(SystemPort::new(path, baud), Backoff::default())
    }
}

impl<O: PortOpener> SerialSink<O> {
    pub fn with_opener(opener: O, backoff: Backoff) -> SerialSink<O> {
        SerialSink::with_clock(opener, backoff, MonotonicClock)
    }
}

impl<O: PortOpener, C: Clock> SerialSink<O, C> {
    /// A sink whose reopen schedule runs on `clock` (tests pass a manual one).
    pub fn with_clock(opener: O, backoff: Backoff, clock: C) -> SerialSink<O, C> {
        SerialSink {
            opener,
            backoff,
            clock,
            port: None,
        }
    }

    pub fn is_connected(&self) -> bool {
        self.port.is_some()
    }

    fn connect(&mut self) -> Result<&mut Box<dyn SerialPort>, LinkError> {
        let port = match self.port.take() {
            Some(port) => port,
            None => self.reopen(self.clock.now_us())?,
        };
        Ok(self.port.insert(port))
    }

    fn reopen(&mut self, now_us: u64) -> Result<Box<dyn SerialPort>, LinkError> {
        if !self.backoff.is_ready(now_us) {
            let retry_in = Duration::from_micros(self.backoff.ready_at_us() - now_us);
            return Err(LinkError::Disconnected { retry_in });
        }
        match self.opener.open().and_then(prepare) {
            Ok(port) => {
                tracing::info!(port = ?port.name(), "serial link up");
                self.backoff.succeeded();
                Ok(port)
            }
            Err(err) => {
                self.backoff.failed(now_us);
                let delay = Duration::from_micros(self.backoff.ready_at_us() - now_us);
                tracing::debug!(%err, ?delay, "serial open failed");
                Err(err.into())
            }
        }
    }
}

/// Drops whatever an earlier session left in the output queue and sends a
/// lone delimiter, so the receiver discards any half frame it holds.
fn prepare(mut port: Box<dyn SerialPort>) -> serialport::Result<Box<dyn SerialPort>> {
    port.clear(ClearBuffer::Output)?;
    port.write_all(&[0])?;
    Ok(port)
}

impl<O: PortOpener, C: Clock> CellSink for SerialSink<O, C> {
    fn send(&mut self, msg: &Message) -> Result<(), LinkError> {
        let mut frame = [0u8; MAX_FRAME_LEN];
        let len = encode_frame(msg, &mut frame)?;
        let port = self.connect()?;
        // No flush: tcdrain can block without bound on stuck flow control.
        if let Err(err) = port.write_all(&frame[..len]) {
            // Discard queued bytes so closing cannot wait on a dead line.
            let _ = port.clear(ClearBuffer::Output);
            self.port = None;
            tracing::warn!(%err, "serial link down");
            return Err(err.into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;
    use crate::link::{HealthFlags, StatusRepr};
    use std::cell::Cell as Counter;

    #[test]
    fn failed_open_is_not_retried_before_the_backoff_expires() {
        let attempts = Counter::new(0);
        let opener = || {
            attempts.set(attempts.get() + 1);
            Err(serialport::Error::new(
                serialport::ErrorKind::NoDevice,
                "unplugged",
            ))
        };
        let clock = ManualClock::new(1_000_000);
        let mut sink = SerialSink::with_clock(
            opener,
            Backoff::new(Duration::from_secs(60), Duration::from_secs(60)),
            clock.clone(),
        );
        let msg = Message::Status(StatusRepr {
            seq: 0,
            timestamp_us: 0,
            fps_x100: 0,
            latency_p99_us: 0,
            drops: 0,
            health: HealthFlags::empty(),
        });
        assert!(matches!(sink.send(&msg), Err(LinkError::Serial(_))));
        for _ in 0..10 {
            assert!(matches!(sink.send(&msg), Err(LinkError::Disconnected { .. })));
        }
        assert_eq!(attempts.get(), 1);
        assert!(!sink.is_connected());
        clock.advance(Duration::from_secs(60));
        assert!(matches!(sink.send(&msg), Err(LinkError::Serial(_))));
        assert_eq!(attempts.get(), 2);
    }
}
