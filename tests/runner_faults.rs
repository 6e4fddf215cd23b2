//! The live loop under faults: stale results are sent flagged `stale`, a lost camera keeps heartbeats going
//! with its health flag, corrupt/truncated frames are skipped and counted, a refused serial write
//! queues nothing, and `stop` ends the run cleanly. Light profile, few frames: the loop is under
//! test here, not the networks.

mod common;

use common::*;
use nico_gaze::backoff::Backoff;
use nico_gaze::capture::fault::{FaultConfig, FaultInjector};
use nico_gaze::capture::latest::LatestFrame;
use nico_gaze::capture::memory::MemorySource;
use nico_gaze::capture::reconnect::Reconnect;
use nico_gaze::capture::CaptureError;
use nico_gaze::clock::monotonic_us;
use nico_gaze::link::{
    encode_frame, CellSink, FrameDecoder, GazeFlags, HealthFlags, LinkError, Message, StatusRepr,
};
use nico_gaze::pipeline::runner::{run, RunOptions};
use nico_gaze::pipeline::{ModelSet, PipelineConfig, Profile};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Records what reaches the robot; refuses the sends whose index is in `refuse`; raises `stop`
/// after `stop_after` gaze messages.
#[derive(Default)]
struct Recorder {
    messages: Vec<Message>,
    attempts: usize,
    refuse: std::ops::Range<usize>,
    stop_after: Option<(usize, Arc<AtomicBool>)>,
    /// Raises the flag after this many sends, accepted or not.
    stop_after_attempts: Option<(usize, Arc<AtomicBool>)>,
}

impl CellSink for Recorder {
    fn send(&mut self, msg: &Message) -> Result<(), LinkError> {
        let attempt = self.attempts;
        self.attempts += 1;
        if let Some((n, stop)) = &self.stop_after_attempts {
            if self.attempts >= *n {
                stop.store(true, Ordering::Relaxed);
            }
        }
        if self.refuse.contains(&attempt) {
            return Err(LinkError::Disconnected {
                retry_in: Duration::from_millis(100),
            });
        }
        self.messages.push(*msg);
        if let Some((n, stop)) = &self.stop_after {
            if self.gaze().count() >= *n {
                stop.store(true, Ordering::Relaxed);
            }
        }
        Ok(())
    }
}

impl Recorder {
    fn gaze(&self) -> impl Iterator<Item = &nico_gaze::link::GazeRepr> {
        self.messages
            .iter()
            .filter_map(|m| if let Message::Gaze(g) = m { Some(g) } else { None })
    }

    fn statuses(&self) -> impl Iterator<Item = &nico_gaze::link::StatusRepr> {
        self.messages
            .iter()
            .filter_map(|m| if let Message::Status(s) = m { Some(s) } else { None })
    }
}

/// A pipeline whose freshness bound no test frame can miss, so timing on a busy machine does not
/// decide what is sent (the stale test sets its own); its loop runs frames in turn, or with one
/// frame's estimation beside the next one's perception (`overlap`, the light profile's default;
/// tests/runner_overlap.rs has what differs).
fn patient_pipeline(overlap: bool) -> nico_gaze::pipeline::GazePipeline {
    pipeline_with(PipelineConfig {
        models_dir: repo().join("models"),
        profile: Profile::Light,
        max_age_ms: 60_000,
        overlap_frames: Some(overlap),
        ..PipelineConfig::default()
    })
}

/// How the loop meets its source in [`run_through_faults`]: frames in turn, overlapped behind a
/// camera faster than the loop, or overlapped and read ahead (a source that never waits).
#[derive(Debug, Clone, Copy)]
enum Loop {
    InTurn,
    Overlapped,
    ReadAhead,
}

const LOOPS: [Loop; 3] = [Loop::InTurn, Loop::Overlapped, Loop::ReadAhead];

/// `pairs` pairs of the bundled stream through `config`'s faults (seeded) and the loop, to the
/// end of the stream: what the run counted and what reached the robot.
fn run_through_faults(
    mode: Loop,
    pairs: u64,
    config: FaultConfig,
    seed: u64,
    options: RunOptions,
) -> (nico_gaze::pipeline::runner::RunStats, Recorder) {
    let mut p = patient_pipeline(!matches!(mode, Loop::InTurn));
    let frames = MemorySource::new(replay_frames(2), 30.0).with_limit(pairs);
    let mut sink = Recorder::default();
    let stop = AtomicBool::new(false);
    let stats = match mode {
        Loop::ReadAhead => {
            let mut source = FaultInjector::new(Posing::always_ready(frames), config, seed).unwrap();
            run(&mut p, &mut source, &mut sink, &stop, options)
        }
        _ => {
            let mut source = FaultInjector::new(frames, config, seed).unwrap();
            run(&mut p, &mut source, &mut sink, &stop, options)
        }
    };
    (stats.unwrap(), sink)
}

fn every_frame_status() -> RunOptions {
    RunOptions {
        max_frames: None,
        status_every: Duration::ZERO,
    }
}

#[test]
fn results_older_than_the_freshness_bound_are_sent_flagged_stale() {
    let mut p = pipeline(Profile::Light);
    // Captured half a second ago: every result is stale on arrival.
    let mut source = MemorySource::starting_at(replay_frames(3), 0.0, monotonic_us() - 500_000).with_limit(3);
    let mut sink = Recorder::default();
    let stats = run(
        &mut p,
        &mut source,
        &mut sink,
        &AtomicBool::new(false),
        every_frame_status(),
    )
    .unwrap();
    assert_eq!((stats.frames, stats.stale, stats.sent), (3, 3, 3));
    let seqs: Vec<u32> = sink.gaze().map(|g| g.seq).collect();
    assert_eq!(seqs, [0, 1, 2], "every processed capture goes out, in order");
    assert!(sink.gaze().all(|g| g.flags.contains(GazeFlags::STALE)));
    assert!(sink.statuses().count() >= 3, "heartbeats continue");
    // Sent results are not drops: nothing was skipped.
    assert!(sink.statuses().all(|s| s.drops == 0));
}

#[test]
fn fresh_results_are_not_flagged_stale() {
    for overlap in [false, true] {
        let mut p = patient_pipeline(overlap);
        let mut source = MemorySource::new(replay_frames(2), 30.0).with_limit(2);
        let mut sink = Recorder::default();
        run(
            &mut p,
            &mut source,
            &mut sink,
            &AtomicBool::new(false),
            every_frame_status(),
        )
        .unwrap();
        assert_eq!(sink.gaze().count(), 2);
        assert!(sink.gaze().all(|g| !g.flags.contains(GazeFlags::STALE)));
    }
}

#[test]
fn an_unpaced_replay_stamps_status_on_the_gaze_timeline() {
    for overlap in [false, true] {
        let mut p = patient_pipeline(overlap);
        // 1000 fps virtual: the timeline runs far ahead of the real processing time.
        let start = 5_000_000;
        let mut source =
            Posing::unpaced(MemorySource::starting_at(replay_frames(2), 1000.0, start).with_limit(4));
        let mut sink = Recorder::default();
        run(
            &mut p,
            &mut source,
            &mut sink,
            &AtomicBool::new(false),
            every_frame_status(),
        )
        .unwrap();
        let gaze: Vec<u64> = sink.gaze().map(|g| g.timestamp_us).collect();
        assert_eq!(gaze, [start, start + 1000, start + 2000, start + 3000]);
        // Each status follows a gaze message and carries that frame's time: one clock on the wire.
        let mut last_gaze = None;
        for msg in &sink.messages {
            match msg {
                Message::Gaze(g) => last_gaze = Some(g.timestamp_us),
                Message::Status(s) => {
                    if let Some(t) = last_gaze {
                        assert_eq!(s.timestamp_us, t, "status {} off the gaze clock", s.seq);
                    }
                }
            }
        }
        assert!(sink.statuses().count() >= 4);
    }
}

#[test]
fn a_lost_camera_keeps_heartbeats_going_with_its_health_flag() {
    for mode in LOOPS {
        let config = FaultConfig {
            disconnect: 0.5,
            disconnect_calls: 2,
            ..FaultConfig::default()
        };
        let (stats, sink) = run_through_faults(mode, 6, config, 7, every_frame_status());
        assert!(
            stats.capture_reconnects >= 2,
            "{mode:?}: {} reconnects",
            stats.capture_reconnects
        );
        assert_eq!(
            stats.frames, 6,
            "{mode:?}: every frame after the reconnects is still processed"
        );
        let reconnecting = sink
            .statuses()
            .filter(|s| s.health.contains(HealthFlags::CAMERA_RECONNECTING))
            .count();
        assert!(
            reconnecting >= 2,
            "{mode:?}: {reconnecting} heartbeats flagged the lost camera"
        );
        assert!(sink.statuses().any(|s| s.health.contains(HealthFlags::CAMERA_OK)));
    }
}

#[test]
fn corrupt_and_truncated_frames_are_skipped_and_counted() {
    let mut sent_pairs: Vec<Vec<u64>> = Vec::new();
    for mode in LOOPS {
        let config = FaultConfig {
            truncate: 0.4,
            ..FaultConfig::default()
        };
        let (stats, sink) = run_through_faults(mode, 8, config, 3, RunOptions::default());
        assert!(
            stats.capture_skipped >= 1,
            "{mode:?}: nothing was truncated with this seed"
        );
        // Each of the 8 source pairs is either processed or skipped, and every processed one is sent.
        assert_eq!(stats.frames + stats.capture_skipped, 8, "{mode:?}");
        assert_eq!(stats.sent, stats.frames, "{mode:?}");
        // The seed fixes which pairs are cut: every loop sends the others, and no cut one. Each
        // run's source starts its clock when made, so pairs are told apart by their distance
        // from the first one sent.
        let start = sink.gaze().next().map_or(0, |g| g.timestamp_us);
        let stamps: Vec<u64> = sink.gaze().map(|g| g.timestamp_us - start).collect();
        if let Some(first) = sent_pairs.first() {
            assert_eq!(&stamps, first, "{mode:?}: the pairs sent");
        }
        sent_pairs.push(stamps);
    }
}

#[test]
fn a_refused_serial_write_is_dropped_not_queued() {
    for overlap in [false, true] {
        let mut p = patient_pipeline(overlap);
        let mut source = MemorySource::new(replay_frames(2), 30.0).with_limit(6);
        let mut sink = Recorder {
            refuse: 0..3,
            ..Recorder::default()
        };
        let options = RunOptions {
            max_frames: None,
            status_every: Duration::from_secs(3600),
        };
        let stats = run(&mut p, &mut source, &mut sink, &AtomicBool::new(false), options).unwrap();
        assert_eq!((stats.frames, stats.sink_errors, stats.sent), (6, 3, 3));
        let sent: Vec<u32> = sink.gaze().map(|g| g.seq).collect();
        // The refused messages (seq 0, 1, 2) never arrive later; the link carries on with fresh ones.
        assert_eq!(sent, [3, 4, 5]);
    }
}

#[test]
fn stop_ends_the_run_after_the_current_frame() {
    let mut p = patient_pipeline(false);
    let stop = Arc::new(AtomicBool::new(false));
    let mut source = MemorySource::new(replay_frames(2), 30.0);
    let mut sink = Recorder {
        stop_after: Some((2, Arc::clone(&stop))),
        ..Recorder::default()
    };
    let stats = run(&mut p, &mut source, &mut sink, &stop, RunOptions::default()).unwrap();
    assert_eq!(sink.gaze().count(), 2);
    assert_eq!(stats.frames, 2);
}

#[test]
fn frames_of_another_size_than_the_calibration_are_refused() {
    let mut p = patient_pipeline(false);
    let stop = AtomicBool::new(false);
    let mut source = MemorySource::new(vec![nico_gaze::capture::StereoFrame::new(640, 360)], 30.0);
    let mut sink = Recorder::default();
    let Err(err) = run(&mut p, &mut source, &mut sink, &stop, RunOptions::default()) else {
        panic!("a 640×360 source ran against a 1280×720 calibration");
    };
    let text = err.to_string();
    assert!(text.contains("640×360") && text.contains("1280×720"), "{text}");
    assert!(sink.messages.is_empty(), "nothing is sent");
}

#[test]
fn missing_models_refuse_to_start_naming_the_file() {
    let config = PipelineConfig {
        models_dir: "/nonexistent/models".into(),
        ..PipelineConfig::default()
    };
    match ModelSet::load(&config) {
        Err(e) => assert!(e.to_string().contains("/nonexistent/models/"), "{e}"),
        Ok(_) => panic!("loaded models from nowhere"),
    }
}

/// What reaches the wire, as bytes: plugs the camera in after `plug_after` statuses and stops the
/// run after `stop_after` gaze messages.
struct Wire {
    bytes: Vec<u8>,
    statuses: usize,
    gaze: usize,
    plug_after: usize,
    stop_after: usize,
    plugged: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
}

impl CellSink for Wire {
    fn send(&mut self, msg: &Message) -> Result<(), LinkError> {
        let mut frame = [0u8; nico_gaze::link::MAX_FRAME_LEN];
        let len = encode_frame(msg, &mut frame)?;
        self.bytes.extend_from_slice(&frame[..len]);
        match msg {
            Message::Status(_) => self.statuses += 1,
            Message::Gaze(_) => self.gaze += 1,
        }
        self.plugged
            .store(self.statuses >= self.plug_after, Ordering::Relaxed);
        self.stop.store(self.gaze >= self.stop_after, Ordering::Relaxed);
        Ok(())
    }
}

/// Issue #14: a camera missing at start, behind the capture thread as `run` drives it, looked
/// healthy in every heartbeat (`camera_ok`, `reconnects 0`). On the wire, decoded with the
/// crate's own parser, the statuses say down and reconnecting during the outage and up after it.
#[test]
fn heartbeats_on_the_wire_follow_a_camera_outage_and_its_recovery() {
    let mut p = patient_pipeline(false);
    let plugged = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    let frames = replay_frames(2);
    let camera = Arc::clone(&plugged);
    let open = move || {
        if camera.load(Ordering::Relaxed) {
            Ok(MemorySource::new(frames.clone(), 30.0))
        } else {
            Err(CaptureError::Disconnected {
                path: "/dev/video0".into(),
                source: std::io::Error::from_raw_os_error(libc::ENOENT),
            })
        }
    };
    let backoff = Backoff::new(Duration::from_millis(5), Duration::from_millis(20));
    let mut source = LatestFrame::spawn(Reconnect::new(open, (1280, 720), backoff).unwrap()).unwrap();
    source.wait = Duration::from_millis(20);
    let mut sink = Wire {
        bytes: Vec::new(),
        statuses: 0,
        gaze: 0,
        plug_after: 3,
        stop_after: 3,
        plugged,
        stop: Arc::clone(&stop),
    };
    let options = RunOptions {
        max_frames: None,
        status_every: Duration::from_millis(10),
    };
    let mut stats = run(&mut p, &mut source, &mut sink, &stop, options).unwrap();
    let messages: Vec<Message> = FrameDecoder::new()
        .decode(&sink.bytes)
        .map(|m| m.expect("a valid frame"))
        .collect();
    let first_gaze = messages
        .iter()
        .position(|m| matches!(m, Message::Gaze(_)))
        .expect("the camera came back");
    let statuses = |m: &[Message]| -> Vec<StatusRepr> {
        m.iter()
            .filter_map(|m| {
                if let Message::Status(s) = m {
                    Some(*s)
                } else {
                    None
                }
            })
            .collect()
    };
    let outage = statuses(&messages[..first_gaze]);
    assert!(
        outage.len() >= 3,
        "{} statuses before the first frame",
        outage.len()
    );
    for s in &outage {
        assert!(
            !s.health.contains(HealthFlags::CAMERA_OK) && s.health.contains(HealthFlags::CAMERA_RECONNECTING),
            "during the outage: {}",
            s.health
        );
    }
    let recovered = *statuses(&messages[first_gaze..])
        .last()
        .expect("a status after recovery");
    assert!(
        recovered.health.contains(HealthFlags::CAMERA_OK)
            && !recovered.health.contains(HealthFlags::CAMERA_RECONNECTING),
        "after recovery: {}",
        recovered.health
    );
    assert_eq!(stats.camera.reconnects, 1);
    assert!(
        stats.camera.disconnects >= 3,
        "{} failed opens",
        stats.camera.disconnects
    );
    let line = stats.line();
    assert!(line.contains(", reconnects 1,"), "{line}");
    assert!(line.contains("health camera_ok,serial_ok"), "{line}");
}

/// Issue #14: while no frame arrives only statuses are sent, and `serial_ok` kept what the last
/// gaze send had said. Now each status says whether the send before it got through.
#[test]
fn serial_health_follows_every_send() {
    for overlap in [false, true] {
        let mut p = patient_pipeline(overlap);
        let stop = Arc::new(AtomicBool::new(false));
        let always_gone = FaultConfig {
            disconnect: 1.0,
            ..FaultConfig::default()
        };
        let mut source =
            FaultInjector::new(MemorySource::new(replay_frames(1), 30.0), always_gone, 1).unwrap();
        let mut sink = Recorder {
            refuse: 2..4,
            stop_after_attempts: Some((7, Arc::clone(&stop))),
            ..Recorder::default()
        };
        let stats = run(&mut p, &mut source, &mut sink, &stop, every_frame_status()).unwrap();
        let got: Vec<(u32, bool)> = sink
            .statuses()
            .map(|s| (s.seq, s.health.contains(HealthFlags::SERIAL_OK)))
            .collect();
        assert_eq!(got, [(0, true), (1, true), (4, false), (5, true), (6, true)]);
        assert_eq!(stats.sink_errors, 2);
        assert!(sink.statuses().all(|s| !s.health.contains(HealthFlags::CAMERA_OK)
            && s.health.contains(HealthFlags::CAMERA_RECONNECTING)));
    }
}
