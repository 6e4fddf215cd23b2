//! The writers' on-disk layouts, their loaders, and clear errors for bad paths.

use nico_gaze::calib::Calibration;
use nico_gaze::geometry::ImageSize;
use nico_gaze::sim::{
    calibset::{write_calib_set, CalibSetSpec, CalibSetTruth},
    dataset::{write_dataset, DatasetIndex, DatasetSpec},
    face::FacePhoto,
    output::OutputSettings,
    stage::{resized, Form, Stage},
    stream::{write_stream, StreamManifest, StreamSpec},
    SimError,
};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("nico-sim-{name}-{}", std::process::id()))
}

fn small_stage() -> Stage {
    let calib = Calibration::load(&root().join("calib/example-nico.toml")).unwrap();
    Stage::new(&calib, Some(ImageSize::new(160, 90))).unwrap()
}

#[test]
fn dataset_has_the_papers_layout_and_truth() {
    let stage = small_stage();
    let photo = FacePhoto::load(&root().join("tests/data/obama.toml")).unwrap();
    let dir = temp("dataset");
    // The flat card: its normal is the gaze (tests/sim_head.rs checks the 3D heads).
    let spec = DatasetSpec {
        sessions: 1,
        form: Form::Card,
        ..Default::default()
    };
    let index = write_dataset(&stage, &[photo], &spec, &OutputSettings::default(), &dir).unwrap();
    assert_eq!(index.pairs.len(), 20);
    assert_eq!(DatasetIndex::load(&dir).unwrap(), index);
    for target in 1..=20u8 {
        let d = dir.join(format!("p01/s1/{target}"));
        assert!(
            d.join("0_l.png").is_file() && d.join("0_r.png").is_file(),
            "{}",
            d.display()
        );
        let pair = index.pairs.iter().find(|p| p.target == target).unwrap();
        let truth = index.truth(&dir, pair).unwrap();
        assert_eq!(truth.target, target);
        assert_eq!(truth.glasses, target >= 11, "targets 11–20 wear glasses");
        let g = nalgebra::Vector3::from(truth.gaze_dir);
        let to_target =
            nalgebra::Vector3::from(truth.target_centre_mm) - nalgebra::Vector3::from(truth.head_mm);
        assert!(
            (g - to_target.normalize()).norm() < 1e-12,
            "gaze points at the target"
        );
        let card_normal = truth.camera_from_card.to_pose().rotation * -nalgebra::Vector3::z();
        assert!((card_normal - g).norm() < 1e-9, "the card faces the target");
    }
    let img = image::open(dir.join("p01/s1/3/0_l.png")).unwrap();
    assert_eq!((img.width(), img.height()), (160, 90));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn stream_and_calib_set_load_back() {
    let stage = small_stage();
    let photo = FacePhoto::load(&root().join("tests/data/astronaut.toml")).unwrap();
    let dir = temp("stream");
    // 4 s at 2 fps: fixations last 0.5–2 s, so the person looks at two things at least.
    let spec = StreamSpec {
        frames: 8,
        fps: 2.0,
        ..Default::default()
    };
    let written = write_stream(&stage, &photo, &spec, &OutputSettings::default(), &dir).unwrap();
    let manifest = StreamManifest::load(&dir).unwrap();
    assert_eq!(manifest, written);
    assert_eq!(manifest.frames[1].left_image, "000001_l.png");
    assert!((manifest.frames[2].timestamp_s - 1.0).abs() < 1e-12);
    let changes = manifest
        .frames
        .windows(2)
        .filter(|w| w[0].truth.target != w[1].truth.target)
        .count();
    assert!((1..=7).contains(&changes), "{changes} gaze shifts in 4 s");
    assert_ne!(
        manifest.frames[0].truth.head_mm, manifest.frames[1].truth.head_mm,
        "the head moves"
    );
    let (l, r) = manifest.load_pair(&dir, 2).unwrap();
    assert_eq!((l.width(), r.height()), (160, 90));
    assert!(manifest.load_pair(&dir, 8).is_err());
    std::fs::remove_dir_all(&dir).unwrap();

    let calib = Calibration::load(&root().join("calib/example-nico.toml")).unwrap();
    let mut rig = calib.rig.clone();
    rig.left = resized(&rig.left, ImageSize::new(320, 180));
    rig.right = resized(&rig.right, ImageSize::new(320, 180));
    let dir = temp("calibset");
    let spec = CalibSetSpec {
        poses: 3,
        ..Default::default()
    };
    let truth = write_calib_set(&rig, &spec, &OutputSettings::default(), &dir).unwrap();
    assert_eq!(CalibSetTruth::load(&dir).unwrap(), truth);
    assert_eq!(truth.views.len(), 3);
    for v in &truth.views {
        assert_eq!(v.left_corners_px.len(), 28);
        assert!(v
            .right_corners_px
            .iter()
            .all(|p| p[0] > 0.0 && p[0] < 319.0 && p[1] > 0.0 && p[1] < 179.0));
        assert!(dir.join(&v.left_image).is_file() && dir.join(&v.right_image).is_file());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_paths_are_errors_not_panics() {
    let stage = small_stage();
    let photo = FacePhoto::load(&root().join("tests/data/obama.toml")).unwrap();
    // A directory below a regular file cannot be created.
    let file = temp("not-a-dir");
    std::fs::write(&file, b"x").unwrap();
    let err = write_stream(
        &stage,
        &photo,
        &StreamSpec::default(),
        &OutputSettings::default(),
        &file.join("out"),
    )
    .unwrap_err();
    assert!(matches!(err, SimError::Write { .. }), "{err}");
    assert!(err.to_string().contains("not-a-dir"), "{err}");
    std::fs::remove_file(&file).unwrap();
    let err = FacePhoto::load(&root().join("tests/data/missing.toml")).unwrap_err();
    assert!(err.to_string().contains("missing.toml"), "{err}");
    assert!(StreamManifest::load(&temp("nothing-here")).is_err());
    let too_big = Calibration::load(&root().join("calib/example-nico.toml")).unwrap();
    assert!(matches!(
        Stage::new(&too_big, Some(ImageSize::new(7680, 4320))),
        Err(SimError::Invalid(_))
    ));
}
