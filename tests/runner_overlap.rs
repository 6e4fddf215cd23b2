//! The live loop with consecutive frames overlapped (`overlap_frames`, the default when the gaze
//! network runs on one thread) sends what the loop that runs them in turn sends: the same cells,
//! hits and flags for every frame, in order, each once; and it ends, stops and counts like it.

mod common;

use common::*;
use nico_gaze::capture::memory::MemorySource;
use nico_gaze::capture::FrameSource;
use nico_gaze::link::{CellSink, GazeRepr, LinkError, Message};
use nico_gaze::pipeline::runner::{run, RunOptions, RunStats};
use nico_gaze::pipeline::{PipelineConfig, Profile};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Default)]
struct Gazes(Vec<GazeRepr>);

impl CellSink for Gazes {
    fn send(&mut self, msg: &Message) -> Result<(), LinkError> {
        if let Message::Gaze(g) = msg {
            self.0.push(*g);
        }
        Ok(())
    }
}

/// The bundled stream's first `pairs` pairs through the live loop, the whole-frame scan inline
/// (the background scout's timing would make the runs differ where it comes back).
fn run_stream(profile: Profile, overlap: bool, pairs: u64, stop: &AtomicBool) -> (Vec<GazeRepr>, RunStats) {
    let source = MemorySource::starting_at(replay_frames(pairs as usize), 30.0, 0).with_limit(pairs);
    run_source(profile, overlap, source, None, stop)
}

/// `source` through the live loop as [`run_stream`] runs it, for at most `max_frames` frames.
fn run_source(
    profile: Profile,
    overlap: bool,
    mut source: impl FrameSource + Send,
    max_frames: Option<u64>,
    stop: &AtomicBool,
) -> (Vec<GazeRepr>, RunStats) {
    let mut pipeline = pipeline_with(PipelineConfig {
        models_dir: repo().join("models"),
        profile,
        background_scan: false,
        overlap_frames: Some(overlap),
        max_age_ms: 60_000,
        ..PipelineConfig::default()
    });
    assert_eq!(pipeline.overlaps_frames(), overlap);
    let mut sink = Gazes::default();
    let options = RunOptions {
        max_frames,
        status_every: Duration::from_secs(3600),
    };
    let stats = run(&mut pipeline, &mut source, &mut sink, stop, options).unwrap();
    (sink.0, stats)
}

/// Frame by frame, the same message: sequence, capture stamp, cell, hit and flags.
fn assert_same_messages(expected: &[GazeRepr], got: &[GazeRepr]) {
    for (i, (a, b)) in expected.iter().zip(got).enumerate() {
        assert_eq!(a.seq, b.seq, "frame {i}: sequence");
        assert_eq!(a.timestamp_us, b.timestamp_us, "frame {i}: capture stamp");
        assert_eq!((a.cell, a.hit, a.flags), (b.cell, b.hit, b.flags), "frame {i}");
    }
}

#[test]
fn overlapped_frames_send_what_frames_in_turn_send() {
    let stop = AtomicBool::new(false);
    let (in_turn, turn_stats) = run_stream(Profile::Light, false, 40, &stop);
    let (overlapped, overlap_stats) = run_stream(Profile::Light, true, 40, &stop);
    assert_eq!(in_turn.len(), 40, "one message a frame");
    assert_eq!(
        overlapped.len(),
        40,
        "one message a frame, the last in flight included"
    );
    assert!(
        in_turn.iter().filter(|g| g.hit.is_some()).count() >= 30,
        "the stream's gaze meets the table: a comparison of empty messages would prove nothing"
    );
    assert_same_messages(&in_turn, &overlapped);
    for stats in [&turn_stats, &overlap_stats] {
        assert_eq!((stats.frames, stats.sent, stats.no_face), (40, 40, 0));
    }
    assert_eq!(turn_stats.detections, overlap_stats.detections);
}

#[test]
fn a_camera_slower_than_the_loop_gets_what_frames_in_turn_send() {
    let stop = AtomicBool::new(false);
    let (in_turn, _) = run_stream(Profile::Light, false, 40, &stop);
    let source = Posing::slow_camera(MemorySource::starting_at(replay_frames(40), 30.0, 0).with_limit(40));
    let (slow, stats) = run_source(Profile::Light, true, source, None, &stop);
    assert_eq!(slow.len(), 40, "one message a frame");
    assert_same_messages(&in_turn, &slow);
    assert_eq!((stats.frames, stats.sent), (40, 40));
}

#[test]
fn a_source_read_ahead_sends_what_frames_in_turn_send_and_reads_no_pair_too_many() {
    let stop = AtomicBool::new(false);
    let (in_turn, _) = run_stream(Profile::Light, false, 40, &stop);
    // No limit of its own: the loop's frame count alone ends the run, so a pair read ahead past
    // the last frame would show in the source's count.
    let source = Posing::always_ready(MemorySource::starting_at(replay_frames(40), 30.0, 0));
    let (ahead, stats) = run_source(Profile::Light, true, source, Some(40), &stop);
    assert_eq!(ahead.len(), 40, "one message a frame");
    assert_same_messages(&in_turn, &ahead);
    assert_eq!((stats.frames, stats.sent, stats.camera.delivered), (40, 40, 40));
}

/// Frames overlap unless the gaze network splits over threads of its own (one thread, or the
/// workers' own threads, leave the perceiving worker its core), unless the settings say
/// otherwise either way.
#[test]
fn frames_overlap_unless_the_gaze_network_has_threads_of_its_own_or_told() {
    let base = PipelineConfig::default();
    assert!(base.overlaps_frames(false));
    assert!(!base.overlaps_frames(true));
    let told = |overlap| PipelineConfig {
        overlap_frames: Some(overlap),
        ..base.clone()
    };
    assert!(told(true).overlaps_frames(true));
    assert!(!told(false).overlaps_frames(false));
}

#[test]
fn a_stop_ends_an_overlapped_run_with_the_frame_in_flight_sent() {
    let stop = AtomicBool::new(false);
    let mut pipeline = pipeline_with(PipelineConfig {
        models_dir: repo().join("models"),
        profile: Profile::Light,
        max_age_ms: 60_000,
        ..PipelineConfig::default()
    });
    let mut source = MemorySource::starting_at(replay_frames(6), 30.0, 0);
    struct StopAfter<'a>(usize, &'a AtomicBool, usize);
    impl CellSink for StopAfter<'_> {
        fn send(&mut self, msg: &Message) -> Result<(), LinkError> {
            if let Message::Gaze(_) = msg {
                self.2 += 1;
                if self.2 == self.0 {
                    self.1.store(true, Ordering::Relaxed);
                }
            }
            Ok(())
        }
    }
    let mut sink = StopAfter(5, &stop, 0);
    let options = RunOptions {
        max_frames: None,
        status_every: Duration::from_secs(3600),
    };
    let stats = run(&mut pipeline, &mut source, &mut sink, &stop, options).unwrap();
    // The fifth send raised the flag while the sixth frame was being perceived beside it: that
    // frame is finished and sent, then the loop ends.
    assert_eq!(stats.frames, stats.sent);
    assert!((5..=6).contains(&stats.frames), "{} frames", stats.frames);
    assert_eq!(sink.2 as u64, stats.sent);
}
