//! One frame through every stage: faces in both eyes → stereo match → landmarks → triangulated
//! head point → head pose → gaze → ray ∩ table → smoothed cell. No heap allocation here; the
//! networks allocate inside their engine, tract or rten (docs/PERFORMANCE.md).

use super::{
    config::{PipelineConfig, RightEye},
    models::ModelSet,
    perception::ViewPerception,
    scout::{review, Scan, Scout},
    stereo_faces::{match_faces, primary},
    temporal::{confidence, Evidence, FixationDetector, OneEuro2, Smoother, SmootherKind, WindowedMedian2},
};
use crate::calib::Calibration;
use crate::geometry::{pnp::PoseFit, stereo::Triangulation, table::Ray, GeometryError};
use crate::image::RgbImage;
use crate::infer::{InferError, Pool};
use crate::vision::{
    epipolar_match::EpipolarMatcher,
    face_mesh::{LEFT_IMAGE_EYE, RIGHT_IMAGE_EYE},
    gaze::GazeEstimator,
    gaze_reuse::{ReuseFrame, ReusePolicy},
    head_pose,
    head_pose::FaceModel,
    Face,
};
use nalgebra::{Point2, Point3, Vector3};
use std::time::Instant;

/// Microseconds spent in each stage of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageTimes {
    pub detect_us: u32,
    pub landmarks_us: u32,
    pub gaze_us: u32,
    pub geometry_us: u32,
}

/// What one frame produced.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameOutcome {
    pub timestamp_us: u64,
    /// Target number hit (after smoothing), or the nearest one within `cell_reach_mm`
    /// (`near_cell`); `None` for no face or beyond every cell's reach.
    pub cell: Option<u8>,
    /// `cell` is the nearest target, not the square the hit lies on.
    pub near_cell: bool,
    /// Smoothed hit point in table mm.
    pub hit: Option<Point2<f64>>,
    /// Raw (unsmoothed) hit point in table mm.
    pub raw_hit: Option<Point2<f64>>,
    pub head: Option<Point3<f64>>,
    /// Gaze direction, left camera frame.
    pub direction: Option<Vector3<f64>>,
    pub confidence: f64,
    pub face: bool,
    pub others: u8,
    pub fixation: bool,
    pub looking_at_robot: bool,
    pub off_table: bool,
    pub invalid_geometry: bool,
    /// Faces the detector found beyond `max_faces` this frame (either eye, the larger count);
    /// 0 on frames that only tracked.
    pub faces_dropped: u8,
    /// A face mesh was fitted but not taken for a face ([`crate::vision::face_mesh::Implausible`]):
    /// its eye line, span or head-pose residual is not a face's.
    pub implausible_face: bool,
    /// Whether this frame ran the detector (vs tracking from the last landmarks).
    pub detected: bool,
    /// Whether a background scan came back this frame and moved tracking to another person.
    pub switched: bool,
    /// Whether a background scan's result came back this frame (the scout keeps up).
    pub scanned: bool,
    /// Whether the gaze network was skipped and its last answer reused (`PipelineConfig::gaze_reuse`).
    pub gaze_reused: bool,
    /// How far the normalised eyes changed since the last gaze run, grey levels (what
    /// `gaze_reuse_max_change` bounds); `None` when there was none to compare with.
    pub gaze_change: Option<f32>,
    pub times: StageTimes,
}

pub struct GazePipeline {
    config: PipelineConfig,
    calib: Calibration,
    views: [ViewPerception; 2],
    /// The periodic full-frame scan, when it runs in the background.
    scout: Option<Scout>,
    gaze: GazeEstimator,
    /// When the gaze network may be skipped; `None` with reuse off.
    gaze_reuse: Option<ReusePolicy>,
    face_model: FaceModel,
    smoother: Smoother,
    fixation: FixationDetector,
    frames_since_detection: u32,
    others: u8,
    last_head_pose: Option<crate::geometry::Pose>,
    workers: std::sync::Arc<rayon::ThreadPool>,
    user_calibration: Option<crate::calib::UserCalibration>,
    /// Finds the left eye midpoint in the right view (`RightEye::EpipolarMatch`).
    matcher: EpipolarMatcher,
    /// This frame's eye midpoint in the right view: its mesh's, or the epipolar match.
    right_midpoint: Option<Point2<f64>>,
}

fn micros(since: Instant) -> u32 {
    since.elapsed().as_micros().min(u32::MAX as u128) as u32
}

impl GazePipeline {
    /// Builds the pipeline with its two worker threads (one per eye).
    pub fn new(config: PipelineConfig, calib: Calibration, models: ModelSet) -> Result<Self, std::io::Error> {
        let ModelSet {
            detectors: [dl, dr],
            scouts,
            meshes: [ml, mr],
            mut gaze,
            face_model,
        } = models;
        let scout = scouts.map(Scout::spawn).transpose()?;
        let workers = rayon::ThreadPoolBuilder::new()
            .num_threads(config.workers.max(1))
            .thread_name(|i| format!("nico-gaze-eye-{i}"))
            .start_handler(|_| crate::alloc_count::set_thread_scope(crate::alloc_count::Scope::Ours))
            .build()
            .map_err(std::io::Error::other)?;
        if config.parallel_gaze && config.workers > 1 {
            // The gaze network's engine (tract or rten) gets a pool of its own, charged to the
            // engine by the counting allocator, if splitting pays; else it keeps one thread.
            let pool = gaze
                .network_mut()
                .start_pool(config.workers)
                .map_err(std::io::Error::other)?;
            let pays = threads_pay(&mut gaze, &pool);
            gaze.network_mut()
                .use_pool(pays.then_some(&pool))
                .map_err(std::io::Error::other)?;
        }
        Ok(Self {
            smoother: match config.smoother {
                SmootherKind::OneEuro => Smoother::OneEuro(OneEuro2::new(
                    config.smoothing_min_cutoff_hz,
                    config.smoothing_beta,
                )),
                SmootherKind::Median => Smoother::Median(WindowedMedian2::new(config.median_window)),
            },
            fixation: FixationDetector::new(config.fixation_ms),
            views: [ViewPerception::new(dl, ml), ViewPerception::new(dr, mr)],
            scout,
            gaze_reuse: config.gaze_reuse_policy(),
            matcher: EpipolarMatcher::new(config.min_match_correlation),
            config,
            calib,
            gaze,
            face_model,
            frames_since_detection: 0,
            others: 0,
            last_head_pose: None,
            workers: std::sync::Arc::new(workers),
            user_calibration: None,
            right_midpoint: None,
        })
    }

    /// Runs `f` on the pipeline's worker threads. Call [`GazePipeline::process`] inside it: the
    /// two eyes then split across the workers without touching rayon's global queue, which
    /// allocates as it grows. (Outside it, `process` still works, on the global pool.)
    pub fn with_workers<R: Send>(&mut self, f: impl FnOnce(&mut GazePipeline) -> R + Send) -> R {
        let workers = std::sync::Arc::clone(&self.workers);
        workers.install(|| f(self))
    }

    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    pub fn calibration(&self) -> &Calibration {
        &self.calib
    }

    pub fn gaze_model(&self) -> &str {
        self.gaze.name()
    }

    /// Threads the gaze network runs on (see `PipelineConfig::parallel_gaze`).
    pub fn gaze_threads(&self) -> usize {
        self.gaze.network().threads()
    }

    /// Head pose (face model → left camera) of the last frame that got one; `None` after
    /// [`Self::reset`] or a frame without one. Lets the evaluation run other gaze models on the
    /// same landmarks.
    pub fn head_pose(&self) -> Option<&crate::geometry::Pose> {
        self.last_head_pose.as_ref()
    }

    /// A per-person correction fitted from a few fixations (`nico-gaze report --save-user-calib`),
    /// applied to every gaze direction before the ray is cut with the table.
    pub fn set_user_calibration(&mut self, calibration: Option<crate::calib::UserCalibration>) {
        self.user_calibration = calibration;
    }

    pub fn face_model(&self) -> &FaceModel {
        &self.face_model
    }

    /// Forgets the tracked face and the temporal state (e.g. after a camera reconnect).
    pub fn reset(&mut self) {
        for v in &mut self.views {
            v.tracking = None;
        }
        self.smoother.reset();
        self.fixation.update(None, 0);
        self.last_head_pose = None;
        self.gaze.forget_kept_run();
    }

    /// Processes one stereo pair captured at `timestamp_us`.
    pub fn process(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        timestamp_us: u64,
    ) -> Result<FrameOutcome, InferError> {
        let _span = tracing::debug_span!("frame").entered();
        let mut out = FrameOutcome {
            timestamp_us,
            ..FrameOutcome::default()
        };
        let scan = self.scout.as_mut().and_then(Scout::poll).transpose()?;
        out.scanned = scan.is_some();
        let tracked =
            self.config.tracking && self.perceive_by_tracking(left, right, scan.as_ref(), &mut out)?;
        if !tracked && !self.perceive_by_detection(left, right, &mut out)? {
            out.implausible_face = self.views.iter().any(|v| v.landmarks.implausible.is_some());
            self.lose_face(&mut out);
            return Ok(out);
        }
        out.face = true;
        out.others = self.others;
        self.estimate(left, &mut out)?;
        Ok(out)
    }

    fn perceive_by_tracking(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        scan: Option<&Scan>,
        out: &mut FrameOutcome,
    ) -> Result<bool, InferError> {
        let _span = tracing::debug_span!("track").entered();
        if self.views.iter().any(|v| v.tracking.is_none()) {
            return Ok(false);
        }
        let due = self.config.redetect_every > 0 && self.frames_since_detection >= self.config.redetect_every;
        if due {
            match &mut self.scout {
                None => return Ok(false),
                // A busy scout is offered the next frame again.
                Some(scout) => {
                    if scout.offer(left, right, out.timestamp_us) {
                        self.frames_since_detection = 0;
                    }
                }
            }
        }
        let switch_to = scan.and_then(|scan| self.primary_elsewhere(scan));
        out.switched = switch_to.is_some();
        if out.switched {
            self.gaze.forget_kept_run();
            self.matcher.forget_depth();
        }
        let start = Instant::now();
        let [vl, vr] = &mut self.views;
        let matching = switch_to.is_none() && self.config.right_eye == RightEye::EpipolarMatch;
        let (l, r) = match switch_to {
            Some((fl, fr)) => rayon::join(|| vl.start_tracking(left, &fl), || vr.start_tracking(right, &fr)),
            None if matching => (vl.track(left), Ok(true)),
            None => rayon::join(|| vl.track(left), || vr.track(right)),
        };
        let tracked = l? && r?;
        self.right_midpoint = match (tracked, matching) {
            (false, _) => None,
            (true, false) => Some(vr.landmarks.eye_midpoint()),
            (true, true) => {
                let lm = &vl.landmarks;
                let corners = [
                    LEFT_IMAGE_EYE[0],
                    LEFT_IMAGE_EYE[1],
                    RIGHT_IMAGE_EYE[0],
                    RIGHT_IMAGE_EYE[1],
                ]
                .map(|i| lm.pixel(i));
                let found =
                    self.matcher
                        .eye_midpoint(&self.calib.rig, left, right, &lm.eye_midpoint(), &corners);
                if found.is_none() {
                    // No trustworthy match: this frame has no head point, the next detects.
                    vr.tracking = None;
                }
                found
            }
        };
        out.times.landmarks_us = micros(start);
        self.frames_since_detection += 1;
        Ok(tracked)
    }

    /// Counts the people a background scan found and returns the primary person's detections
    /// when that is no longer the face being tracked.
    fn primary_elsewhere(&mut self, scan: &Scan) -> Option<(Face, Face)> {
        let tracked = self.views[0].tracking?;
        let review = review(
            scan,
            &self.calib.rig,
            &tracked,
            self.config.primary,
            self.config.max_epipolar_deg,
        );
        self.others = review.others;
        review.switch_to
    }

    fn perceive_by_detection(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        out: &mut FrameOutcome,
    ) -> Result<bool, InferError> {
        let _span = tracing::debug_span!("detect").entered();
        out.detected = true;
        self.frames_since_detection = 0;
        let start = Instant::now();
        let [vl, vr] = &mut self.views;
        let (l, r) = rayon::join(|| vl.detect(left).map(|_| ()), || vr.detect(right).map(|_| ()));
        l?;
        r?;
        out.times.detect_us = micros(start);
        let dropped = self
            .views
            .iter()
            .map(|v| v.detections.dropped())
            .max()
            .unwrap_or(0);
        out.faces_dropped = dropped.min(usize::from(u8::MAX)) as u8;
        let pairs = match_faces(
            &self.calib.rig,
            &self.views[0].detections,
            &self.views[1].detections,
            self.config.max_epipolar_deg,
        );
        self.others = pairs.len().saturating_sub(1).min(u8::MAX as usize) as u8;
        let Some(best) = primary(&pairs, self.config.primary) else {
            return Ok(false);
        };
        let (face_l, face_r) = (
            self.views[0].detections[best.left],
            self.views[1].detections[best.right],
        );
        let start = Instant::now();
        let [vl, vr] = &mut self.views;
        let (l, r) = rayon::join(
            || vl.start_tracking(left, &face_l),
            || vr.start_tracking(right, &face_r),
        );
        out.times.landmarks_us = micros(start);
        let tracked = l? && r?;
        self.right_midpoint = tracked.then(|| vr.landmarks.eye_midpoint());
        self.matcher.forget_depth();
        Ok(tracked)
    }

    fn lose_face(&mut self, out: &mut FrameOutcome) {
        for v in &mut self.views {
            v.tracking = None;
        }
        self.smoother.reset();
        self.fixation.update(None, out.timestamp_us);
        self.last_head_pose = None;
        self.gaze.forget_kept_run();
        out.others = self.others;
    }

    fn estimate(&mut self, left: &RgbImage, out: &mut FrameOutcome) -> Result<(), InferError> {
        let _span = tracing::debug_span!("gaze_and_geometry").entered();
        let start = Instant::now();
        let Some(head) = self.head_point(out) else {
            return Ok(());
        };
        let pose = self.fit_head_pose();
        out.times.geometry_us = micros(start);
        let Some(direction) = self.gaze_direction(left, pose, out)? else {
            return Ok(());
        };
        let start = Instant::now();
        let direction = match &self.user_calibration {
            Some(user) => user.apply(&direction, &head.point),
            None => direction,
        };
        out.direction = Some(direction);
        // The person's own recorded glance when the calibration has one, else the ray's geometry.
        out.looking_at_robot = self
            .user_calibration
            .as_ref()
            .and_then(|user| user.looks_at_robot(&direction, &head.point))
            .unwrap_or_else(|| {
                passes_near(
                    &head.point,
                    &direction,
                    &self.calib.rig.right_centre(),
                    self.config.robot_radius_mm,
                )
            });
        self.table_hit(&head, direction, out);
        if out.looking_at_robot {
            // Looking at the robot is looking at no cell; the hit point stays for the record.
            out.cell = None;
            out.near_cell = false;
        }
        out.fixation = self.fixation.update(out.cell, out.timestamp_us);
        out.times.geometry_us += micros(start);
        Ok(())
    }

    /// The paper's head point: the eye midpoint, triangulated; `None` (invalid geometry) when
    /// the two eyes' midpoints do not agree within the configured reprojection bound.
    fn head_point(&mut self, out: &mut FrameOutcome) -> Option<Triangulation> {
        let left = self.views[0].landmarks.eye_midpoint();
        let head = self
            .right_midpoint
            .and_then(|right| self.calib.rig.triangulate_pixels(&left, &right).ok())
            .filter(|t| t.rms_error_px() <= self.config.max_triangulation_px);
        match &head {
            Some(head) => out.head = Some(head.point),
            None => {
                out.invalid_geometry = true;
                self.smoother.reset();
            }
        }
        head
    }

    /// Head pose from the left eye's landmarks, started from the last frame's pose.
    fn fit_head_pose(&self) -> Result<PoseFit, GeometryError> {
        let landmarks = &self.views[0].landmarks;
        head_pose::estimate(
            &self.calib.rig.left,
            &self.face_model,
            landmarks,
            self.last_head_pose.as_ref(),
        )
    }

    /// The gaze network's direction (left camera frame) for a head pose; `None` (invalid
    /// geometry) without a pose or when the face's crop cannot be normalised.
    fn gaze_direction(
        &mut self,
        left: &RgbImage,
        pose: Result<PoseFit, GeometryError>,
        out: &mut FrameOutcome,
    ) -> Result<Option<Vector3<f64>>, InferError> {
        let pose = match pose {
            Ok(pose) => match head_pose::implausibility(&pose, &self.views[0].landmarks) {
                None => pose,
                Some(why) => {
                    tracing::debug!(%why, "face mesh rejected");
                    out.implausible_face = true;
                    out.invalid_geometry = true;
                    self.last_head_pose = None;
                    self.gaze.forget_kept_run();
                    return Ok(None);
                }
            },
            Err(_) => {
                out.invalid_geometry = true;
                self.last_head_pose = None;
                self.gaze.forget_kept_run();
                return Ok(None);
            }
        };
        self.last_head_pose = Some(pose.camera_from_object);
        let start = Instant::now();
        let (gaze, face_model, camera) = (&mut self.gaze, &self.face_model, &self.calib.rig.left);
        let reuse = self.gaze_reuse.as_ref().map(|policy| ReuseFrame {
            policy,
            timestamp_us: out.timestamp_us,
        });
        let gaze =
            gaze.estimate_or_reuse(left, camera, face_model, &pose.camera_from_object, reuse.as_ref())?;
        out.times.gaze_us = micros(start);
        out.gaze_change = self.gaze.last_change();
        match &gaze {
            Some(g) => out.gaze_reused = g.reused,
            None => out.invalid_geometry = true,
        }
        Ok(gaze.map(|g| g.direction.into_inner()))
    }

    /// The gaze ray from `head` cut with the table: the smoothed hit, its cell and the
    /// confidence; off the table (smoother reset) when the ray misses the plane.
    fn table_hit(&mut self, head: &Triangulation, direction: Vector3<f64>, out: &mut FrameOutcome) {
        let ray = Ray {
            origin: head.point,
            direction,
        };
        let Ok(hit) = self.calib.table.intersect(&ray) else {
            out.off_table = true;
            self.smoother.reset();
            return;
        };
        out.raw_hit = Some(hit.table);
        let (smoothed, speed) = self.smoother.filter(hit.table, out.timestamp_us);
        out.hit = Some(smoothed);
        let grid = &self.calib.grid;
        let named = grid.nearest_target(&smoothed, self.config.cell_reach_mm);
        out.cell = named.map(|t| t.number);
        out.near_cell = named.is_some_and(|t| !t.on_square());
        out.off_table = named.is_none();
        // A hit beside its cell is as close to flipping as one on an edge.
        let edge_margin = match named {
            Some(t) if t.on_square() => grid.distance_to_cell_edge(&smoothed).unwrap_or(0.0),
            _ => 0.0,
        } / (grid.square_mm / 2.0);
        let presence = self
            .views
            .iter()
            .map(|v| v.landmarks.presence as f64)
            .fold(1.0, f64::min);
        out.confidence = confidence(&Evidence {
            presence,
            triangulation_px: head.rms_error_px(),
            edge_margin,
            speed_mm_s: speed,
        });
    }
}

/// Single-thread run time below which the gaze network is never split (see [`threads_pay`]).
const MIN_PARALLEL_MS: f64 = 10.0;

/// The start-up probe: whether the gaze network runs clearly faster on `pool` than on one
/// thread (medians of 7 interleaved runs each, after a warm-up; decided once, logged). Networks under
/// [`MIN_PARALLEL_MS`] stay on one thread whatever a back-to-back probe says: in the loop the
/// pool's threads have gone to sleep between frames, and waking them costs more than a small
/// network gains. A failing run says no: the same error then surfaces from the first frame.
fn threads_pay(gaze: &mut GazeEstimator, pool: &Pool) -> bool {
    const PAIRS: usize = 7;
    // Interleaved, so a stall of the (shared) machine hits both sides alike.
    let mut run = |pool: Option<&Pool>| -> Result<f64, InferError> {
        gaze.network_mut().use_pool(pool)?;
        gaze.time_network_ms()
    };
    let (mut single, mut split) = ([0.0f64; PAIRS], [0.0f64; PAIRS]);
    let probed = (|| -> Result<(), InferError> {
        run(None)?;
        run(Some(pool))?;
        for (one, many) in single.iter_mut().zip(&mut split) {
            *one = run(None)?;
            *many = run(Some(pool))?;
        }
        Ok(())
    })();
    let [one, many] = [single, split].map(|mut t| {
        t.sort_by(f64::total_cmp);
        t[PAIRS / 2]
    });
    let pays = probed.is_ok() && one >= MIN_PARALLEL_MS && many < one * 0.9;
    tracing::info!(
        gaze = gaze.name(),
        one_thread_ms = one,
        pool_ms = many,
        pays,
        "gaze network threads probed"
    );
    pays
}

/// Whether the ray from `origin` along `direction` passes within `radius` of either eye (the left
/// eye is the origin of the frame) in front of the head.
fn passes_near(origin: &Point3<f64>, direction: &Vector3<f64>, right_eye: &Point3<f64>, radius: f64) -> bool {
    let d = direction.normalize();
    [Point3::origin(), *right_eye].iter().any(|eye| {
        let to_eye = eye - origin;
        let along = to_eye.dot(&d);
        along > 0.0 && (to_eye - d * along).norm() <= radius
    })
}
