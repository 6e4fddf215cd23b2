//! A fault injector in the spirit of smoltcp's `phy::FaultInjector`: wraps any source and makes it
//! misbehave the way cameras do — lost, late, repeated, damaged and truncated frames, unplugging —
//! at configured rates and reproducibly from a seed, so the loop's handling of each is tested.

use super::{CaptureError, Eye, FrameSource, SourceHealth, StereoFrame};
use crate::clock::{Clock, MonotonicClock};
use crate::fault::{check_rates, InvalidRate};
use crate::rng::SplitMix64;
use std::path::PathBuf;

/// Probabilities, each in [0, 1], are per delivered pair (drop: per pair read from the inner
/// source); they are drawn independently.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultConfig {
    pub drop: f64,
    pub delay: f64,
    pub delay_us: u64,
    pub delay_mode: DelayMode,
    pub duplicate: f64,
    pub corrupt: f64,
    /// Bytes changed in a corrupted pair.
    pub corrupt_bytes: usize,
    pub truncate: f64,
    pub disconnect: f64,
    /// Calls that return `Disconnected` once a disconnect starts.
    pub disconnect_calls: u32,
}

impl Default for FaultConfig {
    /// No faults; set the rates wanted.
    fn default() -> Self {
        Self {
            drop: 0.0,
            delay: 0.0,
            delay_us: 50_000,
            delay_mode: DelayMode::Sleep,
            duplicate: 0.0,
            corrupt: 0.0,
            corrupt_bytes: 16,
            truncate: 0.0,
            disconnect: 0.0,
            disconnect_calls: 3,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DelayMode {
    /// Deliver late: sleep `delay_us` on the injector's clock (a busy USB bus).
    Sleep,
    /// Claim a later capture time: add `delay_us` to the timestamp (a jittery driver clock).
    Timestamp,
}

/// What was injected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultStats {
    pub dropped: u64,
    pub delayed: u64,
    pub duplicated: u64,
    pub corrupted: u64,
    pub truncated: u64,
    /// Disconnects started.
    pub disconnects: u64,
    /// Calls answered with `Disconnected`.
    pub disconnected_calls: u64,
}

pub struct FaultInjector<S, C: Clock = MonotonicClock> {
    inner: S,
    config: FaultConfig,
    rng: SplitMix64,
    clock: C,
    stats: FaultStats,
    down_for: u32,
    /// Copy of the last pair, kept only when a duplicate is due.
    repeat: StereoFrame,
    repeat_due: bool,
}

impl FaultConfig {
    fn check(&self) -> Result<(), InvalidRate> {
        check_rates(&[
            ("drop", self.drop),
            ("delay", self.delay),
            ("duplicate", self.duplicate),
            ("corrupt", self.corrupt),
            ("truncate", self.truncate),
            ("disconnect", self.disconnect),
        ])
    }
}

impl<S: FrameSource> FaultInjector<S> {
    /// The same seed and source always give the same faults; `InvalidRate` for a rate that is not
    /// a probability.
    pub fn new(inner: S, config: FaultConfig, seed: u64) -> Result<Self, InvalidRate> {
        Self::with_clock(inner, config, seed, MonotonicClock)
    }
}

impl<S: FrameSource, C: Clock> FaultInjector<S, C> {
    pub fn with_clock(inner: S, config: FaultConfig, seed: u64, clock: C) -> Result<Self, InvalidRate> {
        config.check()?;
        // the duplicate buffer is sized now so duplicating never allocates mid-stream
        let repeat = if config.duplicate > 0.0 {
            StereoFrame::for_source(&inner)
        } else {
            StereoFrame::new(0, 0)
        };
        Ok(Self {
            inner,
            config,
            rng: SplitMix64::new(seed),
            clock,
            stats: FaultStats::default(),
            down_for: 0,
            repeat,
            repeat_due: false,
        })
    }

    pub fn stats(&self) -> FaultStats {
        self.stats
    }

    pub fn get_ref(&self) -> &S {
        &self.inner
    }

    pub fn get_mut(&mut self) -> &mut S {
        &mut self.inner
    }

    pub fn into_inner(self) -> S {
        self.inner
    }

    fn disconnected() -> CaptureError {
        CaptureError::Disconnected {
            path: PathBuf::from("fault-injector"),
            source: std::io::Error::new(std::io::ErrorKind::NotConnected, "injected disconnect"),
        }
    }

    fn corrupt(&mut self, out: &mut StereoFrame) {
        for _ in 0..self.config.corrupt_bytes {
            let image = if self.rng.chance(0.5) {
                &mut out.left
            } else {
                &mut out.right
            };
            let data = image.as_raw_mut();
            if data.is_empty() {
                continue;
            }
            let i = self.rng.below(data.len());
            // a non-zero mask always changes the byte
            data[i] ^= (self.rng.below(255) + 1) as u8;
        }
    }
}

impl<S: FrameSource, C: Clock> FrameSource for FaultInjector<S, C> {
    fn next_pair(&mut self, out: &mut StereoFrame) -> Result<(), CaptureError> {
        if self.down_for > 0 {
            self.down_for -= 1;
            self.stats.disconnected_calls += 1;
            return Err(Self::disconnected());
        }
        if self.repeat_due {
            self.repeat_due = false;
            if out.copy_from(&self.repeat).is_ok() {
                self.stats.duplicated += 1;
                return Ok(());
            }
        }
        loop {
            // every pair draws the same rolls in the same order, so a seed fixes the fault pattern
            let c = self.config;
            let disconnect = self.rng.chance(c.disconnect);
            let drop = self.rng.chance(c.drop);
            let truncate = self.rng.chance(c.truncate);
            let corrupt = self.rng.chance(c.corrupt);
            let delay = self.rng.chance(c.delay);
            let duplicate = self.rng.chance(c.duplicate);
            if disconnect {
                self.stats.disconnects += 1;
                self.stats.disconnected_calls += 1;
                self.down_for = c.disconnect_calls.saturating_sub(1);
                return Err(Self::disconnected());
            }
            self.inner.next_pair(out)?;
            if drop {
                self.stats.dropped += 1;
                continue;
            }
            if truncate {
                self.stats.truncated += 1;
                let eye = if self.rng.chance(0.5) {
                    Eye::Left
                } else {
                    Eye::Right
                };
                let bytes = self.rng.below(out.left.as_raw().len() / 10 + 1);
                return Err(CaptureError::Truncated { eye, bytes });
            }
            if corrupt {
                self.stats.corrupted += 1;
                self.corrupt(out);
            }
            if delay {
                self.stats.delayed += 1;
                match c.delay_mode {
                    DelayMode::Sleep => self.clock.sleep_until_us(self.clock.now_us() + c.delay_us),
                    DelayMode::Timestamp => out.timestamp_us += c.delay_us,
                }
            }
            if duplicate && self.repeat.copy_from(out).is_ok() {
                self.repeat_due = true;
            }
            return Ok(());
        }
    }

    fn health(&self) -> SourceHealth {
        let mut h = self.inner.health();
        h.dropped += self.stats.dropped;
        h.truncated += self.stats.truncated;
        h.disconnects += self.stats.disconnected_calls;
        h.connected &= self.down_for == 0;
        h
    }

    fn dimensions(&self) -> (u32, u32) {
        self.inner.dimensions()
    }

    fn is_live(&self) -> bool {
        self.inner.is_live()
    }

    fn never_waits(&self) -> bool {
        self.inner.never_waits()
    }

    fn pair_ready(&self) -> bool {
        self.inner.pair_ready()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::memory::MemorySource;
    use crate::clock::ManualClock;

    fn source() -> MemorySource {
        let mut frames = Vec::new();
        for i in 0..4u8 {
            let mut f = StereoFrame::new(8, 6);
            f.left.as_raw_mut().fill(i);
            f.right.as_raw_mut().fill(100 + i);
            frames.push(f);
        }
        MemorySource::starting_at(frames, 30.0, 1_000_000)
    }

    /// One line per call: what came out.
    fn trace(config: FaultConfig, seed: u64, calls: usize) -> Vec<String> {
        let mut src = FaultInjector::with_clock(source(), config, seed, ManualClock::new(0)).unwrap();
        let mut out = StereoFrame::for_source(&src);
        (0..calls)
            .map(|_| match src.next_pair(&mut out) {
                Ok(()) => format!(
                    "{} {} {}",
                    out.sequence,
                    out.timestamp_us,
                    out.left.as_raw().iter().map(|&b| b as u64).sum::<u64>()
                ),
                Err(e) => e.to_string(),
            })
            .collect()
    }

    fn everything() -> FaultConfig {
        FaultConfig {
            drop: 0.1,
            delay: 0.1,
            delay_mode: DelayMode::Timestamp,
            duplicate: 0.1,
            corrupt: 0.1,
            truncate: 0.1,
            disconnect: 0.05,
            ..FaultConfig::default()
        }
    }

    #[test]
    fn a_seed_fixes_the_faults() {
        let a = trace(everything(), 42, 500);
        assert_eq!(a, trace(everything(), 42, 500));
        assert_ne!(a, trace(everything(), 43, 500));
    }

    #[test]
    fn no_faults_is_transparent() {
        let plain: Vec<String> = {
            let mut src = source();
            let mut out = StereoFrame::for_source(&src);
            (0..50)
                .map(|_| {
                    src.next_pair(&mut out).unwrap();
                    format!(
                        "{} {} {}",
                        out.sequence,
                        out.timestamp_us,
                        out.left.as_raw().iter().map(|&b| b as u64).sum::<u64>()
                    )
                })
                .collect()
        };
        assert_eq!(trace(FaultConfig::default(), 1, 50), plain);
    }

    /// Within 4 standard deviations of `p`·`n`.
    fn assert_rate(count: u64, n: u64, p: f64, what: &str) {
        let (mean, sd) = (p * n as f64, (n as f64 * p * (1.0 - p)).sqrt());
        assert!(
            (count as f64 - mean).abs() <= 4.0 * sd,
            "{what}: {count} of {n}, expected {mean:.0} ± {sd:.0}"
        );
    }

    #[test]
    fn each_fault_occurs_at_its_rate() {
        let n = 20_000;
        for (name, config) in [
            (
                "drop",
                FaultConfig {
                    drop: 0.2,
                    ..FaultConfig::default()
                },
            ),
            (
                "delay",
                FaultConfig {
                    delay: 0.15,
                    ..FaultConfig::default()
                },
            ),
            (
                "duplicate",
                FaultConfig {
                    duplicate: 0.1,
                    ..FaultConfig::default()
                },
            ),
            (
                "corrupt",
                FaultConfig {
                    corrupt: 0.05,
                    ..FaultConfig::default()
                },
            ),
            (
                "truncate",
                FaultConfig {
                    truncate: 0.1,
                    ..FaultConfig::default()
                },
            ),
            (
                "disconnect",
                FaultConfig {
                    disconnect: 0.02,
                    disconnect_calls: 4,
                    ..FaultConfig::default()
                },
            ),
        ] {
            let clock = ManualClock::new(0);
            let mut src = FaultInjector::with_clock(source(), config, 7, clock.clone()).unwrap();
            let mut out = StereoFrame::for_source(&src);
            let mut errors = 0u64;
            for _ in 0..n {
                if src.next_pair(&mut out).is_err() {
                    errors += 1;
                }
            }
            let s = src.stats();
            let inner = src.get_ref().health().delivered;
            match name {
                "drop" => {
                    assert_rate(s.dropped, inner, 0.2, name);
                    assert_eq!(inner - s.dropped, n);
                }
                "delay" => {
                    assert_rate(s.delayed, n, 0.15, name);
                    assert_eq!(clock.now_us(), s.delayed * 50_000, "each delay sleeps delay_us");
                }
                // a duplicate replaces a read, so it is counted per read of the inner source
                "duplicate" => {
                    assert_rate(s.duplicated, inner, 0.1, name);
                    assert_eq!(inner + s.duplicated, n);
                }
                "corrupt" => assert_rate(s.corrupted, n, 0.05, name),
                "truncate" => {
                    assert_rate(s.truncated, n, 0.1, name);
                    assert_eq!(errors, s.truncated);
                }
                "disconnect" => {
                    assert_eq!(s.disconnected_calls, errors);
                    assert_eq!(errors, s.disconnects * 4);
                    // disconnects are rolled only on calls that are not already disconnected
                    assert_rate(s.disconnects, n - 3 * s.disconnects, 0.02, name);
                }
                _ => unreachable!(),
            }
        }
    }

    #[test]
    fn faults_look_like_what_they_model() {
        let mut out = StereoFrame::new(8, 6);
        let config = |f: fn(&mut FaultConfig)| {
            let mut c = FaultConfig::default();
            f(&mut c);
            c
        };
        // duplicate: the same pair, sequence and time, twice
        let mut src = FaultInjector::new(source(), config(|c| c.duplicate = 1.0), 1).unwrap();
        src.next_pair(&mut out).unwrap();
        let first = out.clone();
        src.next_pair(&mut out).unwrap();
        assert_eq!(out, first);
        src.next_pair(&mut out).unwrap();
        assert_eq!(out.sequence, 1);
        // corrupt: pixels change, metadata does not
        let mut src = FaultInjector::new(source(), config(|c| c.corrupt = 1.0), 1).unwrap();
        src.next_pair(&mut out).unwrap();
        let mut clean = StereoFrame::new(8, 6);
        source().next_pair(&mut clean).unwrap();
        assert_ne!((&out.left, &out.right), (&clean.left, &clean.right));
        assert_eq!(
            (out.sequence, out.timestamp_us),
            (clean.sequence, clean.timestamp_us)
        );
        // timestamp delay: capture time moves, nothing sleeps
        let clock = ManualClock::new(0);
        let cfg = config(|c| {
            c.delay = 1.0;
            c.delay_mode = DelayMode::Timestamp;
        });
        let mut src = FaultInjector::with_clock(source(), cfg, 1, clock.clone()).unwrap();
        src.next_pair(&mut out).unwrap();
        assert_eq!(
            (out.timestamp_us, clock.now_us()),
            (clean.timestamp_us + 50_000, 0)
        );
        // disconnect: k calls of Disconnected, then frames again, reported in health
        let mut src = FaultInjector::new(source(), config(|c| c.disconnect_calls = 3), 1).unwrap();
        src.config.disconnect = 1.0;
        for _ in 0..3 {
            let e = src.next_pair(&mut out).unwrap_err();
            assert_eq!(e.recovery(), crate::capture::Recovery::Reconnect);
        }
        src.config.disconnect = 0.0;
        src.next_pair(&mut out).unwrap();
        assert_eq!(src.health().disconnects, 3);
        assert!(src.health().connected);
        // truncate: an error the loop skips
        let mut src = FaultInjector::new(source(), config(|c| c.truncate = 1.0), 1).unwrap();
        let e = src.next_pair(&mut out).unwrap_err();
        assert!(matches!(e, CaptureError::Truncated { .. }));
        assert_eq!(e.recovery(), crate::capture::Recovery::Skip);
    }
}
