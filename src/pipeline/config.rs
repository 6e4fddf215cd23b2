//! Pipeline settings, with the defaults a NICO deployment starts from.

use crate::validate::{self, Interval, Invalid};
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
    #[error("pipeline settings {path}: {invalid}")]
    OutOfRange { path: PathBuf, invalid: Invalid },
}

/// The longest time setting (ms) accepted: a minute of dwell or of frame age is far beyond any
/// use, and keeps every µs conversion far from overflow.
pub const MAX_SETTING_MS: u64 = 60_000;

/// The most worker threads a pipeline takes: the eyes use two, and no board it runs on has more
/// cores than this.
pub const MAX_WORKERS: usize = 64;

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

/// Where the right view's eye midpoint (the head point's right half) comes from while tracking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RightEye {
    /// A face mesh fitted in the right view too.
    Mesh,
    /// The left view's eye midpoint found along its epipolar curve in the right view
    /// (`vision::epipolar_match`): one face mesh per frame instead of two.
    EpipolarMatch,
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
    /// Faces each detector reports per frame (1..=`vision::MAX_FACES`); more are counted as
    /// dropped (`FrameOutcome::faces_dropped`, the final line), weakest first.
    pub max_faces: usize,
    /// A left/right face pair further from the epipolar plane than this is not the same person.
    pub max_epipolar_deg: f64,
    /// Triangulated head points with a larger reprojection error fall back to the box centres.
    pub max_triangulation_px: f64,
    /// Results from frames older than this (capture to send) are sent flagged `stale`.
    pub max_age_ms: u64,
    /// Dwell on one cell for this long to report a fixation.
    pub fixation_ms: u64,
    /// A hit on no white square names the nearest one at most this far away, flagged
    /// `near_cell` (0: only hits on a white square name a cell, as the paper scores).
    pub cell_reach_mm: f64,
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
    /// Let the gaze network's engine (tract or rten, per its spec) split each run over `workers`
    /// threads — tract's over the workers themselves, rten's over a pool of its own — if a
    /// start-up probe finds that faster: not for the small MPIIGaze net.
    pub parallel_gaze: bool,
    /// Skip the gaze network on frames whose normalised eye regions have not changed beyond
    /// sensor noise since the last frame it ran on, and recompose that run's answer with this
    /// frame's head pose (`vision::gaze_reuse`; docs/PERFORMANCE.md measures what it saves).
    pub gaze_reuse: bool,
    /// Mean absolute difference over the normalised eye regions (8-bit grey levels) below which
    /// a frame reuses the last run.
    pub gaze_reuse_max_change: f64,
    /// Head rotation since the last run (degrees) above which the network runs again.
    pub gaze_reuse_max_turn_deg: f64,
    /// The oldest run (capture time, ms) a frame may reuse, so drift cannot accumulate.
    pub gaze_reuse_max_age_ms: u64,
    /// Where the right eye's midpoint comes from while tracking (detection frames fit both meshes).
    pub right_eye: RightEye,
    /// Least normalised cross-correlation an epipolar match must reach; below it the frame has
    /// no head point and the next one detects afresh.
    pub min_match_correlation: f64,
    /// Run one frame's estimation (gaze, geometry, sending) beside the next frame's capture and
    /// perception on the two workers: more frames a second when the loop is behind the camera,
    /// each still sent as soon as it is done (`pipeline::runner`). Unset: the profile's choice
    /// ([`PipelineConfig::overlaps_frames`]).
    pub overlap_frames: Option<bool>,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            models_dir: PathBuf::from("models"),
            profile: Profile::Accurate,
            detector: "blazeface_full_192".into(),
            landmarks: "face_mesh_192".into(),
            // Dynamic int8 (ConvInteger, first conv f32): ≤ 0.92° from f32 on real faces; on
            // tract with AMX tiles 2.6× rten, on tract with AVX2 where x86-64 lacks VNNI (exact
            // there, rten's not, and 1.6× as fast on one Zen 3 thread), on rten elsewhere
            // (docs/PERFORMANCE.md).
            accurate_gaze: "ethxgaze_resnet18_dynint8".into(),
            light_gaze: "mpiigaze_resnet_preact".into(),
            primary: PrimaryRule::Nearest,
            tracking: true,
            redetect_every: 30,
            background_scan: true,
            max_faces: crate::vision::DEFAULT_MAX_FACES,
            max_epipolar_deg: 3.0,
            max_triangulation_px: 8.0,
            max_age_ms: 100,
            fixation_ms: 400,
            // Half the paper's 42 mm square: every point of the board and a half-square margin
            // around it names a cell.
            cell_reach_mm: 21.0,
            robot_radius_mm: 150.0,
            smoothing_min_cutoff_hz: 1.0,
            smoothing_beta: 0.01,
            smoother: super::temporal::SmootherKind::OneEuro,
            median_window: 7,
            workers: 2,
            parallel_gaze: true,
            gaze_reuse: true,
            gaze_reuse_max_change: 5.0,
            gaze_reuse_max_turn_deg: 2.0,
            gaze_reuse_max_age_ms: 200,
            // One face mesh per tracked frame: head points as good as two meshes' on the bundled
            // stream's truth, 6–7 ms less CPU a frame (docs/PERFORMANCE.md).
            right_eye: RightEye::EpipolarMatch,
            min_match_correlation: 0.8,
            overlap_frames: None,
        }
    }
}

impl PipelineConfig {
    /// Whether the periodic full-frame scan runs on the scout thread.
    pub fn scans_in_background(&self) -> bool {
        self.tracking && self.redetect_every > 0 && self.background_scan
    }

    /// Whether the live loop overlaps consecutive frames: as set, else unless the gaze network
    /// splits its runs over threads of its own (`gaze_on_own_pool`: rten's ETH-XGaze without
    /// AMX), which a perception beside it only delays (20 Hz p50 35 → 37 ms). On one thread the
    /// halves are alike (light: perception ~5 ms, estimation ~3 ms, 127 → 171 fps unpaced); on
    /// the workers' own threads (tract's, `Network::pool_beside`) the perceiving worker takes
    /// the network's split work once its frame is perceived (accurate on AVX2: unpaced 26–33 →
    /// 33–40 fps, 20 Hz p50 34–37 → 33–34 ms), docs/PERFORMANCE.md.
    pub fn overlaps_frames(&self, gaze_on_own_pool: bool) -> bool {
        self.overlap_frames.unwrap_or(!gaze_on_own_pool)
    }

    /// The defaults with `profile`: what a command starts from before a settings file or flags.
    pub fn with_profile(profile: Profile) -> Self {
        Self {
            profile,
            ..Self::default()
        }
    }

    /// Reads a TOML file of settings over `base`: only the fields the file sets change (an empty
    /// file leaves `base` as it is, the command's default profile included); unknown ones are
    /// refused (a misspelt knob must not be silently ignored on the robot).
    pub fn load_over(path: &Path, base: &Self) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml_over(&text, path, base)
    }

    /// Parses and checks settings from TOML text over the plain defaults, as
    /// [`PipelineConfig::load`] does for a file; `path` only names the source in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        Self::from_toml_over(text, path, &Self::default())
    }

    /// [`PipelineConfig::load_over`] on text already read.
    pub fn from_toml_over(text: &str, path: &Path, base: &Self) -> Result<Self, ConfigError> {
        let syntax = |source| ConfigError::Syntax {
            path: path.to_owned(),
            source,
        };
        let mut config: Self = toml::from_str(text).map_err(syntax)?;
        config.validate().map_err(|invalid| ConfigError::OutOfRange {
            path: path.to_owned(),
            invalid,
        })?;
        // Every other field's default is shared by all commands; the profile is each command's
        // own choice. (Read after the range checks: a TOML table holds no integer past i64.)
        let table: toml::Table = toml::from_str(text).map_err(syntax)?;
        if !table.contains_key("profile") {
            config.profile = base.profile;
        }
        Ok(config)
    }

    /// [`PipelineConfig::load_over`] the plain defaults.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_over(path, &Self::default())
    }

    /// The gaze reuse bounds, or `None` with reuse off.
    pub fn gaze_reuse_policy(&self) -> Option<crate::vision::gaze_reuse::ReusePolicy> {
        self.gaze_reuse.then(|| crate::vision::gaze_reuse::ReusePolicy {
            max_change: self.gaze_reuse_max_change as f32,
            max_turn_rad: self.gaze_reuse_max_turn_deg.to_radians(),
            max_age_us: self.gaze_reuse_max_age_ms * 1000,
        })
    }

    /// Checks every numeric setting against the range the pipeline can use, naming the first
    /// field outside it (NaN and infinities included).
    pub fn validate(&self) -> Result<(), Invalid> {
        validate::count("max_age_ms", self.max_age_ms, 1..=MAX_SETTING_MS, "ms")?;
        validate::count("fixation_ms", self.fixation_ms, 0..=MAX_SETTING_MS, "ms")?;
        validate::count("workers", self.workers, 1..=MAX_WORKERS, "threads")?;
        validate::count("max_faces", self.max_faces, 1..=crate::vision::MAX_FACES, "faces")?;
        validate::count(
            "gaze_reuse_max_age_ms",
            self.gaze_reuse_max_age_ms,
            1..=MAX_SETTING_MS,
            "ms",
        )?;
        let floats = [
            (
                "max_epipolar_deg",
                self.max_epipolar_deg,
                Interval::above(0.0, 90.0).unit("°"),
            ),
            (
                "max_triangulation_px",
                self.max_triangulation_px,
                Interval::above(0.0, 10_000.0).unit("px"),
            ),
            (
                "cell_reach_mm",
                self.cell_reach_mm,
                Interval::closed(0.0, 1000.0).unit("mm"),
            ),
            (
                "robot_radius_mm",
                self.robot_radius_mm,
                Interval::closed(0.0, 10_000.0).unit("mm"),
            ),
            (
                "smoothing_min_cutoff_hz",
                self.smoothing_min_cutoff_hz,
                Interval::above(0.0, 1000.0).unit("Hz"),
            ),
            (
                "smoothing_beta",
                self.smoothing_beta,
                Interval::closed(0.0, 1000.0),
            ),
            (
                "min_match_correlation",
                self.min_match_correlation,
                Interval::closed(0.0, 1.0),
            ),
            (
                "gaze_reuse_max_change",
                self.gaze_reuse_max_change,
                Interval::closed(0.0, 255.0).unit("grey levels"),
            ),
            (
                "gaze_reuse_max_turn_deg",
                self.gaze_reuse_max_turn_deg,
                Interval::closed(0.0, 90.0).unit("°"),
            ),
        ];
        for (field, value, interval) in floats {
            validate::number(field, value, interval)?;
        }
        let max_window = super::temporal::MAX_MEDIAN_WINDOW;
        validate::count("median_window", self.median_window, 1..=max_window, "samples")?;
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

    /// Issue #14: any `--config` file, even an empty one, switched `run` from its light default to
    /// the accurate profile; a file now changes only what it sets.
    #[test]
    fn a_file_that_sets_no_profile_keeps_the_commands_default() {
        let light = PipelineConfig::with_profile(Profile::Light);
        for (name, text) in [("empty", ""), ("other", "redetect_every = 10\n")] {
            let path = write(name, text);
            let config = PipelineConfig::load_over(&path, &light).unwrap();
            assert_eq!(config.profile, Profile::Light, "{name}");
        }
        let path = write("accurate", "profile = \"accurate\"\n");
        let config = PipelineConfig::load_over(&path, &light).unwrap();
        assert_eq!(config.profile, Profile::Accurate);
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
            ("cell_reach_mm = 1e9", "cell_reach_mm", "[0, 1000]"),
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
            ("median_window = 1000", "median_window", "1..=15 samples"),
            ("workers = 65", "workers", "1..=64 threads"),
            (
                "gaze_reuse_max_age_ms = 0",
                "gaze_reuse_max_age_ms",
                "1..=60000 ms",
            ),
            (
                "gaze_reuse_max_change = -1.0",
                "gaze_reuse_max_change",
                "[0, 255] grey levels",
            ),
            ("gaze_reuse_max_change = nan", "gaze_reuse_max_change", "[0, 255]"),
            (
                "gaze_reuse_max_turn_deg = 91.0",
                "gaze_reuse_max_turn_deg",
                "[0, 90]°",
            ),
            ("min_match_correlation = 1.5", "min_match_correlation", "[0, 1]"),
            ("min_match_correlation = nan", "min_match_correlation", "[0, 1]"),
        ];
        for (i, (line, field, range)) in cases.into_iter().enumerate() {
            let path = write(&format!("range-{i}"), &format!("{line}\n"));
            match PipelineConfig::load(&path) {
                Err(err @ ConfigError::OutOfRange { .. }) => {
                    let message = err.to_string();
                    if let ConfigError::OutOfRange { invalid, .. } = err {
                        assert_eq!(invalid.field, field, "{line}");
                    }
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
            "right_eye = \"epipolar_match\"\nmin_match_correlation = 0.9",
        ] {
            let path = write("range-ok", &format!("{line}\n"));
            assert!(PipelineConfig::load(&path).is_ok(), "{line}");
        }
    }
}
