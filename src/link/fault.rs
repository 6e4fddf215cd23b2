//! A seeded, byte-level fault injector for exercising decoders.
//!
//! It wraps a [`Write`] and treats every `write` call as one frame (what
//! [`FrameWriter`](super::FrameWriter) produces), so faults hit whole frames
//! the way a noisy UART or a flaky USB adapter does.

use crate::fault::{check_rates, InvalidRate};
use crate::rng::SplitMix64;
use std::io::{self, Write};

/// Probabilities per frame, each in [0, 1]; they are exclusive (at most one fault a frame), so
/// they must also sum to at most 1.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultConfig {
    pub drop: f64,
    pub corrupt: f64,
    pub truncate: f64,
    pub duplicate: f64,
}

impl FaultConfig {
    fn check(&self) -> Result<(), InvalidRate> {
        check_rates(&[
            ("drop", self.drop),
            ("corrupt", self.corrupt),
            ("truncate", self.truncate),
            ("duplicate", self.duplicate),
            (
                "drop + corrupt + truncate + duplicate",
                self.drop + self.corrupt + self.truncate + self.duplicate,
            ),
        ])
    }
}

/// What the injector did, to compare with what a decoder saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultStats {
    pub passed: u64,
    pub dropped: u64,
    pub corrupted: u64,
    pub truncated: u64,
    pub duplicated: u64,
}

#[derive(Debug)]
pub struct FaultInjector<W: Write> {
    inner: W,
    config: FaultConfig,
    rng: SplitMix64,
    stats: FaultStats,
}

impl<W: Write> FaultInjector<W> {
    /// The same seed and input always give the same faults; `InvalidRate` for a rate that is
    /// not a probability.
    pub fn new(inner: W, config: FaultConfig, seed: u64) -> Result<FaultInjector<W>, InvalidRate> {
        config.check()?;
        Ok(FaultInjector {
            inner,
            config,
            rng: SplitMix64::new(seed),
            stats: FaultStats::default(),
        })
    }

    pub fn stats(&self) -> FaultStats {
        self.stats
    }

    pub fn get_ref(&self) -> &W {
        &self.inner
    }

    pub fn get_mut(&mut self) -> &mut W {
        &mut self.inner
    }

    pub fn into_inner(self) -> W {
        self.inner
    }

    /// A random index below `len` (which must be non-zero).
    fn index(&mut self, len: usize) -> usize {
        (self.rng.next_u64() % len as u64) as usize
    }
}

impl<W: Write> Write for FaultInjector<W> {
    fn write(&mut self, frame: &[u8]) -> io::Result<usize> {
        if frame.is_empty() {
            return Ok(0);
        }
        let c = self.config;
        let roll = self.rng.uniform();
        let mut bound = c.drop;
        if roll < bound {
            self.stats.dropped += 1;
            return Ok(frame.len());
        }
        bound += c.corrupt;
        if roll < bound {
            self.stats.corrupted += 1;
            let mut copy = [0u8; 256];
            let len = frame.len().min(copy.len());
            copy[..len].copy_from_slice(&frame[..len]);
            let at = self.index(len);
            // A non-zero XOR so the byte really changes.
            copy[at] ^= (self.rng.next_u64() % 255) as u8 + 1;
            self.inner.write_all(&copy[..len])?;
            return Ok(len);
        }
        bound += c.truncate;
        if roll < bound {
            self.stats.truncated += 1;
            // Cut before the delimiter: the stump merges with the next frame.
            let keep = self.index(frame.len());
            self.inner.write_all(&frame[..keep])?;
            return Ok(frame.len());
        }
        bound += c.duplicate;
        if roll < bound {
            self.stats.duplicated += 1;
            self.inner.write_all(frame)?;
        } else {
            self.stats.passed += 1;
        }
        self.inner.write_all(frame)?;
        Ok(frame.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_faults_configured_passes_bytes_through() {
        let mut inj = FaultInjector::new(Vec::new(), FaultConfig::default(), 1).unwrap();
        inj.write_all(b"abc\0").unwrap();
        assert_eq!(inj.get_ref(), b"abc\0");
        assert_eq!(inj.stats().passed, 1);
    }

    #[test]
    fn each_fault_kind_does_what_it_says() {
        let frame = [1u8, 2, 3, 4, 0];
        let all = |config| FaultInjector::new(Vec::new(), config, 7).unwrap();
        let mut drop = all(FaultConfig {
            drop: 1.0,
            ..Default::default()
        });
        drop.write_all(&frame).unwrap();
        assert!(drop.get_ref().is_empty());

        let mut dup = all(FaultConfig {
            duplicate: 1.0,
            ..Default::default()
        });
        dup.write_all(&frame).unwrap();
        assert_eq!(dup.get_ref().as_slice(), [frame, frame].concat().as_slice());

        let mut cut = all(FaultConfig {
            truncate: 1.0,
            ..Default::default()
        });
        cut.write_all(&frame).unwrap();
        assert!(cut.get_ref().len() < frame.len());
        assert!(frame.starts_with(cut.get_ref()));

        let mut bad = all(FaultConfig {
            corrupt: 1.0,
            ..Default::default()
        });
        bad.write_all(&frame).unwrap();
        let diff = bad.get_ref().iter().zip(&frame).filter(|(a, b)| a != b).count();
        assert_eq!(diff, 1);
    }

    #[test]
    fn rates_that_are_not_exclusive_probabilities_are_refused() {
        let over = |config| FaultInjector::new(Vec::new(), config, 1).err().map(|e| e.name);
        let each = FaultConfig {
            drop: 0.6,
            corrupt: 0.6,
            ..Default::default()
        };
        assert_eq!(over(each), Some("drop + corrupt + truncate + duplicate"));
        let negative = FaultConfig {
            truncate: -0.1,
            ..Default::default()
        };
        assert_eq!(over(negative), Some("truncate"));
    }

    #[test]
    fn same_seed_same_faults() {
        let cfg = FaultConfig {
            drop: 0.25,
            corrupt: 0.25,
            truncate: 0.25,
            duplicate: 0.0,
        };
        let run = || {
            let mut inj = FaultInjector::new(Vec::new(), cfg, 42).unwrap();
            for i in 0..50u8 {
                inj.write_all(&[i + 1, 9, 9, 0]).unwrap();
            }
            inj.into_inner()
        };
        assert_eq!(run(), run());
    }
}
