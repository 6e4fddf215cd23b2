//! The frame envelope shared by every message kind: version, kind, body, CRC.
//!
//! Written in smoltcp's `wire` style: [`Packet`] is a zero-copy view with field
//! accessors over any byte buffer; typed bodies live in `gaze` and `status`.
//! Offsets and the CRC variant are specified in `docs/PROTOCOL.md`.

use crc::{Crc, CRC_16_IBM_3740};

/// Protocol version carried in byte 0 of every frame.
pub const VERSION: u8 = 1;
/// Version byte plus kind byte.
pub const HEADER_LEN: usize = 2;
/// Little-endian CRC-16 trailer.
pub const CRC_LEN: usize = 2;
/// Shortest frame that can be checked: header and CRC, empty body.
pub const MIN_FRAME_LEN: usize = HEADER_LEN + CRC_LEN;

/// CRC-16/IBM-3740, better known as CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF,
/// no reflection, xorout 0x0000, check("123456789") = 0x29B1. Chosen because it
/// is what most MCU CRC peripherals and C snippets compute by default.
pub const CRC16: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_3740);

/// Everything that can be wrong with bytes on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("frame of {0} bytes is shorter than header and CRC")]
    Truncated(usize),
    #[error("unsupported protocol version {0}")]
    BadVersion(u8),
    #[error("CRC mismatch: frame says {received:#06x}, bytes give {computed:#06x}")]
    BadCrc { received: u16, computed: u16 },
    #[error("unknown message kind {0:#04x}")]
    UnknownKind(u8),
    #[error("kind {kind:#04x} needs {expected} bytes, frame has {len}")]
    WrongLength { kind: u8, len: usize, expected: usize },
    #[error("cell {0} outside 0..=20")]
    CellOutOfRange(u8),
    /// (The limit, `link::MAX_PAYLOAD_LEN`, follows from the message kinds, which build on this
    /// module: naming it here would make the modules import each other.)
    #[error("frame is longer than any message of the protocol (docs/PROTOCOL.md)")]
    Overlong,
    #[error("malformed COBS encoding")]
    Cobs,
    #[error("output buffer too small")]
    BufferTooSmall,
}

pub type Result<T> = core::result::Result<T, WireError>;

/// Message kinds, byte 1 of every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    Gaze = 0x01,
    Status = 0x02,
}

impl Kind {
    pub fn from_byte(byte: u8) -> Result<Kind> {
        match byte {
            0x01 => Ok(Kind::Gaze),
            0x02 => Ok(Kind::Status),
            other => Err(WireError::UnknownKind(other)),
        }
    }
}

/// A read/write view of one un-stuffed frame (everything between COBS and the body).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet<T: AsRef<[u8]>> {
    buffer: T,
}

impl<T: AsRef<[u8]>> Packet<T> {
    /// Wraps a buffer without checking its length; accessors may panic until
    /// [`Packet::check_len`] has succeeded.
    pub const fn new_unchecked(buffer: T) -> Packet<T> {
        Packet { buffer }
    }

    /// Wraps a buffer after checking that header and CRC fit, so no accessor panics.
    pub fn new_checked(buffer: T) -> Result<Packet<T>> {
        let packet = Packet::new_unchecked(buffer);
        packet.check_len()?;
        Ok(packet)
    }

    pub fn check_len(&self) -> Result<()> {
        let len = self.buffer.as_ref().len();
        if len < MIN_FRAME_LEN {
            Err(WireError::Truncated(len))
        } else {
            Ok(())
        }
    }

    pub fn into_inner(self) -> T {
        self.buffer
    }

    pub fn version(&self) -> u8 {
        self.buffer.as_ref()[0]
    }

    pub fn kind(&self) -> u8 {
        self.buffer.as_ref()[1]
    }

    /// The kind-specific bytes between header and CRC.
    pub fn body(&self) -> &[u8] {
        let data = self.buffer.as_ref();
        &data[HEADER_LEN..data.len() - CRC_LEN]
    }

    /// The CRC as transmitted (last two bytes, little-endian).
    pub fn crc(&self) -> u16 {
        let data = self.buffer.as_ref();
        u16::from_le_bytes([data[data.len() - 2], data[data.len() - 1]])
    }

    /// The CRC of everything before the trailer.
    pub fn computed_crc(&self) -> u16 {
        let data = self.buffer.as_ref();
        CRC16.checksum(&data[..data.len() - CRC_LEN])
    }

    /// Envelope checks in the documented order: length, version, CRC.
    /// Version goes before CRC so a future version with another trailer is
    /// reported as such rather than as corruption.
    pub fn check(&self) -> Result<()> {
        self.check_len()?;
        if self.version() != VERSION {
            return Err(WireError::BadVersion(self.version()));
        }
        let (received, computed) = (self.crc(), self.computed_crc());
        if received != computed {
            return Err(WireError::BadCrc { received, computed });
        }
        Ok(())
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> Packet<T> {
    pub fn set_version(&mut self, version: u8) {
        self.buffer.as_mut()[0] = version;
    }

    pub fn set_kind(&mut self, kind: u8) {
        self.buffer.as_mut()[1] = kind;
    }

    pub fn body_mut(&mut self) -> &mut [u8] {
        let data = self.buffer.as_mut();
        let end = data.len() - CRC_LEN;
        &mut data[HEADER_LEN..end]
    }

    /// Writes the CRC of the preceding bytes into the trailer; call last.
    pub fn fill_crc(&mut self) {
        let crc = self.computed_crc().to_le_bytes();
        let data = self.buffer.as_mut();
        let end = data.len();
        data[end - CRC_LEN..].copy_from_slice(&crc);
    }
}

/// Copies a field slice into an array for `from_le_bytes`; callers pass
/// ranges of exactly `N` bytes from a length-checked view.
pub(crate) fn array<const N: usize>(field: &[u8]) -> [u8; N] {
    let mut out = [0; N];
    out.copy_from_slice(field);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_is_ccitt_false_with_documented_check_value() {
        assert_eq!(CRC16.checksum(b"123456789"), 0x29B1);
    }

    #[test]
    fn short_buffers_are_rejected_not_indexed() {
        for len in 0..MIN_FRAME_LEN {
            let buf = [0u8; MIN_FRAME_LEN];
            assert_eq!(Packet::new_checked(&buf[..len]), Err(WireError::Truncated(len)));
        }
    }

    #[test]
    fn check_orders_version_before_crc() {
        let mut buf = [VERSION, 0x7F, 0, 0];
        let mut packet = Packet::new_unchecked(&mut buf[..]);
        packet.fill_crc();
        assert_eq!(packet.check(), Ok(()));
        packet.set_version(9);
        assert_eq!(packet.check(), Err(WireError::BadVersion(9)));
        packet.set_version(VERSION);
        packet.set_kind(0x7E);
        assert!(matches!(packet.check(), Err(WireError::BadCrc { .. })));
    }
}
