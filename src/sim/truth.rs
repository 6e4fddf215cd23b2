//! What a rendered frame shows, exactly: the serialised truth written beside every image.
//! Coordinates are the left camera frame (mm) and pixels of each eye (pixel centres at integers),
//! all computed with the geometry's `project`, never measured from the image.

use crate::geometry::{pose, Pose};
use nalgebra::{Matrix3, Point2, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid transform as in the calibration file: row-major rotation, translation in mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseJson {
    pub rotation: [[f64; 3]; 3],
    pub translation_mm: [f64; 3],
}

impl From<&Pose> for PoseJson {
    fn from(p: &Pose) -> Self {
        let r = p.rotation.to_rotation_matrix();
        let m = r.matrix();
        Self {
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)])),
            translation_mm: p.translation.vector.into(),
        }
    }
}

impl PoseJson {
    pub fn to_pose(&self) -> Pose {
        let r = Matrix3::from_fn(|i, j| self.rotation[i][j]);
        pose::from_matrix(&r, &Vector3::from(self.translation_mm))
    }
}

pub fn px(p: Option<Point2<f64>>) -> Option<[f64; 2]> {
    p.map(|p| [p.x, p.y])
}

/// One eye's truth for a scene frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewTruth {
    /// The head point's pixel (`null` when it has no projection).
    pub head_px: Option<[f64; 2]>,
    /// The looked-at target's centre pixel.
    pub target_px: Option<[f64; 2]>,
    /// Every target centre's pixel; entry k is target k + 1.
    pub target_centres_px: Vec<Option<[f64; 2]>>,
}

/// Truth of one stereo frame of the NICO scene (display + person).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneTruth {
    /// Target number (1–20) the person looks at; 0 while looking at the robot.
    pub target: u8,
    /// The person looks at the robot (the cameras' midpoint) rather than at a square.
    #[serde(default)]
    pub looking_at_robot: bool,
    /// How far the lids are closed (0 open … 1 shut, a blink).
    #[serde(default)]
    pub blink: f64,
    /// Whether the card wears the drawn glasses (the paper's protocol: targets 11–20).
    pub glasses: bool,
    /// Photo name on the head card.
    pub photo: String,
    /// Head point: the eye midpoint on the card, left camera frame, mm.
    pub head_mm: [f64; 3],
    /// Unit gaze direction, left camera frame: from the head point to the target centre. It is the
    /// card normal. As gaze truth for the *image* it holds only approximately: the photo's subject
    /// looks into the photographer's lens (so their eyes point along the face normal up to a few
    /// degrees), the face is flat (no relief, no parallax between eyes and nose), and there is no
    /// eye-in-head rotation: the whole head turns to the target.
    pub gaze_dir: [f64; 3],
    /// The same direction as the paper's (yaw, pitch) in the left camera frame, degrees.
    pub gaze_yaw_pitch_deg: [f64; 2],
    /// Target centre, left camera frame and table coordinates (mm). While looking at the robot:
    /// the cameras' midpoint, and the table point below it.
    pub target_centre_mm: [f64; 3],
    pub target_centre_table_mm: [f64; 2],
    /// Table plane pose (table → left camera), as in the calibration file.
    pub camera_from_table: PoseJson,
    /// Head card pose (card → left camera): +x photo right, +y photo down, +z into the photo.
    /// For a 3D head, the head frame (same axes; origin at the midpoint of the eye corners).
    pub camera_from_card: PoseJson,
    /// 3D heads only: how the eyes were rendered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eyes: Option<EyesTruth>,
    pub left: ViewTruth,
    pub right: ViewTruth,
}

/// The rendered eyes of a 3D head, left camera frame: the eyeball centres and unit axes of the
/// eye on the image's left and right (when the person faces the robot). The visual axes meet
/// at the target; the optical axes (the iris centres) are turned from them by angle kappa.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EyesTruth {
    pub centres_mm: [[f64; 3]; 2],
    pub visual_axes: [[f64; 3]; 2],
    pub optical_axes: [[f64; 3]; 2],
    /// Unit direction the face points (head −z).
    pub head_facing: [f64; 3],
    /// Eye-in-head rotation of the eyes' mean visual axis, degrees: yaw towards the photo's
    /// right (+x of the head, the person's left), pitch down.
    pub eye_in_head_yaw_pitch_deg: [f64; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trips_through_json_form() {
        let p = pose::from_rodrigues(&Vector3::new(0.1, -0.2, 0.3), &Vector3::new(1.0, 2.0, 3.0));
        let back = PoseJson::from(&p).to_pose();
        assert!((back.to_homogeneous() - p.to_homogeneous()).norm() < 1e-12);
        let m = PoseJson::from(&p).rotation;
        let r = pose::rotation_from_rodrigues(&Vector3::new(0.1, -0.2, 0.3));
        assert!((m[0][1] - r[(0, 1)]).abs() < 1e-12, "row-major");
    }
}
