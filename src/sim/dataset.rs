//! Stereo gaze datasets in the paper's layout: `DIR/<participant>/<session>/<target>/<n>_l.png`,
//! `<n>_r.png` and `<n>_truth.json`, plus `DIR/dataset.json` listing every pair. One participant
//! per face photo; each session moves the head; targets 11–20 are recorded with glasses, as in
//! the paper's protocol.

use super::face::FacePhoto;
use super::output::{create_dir, read_json, write_json, OutputSettings};
use super::stage::{head_position, Form, Person, Stage};
use super::truth::SceneTruth;
use super::SimError;
use crate::rng::SplitMix64;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const DATASET_SCHEMA: u32 = 1;

/// First target recorded with glasses.
pub const GLASSES_FROM_TARGET: u8 = 11;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DatasetSpec {
    pub sessions: u32,
    pub pairs_per_target: u32,
    /// Session head offsets are drawn up to this far (mm, per table axis) from the default head.
    pub session_spread_mm: f64,
    /// Per-pair head jitter (mm, per axis).
    pub jitter_mm: f64,
    pub form: Form,
}

impl Default for DatasetSpec {
    fn default() -> Self {
        Self {
            sessions: 2,
            pairs_per_target: 1,
            session_spread_mm: 80.0,
            jitter_mm: 8.0,
            form: Form::Head,
        }
    }
}

/// One pair in `dataset.json`; paths relative to the dataset directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetPair {
    pub participant: String,
    pub session: String,
    pub target: u8,
    pub sample: u32,
    pub left_image: String,
    pub right_image: String,
    pub truth: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetIndex {
    pub schema: u32,
    pub image_size: [u32; 2],
    /// Participant name → photo name.
    pub participants: Vec<(String, String)>,
    pub pairs: Vec<DatasetPair>,
}

impl DatasetIndex {
    pub fn load(dir: &Path) -> Result<Self, SimError> {
        read_json(&dir.join("dataset.json"))
    }

    /// The truth of one listed pair.
    pub fn truth(&self, dir: &Path, pair: &DatasetPair) -> Result<SceneTruth, SimError> {
        read_json(&dir.join(&pair.truth))
    }
}

fn offset(rng: &mut SplitMix64, spread: f64) -> Vector3<f64> {
    Vector3::new(
        rng.range(-spread, spread),
        rng.range(-spread, spread) * 0.5,
        rng.range(-spread, spread) * 0.5,
    )
}

/// Renders and writes the dataset; returns its index (also written to `dataset.json`).
pub fn write_dataset(
    stage: &Stage,
    photos: &[FacePhoto],
    spec: &DatasetSpec,
    out: &OutputSettings,
    dir: &Path,
) -> Result<DatasetIndex, SimError> {
    if photos.is_empty() {
        return Err(SimError::Invalid(
            "a dataset needs at least one face photo".into(),
        ));
    }
    create_dir(dir)?;
    let mut rng = SplitMix64::new(out.seed);
    let size = stage.image_size();
    let mut index = DatasetIndex {
        schema: DATASET_SCHEMA,
        image_size: [size.width, size.height],
        participants: Vec::new(),
        pairs: Vec::new(),
    };
    let targets = stage.calib.grid.target_count() as u8;
    let mut frame = 0u64;
    for (p, photo) in photos.iter().enumerate() {
        let participant = format!("p{:02}", p + 1);
        index.participants.push((participant.clone(), photo.name.clone()));
        for s in 0..spec.sessions {
            let session = format!("s{}", s + 1);
            let session_offset = offset(&mut rng, spec.session_spread_mm);
            for target in 1..=targets {
                let rel_dir = PathBuf::from(&participant)
                    .join(&session)
                    .join(target.to_string());
                create_dir(&dir.join(&rel_dir))?;
                for n in 0..spec.pairs_per_target {
                    let head =
                        head_position(&stage.calib, &(session_offset + offset(&mut rng, spec.jitter_mm)));
                    let person = Person {
                        photo,
                        head,
                        target,
                        glasses: target >= GLASSES_FROM_TARGET,
                        form: spec.form,
                        facing: None,
                        blink: 0.0,
                    };
                    let (scene, truth) = stage.shot(&person)?;
                    let images = stage.render_pair(&scene, out.supersampling);
                    let (l, r) = out.pair_names(&n.to_string());
                    let t = format!("{n}_truth.json");
                    out.write_pair(
                        &images,
                        frame,
                        &dir.join(&rel_dir).join(&l),
                        &dir.join(&rel_dir).join(&r),
                    )?;
                    write_json(&dir.join(&rel_dir).join(&t), &truth)?;
                    let rel = |f: &str| rel_dir.join(f).to_string_lossy().into_owned();
                    index.pairs.push(DatasetPair {
                        participant: participant.clone(),
                        session: session.clone(),
                        target,
                        sample: n,
                        left_image: rel(&l),
                        right_image: rel(&r),
                        truth: rel(&t),
                    });
                    frame += 1;
                }
            }
        }
    }
    write_json(&dir.join("dataset.json"), &index)?;
    Ok(index)
}
