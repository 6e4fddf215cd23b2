//! What a solve holds fixed and the bounds it must meet: read by the solvers and by the
//! parameterisation of the intrinsics alike.

/// Which terms a solve holds fixed, and the bounds its result must meet.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibOptions {
    /// Mei: keep the skew at zero (OpenCV's `CALIB_FIX_SKEW`; real sensors have none).
    pub fix_skew: bool,
    /// Pinhole: keep k3 at zero (`CALIB_FIX_K3`; it overfits narrow lenses).
    pub fix_k3: bool,
    /// Keep p1, p2 at zero.
    pub fix_tangential: bool,
    /// Mei: hold ξ at this value (ξ trades off against γ and k1/k2 on narrow boards).
    pub fix_xi: Option<f64>,
    /// A view is dropped when its RMS exceeds this factor times the median view RMS…
    pub outlier_factor: f64,
    /// …and this absolute floor (px), so a clean set does not lose its slightly worse views.
    pub outlier_floor_px: f64,
    /// Results with a larger overall RMS (px) fail `validate`.
    pub max_rms_px: f64,
    pub max_iterations: usize,
}

impl Default for CalibOptions {
    fn default() -> Self {
        Self {
            fix_skew: true,
            fix_k3: true,
            fix_tangential: false,
            fix_xi: None,
            outlier_factor: 3.0,
            outlier_floor_px: 0.5,
            max_rms_px: 1.0,
            max_iterations: 200,
        }
    }
}
