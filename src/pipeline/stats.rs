//! Latency percentiles over a fixed window of recent frames: no allocation, O(n) per query.

use heapless::HistoryBuf;

/// Frames kept for percentiles (about 2 minutes at 30 Hz).
pub const WINDOW: usize = 4096;

#[derive(Clone)]
pub struct LatencyWindow {
    samples: HistoryBuf<u32, WINDOW>,
    /// Where a quantile query reorders a copy of the samples.
    scratch: [u32; WINDOW],
}

impl Default for LatencyWindow {
    fn default() -> Self {
        Self {
            samples: HistoryBuf::new(),
            scratch: [0; WINDOW],
        }
    }
}

impl LatencyWindow {
    pub fn push(&mut self, micros: u32) {
        self.samples.write(micros);
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The q-quantile (0..1) by nearest rank, or 0 when empty.
    pub fn quantile(&mut self, q: f64) -> u32 {
        let n = self.samples.len();
        if n == 0 {
            return 0;
        }
        self.scratch[..n].copy_from_slice(self.samples.as_slice());
        let rank = ((q.clamp(0.0, 1.0) * n as f64).ceil() as usize).clamp(1, n) - 1;
        *self.scratch[..n].select_nth_unstable(rank).1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_by_nearest_rank_over_the_window() {
        let mut w = LatencyWindow::default();
        assert_eq!(w.quantile(0.5), 0);
        for v in 1..=100 {
            w.push(v);
        }
        assert_eq!(w.quantile(0.5), 50);
        assert_eq!(w.quantile(0.99), 99);
        assert_eq!(w.quantile(1.0), 100);
        for _ in 0..WINDOW {
            w.push(7);
        }
        assert_eq!((w.quantile(0.01), w.quantile(1.0), w.len()), (7, 7, WINDOW));
    }
}
