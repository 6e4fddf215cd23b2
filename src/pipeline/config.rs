//! Pipeline settings, with the defaults a NICO deployment starts from.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A pipeline settings file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read pipeline settings {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("pipeline settings {path} are not valid TOML settings")]
    Syntax {
        path: PathBuf,
        #[source]
        source: toml::de::Error,
    },
    #[error("pipeline settings {path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("pipeline settings {path}: `{field}` {reason}")]
    OutOfRange {
        path: PathBuf,
        field: &'static str,
        reason: String,
    },
}

/// A setting outside the range the pipeline can use: the field and the allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}` {reason}")]
pub struct InvalidSetting {
    pub field: &'static str,
    pub reason: String,
}

/// The longest time setting (ms) accepted: a minute of dwell or of frame age is far beyond any
/// use, and keeps every µs conversion far from overflow.
pub const MAX_SETTING_MS: u64 = 60_000;

/// Which gaze network runs: the accurate ETH-XGaze face model or the light MPIIGaze eye model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    Accurate,
    Light,
}
crate::choice::named_choices!(Profile { "accurate" => Accurate, "light" => Light });

/// How the primary person is chosen when several are in view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PrimaryRule {
    /// The person whose head is nearest the robot's eyes.
    Nearest,
    /// The person with the largest face in the left view.
    Largest,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    pub models_dir: PathBuf,
    pub profile: Profile,
    pub detector: String,
    pub landmarks: String,
    pub accurate_gaze: String,
    pub light_gaze: String,
    pub primary: PrimaryRule,
    /// Track the face from the last landmarks instead of detecting every frame (MediaPipe-style).
    pub tracking: bool,
    /// Scan the whole frame for people at least this often while tracking (frames; 0 = never).
    pub redetect_every: u32,
    /// Run that scan on a thread of its own, off the critical path, instead of inline in the
    /// frame that is due (which then waits for the full-frame detector in both eyes).
    pub background_scan: bool,
    /// A left/right face pair further from the epipolar plane than this is not the same person.
    pub max_epipolar_deg: f64,
    /// Triangulated head points with a larger reprojection error fall back to the box centres.
    pub max_triangulation_px: f64,
    /// Results from frames older than this are never sent.
    pub max_age_ms: u64,
    /// Dwell on one cell for this long to report a fixation.
    pub fixation_ms: u64,
    /// A ray passing this close to the eyes counts as looking at the robot.
    pub robot_radius_mm: f64,
    /// One-Euro filter: minimum cutoff (Hz) and speed coefficient (per mm/s).
    pub smoothing_min_cutoff_hz: f64,
    pub smoothing_beta: f64,
    /// One-Euro (default: less lag) or a windowed median (robust to single wild frames).
    pub smoother: super::temporal::SmootherKind,
    /// Samples of the windowed median (at most `temporal::MAX_MEDIAN_WINDOW`).
    pub median_window: usize,
    /// Worker threads: 2 runs the eyes in parallel on a 2-core board; 1 runs them in turn.
    pub workers: usize,
    /// Let tract split the gaze network's matrix products over `workers` threads (the eyes'
    /// stages are done by then, so both cores are free for it), if a start-up probe finds that
    /// faster: it is for ResNet-18 (1.5×), not for the small MPIIGaze net.
    pub parallel_gaze: bool,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            models_dir: PathBuf::from("models"),
            profile: Profile::Accurate,
            detector: "blazeface_full_192".into(),
            landmarks: "face_mesh_192".into(),
            // f32, not int8: tract runs the QOperator int8 ResNet18 slower than f32 (docs/PERFORMANCE.md).
            accurate_gaze: "ethxgaze_resnet18_f32".into(),
            light_gaze: "mpiigaze_resnet_preact".into(),
            primary: PrimaryRule::Nearest,
            tracking: true,
            redetect_every: 30,
            background_scan: true,
            max_epipolar_deg: 3.0,
            max_triangulation_px: 8.0,
            max_age_ms: 100,
            fixation_ms: 400,
            robot_radius_mm: 150.0,
            smoothing_min_cutoff_hz: 1.0,
            smoothing_beta: 0.01,
            smoother: super::temporal::SmootherKind::OneEuro,
            median_window: 7,
            workers: 2,
            parallel_gaze: true,
        }
    }
}

impl PipelineConfig {
    /// Whether the periodic full-frame scan runs on the scout thread.
    pub fn scans_in_background(&self) -> bool {
        self.tracking && self.redetect_every > 0 && self.background_scan
    }

    /// Reads a TOML file of settings; fields it leaves out keep their defaults, unknown ones are
    /// refused (a misspelt knob must not be silently ignored on the robot).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        let config: Self = toml::from_str(&text).map_err(|source| ConfigError::Syntax {
            path: path.to_owned(),
            source,
        })?;
        if config.workers == 0 {
            return Err(ConfigError::Invalid {
                path: path.to_owned(),
                message: "workers must be at least 1".into(),
            });
        }
        config
            .validate()
            .map_err(|InvalidSetting { field, reason }| ConfigError::OutOfRange {
                path: path.to_owned(),
                field,
                reason,
            })?;
        Ok(config)
    }

    /// Checks every numeric setting against the range the pipeline can use, naming the first
    /// field outside it (NaN and infinities included).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let ms = |field: &'static str, value: u64, min: u64| {
            if (min..=MAX_SETTING_MS).contains(&value) {
                Ok(())
            } else {
                Err(InvalidSetting {
                    field,
                    reason: format!("must lie in {min}..={MAX_SETTING_MS} ms, got {value}"),
                })
            }
        };
        ms("max_age_ms", self.max_age_ms, 1)?;
        ms("fixation_ms", self.fixation_ms, 0)?;
        // (field, value, lowest allowed, whether the lowest is allowed, highest allowed, unit)
        let floats: [(&'static str, f64, f64, bool, f64, &str); 5] = [
            ("max_epipolar_deg", self.max_epipolar_deg, 0.0, false, 90.0, "°"),
            (
                "max_triangulation_px",
                self.max_triangulation_px,
                0.0,
                false,
                10_000.0,
                " px",
            ),
            (
                "robot_radius_mm",
                self.robot_radius_mm,
                0.0,
                true,
                10_000.0,
                " mm",
            ),
            (
                "smoothing_min_cutoff_hz",
                self.smoothing_min_cutoff_hz,
                0.0,
                false,
                1000.0,
                " Hz",
            ),
            ("smoothing_beta", self.smoothing_beta, 0.0, true, 1000.0, ""),
        ];
        for (field, value, low, low_included, high, unit) in floats {
            let above_low = if low_included { value >= low } else { value > low };
            if !(value.is_finite() && above_low && value <= high) {
                let open = if low_included { '[' } else { '(' };
                return Err(InvalidSetting {
                    field,
                    reason: format!("must be a finite number in {open}{low}, {high}]{unit}, got {value}"),
                });
            }
        }
        let max_window = super::temporal::MAX_MEDIAN_WINDOW;
        if !(1..=max_window).contains(&self.median_window) {
            return Err(InvalidSetting {
                field: "median_window",
                reason: format!("must lie in 1..={max_window} samples, got {}", self.median_window),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let path = std::env::temp_dir().join(format!("nico-gaze-{}-{name}.toml", std::process::id()));
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn a_partial_file_keeps_the_other_defaults() {
        let path = write(
            "partial",
            "profile = \"light\"\ndetector = \"retinaface_mnet025_640x360\"\n",
        );
        let config = PipelineConfig::load(&path).unwrap();
        assert_eq!(config.profile, Profile::Light);
        assert_eq!(config.detector, "retinaface_mnet025_640x360");
        assert_eq!(config.redetect_every, PipelineConfig::default().redetect_every);
    }

    #[test]
    fn misspelt_fields_missing_files_and_zero_workers_are_errors() {
        let path = write("misspelt", "redetect_evry = 10\n");
        let err = PipelineConfig::load(&path).unwrap_err();
        let message = crate::error_chain::Chain(&err).to_string();
        assert!(message.contains("redetect_evry"), "{message}");
        let path = write("zero-workers", "workers = 0\n");
        assert!(PipelineConfig::load(&path)
            .unwrap_err()
            .to_string()
            .contains("workers"));
        let missing = Path::new("/nonexistent/pipeline.toml");
        assert!(PipelineConfig::default().validate().is_ok());
        assert!(matches!(
            PipelineConfig::load(missing),
            Err(ConfigError::Read { .. })
        ));
    }

    /// Issue #14: `fixation_ms`/`max_age_ms` near u64::MAX overflowed the µs conversion, and NaN
    /// or negative float settings went straight into the filters; each is refused at load, naming
    /// the field and its range.
    #[test]
    fn out_of_range_settings_name_the_field_and_range() {
        let cases = [
            ("fixation_ms = 9223372036854775807", "fixation_ms", "0..=60000 ms"),
            ("max_age_ms = 9223372036854775807", "max_age_ms", "1..=60000 ms"),
            ("max_age_ms = 18446744073709551615", "max_age_ms", "1..=60000 ms"),
            ("max_age_ms = 0", "max_age_ms", "1..=60000 ms"),
            ("fixation_ms = 60001", "fixation_ms", "0..=60000 ms"),
            ("max_epipolar_deg = nan", "max_epipolar_deg", "(0, 90]"),
            ("max_epipolar_deg = -1.0", "max_epipolar_deg", "(0, 90]"),
            ("max_triangulation_px = inf", "max_triangulation_px", "(0, 10000]"),
            ("max_triangulation_px = 0.0", "max_triangulation_px", "(0, 10000]"),
            ("robot_radius_mm = -5.0", "robot_radius_mm", "[0, 10000]"),
            (
                "smoothing_min_cutoff_hz = nan",
                "smoothing_min_cutoff_hz",
                "(0, 1000]",
            ),
            (
                "smoothing_min_cutoff_hz = -1.0",
                "smoothing_min_cutoff_hz",
                "(0, 1000]",
            ),
            ("smoothing_beta = -0.5", "smoothing_beta", "[0, 1000]"),
            ("smoothing_beta = nan", "smoothing_beta", "[0, 1000]"),
            ("median_window = 0", "median_window", "1..=15"),
            ("median_window = 16", "median_window", "1..=15"),
        ];
        for (i, (line, field, range)) in cases.into_iter().enumerate() {
            let path = write(&format!("range-{i}"), &format!("{line}\n"));
            match PipelineConfig::load(&path) {
                Err(err @ ConfigError::OutOfRange { field: f, .. }) => {
                    assert_eq!(f, field, "{line}");
                    let message = err.to_string();
                    assert!(
                        message.contains(field) && message.contains(range),
                        "{line}: {message}"
                    );
                }
                other => panic!("{line}: expected {field} out of range, got {other:?}"),
            }
        }
        for line in [
            "fixation_ms = 60000",
            "max_age_ms = 60000",
            "fixation_ms = 0",
            "smoothing_beta = 0.0",
        ] {
            let path = write("range-ok", &format!("{line}\n"));
            assert!(PipelineConfig::load(&path).is_ok(), "{line}");
        }
    }
}
