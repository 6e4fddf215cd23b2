//! Mei renders bend straight board edges exactly as the model says: the black/white transition
//! measured in each image column lies within 0.1 px of the projected edge, while the edge curves
//! by many pixels away from a straight chord.

use nalgebra::{Point3, Vector3};
use nico_gaze::calib::Calibration;
use nico_gaze::geometry::{pose, table::GridLayout, Camera, Pose};
use nico_gaze::sim::{
    calibset::board_patch,
    image::PixelFormat,
    raytable::RayTable,
    scene::{render, Scene, Supersampling},
};
use std::path::PathBuf;

const LAYOUT: GridLayout = GridLayout {
    inner_cols: 9,
    inner_rows: 6,
    square_mm: 45.0,
};

/// Image column where the projected edge point at board x is, and its row.
fn project(camera: &Camera, camera_from_board: &Pose, x: f64, y: f64) -> (f64, f64) {
    let p = camera
        .project(&(camera_from_board * Point3::new(x, y, 0.0)))
        .unwrap();
    (p.x, p.y)
}

/// Row of the edge y = const at image column u, by bisection on board x within [x0, x1].
fn edge_row_at(camera: &Camera, pose: &Pose, y: f64, u: f64, (mut x0, mut x1): (f64, f64)) -> f64 {
    let increasing = project(camera, pose, x1, y).0 > project(camera, pose, x0, y).0;
    for _ in 0..60 {
        let xm = 0.5 * (x0 + x1);
        if (project(camera, pose, xm, y).0 < u) == increasing {
            x0 = xm;
        } else {
            x1 = xm;
        }
    }
    project(camera, pose, 0.5 * (x0 + x1), y).1
}

#[test]
fn mei_edges_curve_as_projected() {
    let calib = Calibration::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("calib/example-nico.toml"))
        .unwrap();
    let camera = calib.rig.left;
    // A 450×315 mm board 330 mm ahead, rolled 4° so edges cross the pixel grid.
    let rotation = pose::from_rodrigues(&Vector3::new(0.08, -0.1, 4f64.to_radians()), &Vector3::zeros());
    let centre = Vector3::new(4.0 * 45.0, 2.5 * 45.0, 0.0);
    let pose = Pose::from_parts(
        (Vector3::new(0.0, 0.0, 330.0) - rotation * centre).into(),
        rotation.rotation,
    );
    let scene = Scene {
        patches: vec![board_patch(LAYOUT, 20.0, pose)],
        heads: Vec::new(),
        background: [0.5; 3],
    };
    let img = render(
        &scene,
        &Pose::identity(),
        &RayTable::new(&camera),
        Supersampling::Fixed(8),
    );
    let grey = img.to_8bit(PixelFormat::Grey).to_luma8();
    let (black, white) = (0.03 * 255.0, 0.95 * 255.0);
    let s = LAYOUT.square_mm;
    let mut worst = 0.0f64;
    let mut checked = 0;
    let mut largest_sagitta = 0.0f64;
    for r in 1..LAYOUT.inner_rows {
        let y = s * r as f64;
        // The edge between board rows: from the left end of the squares to the right end.
        let (ua, va) = project(&camera, &pose, -s, y);
        let (ub, vb) = project(&camera, &pose, s * LAYOUT.inner_cols as f64, y);
        for col in 0..=LAYOUT.inner_cols {
            // The middle half of square column `col`'s stretch of the edge, away from junctions.
            let x0 = (col as f64 - 0.75) * s;
            let x1 = (col as f64 - 0.25) * s;
            // Above the edge (board row r) the square (col, r) is black when col + r is even.
            let top_black = (col + r) % 2 == 0;
            let (u0, u1) = (project(&camera, &pose, x0, y).0, project(&camera, &pose, x1, y).0);
            for u in (u0.min(u1).ceil() as i64)..=(u0.max(u1).floor() as i64) {
                let v_true = edge_row_at(&camera, &pose, y, u as f64, (x0, x1));
                // Σ of "above-edge" coverage over a window = edge position − window start.
                let j0 = v_true.round() as i64 - 6;
                let coverage: f64 = (j0..j0 + 13)
                    .map(|j| {
                        let g = grey.get_pixel(u as u32, j as u32).0[0] as f64;
                        let f = (g - white) / (black - white);
                        if top_black {
                            f
                        } else {
                            1.0 - f
                        }
                    })
                    .sum();
                let v_measured = j0 as f64 - 0.5 + coverage;
                worst = worst.max((v_measured - v_true).abs());
                checked += 1;
                let chord = va + (vb - va) * (u as f64 - ua) / (ub - ua);
                largest_sagitta = largest_sagitta.max((v_true - chord).abs());
            }
        }
    }
    eprintln!("{checked} edge samples: worst {worst:.4} px from projection; edges bend up to {largest_sagitta:.1} px");
    assert!(checked > 1000, "only {checked} samples");
    assert!(
        largest_sagitta > 10.0,
        "the board edges should curve visibly, bent {largest_sagitta} px"
    );
    assert!(worst < 0.1, "edge {worst} px from the projected curve");
}
