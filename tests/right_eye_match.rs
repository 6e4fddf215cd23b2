//! The right view's eye midpoint by epipolar match instead of a second face mesh (issue #13 §3):
//! on the bundled stream, with the renderer's head point as truth, the matched head points are
//! as good as the two meshes' (the same frames, the same left mesh), every tracked frame gets
//! one, and the gaze ray it starts is unchanged.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use nico_gaze::pipeline::{config::RightEye, FrameOutcome, PipelineConfig, Profile};

const FRAMES: usize = 50;

fn run(right_eye: RightEye) -> Vec<FrameOutcome> {
    let frames = replay_frames(FRAMES);
    let mut p = pipeline_with(PipelineConfig {
        models_dir: repo().join("models"),
        profile: Profile::Light,
        right_eye,
        ..PipelineConfig::default()
    });
    p.with_workers(|p| {
        frames
            .iter()
            .enumerate()
            .map(|(i, f)| p.process(&f.left, &f.right, i as u64 * 100_000).unwrap())
            .collect()
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn matched_head_points_are_as_good_as_two_meshes() {
    let truth = replay_truth();
    let truth_head = |i: usize| {
        let h = &truth["frames"][i]["truth"]["head_mm"];
        Point3::new(f(&h[0]), f(&h[1]), f(&h[2]))
    };
    let errors = |outs: &[FrameOutcome]| -> Vec<f64> {
        outs.iter()
            .enumerate()
            .filter_map(|(i, o)| o.head.map(|h| (h - truth_head(i)).norm()))
            .collect()
    };
    let (mesh, matched) = (run(RightEye::Mesh), run(RightEye::EpipolarMatch));
    let (e_mesh, e_match) = (errors(&mesh), errors(&matched));
    let gaze_apart: Vec<f64> = mesh
        .iter()
        .zip(&matched)
        .filter_map(|(a, b)| {
            let (a, b): (Vector3<f64>, Vector3<f64>) = (a.direction?, b.direction?);
            Some(a.angle(&b).to_degrees())
        })
        .collect();
    println!(
        "head point error vs truth over {FRAMES} frames: two meshes {} frames, median {:.1} mm, max {:.1}; \
         epipolar match {} frames, median {:.1} mm, max {:.1}; gaze directions apart: median {:.3}°, max {:.3}°",
        e_mesh.len(),
        median(e_mesh.clone()),
        e_mesh.iter().copied().fold(0.0, f64::max),
        e_match.len(),
        median(e_match.clone()),
        e_match.iter().copied().fold(0.0, f64::max),
        median(gaze_apart.clone()),
        gaze_apart.iter().copied().fold(0.0, f64::max),
    );
    assert!(
        e_mesh.len() >= FRAMES * 9 / 10,
        "two meshes gave {} head points",
        e_mesh.len()
    );
    assert!(
        e_match.len() >= e_mesh.len(),
        "the match lost head points: {} vs {}",
        e_match.len(),
        e_mesh.len()
    );
    assert!(
        median(e_match.clone()) <= median(e_mesh.clone()) + 2.0,
        "matched head points are worse: median {:.1} vs {:.1} mm",
        median(e_match),
        median(e_mesh)
    );
    assert!(
        median(gaze_apart) < 0.5,
        "the gaze network saw other crops: the left mesh must be the same in both runs"
    );
    assert!(
        matched.iter().filter(|o| o.detected).count() <= 2,
        "matches failed and forced detections"
    );
}

/// A right view that stops showing the face (covered, a failed camera giving grey frames): the
/// match is refused, that frame has no head point (invalid geometry, no gaze), and the next
/// frame detects afresh instead of tracking on.
#[test]
fn a_refused_match_gives_no_head_point_and_the_next_frame_detects() {
    let frames = replay_frames(3);
    let mut p = pipeline_with(PipelineConfig {
        models_dir: repo().join("models"),
        profile: Profile::Light,
        right_eye: RightEye::EpipolarMatch,
        ..PipelineConfig::default()
    });
    let mut grey = frames[1].right.clone();
    grey.as_raw_mut().fill(128);
    let outs: Vec<FrameOutcome> = p.with_workers(|p| {
        [
            (&frames[0].left, &frames[0].right),
            (&frames[1].left, &grey),
            (&frames[2].left, &frames[2].right),
        ]
        .iter()
        .enumerate()
        .map(|(i, (l, r))| p.process(l, r, i as u64 * 100_000).unwrap())
        .collect()
    });
    assert!(
        outs[0].detected && outs[0].head.is_some(),
        "the first frame detects and triangulates"
    );
    assert!(
        !outs[1].detected && outs[1].face,
        "the second frame tracks the left face"
    );
    assert!(outs[1].head.is_none() && outs[1].invalid_geometry && outs[1].direction.is_none());
    assert!(outs[2].detected, "after a refused match the next frame detects");
    assert!(outs[2].head.is_some(), "and finds the head again");
}
