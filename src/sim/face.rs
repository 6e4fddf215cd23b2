//! Faces from real photographs, in two forms: the 3D head built from the photo's face mesh
//! (`head::HeadModel`, when `<name>.mesh.json` lies beside the photo), whose eyes turn to the
//! target, and the older flat "head card" turned to face the target, whose gaze truth holds only
//! as far as the photo's subject looked into the lens (see `truth::SceneTruth::gaze_dir`).

use super::head::{FaceScan, HeadModel};
use super::image::load;
use super::scene::Patch;
use super::texture::{Glasses, Photo, Texture};
use super::SimError;
use crate::geometry::Pose;
use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Mean adult interpupillary distance: it sets the card's scale (mm per photo pixel).
pub const IPD_MM: f64 = 63.0;

/// The eye file next to a photo (`tests/data/<name>.toml`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EyesFile {
    photo: String,
    image_left_eye_px: [f64; 2],
    image_right_eye_px: [f64; 2],
}

/// A face photo with its measured eye centres, as two ready textures (with and without glasses).
#[derive(Debug, Clone)]
pub struct FacePhoto {
    /// File stem of the photo, e.g. "obama": recorded in the truth.
    pub name: String,
    pub path: PathBuf,
    pub image_left_eye_px: [f64; 2],
    pub image_right_eye_px: [f64; 2],
    plain: Arc<Photo>,
    glasses: Arc<Photo>,
    /// The drawn glasses, in card mm (= head-frame x, y near the eyes).
    pub glasses_drawn: Option<Glasses>,
    /// The 3D head, when the photo's face mesh was measured.
    pub head: Option<Arc<HeadModel>>,
}

impl FacePhoto {
    /// Loads the eye file and the photo it names (relative to the eye file).
    pub fn load(eyes_file: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(eyes_file).map_err(|source| SimError::Read {
            path: eyes_file.to_owned(),
            source,
        })?;
        let eyes: EyesFile = toml::from_str(&text).map_err(|e| SimError::Parse {
            path: eyes_file.to_owned(),
            message: e.to_string(),
        })?;
        let path = eyes_file.parent().unwrap_or(Path::new(".")).join(&eyes.photo);
        let rgb = load(&path)?.to_rgb8();
        let (l, r) = (eyes.image_left_eye_px, eyes.image_right_eye_px);
        let ipd_px = ((r[0] - l[0]).powi(2) + (r[1] - l[1]).powi(2)).sqrt();
        let inside = |p: [f64; 2]| {
            p[0] >= 0.0 && p[1] >= 0.0 && p[0] < rgb.width() as f64 && p[1] < rgb.height() as f64
        };
        if !(ipd_px >= 4.0 && inside(l) && inside(r) && r[0] > l[0]) {
            return Err(SimError::Parse {
                path: eyes_file.to_owned(),
                message: "eye positions must lie in the photo, left of each other and ≥ 4 px apart".into(),
            });
        }
        let mm_per_px = IPD_MM / ipd_px;
        let origin_px = [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0];
        let to_mm = |p: [f64; 2]| {
            [
                ((p[0] - origin_px[0]) * mm_per_px) as f32,
                ((p[1] - origin_px[1]) * mm_per_px) as f32,
            ]
        };
        let plain = Photo {
            width: rgb.width(),
            height: rgb.height(),
            rgb: rgb.into_raw(),
            origin_px,
            mm_per_px,
            glasses: None,
        };
        let glasses = Photo {
            glasses: Some(Glasses {
                left_eye_mm: to_mm(l),
                right_eye_mm: to_mm(r),
                radius_mm: 21.0,
                line_mm: 3.0,
            }),
            ..plain.clone()
        };
        let glasses_drawn = glasses.glasses;
        let scan_path = eyes_file.with_extension("mesh.json");
        let plain = Arc::new(plain);
        let head = match scan_path.exists() {
            true => Some(Arc::new(HeadModel::new(
                Arc::clone(&plain),
                &FaceScan::load(&scan_path)?,
                mm_per_px,
            )?)),
            false => None,
        };
        Ok(Self {
            name: path
                .file_stem()
                .map_or("photo".into(), |s| s.to_string_lossy().into_owned()),
            path,
            image_left_eye_px: l,
            image_right_eye_px: r,
            plain,
            glasses: Arc::new(glasses),
            glasses_drawn,
            head,
        })
    }

    pub fn texture(&self, glasses: bool) -> &Arc<Photo> {
        if glasses {
            &self.glasses
        } else {
            &self.plain
        }
    }
}

/// Where the card is and which way the face points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadCard {
    /// Eye midpoint (the card's origin), left camera frame, mm.
    pub head: Point3<f64>,
    /// Unit direction the face looks along (the card normal, out of the photo).
    pub facing: Vector3<f64>,
    /// World up (the table normal, towards the camera side): keeps the photo upright.
    pub up: Vector3<f64>,
}

impl HeadCard {
    /// World ← card: +x photo right, +y photo down, +z into the photo (the face looks along −z).
    /// `None` when the face looks straight up or down (no upright orientation).
    pub fn world_from_card(&self) -> Option<Pose> {
        let z = -self.facing.try_normalize(1e-12)?;
        let down = -self.up;
        let y = (down - z * down.dot(&z)).try_normalize(1e-6)?;
        let x = y.cross(&z);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Some(Pose::from_parts(
            Translation3::from(self.head.coords),
            UnitQuaternion::from_rotation_matrix(&r),
        ))
    }

    pub fn patch(&self, photo: &FacePhoto, glasses: bool) -> Option<Patch> {
        let texture = photo.texture(glasses).clone();
        let (min_mm, max_mm) = texture.bounds_mm();
        Some(Patch {
            world_from_patch: self.world_from_card()?,
            min_mm,
            max_mm,
            texture: Texture::Photo(texture),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn card_faces_its_direction_upright() {
        let card = HeadCard {
            head: Point3::new(10.0, -20.0, 1000.0),
            facing: Vector3::new(0.0, 0.3, -1.0).normalize(),
            up: -Vector3::y(),
        };
        let pose = card.world_from_card().unwrap();
        let normal_out = pose.rotation * -Vector3::z();
        assert!((normal_out - card.facing).norm() < 1e-12);
        let photo_down = pose.rotation * Vector3::y();
        assert!(photo_down.dot(&Vector3::y()) > 0.9, "photo down is world down");
        // Seen from the camera (the face looks at it), photo right is image right: not mirrored.
        assert!((pose.rotation * Vector3::x()).x > 0.99);
        assert_eq!(pose * Point3::origin(), card.head);
        let straight_down = HeadCard {
            facing: Vector3::y(),
            ..card
        };
        assert!(straight_down.world_from_card().is_none());
    }

    #[test]
    fn loading_reports_missing_and_bad_files() {
        let missing = FacePhoto::load(Path::new("/nonexistent/face.toml")).unwrap_err();
        assert!(matches!(missing, SimError::Read { .. }), "{missing}");
        let dir = std::env::temp_dir().join(format!("nico-face-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let eyes = dir.join("x.toml");
        std::fs::write(
            &eyes,
            "photo = \"x.png\"\nimage_left_eye_px = [1, 1]\nimage_right_eye_px = [9, 1]\n",
        )
        .unwrap();
        let no_photo = FacePhoto::load(&eyes).unwrap_err();
        assert!(no_photo.to_string().contains("x.png"), "{no_photo}");
        std::fs::write(&eyes, "photo = 3\n").unwrap();
        assert!(matches!(
            FacePhoto::load(&eyes).unwrap_err(),
            SimError::Parse { .. }
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
