//! A source over frames held in memory: for tests and benchmarks of everything downstream of capture,
//! with no decoding and no allocation per frame.

use super::{CaptureError, FrameSource, SourceHealth, StereoFrame};
use crate::clock::monotonic_us;

/// Cycles through its frames for ever (or `limit` pairs), copying each into the caller's buffers.
/// Timestamps advance by the nominal period from a start time; nothing sleeps. To the loop it is
/// a camera faster than the loop: live, and a pair always waiting.
pub struct MemorySource {
    frames: Vec<StereoFrame>,
    period_us: u64,
    start_us: u64,
    limit: Option<u64>,
    health: SourceHealth,
}

impl MemorySource {
    /// Timestamps start now on the monotonic clock.
    pub fn new(frames: Vec<StereoFrame>, fps: f64) -> Self {
        Self::starting_at(frames, fps, monotonic_us())
    }

    pub fn starting_at(frames: Vec<StereoFrame>, fps: f64, start_us: u64) -> Self {
        Self {
            frames,
            period_us: if fps > 0.0 { (1e6 / fps) as u64 } else { 0 },
            start_us,
            limit: None,
            health: SourceHealth {
                connected: true,
                ..SourceHealth::default()
            },
        }
    }

    /// Ends the stream after `pairs` pairs.
    pub fn with_limit(mut self, pairs: u64) -> Self {
        self.limit = Some(pairs);
        self
    }
}

impl FrameSource for MemorySource {
    fn next_pair(&mut self, out: &mut StereoFrame) -> Result<(), CaptureError> {
        let n = self.health.delivered;
        if self.frames.is_empty() || self.limit.is_some_and(|l| n >= l) {
            self.health.connected = false;
            return Err(CaptureError::EndOfStream);
        }
        let index = (n % self.frames.len() as u64) as usize;
        let src = &self.frames[index];
        out.copy_from(src)?;
        out.timestamp_us = self.start_us + n * self.period_us;
        out.sequence = n;
        out.frame_index = index as u64;
        self.health.delivered += 1;
        Ok(())
    }

    fn health(&self) -> SourceHealth {
        self.health
    }

    fn dimensions(&self) -> (u32, u32) {
        self.frames
            .first()
            .map_or((0, 0), |f| (f.left.width(), f.left.height()))
    }

    fn pair_ready(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycles_with_nominal_timestamps_and_ends_at_the_limit() {
        let mut frames = vec![StereoFrame::new(2, 1), StereoFrame::new(2, 1)];
        frames[1].left.put_pixel(0, 0, [9, 9, 9]);
        let mut src = MemorySource::starting_at(frames, 50.0, 1_000).with_limit(3);
        let mut out = StereoFrame::for_source(&src);
        let mut seen = Vec::new();
        while src.next_pair(&mut out).is_ok() {
            seen.push((
                out.sequence,
                out.frame_index,
                out.timestamp_us,
                out.left.pixel(0, 0)[0],
            ));
        }
        assert_eq!(seen, [(0, 0, 1_000, 0), (1, 1, 21_000, 9), (2, 0, 41_000, 0)]);
        assert!(matches!(src.next_pair(&mut out), Err(CaptureError::EndOfStream)));
        assert!(!src.health().connected);
    }
}
