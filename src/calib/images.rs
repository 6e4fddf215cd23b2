//! Image lists for the `calibrate` commands: glob patterns expanded in name order (left and right
//! lists pair up by position), files decoded to grey, and one board detected per image.

use super::{
    BoardSpec, CalibrateError, ChessboardDetector, CornerDetector, DetectError, GrayImage, ViewCorners,
};
use crate::geometry::ImageSize;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The files a glob pattern names, sorted by name; an error when it names none.
pub fn expand(pattern: &str) -> Result<Vec<PathBuf>, CalibrateError> {
    let bad = |message: String| CalibrateError::Pattern {
        pattern: pattern.to_owned(),
        message,
    };
    let mut paths = glob::glob(pattern)
        .map_err(|e| bad(e.to_string()))?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad(e.to_string()))?;
    paths.retain(|p| p.is_file());
    paths.sort();
    if paths.is_empty() {
        return Err(bad(
            "matches no files (quote the pattern so the shell does not expand it)".into(),
        ));
    }
    Ok(paths)
}

/// A PNG or JPEG file, decoded (the format is taken from its bytes, not its name).
fn load(path: &Path) -> Result<image::DynamicImage, CalibrateError> {
    let unreadable = |message: String| CalibrateError::Image {
        path: path.to_owned(),
        message,
    };
    image::ImageReader::open(path)
        .map_err(|e| unreadable(e.to_string()))?
        .with_guessed_format()
        .map_err(|e| unreadable(e.to_string()))?
        .decode()
        .map_err(|e| unreadable(e.to_string()))
}

/// A PNG or JPEG file as 8-bit grey.
pub fn load_grey(path: &Path) -> Result<image::GrayImage, CalibrateError> {
    load(path).map(|img| img.to_luma8())
}

/// A PNG or JPEG file as RGB (for the overlay).
pub fn load_rgb(path: &Path) -> Result<image::RgbImage, CalibrateError> {
    load(path).map(|img| img.to_rgb8())
}

/// One image's detection: its size, and the board or why none was found.
#[derive(Debug, Clone)]
pub struct Detection {
    pub path: PathBuf,
    pub size: ImageSize,
    pub corners: Result<ViewCorners, DetectError>,
}

/// Finds the board in one grey image.
pub fn detect_in(
    image: &image::GrayImage,
    board: &BoardSpec,
    detector: &ChessboardDetector,
) -> Result<ViewCorners, DetectError> {
    let grey = GrayImage {
        width: image.width(),
        height: image.height(),
        pixels: image.as_raw(),
    };
    detector.detect(&grey, board)
}

/// Loads and detects every calibration-board image (in parallel, with a progress bar on a terminal); an unreadable
/// file is an error, a missing board is recorded in its [`Detection`].
pub fn detect_all(paths: &[PathBuf], board: &BoardSpec) -> Result<Vec<Detection>, CalibrateError> {
    let bar = ProgressBar::new(paths.len() as u64).with_style(
        ProgressStyle::with_template("detecting boards {bar:40} {pos}/{len} {wide_msg}")
            .expect("a valid template"),
    );
    let detections = paths
        .par_iter()
        .map(|path| {
            let image = load_grey(path)?;
            let detection = Detection {
                path: path.clone(),
                size: ImageSize::new(image.width(), image.height()),
                corners: detect_in(&image, board, &ChessboardDetector::default()),
            };
            bar.inc(1);
            Ok(detection)
        })
        .collect::<Result<Vec<_>, CalibrateError>>();
    bar.finish_and_clear();
    detections
}

/// Why an image gave no board, with what to do; a larger board than `--board` says gets its own
/// hint, since that is the usual typo.
pub fn explain(error: &DetectError, board: &BoardSpec) -> String {
    match error {
        DetectError::Partial { found, expected } if found > expected => format!(
            "found {found} inner corners but --board {}x{} has {expected}: is --board right? (count \
             inner corners: a board of 8×5 squares is 7x4)",
            board.inner_cols, board.inner_rows
        ),
        other => other.to_string(),
    }
}

/// Checks that every image of one eye has one size; returns it.
pub fn common_size(eye: &str, detections: &[Detection]) -> Result<ImageSize, CalibrateError> {
    let first = &detections[0];
    match detections.iter().find(|d| d.size != first.size) {
        Some(other) => Err(CalibrateError::ImageSizes {
            eye: eye.to_owned(),
            first: first.path.clone(),
            first_size: [first.size.width, first.size.height],
            other: other.path.clone(),
            other_size: [other.size.width, other.size.height],
        }),
        None => Ok(first.size),
    }
}
