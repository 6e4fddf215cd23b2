//! Camera models against OpenCV (`projectPoints`, `omnidir.projectPoints`, `omnidir.undistortPoints`),
//! analytic Jacobians against finite differences, and project∘unproject round trips.

mod common;

use common::*;
use nalgebra::{DimName, Point2, Point3, Vector3};
use nico_gaze::geometry::{pose, CameraModel, ImageSize, Mei, Pinhole, RadialTangential};
use proptest::prelude::*;

const SIZE: ImageSize = ImageSize {
    width: 1280,
    height: 720,
};

fn pinhole_from(case: &serde_json::Value) -> Pinhole {
    let k = m3(&case["K"]);
    let d = vec_f(&case["dist"]);
    Pinhole::new(
        SIZE,
        k[(0, 0)],
        k[(1, 1)],
        k[(0, 2)],
        k[(1, 2)],
        RadialTangential {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        },
    )
}

fn mei_from(case: &serde_json::Value) -> Mei {
    let k = m3(&case["K"]);
    let d = vec_f(&case["D"]);
    Mei::new(
        SIZE,
        k[(0, 0)],
        k[(1, 1)],
        k[(0, 1)],
        k[(0, 2)],
        k[(1, 2)],
        f(&case["xi"]),
        RadialTangential {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: 0.0,
        },
    )
}

#[test]
fn pinhole_projection_matches_opencv_project_points() {
    let fx = fixture("pinhole_project.json");
    let mut worst: f64 = 0.0;
    for case in cases(&fx) {
        let cam = pinhole_from(case);
        let pose = pose::from_rodrigues(&v3(&case["rvec"]), &v3(&case["tvec"]));
        for (p, expected) in points3(&case["points"]).iter().zip(points2(&case["pixels"])) {
            let px = cam.project(&(pose * p)).expect("point in front of the camera");
            worst = worst.max((px - expected).norm());
        }
    }
    assert!(worst < 1e-6, "worst pinhole deviation from OpenCV {worst:e} px");
}

#[test]
fn mei_projection_matches_opencv_omnidir() {
    let fx = fixture("omnidir_project.json");
    let mut worst: f64 = 0.0;
    for case in cases(&fx) {
        let cam = mei_from(case);
        let pose = pose::from_rodrigues(&v3(&case["rvec"]), &v3(&case["tvec"]));
        for (p, expected) in points3(&case["points"]).iter().zip(points2(&case["pixels"])) {
            let px = cam
                .project(&(pose * p))
                .expect("point inside the Mei model's valid region");
            worst = worst.max((px - expected).norm());
        }
    }
    assert!(worst < 1e-6, "worst Mei deviation from OpenCV {worst:e} px");
}

#[test]
fn mei_unprojection_recovers_true_bearings_and_agrees_with_opencv_undistort() {
    let fx = fixture("omnidir_undistort.json");
    let (mut worst_truth, mut worst_opencv): (f64, f64) = (0.0, 0.0);
    for case in cases(&fx) {
        let cam = mei_from(case);
        let pixels = points2(&case["pixels"]);
        let truth: Vec<Vector3<f64>> = case["bearings"].as_array().unwrap().iter().map(v3).collect();
        let opencv = points2(&case["undistorted"]);
        for ((px, b), u) in pixels.iter().zip(&truth).zip(&opencv) {
            let bearing = cam.unproject(px).expect("pixel inside the image circle");
            worst_truth = worst_truth.max((bearing.into_inner() - b.normalize()).norm());
            let opencv_bearing = Vector3::new(u.x, u.y, 1.0).normalize();
            worst_opencv = worst_opencv.max((bearing.into_inner() - opencv_bearing).norm());
        }
    }
    assert!(
        worst_truth < 1e-9,
        "unproject vs true bearing: {worst_truth:e} rad"
    );
    // OpenCV stops its fixed-point undistortion after 20 iterations; ours runs Newton to convergence.
    assert!(
        worst_opencv < 1e-6,
        "unproject vs cv2.omnidir.undistortPoints: {worst_opencv:e} rad"
    );
}

fn assert_jacobians<C: CameraModel>(cam: &C, p: Point3<f64>)
where
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<nalgebra::U2, C::ParamCount>
        + nalgebra::allocator::Allocator<C::ParamCount>,
{
    let j = cam.project_with_jacobians(&p).expect("projectable");
    assert!((j.pixel - cam.project(&p).unwrap()).norm() < 1e-12);
    for axis in 0..3 {
        let h = 1e-5 * (1.0 + p.coords.norm());
        let mut plus = p;
        let mut minus = p;
        plus[axis] += h;
        minus[axis] -= h;
        let numeric = (cam.project(&plus).unwrap() - cam.project(&minus).unwrap()) / (2.0 * h);
        let analytic = j.d_point.column(axis);
        assert!(
            (numeric - analytic).norm() < 1e-5 * (1.0 + analytic.norm()),
            "d/dpoint[{axis}]: {numeric} vs {analytic}"
        );
    }
    let params = cam.params();
    for k in 0..C::ParamCount::dim() {
        let h = 1e-6 * (1.0 + params[k].abs());
        let mut plus = params.clone();
        let mut minus = params.clone();
        plus[k] += h;
        minus[k] -= h;
        let numeric = (cam.with_params(&plus).project(&p).unwrap()
            - cam.with_params(&minus).project(&p).unwrap())
            / (2.0 * h);
        let analytic = j.d_params.column(k);
        assert!(
            (numeric - analytic).norm() < 1e-5 * (1.0 + analytic.norm()),
            "d/dparam[{k}]: {numeric} vs {analytic}"
        );
    }
}

fn example_mei() -> Mei {
    Mei::new(
        SIZE,
        1350.0,
        1348.0,
        0.4,
        642.5,
        357.5,
        1.2,
        RadialTangential {
            k1: -0.12,
            k2: 0.03,
            p1: 1e-4,
            p2: -2e-4,
            k3: 0.0,
        },
    )
}

fn example_pinhole() -> Pinhole {
    Pinhole::new(
        SIZE,
        900.0,
        905.0,
        640.0,
        360.0,
        RadialTangential {
            k1: -0.2,
            k2: 0.05,
            p1: 1e-3,
            p2: -5e-4,
            k3: -0.01,
        },
    )
}

#[test]
fn analytic_jacobians_match_finite_differences() {
    for p in [
        Point3::new(100.0, -50.0, 600.0),
        Point3::new(-400.0, 300.0, 500.0),
        Point3::new(10.0, 5.0, 2000.0),
    ] {
        assert_jacobians(&example_mei(), p);
        assert_jacobians(&example_pinhole(), p);
    }
}

#[test]
fn points_outside_a_model_have_no_projection() {
    assert!(example_pinhole()
        .project(&Point3::new(0.0, 0.0, -100.0))
        .is_none());
    assert!(example_pinhole().project(&Point3::new(10.0, 0.0, 0.0)).is_none());
    // ξ = 1.2: points with Zs < −1/ξ lie beyond the model's horizon (the projection would fold back).
    assert!(example_mei().project(&Point3::new(10.0, 0.0, -100.0)).is_none());
    assert!(example_mei().project(&Point3::origin()).is_none());
    // A Mei camera with ξ > 1 still sees somewhat behind its image plane.
    assert!(example_mei().project(&Point3::new(100.0, 0.0, -10.0)).is_some());
}

proptest! {
    #[test]
    fn mei_unproject_then_project_is_identity(u in 0.0f64..1279.0, v in 0.0f64..719.0) {
        let cam = example_mei();
        let px = Point2::new(u, v);
        let b = cam.unproject(&px).expect("every pixel of this lens has a bearing");
        let back = cam.project(&Point3::from(b.into_inner() * 750.0)).unwrap();
        prop_assert!((back - px).norm() < 1e-7, "{px} -> {back}");
    }

    #[test]
    fn pinhole_unproject_then_project_is_identity(u in 0.0f64..1279.0, v in 0.0f64..719.0) {
        let cam = example_pinhole();
        let px = Point2::new(u, v);
        let b = cam.unproject(&px).expect("inside the invertible region");
        let back = cam.project(&Point3::from(b.into_inner() * 750.0)).unwrap();
        prop_assert!((back - px).norm() < 1e-7, "{px} -> {back}");
    }

    #[test]
    fn mei_project_then_unproject_recovers_the_bearing(x in -1.0f64..1.0, y in -0.6f64..0.6, depth in 100.0f64..5000.0) {
        let cam = example_mei();
        let p = Point3::from(Vector3::new(x, y, 1.0).normalize() * depth);
        let px = cam.project(&p).unwrap();
        let b = cam.unproject(&px).unwrap();
        // Chord distance, not `angle` (acos loses half the digits near 0).
        prop_assert!((b.into_inner() - p.coords.normalize()).norm() < 1e-12);
    }
}
