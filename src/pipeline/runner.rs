//! The live loop: frames from a source → the pipeline → gaze and status messages to a sink.
//! Results older than the freshness bound are sent flagged `stale`; a camera or serial fault
//! never stops the loop, only `stop`, the end of a recording, or a fatal source error do.

use super::{
    estimate::Estimator, outcome::FrameOutcome, perceive::Perceived, scout::InFlightGuard,
    stats::LatencyWindow, GazePipeline,
};
use crate::capture::{CaptureError, FrameSource, Recovery, SourceHealth, StereoFrame};
use crate::clock::{duration_us, monotonic_us};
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
    /// Faces beyond `max_faces`, summed over the frames that ran the detector.
    pub faces_dropped: u64,
    /// Frames whose face mesh was refused as not a face's (`FrameOutcome::implausible_face`).
    pub faces_refused: u64,
    pub detections: u64,
    /// Background scans that came back (the scout runs only on otherwise idle cores).
    pub scans: u64,
    /// Frames that reused the last gaze run instead of running the network.
    pub gaze_reused: u64,
    pub cells: u64,
    pub capture_skipped: u64,
    /// Camera losses that reached the loop as errors (a source behind
    /// [`crate::capture::latest::LatestFrame`] reports its losses in `camera` only).
    pub capture_reconnects: u64,
    /// Messages the sink did not take: a port down, no pty listener, a stdout nobody reads.
    pub sink_errors: u64,
    /// The source's own counters at the last heartbeat (and at the end).
    pub camera: SourceHealth,
    /// The health bits of the last heartbeat (and at the end).
    pub health: HealthFlags,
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
            "frames {} ({:.1} fps), cells {}, gaze reused {}, scans {}, no face {}, faces refused {}, faces over capacity {}, stale {}, capture skipped {}, disconnects {}, reconnects {}, sink errors {}; \
             health {}; latency p50 {:.1} ms p99 {:.1} ms; detect p50 {:.1} ms, landmarks p50 {:.1} ms, gaze p50 {:.1} ms",
            self.frames,
            self.fps(),
            self.cells,
            self.gaze_reused,
            self.scans,
            self.no_face,
            self.faces_refused,
            self.faces_dropped,
            self.stale,
            self.capture_skipped,
            self.camera.disconnects,
            self.camera.reconnects,
            self.sink_errors,
            self.health,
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

/// Age of a frame when it was received. A live source (camera, paced replay) stamps on the
/// monotonic clock, so the difference is its age however large (a pair 11 s old is 11 s old and
/// goes out flagged stale); an unpaced replay stamps virtual times, treated as "just captured".
fn age_at_receipt(live: bool, timestamp_us: u64, received_us: u64) -> u64 {
    if live {
        received_us.saturating_sub(timestamp_us)
    } else {
        0
    }
}

/// The status message's `drops`: the count modulo 2³², as the protocol says (a receiver takes
/// differences, which stay right across the wrap).
fn drops_on_wire(dropped: u64) -> u32 {
    dropped as u32
}

fn gaze_message(out: &FrameOutcome, seq: u32, stale: bool) -> Message {
    let mut flags = GazeFlags::empty();
    flags.set(GazeFlags::STALE, stale);
    flags.set(GazeFlags::FIXATION, out.fixation);
    flags.set(GazeFlags::LOOKING_AT_ROBOT, out.looking_at_robot);
    flags.set(GazeFlags::OFF_TABLE, out.off_table);
    flags.set(GazeFlags::NEAR_CELL, out.near_cell);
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

/// The status heartbeat: the device health as it is now, and when the next status is due.
/// Time is passed in (as smoltcp's `poll(timestamp)`), so the schedule is testable and the
/// clock is read once per iteration.
struct Heartbeat {
    every_us: u64,
    last_us: u64,
    seq: u32,
    /// A pair arrived since the last timeout or loss.
    delivering: bool,
    /// A loss reached the loop and no pair has arrived since.
    lost: bool,
    /// The sink took the last message offered to it (gaze or status).
    sink_ok: bool,
}

impl Heartbeat {
    fn new(every: Duration, now_us: u64) -> Self {
        Self {
            every_us: duration_us(every),
            last_us: now_us,
            seq: 0,
            delivering: false,
            lost: false,
            sink_ok: true,
        }
    }

    fn on_pair(&mut self) {
        self.delivering = true;
        self.lost = false;
    }

    fn on_capture_error(&mut self, error: &CaptureError) {
        match error.recovery() {
            Recovery::Reconnect => {
                self.delivering = false;
                self.lost = true;
            }
            // no pair within the source's wait: the camera is not delivering
            _ if matches!(error, CaptureError::Timeout { .. }) => self.delivering = false,
            _ => {}
        }
    }

    fn on_send(&mut self, ok: bool) {
        self.sink_ok = ok;
    }

    /// The camera is up while it is open and delivering pairs; reconnecting while a loss reached
    /// the loop, or while a source that has lost it is closed (a
    /// [`crate::capture::reconnect::Reconnect`] between reopen attempts). A finished replay is
    /// closed without a loss: down, not reconnecting.
    fn health(&self, camera: &SourceHealth) -> HealthFlags {
        let mut health = HealthFlags::MODEL_OK | HealthFlags::CALIBRATION_OK;
        health.set(HealthFlags::CAMERA_OK, camera.connected && self.delivering);
        let closed_after_loss = !camera.connected && camera.disconnects > 0;
        health.set(HealthFlags::CAMERA_RECONNECTING, self.lost || closed_after_loss);
        health.set(HealthFlags::SERIAL_OK, self.sink_ok);
        health
    }

    /// The source's counters and the health they give, into `stats`.
    fn observe(&self, source: &(dyn FrameSource + Send), stats: &mut RunStats) {
        stats.camera = source.health();
        stats.health = self.health(&stats.camera);
    }

    /// When a status is due at `now_us` (monotonic, for the schedule): sends it to `sink`, stamped
    /// `stamp_us` on the gaze messages' clock, and logs the status line.
    fn poll(
        &mut self,
        now_us: u64,
        stamp_us: u64,
        source: &(dyn FrameSource + Send),
        stats: &mut RunStats,
        sink: &mut (dyn CellSink + Send),
    ) {
        if now_us.saturating_sub(self.last_us) < self.every_us {
            return;
        }
        self.last_us = now_us;
        stats.finished_us = now_us;
        self.observe(source, stats);
        let status = Message::Status(StatusRepr {
            seq: self.seq,
            timestamp_us: stamp_us,
            fps_x100: (stats.fps() * 100.0).round().min(u16::MAX as f64) as u16,
            latency_p99_us: stats.end_to_end.quantile(0.99),
            drops: drops_on_wire(stats.capture_skipped),
            health: stats.health,
        });
        self.seq = self.seq.wrapping_add(1);
        let sent = sink.send(&status).is_ok();
        self.on_send(sent);
        stats.sink_errors += u64::from(!sent);
        tracing::info!(target: "nico_gaze::status", "{}", stats.line());
    }
}

/// Told of every frame the loop has processed and sent, with the monotonic time it finished: a
/// service manager's watchdog is fed from here, so a loop that stops processing frames stops
/// feeding it (`crate::service::notify`). Called once per frame: it must not allocate.
pub trait FrameHook {
    fn frame_done(&mut self, now_us: u64);
}

/// No hook: what [`run`] uses.
impl FrameHook for () {
    fn frame_done(&mut self, _now_us: u64) {}
}

/// Counts a processed frame's outcome and the stage times it spent.
fn count_outcome(stats: &mut RunStats, outcome: &FrameOutcome) {
    stats.frames += 1;
    stats.detections += u64::from(outcome.detected);
    stats.gaze_reused += u64::from(outcome.gaze_reused);
    stats.scans += u64::from(outcome.scanned);
    stats.no_face += u64::from(!outcome.face);
    stats.faces_dropped += u64::from(outcome.faces_dropped);
    stats.faces_refused += u64::from(outcome.implausible_face);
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
    run_with_hook(pipeline, source, sink, stop, options, &mut ())
}

/// [`run`], telling `hook` of every processed frame.
pub fn run_with_hook(
    pipeline: &mut GazePipeline,
    source: &mut (dyn FrameSource + Send),
    sink: &mut (dyn CellSink + Send),
    stop: &AtomicBool,
    options: RunOptions,
    hook: &mut (dyn FrameHook + Send),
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
    pipeline.with_workers(|pipeline| run_on_workers(pipeline, source, sink, stop, options, hook))
}

/// What the loop carries from frame to frame: counters, the heartbeat, the wire's sequence and
/// clock.
struct LoopState {
    stats: RunStats,
    heartbeat: Heartbeat,
    gaze_seq: u32,
    max_age_us: u64,
    live: bool,
    /// The clock of every timestamp on the wire: the monotonic clock, or for an unpaced replay
    /// its virtual timeline, on which "now" is the capture time of the latest frame sent (the
    /// start before any), so a status is never ahead of the gaze messages before it.
    latest_capture_us: Option<u64>,
}

/// A frame received: when, and how old it already was.
#[derive(Clone, Copy)]
struct Receipt {
    received_us: u64,
    age_us: u64,
}

impl Receipt {
    /// Received now, a frame captured at `timestamp_us`.
    fn at(live: bool, timestamp_us: u64) -> Self {
        let received_us = monotonic_us();
        Self {
            received_us,
            age_us: age_at_receipt(live, timestamp_us, received_us),
        }
    }
}

/// What the loop does after a capture error.
enum AfterCaptureError {
    Continue,
    End,
}

impl LoopState {
    fn new(options: &RunOptions, max_age_ms: u64, live: bool) -> Self {
        let started_us = monotonic_us();
        Self {
            stats: RunStats {
                started_us,
                ..RunStats::default()
            },
            heartbeat: Heartbeat::new(options.status_every, started_us),
            gaze_seq: 0,
            max_age_us: max_age_ms.saturating_mul(1000),
            live,
            latest_capture_us: None,
        }
    }

    /// A pair arrived.
    fn note_pair(&mut self) {
        self.heartbeat.on_pair();
    }

    /// Counts a processed frame and sends its gaze message (a stale one flagged).
    fn deliver(
        &mut self,
        outcome: &FrameOutcome,
        receipt: Receipt,
        sink: &mut (dyn CellSink + Send),
        hook: &mut (dyn FrameHook + Send),
    ) {
        count_outcome(&mut self.stats, outcome);
        self.latest_capture_us = Some(outcome.timestamp_us);
        let latency = receipt.age_us + monotonic_us().saturating_sub(receipt.received_us);
        // The freshness bound is about real time: a frame from an unpaced replay, stamped on its
        // own virtual timeline, is never too old. A stale result still goes out, flagged, so the
        // controller sees every processed capture and decides itself.
        let stale = self.live && latency > self.max_age_us;
        if stale {
            self.stats.stale += 1;
            tracing::debug!(latency_us = latency, "stale result, sent flagged");
        }
        let message = gaze_message(outcome, self.gaze_seq, stale);
        self.gaze_seq = self.gaze_seq.wrapping_add(1);
        let sent = sink.send(&message);
        self.heartbeat.on_send(sent.is_ok());
        match sent {
            Ok(()) => {
                self.stats.sent += 1;
                let latency = receipt.age_us + monotonic_us().saturating_sub(receipt.received_us);
                self.stats.end_to_end.push(latency.min(u32::MAX as u64) as u32);
            }
            Err(e) => {
                self.stats.sink_errors += 1;
                tracing::debug!(error = %crate::error_chain::Chain(&e), "sink refused a message; nothing is queued");
            }
        }
        hook.frame_done(monotonic_us());
    }

    fn capture_failed(
        &mut self,
        e: CaptureError,
        pipeline: &mut GazePipeline,
    ) -> Result<AfterCaptureError, RunError> {
        self.heartbeat.on_capture_error(&e);
        match e.recovery() {
            Recovery::Skip => {
                self.stats.capture_skipped += 1;
                tracing::debug!(error = %crate::error_chain::Chain(&e), "frame skipped");
            }
            Recovery::Reconnect => {
                self.stats.capture_reconnects += 1;
                pipeline.reset();
                tracing::warn!(error = %crate::error_chain::Chain(&e), "camera lost; reopening with backoff");
            }
            Recovery::End => return Ok(AfterCaptureError::End),
            Recovery::Fatal => return Err(RunError::Source(e)),
        }
        Ok(AfterCaptureError::Continue)
    }

    fn poll_heartbeat(&mut self, source: &(dyn FrameSource + Send), sink: &mut (dyn CellSink + Send)) {
        let now = monotonic_us();
        let stamp = if self.live {
            now
        } else {
            self.latest_capture_us.unwrap_or(self.stats.started_us)
        };
        self.heartbeat.poll(now, stamp, source, &mut self.stats, sink);
    }

    fn finish(mut self, source: &(dyn FrameSource + Send)) -> RunStats {
        self.stats.finished_us = monotonic_us();
        self.heartbeat.observe(source, &mut self.stats);
        self.stats
    }
}

fn run_on_workers(
    pipeline: &mut GazePipeline,
    source: &mut (dyn FrameSource + Send),
    sink: &mut (dyn CellSink + Send),
    stop: &AtomicBool,
    options: RunOptions,
    hook: &mut (dyn FrameHook + Send),
) -> Result<RunStats, RunError> {
    if pipeline.overlaps_frames() {
        return run_overlapped(pipeline, source, sink, stop, options, hook);
    }
    let (w, h) = source.dimensions();
    let mut frame = StereoFrame::new(w, h);
    let mut state = LoopState::new(&options, pipeline.config().max_age_ms, source.is_live());
    while !stop.load(Ordering::Relaxed) && options.max_frames.is_none_or(|m| state.stats.frames < m) {
        match source.next_pair(&mut frame) {
            Ok(()) => {
                state.note_pair();
                let receipt = Receipt::at(state.live, frame.timestamp_us);
                let outcome = pipeline.process(&frame.left, &frame.right, frame.timestamp_us)?;
                state.deliver(&outcome, receipt, sink, hook);
            }
            Err(e) => {
                if let AfterCaptureError::End = state.capture_failed(e, pipeline)? {
                    break;
                }
            }
        }
        state.poll_heartbeat(source, sink);
    }
    Ok(state.finish(source))
}

/// A frame perceived, waiting for its estimation on the next turn of the overlapped loop.
struct InFlight {
    outcome: FrameOutcome,
    seen: Option<Perceived>,
    receipt: Receipt,
    /// Counted in flight (the scout waits for gaps) until its result is sent.
    _counted: InFlightGuard,
}

/// What one turn's capture-and-perceive half brought. Held on the stack and moved once a turn:
/// boxing the large variant would allocate every frame.
#[allow(clippy::large_enum_variant)]
enum Captured {
    /// Nothing was asked for: the loop is winding down.
    Nothing,
    Failed(CaptureError),
    Perceived(InFlight),
}

/// The loop with one frame's estimation beside the next frame's capture and perception, on
/// the two workers (`PipelineConfig::overlap_frames`): throughput up to the slower half's
/// rate instead of the whole frame's. Each frame's result is still sent the moment its own
/// estimation ends. Two frame buffers take turns; a refused epipolar match makes the frame
/// after the next one detect (the next is already perceived).
///
/// A source that never waits for a camera (`FrameSource::never_waits`: an unpaced replay) is
/// read ahead: the worker that has just sent its frame reads the next pair into the buffer it
/// freed, so the copy or decode is off the perceiving worker's path. A camera is read when its
/// pair is due, so that pair is the newest; and while it has no pair waiting
/// (`FrameSource::pair_ready`), the frame in flight is finished first, on both workers, as
/// frames in turn would: overlapped beside a wait it would only be later, on one worker.
fn run_overlapped(
    pipeline: &mut GazePipeline,
    source: &mut (dyn FrameSource + Send),
    sink: &mut (dyn CellSink + Send),
    stop: &AtomicBool,
    options: RunOptions,
    hook: &mut (dyn FrameHook + Send),
) -> Result<RunStats, RunError> {
    let (w, h) = source.dimensions();
    let mut frames = [StereoFrame::new(w, h), StereoFrame::new(w, h)];
    let mut state = LoopState::new(&options, pipeline.config().max_age_ms, source.is_live());
    let live = state.live;
    let read_ahead = source.never_waits();
    let frames_in_flight = pipeline.frames_in_flight();
    let mut in_flight: Option<InFlight> = None;
    // The read made last turn into `frames[next]`, when reading ahead.
    let mut ahead: Option<Result<(), CaptureError>> = None;
    let mut ended = false;
    // The buffer the next pair is captured into; the other holds the frame in flight.
    let mut next = 0usize;
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        if stopping {
            ahead = None; // a replayed pair read but never perceived
        }
        let wanted = |extra: bool| {
            let started = state.stats.frames + u64::from(in_flight.is_some()) + u64::from(extra);
            !ended && !stopping && options.max_frames.is_none_or(|m| started < m)
        };
        let capture = ahead.is_none() && wanted(false);
        if !capture && ahead.is_none() && in_flight.is_none() {
            break;
        }
        let [f0, f1] = &mut frames;
        let (into, held) = if next == 0 { (f0, f1) } else { (f1, f0) };
        // This turn's pair when reading ahead: read last turn, else now (the first turn, or
        // after a failed read).
        let pair = match ahead.take() {
            None if read_ahead && capture => Some(source.next_pair(into)),
            read => read,
        };
        let read_next = matches!(pair, Some(Ok(()))) && wanted(true);
        // No pair waiting: nothing to overlap with yet, so the frame in flight is finished now.
        if capture && !read_ahead && !source.pair_ready() {
            if let Some(frame) = in_flight.take() {
                if !send_in_flight(pipeline.halves().1, frame, held, &mut state, sink, hook)? {
                    pipeline.halves().0.lose_right_view();
                }
            }
        }
        let (reads_now, reads_ahead) = if read_ahead {
            (None, Some(&mut *source))
        } else {
            (Some(&mut *source), None)
        };
        let (front, back) = pipeline.halves();
        let landing = in_flight.take();
        let (captured, concluded) = rayon::join(
            || -> Result<Captured, InferError> {
                let got = match (pair, reads_now) {
                    (Some(read), _) => read,
                    (None, Some(src)) if capture => src.next_pair(into),
                    (None, _) => return Ok(Captured::Nothing),
                };
                if let Err(e) = got {
                    return Ok(Captured::Failed(e));
                }
                let receipt = Receipt::at(live, into.timestamp_us);
                let counted = frames_in_flight.begin();
                let mut outcome = FrameOutcome {
                    timestamp_us: into.timestamp_us,
                    ..FrameOutcome::default()
                };
                let seen = front.perceive(&into.left, &into.right, &mut outcome)?;
                Ok(Captured::Perceived(InFlight {
                    outcome,
                    seen,
                    receipt,
                    _counted: counted,
                }))
            },
            || -> Result<Concluded, InferError> {
                let right_found = match landing {
                    Some(frame) => send_in_flight(back, frame, held, &mut state, sink, hook)?,
                    None => true,
                };
                // `held` is free now; the next turn perceives it
                let read = match reads_ahead {
                    Some(src) if read_next => Some(src.next_pair(held)),
                    _ => None,
                };
                Ok(Concluded { right_found, read })
            },
        );
        let concluded = concluded?;
        if !concluded.right_found {
            pipeline.halves().0.lose_right_view();
        }
        ahead = concluded.read;
        match captured? {
            Captured::Nothing => {}
            Captured::Failed(e) => {
                if let AfterCaptureError::End = state.capture_failed(e, pipeline)? {
                    ended = true;
                }
            }
            Captured::Perceived(frame) => {
                state.note_pair();
                in_flight = Some(frame);
                next = 1 - next;
            }
        }
        state.poll_heartbeat(source, sink);
    }
    Ok(state.finish(source))
}

/// Estimates the frame in flight from its pair in `held` and sends its result; false when the
/// epipolar match refused it.
fn send_in_flight(
    back: &mut Estimator,
    frame: InFlight,
    held: &StereoFrame,
    state: &mut LoopState,
    sink: &mut (dyn CellSink + Send),
    hook: &mut (dyn FrameHook + Send),
) -> Result<bool, InferError> {
    let InFlight {
        mut outcome,
        seen,
        receipt,
        _counted,
    } = frame;
    let right_found = back.conclude(seen.as_ref(), &held.left, &held.right, &mut outcome)?;
    state.deliver(&outcome, receipt, sink, hook);
    Ok(right_found)
}

/// What one turn's estimating half brought: whether the match found the right view, and the
/// next pair's read when reading ahead.
struct Concluded {
    right_found: bool,
    read: Option<Result<(), CaptureError>>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_frame_of_any_age_is_that_old_and_a_virtual_stamp_is_fresh() {
        assert_eq!(
            age_at_receipt(true, 1_000_000, 12_000_000),
            11_000_000,
            "11 s old, not 0"
        );
        assert_eq!(
            age_at_receipt(true, 5_000, 4_000),
            0,
            "a stamp ahead of the clock"
        );
        assert_eq!(
            age_at_receipt(false, 0, 12_000_000),
            0,
            "an unpaced replay's virtual time"
        );
    }

    #[test]
    fn drops_wrap_modulo_two_to_the_32() {
        assert_eq!(drops_on_wire(7), 7);
        assert_eq!(drops_on_wire(u64::from(u32::MAX)), u32::MAX);
        assert_eq!(drops_on_wire(u64::from(u32::MAX) + 5), 4);
    }
}
