//! The periodic full-frame face scan, off the critical path. While the primary face is tracked,
//! the loop hands a copy of one stereo pair to a scout thread every `redetect_every` frames and
//! never waits for it; the scout's detections come back a frame or two later and tell the loop
//! how many other people there are and whether someone else has become the primary person.
//! A frame that would otherwise run the full-frame detector inline (13 ms per eye for
//! BlazeFace full-range in tract) costs the loop one copy of the pair instead.

use super::{
    config::PrimaryRule,
    stereo_faces::{match_faces, primary},
};
use crate::geometry::stereo::StereoRig;
use crate::image::RgbImage;
use crate::infer::InferError;
use crate::vision::{crop::Roi, detector::Detector, Face, Faces};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How many frames the loop has between their start and their result: the scout starts each
/// detector run only while this is 0, so its 13 ms runs fill the gaps between frames instead of
/// evicting a frame's networks from the caches (at 20 Hz, accurate: p99 48 ms with the scan
/// beside the frames, 42 without it). Cloning shares the count; counting allocates nothing.
#[derive(Clone, Default)]
pub struct FramesInFlight(Arc<AtomicU32>);

/// One frame in flight, until dropped.
pub struct InFlightGuard(FramesInFlight);

impl FramesInFlight {
    pub fn begin(&self) -> InFlightGuard {
        self.0.fetch_add(1, Ordering::AcqRel);
        InFlightGuard(self.clone())
    }

    fn idle(&self) -> bool {
        self.0.load(Ordering::Acquire) == 0
    }
}

impl Drop for InFlightGuard {
    fn drop(&mut self) {
        self.0 .0.fetch_sub(1, Ordering::AcqRel);
    }
}

/// The longest the scout waits for a gap between frames before a detector run: a loop that
/// never idles (an unpaced benchmark) still gets its scans, a few times slower.
const MAX_WAIT_FOR_GAP: Duration = Duration::from_millis(100);
/// How often the waiting scout looks again.
const GAP_POLL: Duration = Duration::from_millis(2);

/// Waits until no frame is in flight, or [`MAX_WAIT_FOR_GAP`].
fn wait_for_gap(frames: &FramesInFlight) {
    let start = Instant::now();
    while !frames.idle() && start.elapsed() < MAX_WAIT_FOR_GAP {
        std::thread::sleep(GAP_POLL);
    }
}

/// One scan: the pair it looked at (reused buffers) and what it found.
struct Job {
    images: [RgbImage; 2],
    timestamp_us: u64,
    faces: [Faces; 2],
    error: Option<InferError>,
}

/// What a finished scan found in both eyes.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Capture time of the pair it scanned.
    pub timestamp_us: u64,
    pub faces: [Faces; 2],
}

/// What a scan means for the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Review {
    /// People seen besides the primary one.
    pub others: u8,
    /// The primary person's detections (left, right) when they are not the face being tracked.
    pub switch_to: Option<(Face, Face)>,
}

/// Matches the scan's faces across the eyes, picks the primary person by `rule`, and compares
/// it with the face tracked in the left eye at `tracked`: a primary whose box centre lies more
/// than half the ROI's width away is someone else.
pub fn review(
    scan: &Scan,
    rig: &StereoRig,
    tracked: &Roi,
    rule: PrimaryRule,
    max_epipolar_deg: f64,
) -> Review {
    let pairs = match_faces(rig, &scan.faces[0], &scan.faces[1], max_epipolar_deg);
    let others = pairs.len().saturating_sub(1).min(u8::MAX as usize) as u8;
    let switch_to = primary(&pairs, rule).and_then(|best| {
        let (left, right) = (scan.faces[0][best.left], scan.faces[1][best.right]);
        let offset = left.bbox.centre().coords.cast::<f64>() - tracked.centre.coords;
        (offset.norm() > tracked.width / 2.0).then_some((left, right))
    });
    Review { others, switch_to }
}

/// Puts the calling (scout) thread under `SCHED_IDLE`: it then runs only when a core would
/// otherwise be idle, so a scan never takes a core from a frame in flight (at 20 Hz a scan's
/// 4 detector runs stole one of the gaze network's two threads for 2–3 frames, the p99).
/// At the camera's rate the loop leaves a quarter or more of each frame period idle, and a scan
/// finishes there; a loop that saturates both cores (an unpaced benchmark) delays scans, and the
/// tracker's own fallback, the inline detector, covers a lost face. Not Linux, or refused (a
/// sandbox): a warning, and the scout runs at normal priority as before.
fn run_only_on_idle_cores() {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param for SCHED_IDLE.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
        if rc != 0 {
            tracing::warn!(
                error = %std::io::Error::last_os_error(),
                "scout: SCHED_IDLE refused; scans run at normal priority"
            );
        }
    }
    #[cfg(not(target_os = "linux"))]
    tracing::warn!("scout: no idle scheduling class on this OS; scans run at normal priority");
}

pub struct Scout {
    /// `Some` while the scout is idle: the buffers to fill for the next scan.
    idle: Option<Box<Job>>,
    to_scout: Option<SyncSender<Box<Job>>>,
    from_scout: Receiver<Box<Job>>,
    thread: Option<JoinHandle<()>>,
}

impl Scout {
    /// Starts the scout thread with its own two detectors. Its pair buffers are sized by the
    /// first pair offered (and again only if the frame size changes).
    pub fn spawn(detectors: [Detector; 2], frames: FramesInFlight) -> std::io::Result<Self> {
        let (to_scout, jobs) = sync_channel::<Box<Job>>(1);
        let (done, from_scout) = sync_channel::<Box<Job>>(1);
        let thread = std::thread::Builder::new()
            .name("nico-gaze-scout".into())
            .spawn(move || {
                crate::alloc_count::set_thread_scope(crate::alloc_count::Scope::Ours);
                run_only_on_idle_cores();
                let mut detectors = detectors;
                for mut job in jobs {
                    let _span = tracing::debug_span!("scout_scan").entered();
                    job.error = None;
                    for (k, detector) in detectors.iter_mut().enumerate() {
                        match detector.detect_frame_between(&job.images[k], &mut || wait_for_gap(&frames)) {
                            Ok(faces) => job.faces[k] = faces,
                            Err(e) => {
                                job.faces[k].clear();
                                job.error = Some(e);
                            }
                        }
                    }
                    if done.send(job).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Self {
            idle: Some(Box::new(Job {
                images: [RgbImage::new(0, 0), RgbImage::new(0, 0)],
                timestamp_us: 0,
                faces: [Faces::new(), Faces::new()],
                error: None,
            })),
            to_scout: Some(to_scout),
            from_scout,
            thread: Some(thread),
        })
    }

    /// Hands a copy of the pair to the scout if it is idle; `false` when no scan was started
    /// (busy, or the scout is gone).
    pub fn offer(&mut self, left: &RgbImage, right: &RgbImage, timestamp_us: u64) -> bool {
        let Some(to_scout) = &self.to_scout else {
            return false;
        };
        let Some(mut job) = self.idle.take() else {
            return false;
        };
        for (src, dst) in [left, right].into_iter().zip(&mut job.images) {
            if (src.width(), src.height()) != (dst.width(), dst.height()) {
                *dst = RgbImage::new(src.width(), src.height());
            }
            dst.as_raw_mut().copy_from_slice(src.as_raw());
        }
        job.timestamp_us = timestamp_us;
        match to_scout.try_send(job) {
            Ok(()) => true,
            Err(TrySendError::Full(job)) => {
                self.idle = Some(job);
                false
            }
            Err(TrySendError::Disconnected(job)) => {
                // The scout thread has stopped: keep the buffers, never scan again.
                self.idle = Some(job);
                self.to_scout = None;
                false
            }
        }
    }

    /// The finished scan, if one came back since the last call. Never blocks.
    pub fn poll(&mut self) -> Option<Result<Scan, InferError>> {
        match self.from_scout.try_recv() {
            Ok(mut job) => {
                let result = match job.error.take() {
                    Some(e) => Err(e),
                    None => Ok(Scan {
                        timestamp_us: job.timestamp_us,
                        faces: job.faces.clone(),
                    }),
                };
                self.idle = Some(job);
                Some(result)
            }
            Err(TryRecvError::Empty | TryRecvError::Disconnected) => None,
        }
    }
}

impl Drop for Scout {
    fn drop(&mut self) {
        // Closing the job channel ends the scout's loop once its scan (if any) is done.
        self.to_scout = None;
        while self.from_scout.recv().is_ok() {}
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scout_waits_for_a_gap_between_frames_but_not_for_ever() {
        let frames = FramesInFlight::default();
        assert!(frames.idle());
        let first = frames.begin();
        let overlapped = frames.begin();
        drop(overlapped);
        assert!(!frames.idle(), "one frame still in flight");
        let start = Instant::now();
        wait_for_gap(&frames);
        assert!(
            start.elapsed() >= MAX_WAIT_FOR_GAP,
            "a loop that never idles still gets its scans"
        );
        // A frame ending while the scout waits lets it run.
        let waiting = frames.clone();
        let scout = std::thread::spawn(move || {
            wait_for_gap(&waiting);
            waiting.idle()
        });
        std::thread::sleep(Duration::from_millis(5));
        drop(first);
        assert!(scout.join().unwrap(), "the scout ran in the gap");
        assert!(frames.idle());
    }
    use crate::calib::Calibration;
    use crate::vision::BoundingBox;
    use nalgebra::{Point2, Point3};

    fn rig() -> StereoRig {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/calib/example-nico.toml");
        Calibration::load(std::path::Path::new(path)).unwrap().rig
    }

    /// A 160 mm wide face box around the projection of `head` (left camera frame) in each eye.
    fn faces_of(rig: &StereoRig, head: Point3<f64>) -> (Face, Face) {
        let face = |camera: &crate::geometry::Camera, p: Point3<f64>| {
            let c = camera.project(&p).unwrap();
            let half = (camera
                .project(&(p + nalgebra::Vector3::new(80.0, 0.0, 0.0)))
                .unwrap()
                - c)
                .norm() as f32;
            let centre = Point2::new(c.x as f32, c.y as f32);
            Face {
                bbox: BoundingBox {
                    x_min: centre.x - half,
                    y_min: centre.y - half,
                    width: 2.0 * half,
                    height: 2.0 * half,
                },
                keypoints: [centre; 6],
                score: 0.9,
            }
        };
        (
            face(&rig.left, head),
            face(&rig.right, rig.right_from_left * head),
        )
    }

    fn tracking(face: &Face) -> Roi {
        Roi {
            centre: face.bbox.centre().coords.cast::<f64>().into(),
            width: face.bbox.width as f64 * 1.5,
            height: face.bbox.height as f64 * 1.5,
            rotation: 0.0,
        }
    }

    #[test]
    fn a_nearer_person_takes_over_and_the_tracked_one_is_kept_otherwise() {
        let rig = rig();
        let near = faces_of(&rig, Point3::new(-150.0, 100.0, 700.0));
        let far = faces_of(&rig, Point3::new(350.0, 50.0, 1400.0));
        let mut scan = Scan {
            timestamp_us: 0,
            faces: [Faces::new(), Faces::new()],
        };
        for (l, r) in [far, near] {
            scan.faces[0].push(l);
            scan.faces[1].push(r);
        }
        let tracking_far = review(&scan, &rig, &tracking(&far.0), PrimaryRule::Nearest, 3.0);
        assert_eq!(tracking_far.others, 1);
        assert_eq!(tracking_far.switch_to, Some(near));
        let tracking_near = review(&scan, &rig, &tracking(&near.0), PrimaryRule::Nearest, 3.0);
        assert_eq!(
            tracking_near,
            Review {
                others: 1,
                switch_to: None
            }
        );
        // By size the near face wins as well: no switch while it is the one tracked.
        let by_size = review(&scan, &rig, &tracking(&near.0), PrimaryRule::Largest, 3.0);
        assert_eq!(by_size.switch_to, None);
    }

    #[test]
    fn an_empty_scan_changes_nothing_but_the_count() {
        let rig = rig();
        let near = faces_of(&rig, Point3::new(0.0, 0.0, 800.0));
        let scan = Scan {
            timestamp_us: 0,
            faces: [Faces::new(), Faces::new()],
        };
        assert_eq!(
            review(&scan, &rig, &tracking(&near.0), PrimaryRule::Nearest, 3.0),
            Review {
                others: 0,
                switch_to: None
            }
        );
    }
}
