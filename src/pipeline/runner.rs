//! The live loop: frames from a source → the pipeline → gaze and status messages to a sink.
//! Frames older than the freshness bound are never sent; a camera or serial fault never stops
//! the loop, only `stop`, the end of a recording, or a fatal source error do.

use super::{stats::LatencyWindow, tracker::FrameOutcome, GazePipeline};
use crate::capture::{CaptureError, FrameSource, Recovery, StereoFrame};
use crate::clock::monotonic_us;
use crate::infer::InferError;
use crate::link::{
    confidence_to_wire, Cell, CellSink, GazeFlags, GazeRepr, HealthFlags, Message, StatusRepr, TablePoint,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    /// Stop after this many processed frames.
    pub max_frames: Option<u64>,
    /// Status heartbeat to the sink and one status line in the log this often.
    pub status_every: Duration,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            max_frames: None,
            status_every: Duration::from_secs(1),
        }
    }
}

/// Counters and latency windows of a run.
#[derive(Clone, Default)]
pub struct RunStats {
    pub frames: u64,
    pub sent: u64,
    pub stale: u64,
    pub no_face: u64,
    pub detections: u64,
    pub cells: u64,
    pub capture_skipped: u64,
    pub capture_reconnects: u64,
    pub sink_errors: u64,
    /// Capture → serial write, µs.
    pub end_to_end: LatencyWindow,
    pub detect: LatencyWindow,
    pub landmarks: LatencyWindow,
    pub gaze: LatencyWindow,
    pub geometry: LatencyWindow,
    pub started_us: u64,
    pub finished_us: u64,
}

impl RunStats {
    pub fn fps(&self) -> f64 {
        let secs = self.finished_us.saturating_sub(self.started_us) as f64 * 1e-6;
        if secs > 0.0 {
            self.frames as f64 / secs
        } else {
            0.0
        }
    }

    /// One human-readable status line.
    pub fn line(&mut self) -> String {
        format!(
            "frames {} ({:.1} fps), cells {}, no face {}, stale {}, capture skipped {}, reconnects {}, sink errors {}; \
             latency p50 {:.1} ms p99 {:.1} ms; detect p50 {:.1} ms, landmarks p50 {:.1} ms, gaze p50 {:.1} ms",
            self.frames,
            self.fps(),
            self.cells,
            self.no_face,
            self.stale,
            self.capture_skipped,
            self.capture_reconnects,
            self.sink_errors,
            self.end_to_end.quantile(0.5) as f64 / 1e3,
            self.end_to_end.quantile(0.99) as f64 / 1e3,
            self.detect.quantile(0.5) as f64 / 1e3,
            self.landmarks.quantile(0.5) as f64 / 1e3,
            self.gaze.quantile(0.5) as f64 / 1e3,
        )
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("the frame source failed")]
    Source(#[source] CaptureError),
    #[error("inference failed")]
    Infer(#[from] InferError),
    #[error(
        "the frames are {}×{} px but the calibration is for {}×{} px: calibrate this camera mode, or capture at the calibrated size",
        frames[0], frames[1], calibrated[0], calibrated[1]
    )]
    ImageSize { frames: [u32; 2], calibrated: [u32; 2] },
}

/// Age of a frame when it was received: its timestamp is on the monotonic clock for cameras and
/// paced replays; unpaced replays stamp virtual times, which are treated as "just captured".
fn age_at_receipt(timestamp_us: u64, received_us: u64) -> u64 {
    let age = received_us.saturating_sub(timestamp_us);
    if timestamp_us <= received_us && age < 10_000_000 {
        age
    } else {
        0
    }
}

fn gaze_message(out: &FrameOutcome, seq: u32) -> Message {
    let mut flags = GazeFlags::empty();
    flags.set(GazeFlags::FIXATION, out.fixation);
    flags.set(GazeFlags::LOOKING_AT_ROBOT, out.looking_at_robot);
    flags.set(GazeFlags::OFF_TABLE, out.off_table);
    flags.set(GazeFlags::NO_FACE, !out.face);
    flags.set(GazeFlags::INVALID_GEOMETRY, out.invalid_geometry);
    Message::Gaze(GazeRepr {
        seq,
        timestamp_us: out.timestamp_us,
        cell: out.cell.and_then(Cell::new).unwrap_or(Cell::NONE),
        hit: out.hit.and_then(|h| TablePoint::from_mm(h.x as f32, h.y as f32)),
        confidence: confidence_to_wire(out.confidence as f32),
        flags,
    })
}

/// The status heartbeat: the device health the loop has seen, and when the next status is due.
/// Time is passed in (as smoltcp's `poll(timestamp)`), so the schedule is testable and the
/// clock is read once per iteration.
struct Heartbeat {
    every_us: u64,
    last_us: u64,
    seq: u32,
    camera_ok: bool,
    reconnecting: bool,
    serial_ok: bool,
}

impl Heartbeat {
    fn new(every: Duration, now_us: u64) -> Self {
        Self {
            every_us: every.as_micros() as u64,
            last_us: now_us,
            seq: 0,
            camera_ok: true,
            reconnecting: false,
            serial_ok: true,
        }
    }

    fn on_pair(&mut self) {
        self.camera_ok = true;
        self.reconnecting = false;
    }

    fn on_capture_error(&mut self, recovery: Recovery) {
        if recovery == Recovery::Reconnect {
            self.camera_ok = false;
            self.reconnecting = true;
        }
    }

    fn on_send(&mut self, ok: bool) {
        self.serial_ok = ok;
    }

    fn health(&self) -> HealthFlags {
        let mut health = HealthFlags::MODEL_OK | HealthFlags::CALIBRATION_OK;
        health.set(HealthFlags::CAMERA_OK, self.camera_ok);
        health.set(HealthFlags::CAMERA_RECONNECTING, self.reconnecting);
        health.set(HealthFlags::SERIAL_OK, self.serial_ok);
        health
    }

    /// When a status is due at `now_us`: sends it to `sink` and logs the status line.
    fn poll(&mut self, now_us: u64, stats: &mut RunStats, sink: &mut (dyn CellSink + Send)) {
        if now_us.saturating_sub(self.last_us) < self.every_us {
            return;
        }
        self.last_us = now_us;
        stats.finished_us = now_us;
        let status = Message::Status(StatusRepr {
            seq: self.seq,
            timestamp_us: now_us,
            fps_x100: (stats.fps() * 100.0).round().min(u16::MAX as f64) as u16,
            latency_p99_us: stats.end_to_end.quantile(0.99),
            drops: (stats.stale + stats.capture_skipped).min(u32::MAX as u64) as u32,
            health: self.health(),
        });
        self.seq = self.seq.wrapping_add(1);
        if sink.send(&status).is_err() {
            stats.sink_errors += 1;
        }
        tracing::info!(target: "nico_gaze::status", "{}", stats.line());
    }
}

/// Counts a processed frame's outcome and the stage times it spent.
fn count_outcome(stats: &mut RunStats, outcome: &FrameOutcome) {
    stats.frames += 1;
    stats.detections += u64::from(outcome.detected);
    stats.no_face += u64::from(!outcome.face);
    stats.cells += u64::from(outcome.cell.is_some());
    for (window, v) in [
        (&mut stats.detect, outcome.times.detect_us),
        (&mut stats.landmarks, outcome.times.landmarks_us),
        (&mut stats.gaze, outcome.times.gaze_us),
        (&mut stats.geometry, outcome.times.geometry_us),
    ] {
        if v > 0 {
            window.push(v);
        }
    }
}

/// Runs until `stop` is set, the source ends, or `options.max_frames` frames were processed.
/// The loop itself runs on the pipeline's worker threads, so the eyes split across them without
/// a cross-pool hand-off per frame.
pub fn run(
    pipeline: &mut GazePipeline,
    source: &mut (dyn FrameSource + Send),
    sink: &mut (dyn CellSink + Send),
    stop: &AtomicBool,
    options: RunOptions,
) -> Result<RunStats, RunError> {
    // Pixels of another size than the calibration's would be read through the wrong camera
    // model: every ray, head point and cell would be wrong without any error.
    let rig = &pipeline.calibration().rig;
    let (w, h) = source.dimensions();
    for camera in [&rig.left, &rig.right] {
        let size = camera.image_size();
        if (w, h) != (size.width, size.height) {
            return Err(RunError::ImageSize {
                frames: [w, h],
                calibrated: [size.width, size.height],
            });
        }
    }
    pipeline.with_workers(|pipeline| run_on_workers(pipeline, source, sink, stop, options))
}

fn run_on_workers(
    pipeline: &mut GazePipeline,
    source: &mut (dyn FrameSource + Send),
    sink: &mut (dyn CellSink + Send),
    stop: &AtomicBool,
    options: RunOptions,
) -> Result<RunStats, RunError> {
    let (w, h) = source.dimensions();
    let mut frame = StereoFrame::new(w, h);
    let mut stats = RunStats {
        started_us: monotonic_us(),
        ..RunStats::default()
    };
    let max_age_us = pipeline.config().max_age_ms.saturating_mul(1000);
    let mut gaze_seq = 0u32;
    let mut heartbeat = Heartbeat::new(options.status_every, stats.started_us);
    let live = source.is_live();
    while !stop.load(Ordering::Relaxed) && options.max_frames.is_none_or(|m| stats.frames < m) {
        match source.next_pair(&mut frame) {
            Ok(()) => {
                heartbeat.on_pair();
                let received = monotonic_us();
                let age = age_at_receipt(frame.timestamp_us, received);
                let outcome = pipeline.process(&frame.left, &frame.right, frame.timestamp_us)?;
                count_outcome(&mut stats, &outcome);
                let latency = age + monotonic_us().saturating_sub(received);
                // The freshness bound is about real time: a frame from an unpaced replay, stamped
                // on its own virtual timeline, is never too old.
                if live && latency > max_age_us {
                    stats.stale += 1;
                    tracing::debug!(latency_us = latency, "stale result dropped");
                } else {
                    let message = gaze_message(&outcome, gaze_seq);
                    gaze_seq = gaze_seq.wrapping_add(1);
                    let sent = sink.send(&message);
                    heartbeat.on_send(sent.is_ok());
                    match sent {
                        Ok(()) => {
                            stats.sent += 1;
                            stats.end_to_end.push(
                                (age + monotonic_us().saturating_sub(received)).min(u32::MAX as u64) as u32,
                            );
                        }
                        Err(e) => {
                            stats.sink_errors += 1;
                            tracing::debug!(error = %crate::error_chain::Chain(&e), "sink refused a message; nothing is queued");
                        }
                    }
                }
            }
            Err(e) => {
                let recovery = e.recovery();
                heartbeat.on_capture_error(recovery);
                match recovery {
                    Recovery::Skip => {
                        stats.capture_skipped += 1;
                        tracing::debug!(error = %crate::error_chain::Chain(&e), "frame skipped");
                    }
                    Recovery::Reconnect => {
                        stats.capture_reconnects += 1;
                        pipeline.reset();
                        tracing::warn!(error = %crate::error_chain::Chain(&e), "camera lost; reopening with backoff");
                    }
                    Recovery::End => break,
                    Recovery::Fatal => return Err(RunError::Source(e)),
                }
            }
        }
        heartbeat.poll(monotonic_us(), &mut stats, sink);
    }
    stats.finished_us = monotonic_us();
    Ok(stats)
}
