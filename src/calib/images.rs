//! Image lists for the `calibrate` commands: glob patterns expanded in name order (left and right
//! lists pair up by position), files decoded to grey, and one board detected per image.

use super::{
    BoardSpec, CalibrateError, ChessboardDetector, CornerDetector, DetectError, GrayImage, ViewCorners,
};
use crate::geometry::ImageSize;
use crate::image::file::load;
use crate::progress::Progress;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The files a glob pattern names, sorted by name; an error when it names none.
pub fn expand(pattern: &str) -> Result<Vec<PathBuf>, CalibrateError> {
    let pattern = pattern.to_owned();
    let mut paths = match glob::glob(&pattern) {
        Ok(paths) => paths.collect::<Result<Vec<_>, _>>(),
        Err(source) => return Err(CalibrateError::Pattern { pattern, source }),
    }
    .map_err(|source| CalibrateError::PatternRead {
        pattern: pattern.clone(),
        source,
    })?;
    paths.retain(|p| p.is_file());
    paths.sort();
    if paths.is_empty() {
        return Err(CalibrateError::NoMatch { pattern });
    }
    Ok(paths)
}

/// A PNG or JPEG file as 8-bit grey.
pub fn load_grey(path: &Path) -> Result<image::GrayImage, CalibrateError> {
    Ok(load(path)?.to_luma8())
}

/// A PNG or JPEG file as RGB (for the overlay).
pub fn load_rgb(path: &Path) -> Result<image::RgbImage, CalibrateError> {
    Ok(load(path)?.to_rgb8())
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

/// Loads and detects every calibration-board image (in parallel, one `progress` step per image);
/// an unreadable file is an error, a missing board is recorded in its [`Detection`].
pub fn detect_all(
    paths: &[PathBuf],
    board: &BoardSpec,
    progress: &dyn Progress,
) -> Result<Vec<Detection>, CalibrateError> {
    progress.start(paths.len() as u64);
    let detections = paths
        .par_iter()
        .map(|path| {
            let image = load_grey(path)?;
            let detection = Detection {
                path: path.clone(),
                size: ImageSize::new(image.width(), image.height()),
                corners: detect_in(&image, board, &ChessboardDetector::default()),
            };
            progress.step();
            Ok(detection)
        })
        .collect::<Result<Vec<_>, CalibrateError>>();
    progress.finish();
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
