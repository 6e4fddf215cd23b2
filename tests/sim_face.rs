//! Head cards: the photo appears on the card where the card geometry says (photo pixel → card
//! mm → `project`), the head point truth is the rendered eye midpoint, and the glasses are drawn.

use image::Rgb;
use nalgebra::{Point2, Point3, Vector3};
use nico_gaze::geometry::{Camera, ImageSize, Pinhole, Pose, RadialTangential};
use nico_gaze::sim::{
    face::{FacePhoto, HeadCard, IPD_MM},
    image::PixelFormat,
    raytable::RayTable,
    scene::{render, Scene, Supersampling},
};
use std::path::PathBuf;

fn photo(name: &str) -> FacePhoto {
    FacePhoto::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("tests/data/{name}.toml")))
        .unwrap()
}

fn bilinear(img: &image::RgbImage, p: Point2<f64>) -> [f64; 3] {
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (fx, fy) = (p.x - x0, p.y - y0);
    let px = |x: f64, y: f64| -> Rgb<u8> { *img.get_pixel(x as u32, y as u32) };
    std::array::from_fn(|c| {
        let top = px(x0, y0).0[c] as f64 * (1.0 - fx) + px(x0 + 1.0, y0).0[c] as f64 * fx;
        let bottom = px(x0, y0 + 1.0).0[c] as f64 * (1.0 - fx) + px(x0 + 1.0, y0 + 1.0).0[c] as f64 * fx;
        top * (1.0 - fy) + bottom * fy
    })
}

#[test]
fn the_photo_is_mapped_onto_the_card_geometry() {
    for name in ["obama", "astronaut"] {
        let face = photo(name);
        let original = image::open(&face.path).unwrap().to_rgb8();
        let camera = Camera::Pinhole(Pinhole::new(
            ImageSize::new(640, 480),
            800.0,
            800.0,
            320.2,
            239.7,
            RadialTangential::default(),
        ));
        // The card 700 mm ahead, turned 25° away about the vertical and facing the camera otherwise.
        let card = HeadCard {
            head: Point3::new(10.0, -40.0, 700.0),
            facing: Vector3::new(0.42, 0.0, -0.9).normalize(),
            up: -Vector3::y(),
        };
        let scene = Scene {
            patches: vec![card.patch(&face, false).unwrap()],
            heads: Vec::new(),
            background: [0.0, 1.0, 0.0],
        };
        let rendered = render(
            &scene,
            &Pose::identity(),
            &RayTable::new(&camera),
            Supersampling::default(),
        )
        .to_8bit(PixelFormat::Rgb)
        .to_rgb8();
        let world_from_card = card.world_from_card().unwrap();
        let (l, r) = (face.image_left_eye_px, face.image_right_eye_px);
        let mid = [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0];
        let mm_per_px = IPD_MM / ((r[0] - l[0]).powi(2) + (r[1] - l[1]).powi(2)).sqrt();
        // Compare the photo and the render at a grid of photo points away from the border.
        let (w, h) = original.dimensions();
        let mut total = 0.0;
        let mut n = 0;
        for gy in 1..10 {
            for gx in 1..10 {
                let p = Point2::new(w as f64 * gx as f64 / 10.0, h as f64 * gy as f64 / 10.0);
                let on_card = Point3::new((p.x - mid[0]) * mm_per_px, (p.y - mid[1]) * mm_per_px, 0.0);
                let q = camera.project(&(world_from_card * on_card)).unwrap();
                let want = bilinear(&original, p);
                let got = bilinear(&rendered, q);
                total += (0..3).map(|c| (want[c] - got[c]).abs()).sum::<f64>() / 3.0;
                n += 1;
            }
        }
        let mean = total / n as f64;
        assert!(
            mean < 8.0,
            "{name}: render differs from the photo by {mean:.1} levels on average"
        );
        // The head point is the eye midpoint on the card: its pixel lies on the segment between
        // the two rendered eyes (under perspective, not necessarily at its middle).
        let head_px = camera.project(&card.head).unwrap();
        let eye = |e: [f64; 2]| {
            let on_card = Point3::new((e[0] - mid[0]) * mm_per_px, (e[1] - mid[1]) * mm_per_px, 0.0);
            camera.project(&(world_from_card * on_card)).unwrap()
        };
        let (el, er) = (eye(l), eye(r));
        let along = (er - el).normalize();
        let t = (head_px - el).dot(&along) / (er - el).norm();
        let off_line = ((head_px - el) - along * (head_px - el).dot(&along)).norm();
        assert!(
            off_line < 0.05 && t > 0.4 && t < 0.6,
            "{name}: head pixel t = {t}, {off_line} px off"
        );
    }
}

#[test]
fn glasses_frames_are_drawn_around_the_eyes() {
    let face = photo("obama");
    let camera = Camera::Pinhole(Pinhole::new(
        ImageSize::new(320, 240),
        800.0,
        800.0,
        159.5,
        119.5,
        RadialTangential::default(),
    ));
    let card = HeadCard {
        head: Point3::new(0.0, 0.0, 500.0),
        facing: -Vector3::z(),
        up: -Vector3::y(),
    };
    let render_with = |glasses: bool| {
        let scene = Scene {
            patches: vec![card.patch(&face, glasses).unwrap()],
            heads: Vec::new(),
            background: [0.0; 3],
        };
        render(
            &scene,
            &Pose::identity(),
            &RayTable::new(&camera),
            Supersampling::default(),
        )
        .to_8bit(PixelFormat::Grey)
        .to_luma8()
    };
    let (plain, glasses) = (render_with(false), render_with(true));
    // The lower rim of the right-hand frame: 21 mm below that eye (31.5 mm right of the midpoint).
    let rim = camera.project(&Point3::new(31.5 * 0.998, 21.0, 500.0)).unwrap();
    let (x, y) = (rim.x.round() as u32, rim.y.round() as u32);
    assert!(glasses.get_pixel(x, y).0[0] < 40, "frame is dark");
    assert!(
        plain.get_pixel(x, y).0[0] > glasses.get_pixel(x, y).0[0] + 30,
        "no frame without glasses"
    );
}
