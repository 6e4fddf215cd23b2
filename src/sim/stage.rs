//! The NICO scene of the paper's protocol: the table, the numbered display lying on it in the
//! calibrated plane, and a person's head card opposite the robot looking at one target. Builds
//! the scene and its truth; renders both eyes through cached ray tables.

use super::face::{FacePhoto, HeadCard};
use super::image::LinearImage;
use super::raytable::RayTable;
use super::scene::{render, Patch, Scene, Supersampling};
use super::texture::{Board, Texture};
use super::truth::{px, PoseJson, SceneTruth, ViewTruth};
use super::SimError;
use crate::calib::Calibration;
use crate::geometry::table::{GridLayout, TablePlane};
use crate::geometry::{gaze::YawPitch, Camera, ImageSize, Mei, Pinhole, Pose};
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};

/// White border of the display around its squares, mm.
pub const DISPLAY_MARGIN_MM: f64 = 21.0;
/// Table top: a wood-coloured plane 1 mm under the display (the display is nearest).
const TABLE_COLOUR: [f32; 3] = [0.55, 0.42, 0.30];
const TABLE_DROP_MM: f64 = 1.0;
/// Table extent around the board, in table coordinates (mm): reaches under the person.
const TABLE_MIN_MM: [f64; 2] = [-600.0, -400.0];
const TABLE_MAX_MM: [f64; 2] = [900.0, 1400.0];
/// The room behind everything.
const WALL_COLOUR: [f32; 3] = [0.72, 0.74, 0.76];

/// A camera model resampled to another image size (same field of view): focal lengths, skew and
/// principal point scale with the OpenCV pixel-centre convention u' = s·(u + ½) − ½.
/// (Written here, not in `geometry`, which the simulator does not modify.)
pub fn resized(camera: &Camera, size: ImageSize) -> Camera {
    let old = camera.image_size();
    let sx = size.width as f64 / old.width as f64;
    let sy = size.height as f64 / old.height as f64;
    match camera {
        Camera::Pinhole(c) => Camera::Pinhole(Pinhole {
            size,
            fx: c.fx * sx,
            fy: c.fy * sy,
            cx: (c.cx + 0.5) * sx - 0.5,
            cy: (c.cy + 0.5) * sy - 0.5,
            distortion: c.distortion,
        }),
        Camera::Mei(c) => Camera::Mei(Mei {
            size,
            fx: c.fx * sx,
            fy: c.fy * sy,
            skew: c.skew * sx,
            cx: (c.cx + 0.5) * sx - 0.5,
            cy: (c.cy + 0.5) * sy - 0.5,
            ..c.clone()
        }),
    }
}

/// The numbered display lying in the table plane.
pub fn display_patch(table: &TablePlane, grid: GridLayout) -> Patch {
    let board = Board {
        layout: grid,
        margin_mm: DISPLAY_MARGIN_MM,
        numbered: true,
    };
    let (min_mm, max_mm) = board.bounds_mm();
    Patch {
        world_from_patch: table.camera_from_table,
        min_mm,
        max_mm,
        texture: Texture::Board(board),
    }
}

/// A calibration's rig and table, ready to render many frames.
pub struct Stage {
    pub calib: Calibration,
    pub left_rays: RayTable,
    pub right_rays: RayTable,
    display: Patch,
    table_top: Patch,
}

/// The person in one frame.
#[derive(Debug, Clone, Copy)]
pub struct Person<'a> {
    pub photo: &'a FacePhoto,
    /// Eye midpoint, left camera frame, mm.
    pub head: Point3<f64>,
    pub target: u8,
    pub glasses: bool,
}

impl Stage {
    /// `size` resamples both cameras (e.g. to 4K); `None` keeps the calibrated size.
    pub fn new(calib: &Calibration, size: Option<ImageSize>) -> Result<Self, SimError> {
        let mut calib = calib.clone();
        if let Some(size) = size {
            if size.width == 0 || size.height == 0 || size.width > 3840 || size.height > 2160 {
                return Err(SimError::Invalid(format!(
                    "image size {}x{} (1x1 to 3840x2160)",
                    size.width, size.height
                )));
            }
            calib.rig.left = resized(&calib.rig.left, size);
            calib.rig.right = resized(&calib.rig.right, size);
        }
        let display = display_patch(&calib.table, calib.grid);
        let drop = Pose::from_parts(
            Translation3::new(0.0, 0.0, -TABLE_DROP_MM),
            UnitQuaternion::identity(),
        );
        let table_top = Patch {
            world_from_patch: calib.table.camera_from_table * drop,
            min_mm: TABLE_MIN_MM,
            max_mm: TABLE_MAX_MM,
            texture: Texture::Uniform(TABLE_COLOUR),
        };
        Ok(Self {
            left_rays: RayTable::new(&calib.rig.left),
            right_rays: RayTable::new(&calib.rig.right),
            calib,
            display,
            table_top,
        })
    }

    pub fn image_size(&self) -> ImageSize {
        self.calib.rig.left.image_size()
    }

    pub fn up(&self) -> Vector3<f64> {
        table_up(&self.calib)
    }

    /// Target centre in the left camera frame.
    pub fn target_point(&self, target: u8) -> Result<Point3<f64>, SimError> {
        let c = self
            .calib
            .grid
            .target_centre(target)
            .ok_or_else(|| SimError::Invalid(format!("no target {target} on the display")))?;
        Ok(self.calib.table.camera_from_table * Point3::new(c.x, c.y, 0.0))
    }

    /// The scene with the person's card turned to the target, and its truth. Fails when the head
    /// point is not in front of both eyes.
    pub fn shot(&self, person: &Person) -> Result<(Scene, SceneTruth), SimError> {
        let target = self.target_point(person.target)?;
        let gaze = (target - person.head)
            .try_normalize(1e-9)
            .ok_or_else(|| SimError::Invalid("the head is at the target".into()))?;
        let card = HeadCard {
            head: person.head,
            facing: gaze,
            up: self.up(),
        };
        let not_upright = || SimError::Invalid("the face looks straight up or down".into());
        let patch = card.patch(person.photo, person.glasses).ok_or_else(not_upright)?;
        let camera_from_card = patch.world_from_patch;
        let left = self.view_truth(&Pose::identity(), &self.calib.rig.left, person);
        let right = self.view_truth(&self.calib.rig.right_from_left, &self.calib.rig.right, person);
        let size = self.image_size();
        let seen = |v: &ViewTruth| {
            v.head_px
                .is_some_and(|p| size.contains(&nalgebra::Point2::new(p[0], p[1])))
        };
        if !(seen(&left) && seen(&right)) {
            return Err(SimError::NotVisible {
                what: format!("head point {:?}", person.head.coords.as_slice()),
            });
        }
        let yp = YawPitch::from_vector(&gaze);
        let centre_table = self
            .calib
            .grid
            .target_centre(person.target)
            .expect("checked above");
        let truth = SceneTruth {
            target: person.target,
            glasses: person.glasses,
            photo: person.photo.name.clone(),
            head_mm: person.head.coords.into(),
            gaze_dir: gaze.into(),
            gaze_yaw_pitch_deg: [yp.yaw.to_degrees(), yp.pitch.to_degrees()],
            target_centre_mm: target.coords.into(),
            target_centre_table_mm: [centre_table.x, centre_table.y],
            camera_from_table: PoseJson::from(&self.calib.table.camera_from_table),
            camera_from_card: PoseJson::from(&camera_from_card),
            left,
            right,
        };
        let scene = Scene {
            patches: vec![self.display.clone(), self.table_top.clone(), patch],
            background: WALL_COLOUR,
        };
        Ok((scene, truth))
    }

    fn view_truth(&self, camera_from_left: &Pose, camera: &Camera, person: &Person) -> ViewTruth {
        let project = |p: &Point3<f64>| px(camera.project(&(camera_from_left * p)));
        let centres: Vec<_> = (1..=self.calib.grid.target_count() as u8)
            .map(|n| self.target_point(n).ok().and_then(|p| project(&p)))
            .collect();
        ViewTruth {
            head_px: project(&person.head),
            target_px: centres.get(person.target as usize - 1).copied().flatten(),
            target_centres_px: centres,
        }
    }

    /// Both eyes' images of a scene.
    pub fn render_pair(&self, scene: &Scene, supersampling: Supersampling) -> [LinearImage; 2] {
        [
            render(scene, &Pose::identity(), &self.left_rays, supersampling),
            render(
                scene,
                &self.calib.rig.right_from_left,
                &self.right_rays,
                supersampling,
            ),
        ]
    }
}

/// The paper's protocol position opposite the robot (`calib::default_head`), moved by `offset`
/// given in table axes (x along the board, y away from the robot, z up), mm.
pub fn head_position(calib: &Calibration, offset: &Vector3<f64>) -> Point3<f64> {
    let r = calib.table.camera_from_table.rotation;
    crate::calib::default_head(calib) + r * Vector3::new(offset.x, offset.y, 0.0) + table_up(calib) * offset.z
}

/// Unit table normal pointing to the cameras' side (up).
pub fn table_up(calib: &Calibration) -> Vector3<f64> {
    let n = calib.table.normal();
    if n.dot(&-calib.table.camera_from_table.translation.vector) >= 0.0 {
        n
    } else {
        -n
    }
}
