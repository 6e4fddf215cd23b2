//! Rendered checkerboard corners agree with `project`: OpenCV's detector (run once by
//! scripts/fixtures/make_sim_fixtures.py on the committed renders) finds every inner corner within
//! 0.1 px of the truth, for a pinhole and a Mei camera. The test first re-renders each scene and
//! checks it still matches the committed image, so the OpenCV result applies to this renderer.
//!
//! `NICO_SIM_WRITE_FIXTURES=1 cargo test --release --test sim_corners` rewrites the images (the
//! fixture script does this before running OpenCV).

mod common;

use nalgebra::{Point2, Vector3};
use nico_gaze::calib::Calibration;
use nico_gaze::geometry::{pose, table::GridLayout, Camera, ImageSize, Pinhole, Pose, RadialTangential};
use nico_gaze::sim::{
    calibset::board_patch,
    image::{load, save, FileFormat, PixelFormat},
    raytable::RayTable,
    scene::{render, Scene, Supersampling},
};
use std::path::PathBuf;

const LAYOUT: GridLayout = GridLayout {
    inner_cols: 7,
    inner_rows: 4,
    square_mm: 32.0,
};
const MARGIN_MM: f64 = 24.0;

struct Case {
    name: &'static str,
    camera: Camera,
    camera_from_board: Pose,
}

fn cases() -> Vec<Case> {
    let pinhole = Camera::Pinhole(Pinhole::new(
        ImageSize::new(1280, 720),
        905.0,
        903.0,
        641.3,
        358.2,
        RadialTangential {
            k1: -0.08,
            k2: 0.02,
            ..Default::default()
        },
    ));
    let calib = Calibration::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("calib/example-nico.toml"))
        .unwrap();
    vec![
        Case {
            name: "pinhole",
            camera: pinhole,
            camera_from_board: pose::from_rodrigues(
                &Vector3::new(0.35, -0.3, 0.21),
                &Vector3::new(-120.0, -40.0, 520.0),
            ),
        },
        Case {
            name: "mei",
            camera: calib.rig.left,
            camera_from_board: pose::from_rodrigues(
                &Vector3::new(-0.3, 0.4, -0.17),
                &Vector3::new(-70.0, -30.0, 330.0),
            ),
        },
    ]
}

fn fixture_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/sim_board_{name}.png"))
}

fn rendered(case: &Case) -> image::GrayImage {
    let scene = Scene {
        patches: vec![board_patch(LAYOUT, MARGIN_MM, case.camera_from_board)],
        heads: Vec::new(),
        background: [0.45, 0.45, 0.47],
    };
    let img = render(
        &scene,
        &Pose::identity(),
        &RayTable::new(&case.camera),
        Supersampling::default(),
    );
    img.to_8bit(PixelFormat::Grey).to_luma8()
}

fn truth(case: &Case) -> Vec<Point2<f64>> {
    LAYOUT
        .inner_corners()
        .map(|p| {
            case.camera
                .project(&(case.camera_from_board * p))
                .expect("corner visible")
        })
        .collect()
}

#[test]
fn renders_match_the_committed_fixture_images() {
    for case in cases() {
        let img = rendered(&case);
        let path = fixture_path(case.name);
        if std::env::var_os("NICO_SIM_WRITE_FIXTURES").is_some() {
            save(
                &image::DynamicImage::ImageLuma8(img.clone()),
                &path,
                FileFormat::Png,
            )
            .unwrap();
        }
        let committed = load(&path).unwrap().to_luma8();
        assert_eq!(committed.dimensions(), img.dimensions());
        // Bit-exact on this platform; tolerate the odd sample flipped by last-ulp libm differences.
        let differing = img
            .pixels()
            .zip(committed.pixels())
            .filter(|(a, b)| a.0[0].abs_diff(b.0[0]) > 1)
            .count();
        assert!(
            differing <= 20,
            "{}: {differing} pixels differ from the fixture",
            case.name
        );
    }
}

#[test]
fn opencv_finds_the_rendered_corners_where_project_puts_them() {
    let fx = common::fixture("sim_corners.json");
    for case in cases() {
        let want = truth(&case);
        let entry = common::cases(&fx)
            .iter()
            .find(|c| c["name"] == case.name)
            .unwrap_or_else(|| panic!("fixture has no case {}", case.name));
        // The gate is findChessboardCornersSB; the classic cornerSubPix is biased by a few
        // hundredths of a pixel where edges curve inside its window (Mei), so it gets 0.15 px.
        for (method, tolerance) in [("sb", 0.1), ("subpix", 0.15)] {
            let found = common::points2(&entry[method]);
            assert_eq!(found.len(), want.len(), "{} {method}", case.name);
            // OpenCV may start from either end of the board: match each to its nearest truth.
            let errors: Vec<f64> = found
                .iter()
                .map(|f| want.iter().map(|w| (w - f).norm()).fold(f64::INFINITY, f64::min))
                .collect();
            let worst = errors.iter().copied().fold(0.0, f64::max);
            let mean = errors.iter().sum::<f64>() / errors.len() as f64;
            eprintln!("{} {method}: mean {mean:.4} px, worst {worst:.4} px", case.name);
            assert!(
                worst < tolerance,
                "{} {method}: worst corner {worst:.3} px off",
                case.name
            );
        }
    }
}
