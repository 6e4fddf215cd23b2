//! Render time of one eye's frame of the NICO scene (display + table + head card) through the
//! example Mei camera, at 1280×720 and 3840×2160, adaptive 4×4 supersampling. Ray tables are
//! built once outside the timing, as the writers do.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use nico_gaze::calib::Calibration;
use nico_gaze::geometry::{ImageSize, Pose};
use nico_gaze::sim::{
    face::FacePhoto,
    scene::{render, Supersampling},
    stage::{head_position, Form, Person, Stage},
};
use std::path::PathBuf;

fn bench(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let calib = Calibration::load(&root.join("calib/example-nico.toml")).expect("example calibration");
    let photo = FacePhoto::load(&root.join("tests/data/obama.toml")).expect("bundled photo");
    let mut group = c.benchmark_group("render");
    group.sample_size(10);
    for (w, h) in [(1280, 720), (3840, 2160)] {
        let stage = Stage::new(&calib, Some(ImageSize::new(w, h))).expect("stage");
        let person = Person {
            photo: &photo,
            head: head_position(&calib, &Vector3::zeros()),
            target: 7,
            glasses: true,
            form: Form::Head,
            facing: None,
            blink: 0.0,
        };
        let (scene, _) = stage.shot(&person).expect("visible head");
        group.bench_function(format!("left_eye_{w}x{h}"), |b| {
            b.iter(|| {
                render(
                    &scene,
                    &Pose::identity(),
                    &stage.left_rays,
                    Supersampling::default(),
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
