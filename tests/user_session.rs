//! `nico-gaze calibrate user` on the bundled stream: fixations on the cells the rendered person
//! looks at (frames 0–7 target 11, 8–15 target 9, 16–23 target 16) give a correction that lowers
//! the error on them, saved in a file `run --user-calib` loads.

mod common;

use common::repo;
use nico_gaze::calib::user::{CorrectionKind, UserCalibration};
use nico_gaze::eval::user_session::{record, UserInput};
use nico_gaze::pipeline::Profile;

#[test]
fn recorded_fixations_fit_a_correction_that_reduces_their_error() {
    let out = std::env::temp_dir().join(format!("nico-gaze-user-{}.toml", std::process::id()));
    let args = UserInput {
        calib: repo().join("calib/example-nico.toml"),
        source: format!("replay:{}", repo().join("data/replay").display()),
        models: repo().join("models"),
        profile: Profile::Light,
        cells: vec![11, 9, 16],
        frames_per_cell: 5,
        settle_frames: 2,
        participant: "card".into(),
        kind: CorrectionKind::Offset,
        out: out.clone(),
    };
    let session = record(&args).unwrap();
    println!("{}", session.summary(&out));
    assert_eq!(session.fixations.len(), 15);
    assert!(
        session.error_after_deg < session.error_before_deg * 0.8,
        "{} → {}",
        session.error_before_deg,
        session.error_after_deg
    );
    let loaded = UserCalibration::load(&out).unwrap();
    assert_eq!(loaded, session.calibration);
    std::fs::remove_file(out).ok();
}

#[test]
fn a_cell_that_is_not_a_target_is_refused() {
    let args = UserInput {
        calib: repo().join("calib/example-nico.toml"),
        source: "replay:/nonexistent".into(),
        models: repo().join("models"),
        profile: Profile::Light,
        cells: vec![21],
        frames_per_cell: 1,
        settle_frames: 0,
        participant: "x".into(),
        kind: CorrectionKind::Offset,
        out: std::env::temp_dir().join("never-written.toml"),
    };
    let err = record(&args).err().expect("cell 21 does not exist");
    assert!(err.to_string().contains("cell 21"), "{err}");
}
