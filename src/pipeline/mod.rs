//! The per-frame stage code the live loop and the evaluation share: perception in both views,
//! stereo head point, gaze, ray ∩ table, the temporal layer, and the loop that drives them.

pub mod config;
pub mod estimate;
pub mod models;
pub mod outcome;
pub mod perceive;
pub mod perception;
pub mod runner;
pub mod scout;
pub mod single;
pub mod stats;
pub mod stereo_faces;
pub mod temporal;
pub mod tracker;

pub use config::{PipelineConfig, Profile};
pub use models::ModelSet;
pub use outcome::{FrameOutcome, StageTimes};
pub use tracker::GazePipeline;
