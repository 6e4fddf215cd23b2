//! The live loop under faults: stale frames are never sent, a lost camera keeps heartbeats going
//! with its health flag, corrupt/truncated frames are skipped and counted, a refused serial write
//! queues nothing, and `stop` ends the run cleanly. Light profile, few frames: the loop is under
//! test here, not the networks.

mod common;

use common::*;
use nico_gaze::capture::fault::{FaultConfig, FaultInjector};
use nico_gaze::capture::memory::MemorySource;
use nico_gaze::clock::monotonic_us;
use nico_gaze::link::{CellSink, HealthFlags, LinkError, Message};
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
}

impl CellSink for Recorder {
    fn send(&mut self, msg: &Message) -> Result<(), LinkError> {
        let attempt = self.attempts;
        self.attempts += 1;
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
/// decide what is sent (the stale test sets its own).
fn patient_pipeline() -> nico_gaze::pipeline::GazePipeline {
    pipeline_with(PipelineConfig {
        models_dir: repo().join("models"),
        profile: Profile::Light,
        max_age_ms: 60_000,
        ..PipelineConfig::default()
    })
}

fn every_frame_status() -> RunOptions {
    RunOptions {
        max_frames: None,
        status_every: Duration::ZERO,
    }
}

#[test]
fn frames_older_than_the_freshness_bound_are_never_sent() {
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
    assert_eq!((stats.frames, stats.stale, stats.sent), (3, 3, 0));
    assert_eq!(sink.gaze().count(), 0);
    assert!(sink.statuses().count() >= 3, "heartbeats continue");
    assert!(sink.statuses().all(|s| s.drops >= 1 || s.seq == 0));
}

#[test]
fn a_lost_camera_keeps_heartbeats_going_with_its_health_flag() {
    let mut p = patient_pipeline();
    let config = FaultConfig {
        disconnect: 0.5,
        disconnect_calls: 2,
        ..FaultConfig::default()
    };
    let mut source =
        FaultInjector::new(MemorySource::new(replay_frames(2), 30.0).with_limit(6), config, 7).unwrap();
    let mut sink = Recorder::default();
    let stats = run(
        &mut p,
        &mut source,
        &mut sink,
        &AtomicBool::new(false),
        every_frame_status(),
    )
    .unwrap();
    assert!(
        stats.capture_reconnects >= 2,
        "{} reconnects",
        stats.capture_reconnects
    );
    assert_eq!(
        stats.frames, 6,
        "every frame after the reconnects is still processed"
    );
    let reconnecting = sink
        .statuses()
        .filter(|s| s.health.contains(HealthFlags::CAMERA_RECONNECTING))
        .count();
    assert!(
        reconnecting >= 2,
        "{reconnecting} heartbeats flagged the lost camera"
    );
    assert!(sink.statuses().any(|s| s.health.contains(HealthFlags::CAMERA_OK)));
}

#[test]
fn corrupt_and_truncated_frames_are_skipped_and_counted() {
    let mut p = patient_pipeline();
    let config = FaultConfig {
        truncate: 0.4,
        ..FaultConfig::default()
    };
    let mut source =
        FaultInjector::new(MemorySource::new(replay_frames(2), 30.0).with_limit(8), config, 3).unwrap();
    let mut sink = Recorder::default();
    let stats = run(
        &mut p,
        &mut source,
        &mut sink,
        &AtomicBool::new(false),
        RunOptions::default(),
    )
    .unwrap();
    assert!(stats.capture_skipped >= 1, "nothing was truncated with this seed");
    // Each of the 8 source pairs is either processed or skipped, and every processed one is sent.
    assert_eq!(stats.frames + stats.capture_skipped, 8);
    assert_eq!(stats.sent, stats.frames);
}

#[test]
fn a_refused_serial_write_is_dropped_not_queued() {
    let mut p = patient_pipeline();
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

#[test]
fn stop_ends_the_run_after_the_current_frame() {
    let mut p = patient_pipeline();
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
    let mut p = patient_pipeline();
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
