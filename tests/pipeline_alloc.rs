//! Fixed memory: after warm-up, the pipeline makes zero heap allocations per frame in our code
//! over 1000 replayed frames; the engines' (tract's, rten's) own allocations are counted separately and reported.
//! The live loop too, in turn and overlapped: a run of many frames allocates exactly what a
//! short one does (its frame buffers, at the start). One test per binary: the counter is
//! process-wide.

mod common;

use common::*;
use nico_gaze::alloc_count::{self, CountingAllocator};
use nico_gaze::pipeline::Profile;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const WARMUP: usize = 40;
const FRAMES: usize = 1000;

fn steady_state(profile: Profile) {
    let frames = replay_frames(20);
    let mut p = pipeline(profile);
    let step_us = 33_333;
    p.with_workers(|p| {
        for (i, f) in frames.iter().cycle().take(WARMUP).enumerate() {
            p.process(&f.left, &f.right, i as u64 * step_us).unwrap();
        }
    });
    let (faces, used) = p.with_workers(|p| {
        let before = alloc_count::snapshot();
        let mut faces = 0;
        for (i, f) in frames.iter().cycle().take(FRAMES).enumerate() {
            faces += usize::from(
                p.process(&f.left, &f.right, (WARMUP + i) as u64 * step_us)
                    .unwrap()
                    .face,
            );
        }
        (faces, alloc_count::snapshot() - before)
    });
    println!(
        "{profile:?}: {FRAMES} frames, {faces} with a face; ours {} allocations; engines {:.0} allocations and {:.1} MiB per frame; peak live heap {:.1} MiB",
        used.ours,
        used.engine as f64 / FRAMES as f64,
        used.engine_bytes as f64 / FRAMES as f64 / 1048576.0,
        used.peak_bytes as f64 / 1048576.0
    );
    assert!(faces > FRAMES * 9 / 10, "the face was lost: {faces}/{FRAMES}");
    assert_eq!(
        used.ours,
        0,
        "our code allocated {} times ({} bytes) in {FRAMES} frames; latest sizes {:?}",
        used.ours,
        used.ours_bytes,
        alloc_count::recent_sizes_ours()
    );
}

/// Our allocations in one `runner::run` of `pairs` frames.
fn loop_allocations(
    p: &mut nico_gaze::pipeline::GazePipeline,
    frames: &[nico_gaze::capture::StereoFrame],
    pairs: u64,
) -> u64 {
    use nico_gaze::capture::memory::MemorySource;
    use nico_gaze::pipeline::runner::{run, RunOptions};
    let mut source = MemorySource::starting_at(frames.to_vec(), 30.0, 0).with_limit(pairs);
    let mut sink = nico_gaze::link::FrameWriter::new(std::io::sink());
    let options = RunOptions {
        max_frames: None,
        status_every: std::time::Duration::from_secs(3600),
    };
    let stop = std::sync::atomic::AtomicBool::new(false);
    let before = alloc_count::snapshot();
    let stats = run(p, &mut source, &mut sink, &stop, options).unwrap();
    let used = alloc_count::snapshot() - before;
    assert_eq!(stats.sent, pairs);
    // The source's copy of the frames was made before counting; the run owns nothing else.
    used.ours
}

fn live_loop(overlap: bool) {
    let frames = replay_frames(20);
    let mut p = pipeline_with(nico_gaze::pipeline::PipelineConfig {
        models_dir: repo().join("models"),
        profile: Profile::Light,
        overlap_frames: Some(overlap),
        ..nico_gaze::pipeline::PipelineConfig::default()
    });
    loop_allocations(&mut p, &frames, 40);
    let short = loop_allocations(&mut p, &frames, 40);
    let long = loop_allocations(&mut p, &frames, 540);
    println!(
        "live loop, overlap {overlap}: ours {short} allocations in a 40-frame run, {long} in a 540-frame one"
    );
    assert_eq!(long, short, "overlap {overlap}: the loop allocated per frame");
}

#[test]
fn no_allocation_per_frame_in_our_code() {
    steady_state(Profile::Accurate);
    steady_state(Profile::Light);
    live_loop(false);
    live_loop(true);
}
