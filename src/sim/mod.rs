//! The scene simulator: a ray-casting renderer of textured planar patches through the calibrated
//! camera models, with exact truth, for testing every stage without a robot.
//!
//! - [`raytable`]: per-pixel bearings of a camera, cached; [`scene`]: patches and the renderer;
//!   [`texture`] and [`crate::image::font`]: analytic checkerboards, the numbered display, photos.
//! - [`face`]: face photos; [`head`]: 3D heads from their face meshes, with eyes that turn and
//!   lids that follow ([`mesh`]: triangle meshes; [`eyehead`]: the eye–head split of a gaze
//!   shift; [`protocol`]: the paper's protocol as motion); also flat photo head cards;
//!   [`stage`]: the NICO scene (table, display, person) and its truth
//!   ([`truth`]).
//! - [`photometric`]: blur, vignetting, noise, gamma, JPEG; [`image`]: frames and files.
//! - Writers with loaders: [`dataset`] (the paper's layout), [`calibset`] (stereo calibration
//!   images), [`stream`] (replay sequences); [`cli`]: the `nico-gaze sim` subcommands.

pub mod calibset;
pub mod dataset;
pub mod eyehead;
pub mod face;
pub mod head;
pub mod image;
pub mod json;
pub mod mesh;
pub mod output;
pub mod photometric;
pub mod protocol;
pub mod raytable;
pub mod scene;
pub mod stage;
pub mod stream;
pub mod texture;
pub mod truth;

use std::path::PathBuf;

/// Why a simulation could not run; every variant names what to fix.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
    #[error("cannot read {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("cannot write {path}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Image(#[from] crate::image::file::ImageFileError),
    #[error("cannot encode: {0}")]
    Encode(String),
    #[error("{path} is not valid: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("invalid simulation setting: {0}")]
    Invalid(String),
    #[error("{what} is not visible in both cameras")]
    NotVisible { what: String },
}
