//! Corner detection per image (`ChessboardDetector`, as `nico-gaze calibrate` runs it) on a
//! rendered 7×4 board through the example Mei eye, at 1280×720 and resampled to 3840×2160.

use criterion::{criterion_group, criterion_main, Criterion};
use nico_gaze::calib::{BoardSpec, Calibration, ChessboardDetector, CornerDetector, GrayImage};
use nico_gaze::geometry::{pose, ImageSize, Pose};
use nico_gaze::sim::{
    calibset::board_patch,
    image::PixelFormat,
    raytable::RayTable,
    scene::{render, Scene, Supersampling},
    stage::resized,
};
use std::hint::black_box;

fn board_image(size: ImageSize) -> image::GrayImage {
    let calib = Calibration::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/calib/example-nico.toml"
    )))
    .unwrap();
    let camera = resized(&calib.rig.left, size);
    let board = BoardSpec::NICO_CALIBRATION;
    let layout = nico_gaze::geometry::table::GridLayout {
        inner_cols: board.inner_cols,
        inner_rows: board.inner_rows,
        square_mm: board.square_mm,
    };
    let camera_from_board = pose::from_rodrigues(
        &nalgebra::Vector3::new(-0.3, 0.4, -0.17),
        &nalgebra::Vector3::new(-70.0, -30.0, 330.0),
    );
    let scene = Scene {
        patches: vec![board_patch(layout, 24.0, camera_from_board)],
        heads: Vec::new(),
        background: [0.45, 0.45, 0.47],
    };
    render(
        &scene,
        &Pose::identity(),
        &RayTable::new(&camera),
        Supersampling::default(),
    )
    .to_8bit(PixelFormat::Grey)
    .to_luma8()
}

fn bench(c: &mut Criterion) {
    let board = BoardSpec::NICO_CALIBRATION;
    let detector = ChessboardDetector::default();
    let mut group = c.benchmark_group("corners");
    group.sample_size(10);
    for (name, size) in [
        ("1280x720", ImageSize::new(1280, 720)),
        ("3840x2160", ImageSize::new(3840, 2160)),
    ] {
        let img = board_image(size);
        let image = GrayImage {
            width: img.width(),
            height: img.height(),
            pixels: img.as_raw(),
        };
        detector
            .detect(&image, &board)
            .expect("the rendered board is found");
        group.bench_function(name, |b| b.iter(|| detector.detect(black_box(&image), &board)));
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
