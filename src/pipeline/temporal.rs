//! The temporal layer: smoothing of the hit point, fixations on a cell, and a confidence score.

use heapless::HistoryBuf;
use nalgebra::Point2;

/// One-Euro filter (Casiez et al. 2012) on a 2D point: little lag when the gaze moves fast,
/// strong smoothing when it rests.
#[derive(Debug, Clone, Copy)]
pub struct OneEuro2 {
    min_cutoff_hz: f64,
    beta: f64,
    derivative_cutoff_hz: f64,
    state: Option<(Point2<f64>, nalgebra::Vector2<f64>, u64)>,
}

fn smoothing_factor(cutoff_hz: f64, dt_s: f64) -> f64 {
    let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
    1.0 / (1.0 + tau / dt_s)
}

impl OneEuro2 {
    pub fn new(min_cutoff_hz: f64, beta: f64) -> Self {
        Self {
            min_cutoff_hz,
            beta,
            derivative_cutoff_hz: 1.0,
            state: None,
        }
    }

    pub fn reset(&mut self) {
        self.state = None;
    }

    /// Filters a sample taken at `t_us`; returns the smoothed point and its speed (mm/s).
    pub fn filter(&mut self, x: Point2<f64>, t_us: u64) -> (Point2<f64>, f64) {
        let Some((prev, prev_dx, prev_t)) = self.state else {
            self.state = Some((x, nalgebra::Vector2::zeros(), t_us));
            return (x, 0.0);
        };
        let dt = (t_us.saturating_sub(prev_t) as f64 * 1e-6).max(1e-4);
        let dx = (x - prev) / dt;
        let a_d = smoothing_factor(self.derivative_cutoff_hz, dt);
        let dx_hat = prev_dx + (dx - prev_dx) * a_d;
        let cutoff = self.min_cutoff_hz + self.beta * dx_hat.norm();
        let a = smoothing_factor(cutoff, dt);
        let y = prev + (x - prev) * a;
        self.state = Some((y, dx_hat, t_us));
        (y, dx_hat.norm())
    }
}

/// Most samples a windowed median keeps.
pub const MAX_MEDIAN_WINDOW: usize = 15;

/// Component-wise median of the last `window` hit points: robust to single wild frames (a blink,
/// a mesh glitch), at the price of a lag of half the window.
#[derive(Debug, Clone)]
pub struct WindowedMedian2 {
    window: usize,
    /// Holds the most recent `MAX_MEDIAN_WINDOW`; the median reads the newest `window` of them.
    samples: HistoryBuf<Point2<f64>, MAX_MEDIAN_WINDOW>,
    last: Option<(Point2<f64>, u64)>,
}

impl WindowedMedian2 {
    pub fn new(window: usize) -> Self {
        let window = window.clamp(1, MAX_MEDIAN_WINDOW);
        Self {
            window,
            samples: HistoryBuf::new(),
            last: None,
        }
    }

    pub fn reset(&mut self) {
        self.samples.clear();
        self.last = None;
    }

    /// Filters a sample taken at `t_us`; returns the median point and its speed (mm/s).
    pub fn filter(&mut self, x: Point2<f64>, t_us: u64) -> (Point2<f64>, f64) {
        self.samples.write(x);
        let mut xs = [0.0; MAX_MEDIAN_WINDOW];
        let mut ys = [0.0; MAX_MEDIAN_WINDOW];
        let mut len = 0;
        for (i, p) in self.samples.oldest_ordered().rev().take(self.window).enumerate() {
            xs[i] = p.x;
            ys[i] = p.y;
            len = i + 1;
        }
        let median = |v: &mut [f64]| {
            v.sort_unstable_by(f64::total_cmp);
            let n = v.len();
            if n % 2 == 1 {
                v[n / 2]
            } else {
                (v[n / 2 - 1] + v[n / 2]) / 2.0
            }
        };
        let y = Point2::new(median(&mut xs[..len]), median(&mut ys[..len]));
        let speed = match self.last {
            Some((prev, t)) if t_us > t => (y - prev).norm() / ((t_us - t) as f64 * 1e-6),
            _ => 0.0,
        };
        self.last = Some((y, t_us));
        (y, speed)
    }
}

/// Which smoother the pipeline runs on the hit point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SmootherKind {
    OneEuro,
    Median,
}

/// The configured smoother. One lives in each pipeline for its whole life; boxing the larger
/// variant would only add an allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Smoother {
    OneEuro(OneEuro2),
    Median(WindowedMedian2),
}

impl Smoother {
    pub fn filter(&mut self, x: Point2<f64>, t_us: u64) -> (Point2<f64>, f64) {
        match self {
            Smoother::OneEuro(f) => f.filter(x, t_us),
            Smoother::Median(f) => f.filter(x, t_us),
        }
    }

    pub fn reset(&mut self) {
        match self {
            Smoother::OneEuro(f) => f.reset(),
            Smoother::Median(f) => f.reset(),
        }
    }
}

/// Reports a fixation once the same cell has been hit continuously for `dwell_us`.
#[derive(Debug, Clone, Copy)]
pub struct FixationDetector {
    dwell_us: u64,
    current: Option<(u8, u64)>,
}

impl FixationDetector {
    pub fn new(dwell_ms: u64) -> Self {
        Self {
            dwell_us: dwell_ms.saturating_mul(1000),
            current: None,
        }
    }

    pub fn update(&mut self, cell: Option<u8>, t_us: u64) -> bool {
        match (cell, self.current) {
            (Some(c), Some((prev, since))) if c == prev => t_us.saturating_sub(since) >= self.dwell_us,
            (Some(c), _) => {
                self.current = Some((c, t_us));
                self.dwell_us == 0
            }
            (None, _) => {
                self.current = None;
                false
            }
        }
    }
}

/// Evidence that goes into the confidence of one frame's cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evidence {
    /// Face-mesh presence (0..1), the lower of the two eyes.
    pub presence: f64,
    /// RMS reprojection error of the triangulated head point, pixels.
    pub triangulation_px: f64,
    /// Distance from the hit point to the nearest edge of its cell, as a share of half a square.
    pub edge_margin: f64,
    /// Speed of the smoothed hit point, mm/s.
    pub speed_mm_s: f64,
}

/// Product of independent factors in 0..1: a weak link anywhere lowers the whole.
pub fn confidence(e: &Evidence) -> f64 {
    let presence = e.presence.clamp(0.0, 1.0);
    let triangulation = (-e.triangulation_px / 4.0).exp();
    let margin = (0.3 + 0.7 * e.edge_margin.clamp(0.0, 1.0)).min(1.0);
    let stability = 1.0 / (1.0 + e.speed_mm_s / 300.0);
    let c = presence * triangulation * margin * stability;
    if c.is_finite() {
        c.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_euro_smooths_noise_at_rest_and_follows_motion() {
        let mut f = OneEuro2::new(1.0, 0.01);
        let mut worst_rest: f64 = 0.0;
        for k in 0..60u64 {
            let jitter = if k % 2 == 0 { 10.0 } else { -10.0 };
            let (y, _) = f.filter(Point2::new(100.0 + jitter, 50.0), k * 33_333);
            if k > 20 {
                worst_rest = worst_rest.max((y.x - 100.0).abs());
            }
        }
        assert!(worst_rest < 5.0, "±10 mm jitter left {worst_rest} mm");
        let mut y = Point2::origin();
        for k in 60..90u64 {
            y = f.filter(Point2::new(400.0, 50.0), k * 33_333).0;
        }
        assert!(
            (y.x - 400.0).abs() < 10.0,
            "a 300 mm jump is followed within 1 s: {}",
            y.x
        );
    }

    /// Deterministic N(0, σ²) samples (xorshift + Box–Muller).
    fn noise(seed: &mut u64, sigma: f64) -> f64 {
        let mut u = || {
            *seed ^= *seed << 13;
            *seed ^= *seed >> 7;
            *seed ^= *seed << 17;
            (*seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (a, b) = (u().max(1e-300), u());
        sigma * (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }

    /// Rest noise (RMS, mm) and lag (frames to settle within 20 mm after a 200 mm step) of a
    /// smoother on a 30 Hz gaze with σ = 25 mm jitter: the comparison docs/PERFORMANCE.md cites.
    fn rest_noise_and_lag(mut f: Smoother) -> (f64, usize) {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let (mut sq, mut n) = (0.0, 0);
        for k in 0..60u64 {
            let (y, _) = f.filter(
                Point2::new(100.0 + noise(&mut seed, 25.0), 50.0 + noise(&mut seed, 25.0)),
                k * 33_333,
            );
            if k >= 30 {
                sq += (y - Point2::new(100.0, 50.0)).norm_squared();
                n += 1;
            }
        }
        let mut lag = usize::MAX;
        for k in 0..60u64 {
            let (y, _) = f.filter(
                Point2::new(300.0 + noise(&mut seed, 25.0), 50.0 + noise(&mut seed, 25.0)),
                (60 + k) * 33_333,
            );
            if lag == usize::MAX && (y.x - 300.0).abs() < 20.0 {
                lag = k as usize;
            }
        }
        ((sq / n as f64).sqrt(), lag)
    }

    #[test]
    fn one_euro_and_windowed_median_both_smooth_and_follow_a_step() {
        let raw_rms = 25.0 * std::f64::consts::SQRT_2;
        let (euro_rms, euro_lag) = rest_noise_and_lag(Smoother::OneEuro(OneEuro2::new(1.0, 0.01)));
        let (median_rms, median_lag) = rest_noise_and_lag(Smoother::Median(WindowedMedian2::new(7)));
        println!("raw {raw_rms:.1} mm; One-Euro {euro_rms:.1} mm, lag {euro_lag} frames; median-7 {median_rms:.1} mm, lag {median_lag} frames");
        assert!(euro_rms < 0.6 * raw_rms && median_rms < 0.8 * raw_rms);
        assert!(euro_lag < 15 && median_lag < 15, "{euro_lag} {median_lag}");
    }

    #[test]
    fn the_median_ignores_a_single_wild_frame() {
        let mut f = WindowedMedian2::new(5);
        for k in 0..5u64 {
            f.filter(Point2::new(100.0, 50.0), k * 33_333);
        }
        let (y, _) = f.filter(Point2::new(900.0, -400.0), 5 * 33_333);
        assert_eq!(y, Point2::new(100.0, 50.0));
    }

    #[test]
    fn fixation_needs_the_dwell_time_on_one_cell() {
        let mut d = FixationDetector::new(400);
        assert!(!d.update(Some(7), 0));
        assert!(!d.update(Some(7), 300_000));
        assert!(d.update(Some(7), 400_000));
        assert!(!d.update(Some(8), 450_000));
        assert!(!d.update(None, 500_000));
        assert!(!d.update(Some(8), 600_000));
    }

    #[test]
    fn confidence_falls_with_each_kind_of_doubt() {
        let good = Evidence {
            presence: 1.0,
            triangulation_px: 0.5,
            edge_margin: 1.0,
            speed_mm_s: 0.0,
        };
        let base = confidence(&good);
        assert!(base > 0.8);
        assert!(
            confidence(&Evidence {
                presence: 0.5,
                ..good
            }) < base
        );
        assert!(
            confidence(&Evidence {
                triangulation_px: 10.0,
                ..good
            }) < base
        );
        assert!(
            confidence(&Evidence {
                edge_margin: 0.0,
                ..good
            }) < base
        );
        assert!(
            confidence(&Evidence {
                speed_mm_s: 1000.0,
                ..good
            }) < base
        );
        assert_eq!(
            confidence(&Evidence {
                triangulation_px: f64::NAN,
                ..good
            }),
            0.0
        );
    }
}
