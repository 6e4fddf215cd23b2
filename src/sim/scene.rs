//! Scenes of textured planar patches and 3D heads, and the ray caster that renders them through
//! a camera's [`RayTable`]: per sample, the nearest hit (ray–plane intersection within a patch's
//! bounds, or a head's surfaces) gives the colour; pixels are box-filtered over a grid of
//! sub-pixel samples.

use super::head::PosedHead;
use super::image::LinearImage;
use super::raytable::{interpolate, RayTable};
use super::texture::{Rgb, Texture};
use crate::geometry::Pose;
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

/// A flat rectangle: patch coordinates (u, v) ∈ [min, max] (mm) on its z = 0 plane, placed in the
/// world (the left camera frame) by `world_from_patch`.
#[derive(Debug, Clone)]
pub struct Patch {
    pub world_from_patch: Pose,
    pub min_mm: [f64; 2],
    pub max_mm: [f64; 2],
    pub texture: Texture,
}

#[derive(Debug, Clone)]
pub struct Scene {
    pub patches: Vec<Patch>,
    pub heads: Vec<PosedHead>,
    /// Colour of rays that hit nothing (the room).
    pub background: Rgb,
}

/// How many samples per pixel. `Fixed(n)` takes n×n everywhere; `Adaptive(n)` takes the four
/// pixel corners (shared with the neighbours) and the centre, and only where these disagree by
/// more than [`ADAPTIVE_THRESHOLD`] the full n×n grid: flat regions cost about one sample per pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Supersampling {
    Fixed(u32),
    Adaptive(u32),
}

impl Default for Supersampling {
    fn default() -> Self {
        Supersampling::Adaptive(4)
    }
}

/// Largest channel spread of the five probe samples for which a pixel counts as flat.
pub const ADAPTIVE_THRESHOLD: f32 = 1.0 / 255.0;

/// Colour of pixels outside the camera model's image region.
const NO_PREIMAGE: Rgb = [0.0; 3];

/// Rows per parallel work item: large enough to amortise the shared corner row, small enough
/// to balance two cores.
const BAND_ROWS: usize = 8;

/// A patch moved into the camera frame, as the few dot products the inner loop needs.
struct Placed<'a> {
    normal: [f32; 3],
    normal_offset: f32,
    ex: [f32; 3],
    ex_offset: f32,
    ey: [f32; 3],
    ey_offset: f32,
    min: [f32; 2],
    max: [f32; 2],
    texture: &'a Texture,
}

fn dot(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl<'a> Placed<'a> {
    fn new(patch: &'a Patch, camera_from_world: &Pose) -> Self {
        let camera_from_patch = camera_from_world * patch.world_from_patch;
        let r = camera_from_patch.rotation;
        let origin = camera_from_patch * Point3::origin();
        let (ex, ey, n) = (r * Vector3::x(), r * Vector3::y(), r * Vector3::z());
        Self {
            normal: f32x3(&n),
            normal_offset: n.dot(&origin.coords) as f32,
            ex: f32x3(&ex),
            ex_offset: ex.dot(&origin.coords) as f32,
            ey: f32x3(&ey),
            ey_offset: ey.dot(&origin.coords) as f32,
            min: [patch.min_mm[0] as f32, patch.min_mm[1] as f32],
            max: [patch.max_mm[0] as f32, patch.max_mm[1] as f32],
            texture: &patch.texture,
        }
    }
}

/// A head seen from one camera: the ray's origin and rotation into the head frame.
struct PlacedHead<'a> {
    origin: [f32; 3],
    rotation: [[f32; 3]; 3],
    head: &'a PosedHead,
}

impl<'a> PlacedHead<'a> {
    fn new(head: &'a PosedHead, camera_from_world: &Pose) -> Self {
        let head_from_camera = (camera_from_world * head.world_from_head).inverse();
        let m = head_from_camera.rotation.to_rotation_matrix();
        Self {
            origin: f32x3(&head_from_camera.translation.vector),
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)] as f32)),
            head,
        }
    }

    fn trace(&self, d: &[f32; 3]) -> Option<(f32, Rgb)> {
        let dh = self.rotation.map(|row| dot(&row, d));
        self.head.trace(&self.origin, &dh)
    }
}

/// One camera's view of a scene, ready to sample.
struct View<'a> {
    placed: Vec<Placed<'a>>,
    heads: Vec<PlacedHead<'a>>,
    background: Rgb,
}

impl View<'_> {
    /// Colour along a bearing from the camera centre.
    fn shade(&self, d: &[f32; 3]) -> Rgb {
        if d[0].is_nan() {
            return NO_PREIMAGE;
        }
        let mut best: Option<(f32, &Placed, f32, f32)> = None;
        for p in &self.placed {
            let t = p.normal_offset / dot(&p.normal, d);
            if t.is_nan() || t <= 0.0 || best.is_some_and(|b| b.0 <= t) {
                continue;
            }
            let u = t * dot(&p.ex, d) - p.ex_offset;
            let v = t * dot(&p.ey, d) - p.ey_offset;
            if u >= p.min[0] && u <= p.max[0] && v >= p.min[1] && v <= p.max[1] {
                best = Some((t, p, u, v));
            }
        }
        let mut colour = best.map(|(t, p, u, v)| (t, p.texture.sample(u, v)));
        for head in &self.heads {
            if let Some((t, c)) = head.trace(d) {
                if colour.is_none_or(|(best_t, _)| t < best_t) {
                    colour = Some((t, c));
                }
            }
        }
        colour.map_or(self.background, |(_, c)| c)
    }

    fn grid(&self, corners: &[[f32; 3]; 4], n: u32) -> Rgb {
        let mut sum = [0.0f32; 3];
        let step = 1.0 / n as f32;
        for sy in 0..n {
            for sx in 0..n {
                let d = interpolate(corners, (sx as f32 + 0.5) * step, (sy as f32 + 0.5) * step);
                let c = self.shade(&d);
                for k in 0..3 {
                    sum[k] += c[k];
                }
            }
        }
        let w = step * step;
        sum.map(|s| s * w)
    }
}

/// Renders a scene through a camera at `camera_from_world` (identity for the left eye, the rig's
/// `right_from_left` for the right one), whose bearings are `rays`.
pub fn render(
    scene: &Scene,
    camera_from_world: &Pose,
    rays: &RayTable,
    supersampling: Supersampling,
) -> LinearImage {
    let view = View {
        placed: scene
            .patches
            .iter()
            .map(|p| Placed::new(p, camera_from_world))
            .collect(),
        heads: scene
            .heads
            .iter()
            .map(|h| PlacedHead::new(h, camera_from_world))
            .collect(),
        background: scene.background,
    };
    let size = rays.size();
    let (w, h) = (size.width as usize, size.height as usize);
    let mut image = LinearImage::new(size.width, size.height);
    image
        .pixels
        .par_chunks_mut(w * BAND_ROWS)
        .enumerate()
        .for_each(|(band, out)| {
            let j0 = band * BAND_ROWS;
            let rows = out.len() / w;
            match supersampling {
                Supersampling::Fixed(n) => {
                    for (k, px) in out.iter_mut().enumerate() {
                        *px = view.grid(&rays.pixel_corners(k % w, j0 + k / w), n.max(1));
                    }
                }
                Supersampling::Adaptive(n) => adaptive_band(&view, rays, j0, rows, w, n.max(1), out),
            }
        });
    debug_assert_eq!(image.pixels.len(), w * h);
    image
}

fn adaptive_band(view: &View, rays: &RayTable, j0: usize, rows: usize, w: usize, n: u32, out: &mut [Rgb]) {
    let stride = w + 1;
    let mut lattice = Vec::with_capacity(stride * (rows + 1));
    for j in j0..=j0 + rows {
        lattice.extend((0..=w).map(|i| view.shade(&rays.corner(i, j))));
    }
    for (k, px) in out.iter_mut().enumerate() {
        let (i, jj) = (k % w, k / w);
        let corners = rays.pixel_corners(i, j0 + jj);
        let centre = view.shade(&interpolate(&corners, 0.5, 0.5));
        let base = jj * stride + i;
        let probes = [
            lattice[base],
            lattice[base + 1],
            lattice[base + stride],
            lattice[base + stride + 1],
            centre,
        ];
        let flat = (0..3).all(|c| {
            let (lo, hi) = probes
                .iter()
                .fold((f32::MAX, f32::MIN), |(lo, hi), p| (lo.min(p[c]), hi.max(p[c])));
            hi - lo <= ADAPTIVE_THRESHOLD
        });
        *px = if flat {
            std::array::from_fn(|c| probes.iter().map(|p| p[c]).sum::<f32>() / 5.0)
        } else {
            view.grid(&corners, n)
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Camera, ImageSize, Pinhole, RadialTangential};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn camera(w: u32, h: u32, f: f64) -> RayTable {
        RayTable::new(&Camera::Pinhole(Pinhole::new(
            ImageSize::new(w, h),
            f,
            f,
            (w as f64 - 1.0) / 2.0,
            (h as f64 - 1.0) / 2.0,
            RadialTangential::default(),
        )))
    }

    fn square(z: f64, half: f64, colour: Rgb) -> Patch {
        Patch {
            world_from_patch: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, z),
                UnitQuaternion::identity(),
            ),
            min_mm: [-half, -half],
            max_mm: [half, half],
            texture: Texture::Uniform(colour),
        }
    }

    #[test]
    fn nearest_patch_wins_and_misses_show_the_background() {
        // 20×20 px, f = 10: pixel i spans x/z ∈ [(i − 10)/10, (i − 9)/10]. A near red square
        // (|x/z| ≤ 0.15) in front of a far green one (|x/z| ≤ 0.3).
        let rays = camera(20, 20, 10.0);
        let scene = Scene {
            patches: vec![
                square(200.0, 60.0, [0.0, 1.0, 0.0]),
                square(100.0, 15.0, [1.0, 0.0, 0.0]),
            ],
            heads: Vec::new(),
            background: [0.0, 0.0, 1.0],
        };
        let img = render(&scene, &Pose::identity(), &rays, Supersampling::Fixed(4));
        let at = |i: u32, j: u32| img.pixels[(j * 20 + i) as usize];
        assert_eq!(at(10, 10), [1.0, 0.0, 0.0], "near patch in the middle");
        assert_eq!(at(7, 10), [0.0, 1.0, 0.0], "only the far patch");
        assert_eq!(at(6, 10), [0.0, 0.0, 1.0], "just outside the far patch");
        assert_eq!(at(0, 0), [0.0, 0.0, 1.0], "outside everything");
    }

    #[test]
    fn edges_are_box_filtered_by_the_sample_grid() {
        // Square edges at x/z = ±0.25: pixels 7 ([-0.3, -0.2]) and 12 ([0.2, 0.3]) are half covered.
        let rays = camera(20, 20, 10.0);
        let scene = Scene {
            patches: vec![square(100.0, 25.0, [1.0; 3])],
            heads: Vec::new(),
            background: [0.0; 3],
        };
        for ss in [Supersampling::Fixed(4), Supersampling::Adaptive(4)] {
            let img = render(&scene, &Pose::identity(), &rays, ss);
            let row: Vec<f32> = (0..20).map(|i| img.pixels[10 * 20 + i][0]).collect();
            assert!((row[12] - 0.5).abs() < 1e-6, "{ss:?}: {row:?}");
            assert_eq!(row[11], 1.0);
            assert_eq!(row[13], 0.0);
            assert!((row[7] - 0.5).abs() < 1e-6, "left edge at x = -25 mm");
        }
    }

    #[test]
    fn a_patch_behind_the_camera_is_invisible() {
        let rays = camera(8, 8, 4.0);
        let scene = Scene {
            patches: vec![square(-100.0, 1000.0, [1.0; 3])],
            heads: Vec::new(),
            background: [0.25; 3],
        };
        let img = render(&scene, &Pose::identity(), &rays, Supersampling::Adaptive(4));
        assert!(img.pixels.iter().all(|p| *p == [0.25; 3]));
    }
}
