//! Latest frame wins: a capture thread keeps reading the cameras into a fixed pool of three pairs
//! (one being filled, one ready, one held by the consumer), and the consumer always gets the newest
//! complete pair. A slow consumer never works through a queue of stale frames; the pairs it missed
//! are counted as overwritten. Nothing is allocated per frame: buffers only change hands.
//!
//! Dropping the helper stops the thread at once: it raises the [`Wake`] of the clock the source
//! waits on, so a slow paced source or a camera's reopen backoff does not hold up the exit.

use super::{CaptureError, FrameSource, Recovery, SourceHealth, StereoFrame};
use crate::clock::Wake;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Counts kept by the helper itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LatestStats {
    /// Pairs the capture thread completed.
    pub produced: u64,
    /// Pairs handed to the consumer.
    pub consumed: u64,
    /// Completed pairs replaced by a newer one before the consumer took them.
    pub overwritten: u64,
    /// Errors the capture thread skipped (corrupt, truncated, timeouts, disconnects).
    pub skipped_errors: u64,
}

struct Slot {
    frame: StereoFrame,
    fresh: bool,
    stats: LatestStats,
    health: SourceHealth,
    /// Why the capture thread stopped (end of stream or a fatal error), until the consumer takes it.
    finished: Option<CaptureError>,
    done: bool,
}

struct Shared {
    slot: Mutex<Slot>,
    ready: Condvar,
    stop: AtomicBool,
}

impl Shared {
    /// A panic elsewhere must not take capture down with it: the slot holds only plain data.
    fn lock(&self) -> MutexGuard<'_, Slot> {
        self.slot.lock().unwrap_or_else(|p| p.into_inner())
    }
}

pub struct LatestFrame {
    shared: Arc<Shared>,
    front: StereoFrame,
    dimensions: (u32, u32),
    /// How long [`FrameSource::next_pair`] waits before returning `Timeout`: also how often the
    /// loop gets to send a heartbeat and see a stop while no pair arrives.
    pub wait: Duration,
    wake: Wake,
    thread: Option<JoinHandle<()>>,
}

impl LatestFrame {
    /// Starts the capture thread over `source`. The source should not block for ever (v4l sources
    /// use a dequeue timeout), or dropping the helper waits for its next frame.
    pub fn spawn<S: FrameSource + Send + 'static>(source: S) -> std::io::Result<Self> {
        Self::spawn_waking(source, Wake::new())
    }

    /// Like [`LatestFrame::spawn`] for a source whose waits are on a
    /// [`crate::clock::WakeableClock`] of `wake`: dropping the helper raises it, so the thread
    /// stops without waiting out a frame period or a backoff.
    pub fn spawn_waking<S: FrameSource + Send + 'static>(mut source: S, wake: Wake) -> std::io::Result<Self> {
        let dimensions = source.dimensions();
        let (w, h) = dimensions;
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot {
                frame: StereoFrame::new(w, h),
                fresh: false,
                stats: LatestStats::default(),
                health: source.health(),
                finished: None,
                done: false,
            }),
            ready: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let producer = shared.clone();
        let thread = std::thread::Builder::new()
            .name("capture".into())
            .spawn(move || capture(&mut source, &producer))?;
        Ok(Self {
            shared,
            front: StereoFrame::new(w, h),
            dimensions,
            wait: Duration::from_millis(500),
            wake,
            thread: Some(thread),
        })
    }

    /// The newest pair not seen yet, waiting up to `timeout` for one. After the source ends, its last
    /// error (`EndOfStream` or a fatal one) is returned once, then `EndOfStream`.
    pub fn next(&mut self, timeout: Duration) -> Result<&StereoFrame, CaptureError> {
        // `Duration::MAX` means no deadline rather than an overflow
        let deadline = Instant::now().checked_add(timeout);
        let mut slot = self.shared.lock();
        loop {
            if slot.fresh {
                std::mem::swap(&mut self.front, &mut slot.frame);
                slot.fresh = false;
                slot.stats.consumed += 1;
                return Ok(&self.front);
            }
            if slot.done {
                return Err(slot.finished.take().unwrap_or(CaptureError::EndOfStream));
            }
            let left = deadline.map_or(Duration::MAX, |d| d.saturating_duration_since(Instant::now()));
            if left.is_zero() {
                return Err(CaptureError::Timeout { after: timeout });
            }
            slot = self
                .shared
                .ready
                .wait_timeout(slot, left)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }

    pub fn stats(&self) -> LatestStats {
        self.shared.lock().stats
    }
}

fn capture<S: FrameSource>(source: &mut S, shared: &Shared) {
    let (w, h) = source.dimensions();
    let mut back = StereoFrame::new(w, h);
    while !shared.stop.load(Ordering::Relaxed) {
        let result = source.next_pair(&mut back);
        let mut slot = shared.lock();
        slot.health = source.health();
        match result {
            Ok(()) => {
                std::mem::swap(&mut back, &mut slot.frame);
                if slot.fresh {
                    slot.stats.overwritten += 1;
                }
                slot.fresh = true;
                slot.stats.produced += 1;
            }
            Err(e) => match e.recovery() {
                Recovery::Skip | Recovery::Reconnect => {
                    slot.stats.skipped_errors += 1;
                    continue;
                }
                Recovery::End | Recovery::Fatal => {
                    slot.finished = Some(e);
                    slot.done = true;
                    shared.ready.notify_all();
                    return;
                }
            },
        }
        drop(slot);
        shared.ready.notify_one();
    }
    shared.lock().done = true;
    shared.ready.notify_all();
}

impl FrameSource for LatestFrame {
    /// Hands over the newest pair by swapping buffers with `out` (copying only if `out` is smaller
    /// than the pool's buffers).
    fn next_pair(&mut self, out: &mut StereoFrame) -> Result<(), CaptureError> {
        let wait = self.wait;
        self.next(wait)?;
        if out.capacity_pixels() >= self.front.capacity_pixels() {
            std::mem::swap(out, &mut self.front);
            Ok(())
        } else {
            out.copy_from(&self.front)
        }
    }

    fn health(&self) -> SourceHealth {
        let slot = self.shared.lock();
        let mut h = slot.health;
        h.delivered = slot.stats.consumed;
        h.dropped += slot.stats.overwritten;
        h.connected &= !slot.done;
        h
    }

    fn dimensions(&self) -> (u32, u32) {
        self.dimensions
    }

    fn pair_ready(&self) -> bool {
        let slot = self.shared.lock();
        slot.fresh || slot.done
    }
}

impl Drop for LatestFrame {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.wake.raise();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::memory::MemorySource;
    use crate::clock::{Clock, WakeableClock};

    /// A camera at a fixed rate: sleeps one period per pair.
    struct Paced(MemorySource, Duration);

    impl FrameSource for Paced {
        fn next_pair(&mut self, out: &mut StereoFrame) -> Result<(), CaptureError> {
            std::thread::sleep(self.1);
            self.0.next_pair(out)
        }
        fn health(&self) -> SourceHealth {
            self.0.health()
        }
        fn dimensions(&self) -> (u32, u32) {
            self.0.dimensions()
        }
    }

    #[test]
    fn a_slow_consumer_gets_the_newest_pair_and_the_rest_are_counted() {
        let src = Paced(
            MemorySource::new(vec![StereoFrame::new(4, 4)], 500.0),
            Duration::from_millis(2),
        );
        let mut latest = LatestFrame::spawn(src).unwrap();
        let mut last = None;
        for _ in 0..10 {
            std::thread::sleep(Duration::from_millis(15));
            let seq = latest.next(Duration::from_secs(1)).unwrap().sequence;
            assert!(
                last.is_none_or(|l| seq > l + 1),
                "skipped stale frames: {last:?} then {seq}"
            );
            last = Some(seq);
        }
        drop(latest.next(Duration::from_secs(1)));
        let s = latest.stats();
        assert!(s.overwritten > 0);
        assert!(s.produced >= s.consumed + s.overwritten && s.produced <= s.consumed + s.overwritten + 1);
    }

    #[test]
    fn the_end_of_the_source_reaches_the_consumer_after_its_last_pair() {
        let src = MemorySource::new(vec![StereoFrame::new(4, 4)], 30.0).with_limit(1);
        let mut latest = LatestFrame::spawn(src).unwrap();
        let mut out = StereoFrame::for_source(&latest);
        latest.next_pair(&mut out).unwrap();
        assert_eq!(out.sequence, 0);
        assert!(matches!(
            latest.next_pair(&mut out),
            Err(CaptureError::EndOfStream)
        ));
        assert!(matches!(
            latest.next_pair(&mut out),
            Err(CaptureError::EndOfStream)
        ));
        assert!(!latest.health().connected);
    }

    /// A camera at 0.1 Hz: the first pair at once, every further one 10 s later, waiting on `clock`.
    struct Slow {
        inner: MemorySource,
        clock: WakeableClock,
        next_us: Option<u64>,
    }

    impl FrameSource for Slow {
        fn next_pair(&mut self, out: &mut StereoFrame) -> Result<(), CaptureError> {
            let now = self.clock.now_us();
            self.clock.sleep_until_us(*self.next_us.get_or_insert(now));
            self.next_us = Some(now + 10_000_000);
            self.inner.next_pair(out)
        }
        fn health(&self) -> SourceHealth {
            self.inner.health()
        }
        fn dimensions(&self) -> (u32, u32) {
            self.inner.dimensions()
        }
    }

    /// A [`Slow`] camera behind its capture thread, the thread's waits wakeable by the drop.
    fn slow_camera() -> LatestFrame {
        let wake = Wake::new();
        let src = Slow {
            inner: MemorySource::new(vec![StereoFrame::new(4, 4)], 0.1),
            clock: WakeableClock::new(wake.clone()),
            next_us: None,
        };
        LatestFrame::spawn_waking(src, wake).unwrap()
    }

    /// Issue #14: the drop joined a thread asleep until the next frame, so `run` over a slow paced
    /// replay printed its final line and then did not exit.
    #[test]
    fn dropping_interrupts_a_slow_sources_wait() {
        let mut latest = slow_camera();
        latest.next(Duration::from_secs(5)).unwrap();
        // the thread is now asleep until the second pair, 10 s away
        std::thread::sleep(Duration::from_millis(20));
        let start = Instant::now();
        drop(latest);
        let took = start.elapsed();
        assert!(took < Duration::from_millis(200), "the stop took {took:?}");
    }

    #[test]
    fn a_pair_is_ready_from_its_arrival_until_it_is_taken() {
        let mut latest = slow_camera();
        let arrived = Instant::now();
        while !latest.pair_ready() {
            assert!(
                arrived.elapsed() < Duration::from_secs(5),
                "the first pair never showed"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        let mut out = StereoFrame::for_source(&latest);
        latest.next_pair(&mut out).unwrap();
        // the next pair is 10 s away
        assert!(!latest.pair_ready());
    }

    #[test]
    fn no_new_pair_is_a_timeout() {
        let src = Paced(
            MemorySource::new(vec![StereoFrame::new(4, 4)], 1.0),
            Duration::from_millis(300),
        );
        let mut latest = LatestFrame::spawn(src).unwrap();
        let e = latest.next(Duration::from_millis(20)).unwrap_err();
        assert!(matches!(e, CaptureError::Timeout { .. }));
        assert!(latest.next(Duration::from_secs(2)).is_ok());
    }
}
