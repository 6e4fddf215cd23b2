//! Calibration solvers against truth and against OpenCV on the same corners
//! (tests/fixtures/calib_*.json, written by scripts/fixtures/make_calib_fixtures.py).

mod common;

use common::{f, fixture, m3, points2, v3, vec_f};
use nalgebra::{Point2, UnitQuaternion};
use nico_gaze::calib::{
    bearing_agreement, calibrate_camera, calibrate_stereo, check, fit_table_plane, BoardSpec, CalibOptions,
    Calibration, CameraKind, ViewCorners,
};
use nico_gaze::geometry::{pose, Camera, ImageSize, Mei, Pinhole, RadialTangential};
use serde_json::Value;

fn board(v: &Value) -> BoardSpec {
    BoardSpec {
        inner_cols: v["inner_cols"].as_u64().unwrap() as u32,
        inner_rows: v["inner_rows"].as_u64().unwrap() as u32,
        square_mm: f(&v["square_mm"]),
    }
}

fn size(v: &Value) -> ImageSize {
    let s = vec_f(&v["image_size"]);
    ImageSize::new(s[0] as u32, s[1] as u32)
}

fn views(fx: &Value, side: Option<&str>) -> Vec<ViewCorners> {
    fx["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| ViewCorners {
            image_size: size(fx),
            corners: points2(&side.map_or(v, |s| &v[s])["corners"]),
        })
        .collect()
}

fn mei(v: &Value, size: ImageSize) -> Camera {
    let d = vec_f(&v["D"]);
    Camera::Mei(Mei::new(
        size,
        f(&v["fx"]),
        f(&v["fy"]),
        f(&v["s"]),
        f(&v["cx"]),
        f(&v["cy"]),
        f(&v["xi"]),
        RadialTangential {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: 0.0,
        },
    ))
}

fn all_corners(views: &[ViewCorners]) -> Vec<Point2<f64>> {
    views.iter().flat_map(|v| v.corners.iter().copied()).collect()
}

fn within_10_percent(ours: f64, opencv: f64) {
    assert!(
        (ours - opencv).abs() <= 0.1 * opencv,
        "RMS {ours:.4} px vs OpenCV {opencv:.4} px: more than 10 % apart"
    );
}

#[test]
fn pinhole_intrinsics_match_truth_and_opencv() {
    let fx = fixture("calib_pinhole.json");
    let views = views(&fx, None);
    let result = calibrate_camera(
        CameraKind::Pinhole,
        &board(&fx["board"]),
        &views,
        &CalibOptions::default(),
    )
    .unwrap();
    println!("{result}");
    let Camera::Pinhole(c) = &result.camera else {
        panic!("pinhole expected")
    };
    let truth = &fx["truth"];
    let opencv = &fx["opencv"];
    println!(
        "ours rms {:.4}  opencv {:.4}; fx {:.3} (truth {}, opencv {:.3})",
        result.rms_px,
        f(&opencv["rms_per_point"]),
        c.fx,
        f(&truth["fx"]),
        m3(&opencv["K"])[(0, 0)]
    );
    within_10_percent(result.rms_px, f(&opencv["rms_per_point"]));
    assert!((c.fx / f(&truth["fx"]) - 1.0).abs() < 0.005, "fx {}", c.fx);
    assert!((c.fy / f(&truth["fy"]) - 1.0).abs() < 0.005, "fy {}", c.fy);
    assert!((c.cx - f(&truth["cx"])).abs() < 2.0, "cx {}", c.cx);
    assert!((c.cy - f(&truth["cy"])).abs() < 2.0, "cy {}", c.cy);
    // Same minimum as OpenCV: the same corners and model give the same parameters.
    let k = m3(&opencv["K"]);
    assert!(
        (c.fx - k[(0, 0)]).abs() < 0.5 && (c.cx - k[(0, 2)]).abs() < 0.5,
        "OpenCV K {k}"
    );
    assert!(result.dropped.is_empty());
    result.validate(0.5).unwrap();
}

#[test]
fn mei_bearings_match_truth_within_a_third_of_a_pixel() {
    let fx = fixture("calib_mei.json");
    let views = views(&fx, None);
    let result = calibrate_camera(
        CameraKind::Mei,
        &board(&fx["board"]),
        &views,
        &CalibOptions::default(),
    )
    .unwrap();
    println!("{result}");
    let opencv = &fx["opencv"];
    println!(
        "ours rms {:.4}  opencv {:.4} (xi {:.3}, fx {:.1})",
        result.rms_px,
        f(&opencv["rms_per_point"]),
        f(&opencv["xi"]),
        m3(&opencv["K"])[(0, 0)]
    );
    within_10_percent(result.rms_px, f(&opencv["rms_per_point"]));
    let truth = mei(&fx["truth"], size(&fx));
    let agreement = bearing_agreement(&result.camera, &truth, &all_corners(&views)).unwrap();
    println!(
        "bearings vs truth: rms {:.4} px, max {:.4} px, frame rotation {:.4}°",
        agreement.rms_px,
        agreement.max_px,
        agreement.reference_from_estimate.angle().to_degrees()
    );
    assert!(
        agreement.max_px < 0.3,
        "bearings off by up to {:.3} px",
        agreement.max_px
    );
    let xi = result.params.iter().find(|p| p.name == "xi").unwrap();
    assert!(xi.std_dev.is_some_and(|s| s > 0.0), "ξ needs an uncertainty");
    result.validate(0.5).unwrap();
}

#[test]
fn mei_stereo_matches_truth_and_opencv() {
    let fx = fixture("calib_stereo.json");
    let (left, right) = (views(&fx, Some("left")), views(&fx, Some("right")));
    let result = calibrate_stereo(
        CameraKind::Mei,
        &board(&fx["board"]),
        &left,
        &right,
        &CalibOptions::default(),
    )
    .unwrap();
    println!("{result}");
    let opencv = &fx["opencv"];
    let truth_r = m3(&fx["truth_right_from_left"]["R"]);
    let truth_t = v3(&fx["truth_right_from_left"]["t"]);
    let truth = pose::from_matrix(&truth_r, &truth_t);
    let rotation_error = result
        .right_from_left
        .rotation
        .angle_to(&truth.rotation)
        .to_degrees();
    let cv_rotation_error = UnitQuaternion::from_matrix(&m3(&opencv["R"]))
        .angle_to(&truth.rotation)
        .to_degrees();
    println!(
        "baseline {:.4} mm (truth {:.4}, opencv {:.4}); rotation error {:.4}° (opencv {:.4}°); rms {:.4}/{:.4} (opencv {:.4}/{:.4})",
        result.baseline_mm(),
        truth_t.norm(),
        f(&opencv["baseline_mm"]),
        rotation_error,
        cv_rotation_error,
        result.rms_left_px,
        result.rms_right_px,
        f(&opencv["rms_per_point_left"]),
        f(&opencv["rms_per_point_right"])
    );
    assert!((result.baseline_mm() - truth_t.norm()).abs() < 0.5);
    assert!(
        rotation_error < 0.1,
        "relative rotation off by {rotation_error:.3}°"
    );
    within_10_percent(result.rms_left_px, f(&opencv["rms_per_point_left"]));
    within_10_percent(result.rms_right_px, f(&opencv["rms_per_point_right"]));
    for (side, camera, truth) in [
        ("left", &result.left, mei(&fx["truth_left"], size(&fx))),
        ("right", &result.right, mei(&fx["truth_right"], size(&fx))),
    ] {
        let corners = all_corners(if side == "left" { &left } else { &right });
        let a = bearing_agreement(camera, &truth, &corners).unwrap();
        println!("{side} bearings: rms {:.4} px, max {:.4} px", a.rms_px, a.max_px);
        assert!(a.max_px < 0.3, "{side} bearings off by up to {:.3} px", a.max_px);
    }
    result.validate(0.5).unwrap();
}

fn example_calibration() -> Calibration {
    Calibration::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/calib/example-nico.toml"
    )))
    .unwrap()
}

fn plane_views(fx: &Value) -> (ViewCorners, ViewCorners) {
    let v = |side: &str| ViewCorners {
        image_size: size(fx),
        corners: points2(&fx[side]["corners"]),
    };
    (v("left"), v("right"))
}

#[test]
fn table_plane_within_2_mm_and_a_tenth_of_a_degree() {
    let fx = fixture("calib_plane.json");
    let calib = example_calibration();
    let (left, right) = plane_views(&fx);
    let truth = pose::from_matrix(&m3(&fx["truth"]["R"]), &v3(&fx["truth"]["t"]));
    let opencv = pose::from_matrix(&m3(&fx["opencv"]["R"]), &v3(&fx["opencv"]["t"]));
    for right in [None, Some(&right)] {
        let fit = fit_table_plane(&calib.rig, &calib.grid, &left, right).unwrap();
        let pose = fit.table.camera_from_table;
        let dt = (pose.translation.vector - truth.translation.vector).norm();
        let dr = pose.rotation.angle_to(&truth.rotation).to_degrees();
        let dcv = (pose.translation.vector - opencv.translation.vector).norm();
        println!(
            "plane ({}): {dt:.3} mm, {dr:.4}° from truth; {dcv:.3} mm from OpenCV; rms {:.3}/{:?}, other IPPE {:.3}, triangulation {:?} mm",
            if right.is_some() { "both eyes" } else { "left" },
            fit.rms_left_px,
            fit.rms_right_px,
            fit.alternative_rms_px,
            fit.triangulation_rms_mm
        );
        assert!(dt < 2.0 && dr < 0.1, "plane off by {dt:.3} mm / {dr:.4}°");
        fit.validate(0.5).unwrap();
    }
}

#[test]
fn corner_order_maps_to_the_table_frame() {
    // Reversing the corner order describes a board rotated by 180°: the fit must follow the labels.
    let fx = fixture("calib_plane.json");
    let calib = example_calibration();
    let (mut left, _) = plane_views(&fx);
    left.corners.reverse();
    let fit = fit_table_plane(&calib.rig, &calib.grid, &left, None).unwrap();
    let origin = fit.table.camera_from_table.translation.vector;
    let truth_far_corner = pose::from_matrix(&m3(&fx["truth"]["R"]), &v3(&fx["truth"]["t"]))
        * calib
            .grid
            .inner_corner(calib.grid.inner_cols - 1, calib.grid.inner_rows - 1);
    assert!((origin - truth_far_corner.coords).norm() < 2.0);
}

#[test]
fn solved_rig_saves_and_checks() {
    let fx = fixture("calib_stereo.json");
    let (left, right) = (views(&fx, Some("left")), views(&fx, Some("right")));
    let b = board(&fx["board"]);
    let stereo = calibrate_stereo(CameraKind::Mei, &b, &left, &right, &CalibOptions::default()).unwrap();
    let plane = fixture("calib_plane.json");
    let (pl, pr) = plane_views(&plane);
    let grid = example_calibration().grid;
    let table = fit_table_plane(&stereo.rig(), &grid, &pl, Some(&pr)).unwrap();
    println!(
        "plane with the solved rig: rms {:.3}/{:?} px, triangulation {:?} mm",
        table.rms_left_px, table.rms_right_px, table.triangulation_rms_mm
    );
    let calibration = stereo.to_calibration(&table.table, grid, "test", 0.5).unwrap();
    let dir = std::env::temp_dir().join(format!("nico-gaze-calib-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("rig.toml");
    calibration.save(&path).unwrap();
    let loaded = Calibration::load(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let report = check(&loaded.rig, &b, &left, &right).unwrap();
    println!("{report}");
    assert!(
        report.passes(0.3),
        "check RMS {:.3}/{:.3}",
        report.rms_left_px,
        report.rms_right_px
    );
    // Triangulation noise at 220–420 mm with a 65 mm baseline and 0.1 px is ~0.3 mm per neighbour distance.
    assert!(
        report.square_rms_mm < 0.6,
        "square sizes off by {:.3} mm",
        report.square_rms_mm
    );
    // An RMS bound below the noise refuses to produce a file.
    assert!(stereo.to_calibration(&table.table, grid, "test", 0.01).is_err());
}

#[test]
fn pinhole_truth_reprojects_fixture_corners() {
    // Guards the fixture itself: Rust's pinhole reproduces OpenCV's clean corners.
    let fx = fixture("calib_pinhole.json");
    let t = &fx["truth"];
    let d = vec_f(&t["dist"]);
    let camera = Camera::Pinhole(Pinhole::new(
        size(&fx),
        f(&t["fx"]),
        f(&t["fy"]),
        f(&t["cx"]),
        f(&t["cy"]),
        RadialTangential {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        },
    ));
    let object = board(&fx["board"]).object_points();
    for v in fx["views"].as_array().unwrap() {
        let p = pose::from_rodrigues(&v3(&v["rvec"]), &v3(&v["tvec"]));
        for (o, c) in object.iter().zip(points2(&v["corners_true"])) {
            assert!((camera.project(&(p * o)).unwrap() - c).norm() < 1e-6);
        }
    }
}
