//! COBS framing: one message per 0x00-terminated frame, and a streaming
//! decoder that survives arbitrary chunking, garbage and corruption.

use super::message::{Message, MAX_PAYLOAD_LEN};
use super::wire::{Packet, Result, WireError};

/// The longest encoded frame, trailing 0x00 included.
pub const MAX_FRAME_LEN: usize = cobs::max_encoding_length(MAX_PAYLOAD_LEN) + 1;

/// Encodes `msg` as one COBS frame with its trailing 0x00 into `out`; returns the
/// frame length. Uses only the stack.
pub fn encode_frame(msg: &Message, out: &mut [u8]) -> Result<usize> {
    let mut raw = [0u8; MAX_PAYLOAD_LEN];
    let raw = &mut raw[..msg.buffer_len()];
    msg.emit(&mut Packet::new_unchecked(&mut *raw));
    // Check up front: the cobs crate's finalize can report a length past the
    // end of a too-small buffer instead of failing.
    let stuffed = cobs::max_encoding_length(raw.len());
    if out.len() <= stuffed {
        return Err(WireError::BufferTooSmall);
    }
    let len = cobs::try_encode(raw, out).map_err(|_| WireError::BufferTooSmall)?;
    out[len] = 0;
    Ok(len + 1)
}

/// Space-separated upper-case hex, the form used in logs and in the
/// protocol document's examples.
#[derive(Debug, Clone, Copy)]
pub struct Hex<'a>(pub &'a [u8]);

impl core::fmt::Display for Hex<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        for (i, byte) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(" ")?;
            }
            write!(f, "{byte:02X}")?;
        }
        Ok(())
    }
}

/// Streaming frame decoder with a fixed buffer of [`MAX_PAYLOAD_LEN`] bytes.
///
/// Every byte sequence ending in 0x00 yields at most one item; a bad frame costs
/// exactly that frame, and decoding resumes after its 0x00. Empty frames
/// (repeated 0x00) are skipped silently, so senders may use a lone 0x00 to
/// flush a receiver's half-read frame.
#[derive(Debug, Default)]
pub struct FrameDecoder {
    cobs: cobs::DecoderState,
    buf: heapless::Vec<u8, MAX_PAYLOAD_LEN>,
    /// Set after an overlong frame until its 0x00 arrives.
    discarding: bool,
}

impl FrameDecoder {
    pub fn new() -> FrameDecoder {
        FrameDecoder::default()
    }

    /// Feeds one byte; returns an item when the byte completes a frame.
    pub fn feed(&mut self, byte: u8) -> Option<Result<Message>> {
        use cobs::DecodeResult;

        if self.discarding {
            if byte == 0 {
                self.discarding = false;
            }
            return None;
        }
        match self.cobs.feed(byte) {
            Ok(DecodeResult::NoData) => None,
            Ok(DecodeResult::DataStart) => {
                self.buf.clear();
                None
            }
            Ok(DecodeResult::DataContinue(value)) => {
                if self.buf.push(value).is_err() {
                    self.cobs = cobs::DecoderState::default();
                    self.discarding = true;
                    return Some(Err(WireError::Overlong));
                }
                None
            }
            Ok(DecodeResult::DataComplete) => Some(Message::parse(&Packet::new_unchecked(&self.buf[..]))),
            // The crate only fails on a 0x00 inside a COBS block, so this byte
            // already ends the frame and its state machine is back to idle.
            Err(_) => Some(Err(WireError::Cobs)),
        }
    }

    /// Feeds a chunk of any size; the iterator yields one item per completed frame.
    /// Bytes after the last 0x00 stay buffered for the next chunk.
    pub fn decode<'a>(&'a mut self, chunk: &'a [u8]) -> Frames<'a> {
        Frames {
            decoder: self,
            bytes: chunk.iter(),
        }
    }
}

/// Iterator returned by [`FrameDecoder::decode`].
#[derive(Debug)]
pub struct Frames<'a> {
    decoder: &'a mut FrameDecoder,
    bytes: core::slice::Iter<'a, u8>,
}

impl Iterator for Frames<'_> {
    type Item = Result<Message>;

    fn next(&mut self) -> Option<Self::Item> {
        self.bytes.find_map(|&byte| self.decoder.feed(byte))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::{Cell, GazeFlags, GazeRepr};

    fn sample() -> Message {
        Message::Gaze(GazeRepr {
            seq: 7,
            timestamp_us: 1_000,
            cell: Cell::new(3).unwrap(),
            hit: None,
            confidence: 9,
            flags: GazeFlags::FIXATION,
        })
    }

    #[test]
    fn frame_ends_in_its_only_zero() {
        let mut out = [0xAA; MAX_FRAME_LEN];
        let n = encode_frame(&sample(), &mut out).unwrap();
        assert_eq!(out[n - 1], 0);
        assert!(!out[..n - 1].contains(&0));
    }

    #[test]
    fn small_output_buffers_fail_cleanly() {
        let msg = sample();
        let mut out = [0u8; MAX_FRAME_LEN];
        let need = encode_frame(&msg, &mut out).unwrap();
        for len in 0..need {
            assert_eq!(
                encode_frame(&msg, &mut out[..len]),
                Err(WireError::BufferTooSmall)
            );
        }
    }

    #[test]
    fn overlong_frame_is_reported_once_and_next_frame_decodes() {
        let mut stream = [0x01u8; 100].to_vec();
        stream.push(0);
        let mut out = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(&sample(), &mut out).unwrap();
        stream.extend_from_slice(&out[..n]);
        let mut decoder = FrameDecoder::new();
        let items: Vec<_> = decoder.decode(&stream).collect();
        assert_eq!(items, vec![Err(WireError::Overlong), Ok(sample())]);
    }

    #[test]
    fn zero_inside_a_block_is_a_cobs_error_and_resyncs() {
        let mut out = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(&sample(), &mut out).unwrap();
        let mut stream = vec![0x05, 0x11, 0x00];
        stream.extend_from_slice(&out[..n]);
        let mut decoder = FrameDecoder::new();
        let items: Vec<_> = decoder.decode(&stream).collect();
        assert_eq!(items, vec![Err(WireError::Cobs), Ok(sample())]);
    }

    #[test]
    fn byte_at_a_time_equals_whole_chunk() {
        let mut out = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(&sample(), &mut out).unwrap();
        let mut decoder = FrameDecoder::new();
        let items: Vec<_> = out[..n].iter().filter_map(|&b| decoder.feed(b)).collect();
        assert_eq!(items, vec![Ok(sample())]);
    }
}
