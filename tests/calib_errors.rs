//! Calibration solvers on bad or degenerate input: clear errors, never a panic or a NaN result;
//! and exact recovery on noise-free synthetic corners (checks the analytic Jacobians end to end).

mod common;

use common::Noise;
use nalgebra::{Point2, Vector3};
use nico_gaze::calib::{
    bearing_agreement, calibrate_camera, calibrate_stereo, fit_table_plane, BoardSpec, CalibOptions,
    CalibSolveError, Calibration, CameraKind, ViewCorners,
};
use nico_gaze::geometry::{pose, Camera, CameraModel, ImageSize, Mei, Pinhole, Pose, RadialTangential};

const BOARD: BoardSpec = BoardSpec::NICO_CALIBRATION;

fn size() -> ImageSize {
    ImageSize::new(1280, 720)
}

fn pinhole() -> Camera {
    Camera::Pinhole(Pinhole::new(
        size(),
        1000.0,
        1002.0,
        645.0,
        355.0,
        RadialTangential {
            k1: -0.25,
            k2: 0.1,
            p1: 0.0005,
            p2: -0.0003,
            k3: 0.0,
        },
    ))
}

fn mei() -> Camera {
    Camera::Mei(Mei::new(
        size(),
        1350.0,
        1348.0,
        0.0,
        642.5,
        357.5,
        1.2,
        RadialTangential {
            k1: -0.12,
            k2: 0.03,
            p1: 0.0001,
            p2: -0.0002,
            k3: 0.0,
        },
    ))
}

/// Board poses spread over the view with varied tilts; `tilt_scale` 0 makes every board parallel.
fn poses(camera: &Camera, n: usize, depth: f64, tilt_scale: f64) -> Vec<Pose> {
    let centre = Vector3::new(
        BOARD.square_mm * (BOARD.inner_cols - 1) as f64 / 2.0,
        BOARD.square_mm * (BOARD.inner_rows - 1) as f64 / 2.0,
        0.0,
    );
    let object = BOARD.object_points();
    let mut out = Vec::new();
    let mut i = 0usize;
    while out.len() < n {
        let k = i as f64;
        i += 1;
        assert!(i < 10_000, "no pose generator progress");
        let yaw = 0.45 * (k * 2.39996).sin();
        let pitch = 0.25 * (k * 1.61803).cos();
        let direction = Vector3::new(yaw.sin() * pitch.cos(), pitch.sin(), yaw.cos() * pitch.cos());
        let tilt = Vector3::new(
            0.6 * (k * 0.77).sin(),
            0.6 * (k * 1.31).cos(),
            0.3 * (k * 0.53).sin(),
        ) * tilt_scale
            + Vector3::new(0.35, 0.0, 0.0);
        let rotation = pose::rotation_from_rodrigues(&tilt);
        let t = direction * (depth + 60.0 * (k * 0.9).sin()) - rotation * centre;
        let p = pose::from_matrix(&rotation, &t);
        let inside = object.iter().all(|o| {
            camera
                .project(&(p * o))
                .is_some_and(|px| px.x > 8.0 && px.y > 8.0 && px.x < 1271.0 && px.y < 711.0)
        });
        if inside {
            out.push(p);
        }
    }
    out
}

fn render(camera: &Camera, poses: &[Pose], sigma: f64, seed: u64) -> Vec<ViewCorners> {
    let mut noise = Noise::new(seed);
    let object = BOARD.object_points();
    poses
        .iter()
        .map(|p| ViewCorners {
            image_size: camera.image_size(),
            corners: object
                .iter()
                .map(|o| {
                    let px = camera.project(&(p * o)).unwrap();
                    Point2::new(px.x + noise.gaussian(sigma), px.y + noise.gaussian(sigma))
                })
                .collect(),
        })
        .collect()
}

fn options() -> CalibOptions {
    CalibOptions::default()
}

#[test]
fn noise_free_pinhole_is_recovered_exactly() {
    let camera = pinhole();
    let views = render(&camera, &poses(&camera, 12, 400.0, 1.0), 0.0, 1);
    let result = calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).unwrap();
    assert!(result.rms_px < 1e-6, "rms {}", result.rms_px);
    let (Camera::Pinhole(a), Camera::Pinhole(b)) = (&result.camera, &camera) else {
        panic!()
    };
    assert!(
        (a.params() - b.params()).abs().max() < 1e-5,
        "{:?}",
        a.params() - b.params()
    );
}

#[test]
fn noise_free_mei_bearings_are_recovered() {
    let camera = mei();
    let views = render(&camera, &poses(&camera, 15, 300.0, 1.0), 0.0, 2);
    let result = calibrate_camera(CameraKind::Mei, &BOARD, &views, &options()).unwrap();
    assert!(result.rms_px < 1e-3, "rms {}", result.rms_px);
    let pixels: Vec<Point2<f64>> = views.iter().flat_map(|v| v.corners.clone()).collect();
    let a = bearing_agreement(&result.camera, &camera, &pixels).unwrap();
    assert!(a.max_px < 0.01, "bearings off by {} px", a.max_px);
}

#[test]
fn too_few_views_says_how_many() {
    let camera = pinhole();
    let views = render(&camera, &poses(&camera, 2, 400.0, 1.0), 0.1, 3);
    let err = calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).unwrap_err();
    assert_eq!(err, CalibSolveError::TooFewViews { needed: 3, got: 2 });
    assert!(err.to_string().contains("at least 3"), "{err}");
    let err = calibrate_camera(CameraKind::Mei, &BOARD, &[], &options()).unwrap_err();
    assert_eq!(err, CalibSolveError::TooFewViews { needed: 3, got: 0 });
}

#[test]
fn mismatched_stereo_counts_are_refused() {
    let camera = mei();
    let views = render(&camera, &poses(&camera, 5, 300.0, 1.0), 0.1, 4);
    let err = calibrate_stereo(CameraKind::Mei, &BOARD, &views, &views[..4], &options()).unwrap_err();
    assert_eq!(err, CalibSolveError::MismatchedViewCounts { left: 5, right: 4 });
}

#[test]
fn nan_corners_name_the_view() {
    let camera = pinhole();
    let mut views = render(&camera, &poses(&camera, 6, 400.0, 1.0), 0.1, 5);
    views[3].corners[7].y = f64::NAN;
    let err = calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).unwrap_err();
    assert_eq!(err, CalibSolveError::NonFiniteCorner { view: 3, corner: 7 });
}

#[test]
fn wrong_corner_count_and_image_size_are_refused() {
    let camera = pinhole();
    let mut views = render(&camera, &poses(&camera, 6, 400.0, 1.0), 0.1, 6);
    views[2].corners.pop();
    let err = calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).unwrap_err();
    assert_eq!(
        err,
        CalibSolveError::CornerCount {
            view: 2,
            expected: 28,
            got: 27
        }
    );
    let mut views = render(&camera, &poses(&camera, 6, 400.0, 1.0), 0.1, 6);
    views[4].image_size = ImageSize::new(640, 480);
    let err = calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).unwrap_err();
    assert!(
        matches!(err, CalibSolveError::ImageSizeMismatch { view: 4, .. }),
        "{err}"
    );
}

#[test]
fn parallel_boards_are_degenerate() {
    for (kind, camera, depth) in [
        (CameraKind::Pinhole, pinhole(), 400.0),
        (CameraKind::Mei, mei(), 300.0),
    ] {
        for sigma in [0.0, 0.1] {
            let views = render(&camera, &poses(&camera, 10, depth, 0.0), sigma, 7);
            let err = calibrate_camera(kind, &BOARD, &views, &options()).unwrap_err();
            println!("{kind:?} σ {sigma}: {err}");
            assert!(
                matches!(err, CalibSolveError::Degenerate { .. }),
                "{kind:?} σ {sigma}: {err}"
            );
        }
    }
}

#[test]
fn an_outlier_view_is_dropped_and_reported() {
    let camera = pinhole();
    let mut views = render(&camera, &poses(&camera, 12, 400.0, 1.0), 0.1, 8);
    let mut noise = Noise::new(99);
    for c in &mut views[5].corners {
        c.x += noise.gaussian(2.0);
        c.y += noise.gaussian(2.0);
    }
    let result = calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).unwrap();
    assert_eq!(
        result.dropped.iter().map(|d| d.index).collect::<Vec<_>>(),
        vec![5]
    );
    assert!(
        result.warnings.iter().any(|w| w.contains("view 5 dropped")),
        "{:?}",
        result.warnings
    );
    assert!(result.views.iter().all(|v| v.index != 5));
    assert!(result.rms_px < 0.2);
}

#[test]
fn fixed_xi_stays_fixed() {
    let camera = mei();
    let views = render(&camera, &poses(&camera, 10, 300.0, 1.0), 0.1, 9);
    let opts = CalibOptions {
        fix_xi: Some(1.2),
        ..options()
    };
    let result = calibrate_camera(CameraKind::Mei, &BOARD, &views, &opts).unwrap();
    let Camera::Mei(m) = &result.camera else { panic!() };
    assert_eq!(m.xi, 1.2);
    let xi = result.params.iter().find(|p| p.name == "xi").unwrap();
    assert!(xi.fixed && xi.std_dev.is_none());
    // With ξ pinned at the truth the focal length becomes identifiable.
    assert!((m.fx / 1350.0 - 1.0).abs() < 0.01, "fx {}", m.fx);
}

#[test]
fn scrambled_corners_are_refused_naming_the_view() {
    let camera = pinhole();
    let mut views = render(&camera, &poses(&camera, 8, 400.0, 1.0), 0.1, 10);
    views[1].corners.swap(0, 27);
    views[1].corners.swap(3, 12);
    views[6].corners.reverse();
    views[6].corners.swap(2, 20);
    let err = calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).unwrap_err();
    assert!(
        matches!(err, CalibSolveError::ScrambledCorners { view: 1, .. }),
        "{err}"
    );
    println!("{err}");
    // Reversed order is the board turned by 180°, still a valid grid: its pose absorbs the turn, so
    // it is no error for intrinsics (`fit_table_plane` is where the labelling matters).
    let mut views = render(&camera, &poses(&camera, 8, 400.0, 1.0), 0.1, 10);
    views[6].corners.reverse();
    assert!(calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).is_ok());
}

#[test]
fn validate_refuses_a_large_rms() {
    let camera = pinhole();
    let views = render(&camera, &poses(&camera, 8, 400.0, 1.0), 0.3, 11);
    let result = calibrate_camera(CameraKind::Pinhole, &BOARD, &views, &options()).unwrap();
    result.validate(1.0).unwrap();
    let err = result.validate(0.05).unwrap_err();
    assert!(matches!(err, CalibSolveError::RmsTooHigh { .. }), "{err}");
}

#[test]
fn table_plane_checks_its_corners() {
    let calib = Calibration::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/calib/example-nico.toml"
    )))
    .unwrap();
    let short = ViewCorners {
        image_size: size(),
        corners: vec![Point2::new(600.0, 300.0); 27],
    };
    let err = fit_table_plane(&calib.rig, &calib.grid, &short, None).unwrap_err();
    assert!(
        matches!(
            err,
            CalibSolveError::CornerCount {
                expected: 28,
                got: 27,
                ..
            }
        ),
        "{err}"
    );
    let flat = ViewCorners {
        image_size: size(),
        corners: vec![Point2::new(600.0, 300.0); 28],
    };
    assert!(fit_table_plane(&calib.rig, &calib.grid, &flat, None).is_err());
}

#[test]
fn three_tilted_views_suffice() {
    for (kind, camera, depth) in [
        (CameraKind::Pinhole, pinhole(), 400.0),
        (CameraKind::Mei, mei(), 300.0),
    ] {
        let views = render(&camera, &poses(&camera, 3, depth, 1.0), 0.1, 12);
        let result = calibrate_camera(kind, &BOARD, &views, &options()).unwrap();
        assert!(result.rms_px < 0.2, "{kind:?}: rms {}", result.rms_px);
    }
}
