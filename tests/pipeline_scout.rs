//! The background scan: the scout finds exactly what the inline detector finds on the same
//! pair, never blocks the loop, and lets a tracking pipeline run the full-frame detector only
//! when it has no face.

mod common;

use common::*;
use nico_gaze::infer::{ModelSpec, Network};
use nico_gaze::pipeline::scout::Scout;
use nico_gaze::pipeline::{PipelineConfig, Profile};
use nico_gaze::vision::detector::Detector;
use std::time::{Duration, Instant};

fn detector() -> Detector {
    let spec = ModelSpec::load(&repo().join("models/blazeface_full_192.toml")).unwrap();
    Detector::new(Network::load(spec).unwrap()).unwrap()
}

#[test]
fn the_scout_finds_what_the_inline_detector_finds_and_refuses_work_while_busy() {
    let frames = replay_frames(2);
    let mut scout = Scout::spawn([detector(), detector()], Default::default()).unwrap();
    assert!(scout.poll().is_none(), "nothing was offered yet");
    assert!(scout.offer(&frames[0].left, &frames[0].right, 42));
    assert!(
        !scout.offer(&frames[1].left, &frames[1].right, 43),
        "a second scan must not start before the first came back"
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let scan = loop {
        if let Some(scan) = scout.poll() {
            break scan.unwrap();
        }
        assert!(Instant::now() < deadline, "the scan never came back");
        std::thread::sleep(Duration::from_millis(2));
    };
    assert_eq!(scan.timestamp_us, 42);
    let mut inline = detector();
    for (k, image) in [&frames[0].left, &frames[0].right].into_iter().enumerate() {
        let expected = inline.detect_frame(image).unwrap();
        assert_eq!(expected.len(), 1, "the bundled stream shows one person");
        assert_eq!(scan.faces[k], expected, "eye {k}");
    }
    assert!(
        scout.offer(&frames[1].left, &frames[1].right, 43),
        "idle again after the poll"
    );
    drop(scout); // joins the thread with a scan in flight, without hanging
}

#[test]
fn with_a_background_scan_only_the_first_frame_runs_the_detector() {
    let frames = replay_frames(20);
    let run = |background_scan: bool| {
        let mut p = pipeline_with(PipelineConfig {
            models_dir: repo().join("models"),
            profile: Profile::Light,
            redetect_every: 10,
            background_scan,
            ..PipelineConfig::default()
        });
        p.with_workers(|p| {
            let outcomes: Vec<_> = frames
                .iter()
                .cycle()
                .take(60)
                .enumerate()
                .map(|(i, f)| p.process(&f.left, &f.right, i as u64 * 33_333).unwrap())
                .collect();
            outcomes
        })
    };
    let background = run(true);
    let inline = run(false);
    let detected = |o: &[nico_gaze::pipeline::FrameOutcome]| o.iter().filter(|o| o.detected).count();
    assert_eq!(
        detected(&background),
        1,
        "only the first frame has no face to track"
    );
    assert!(detected(&inline) >= 5, "the inline scan detects every 10th frame");
    for o in [&background, &inline] {
        assert!(o.iter().all(|o| o.face && o.others == 0 && !o.switched));
    }
}

/// The scout runs at the lowest priority: a loop paced like a camera leaves it the idle part of
/// each frame period, so its scans come back and are counted (`FrameOutcome::scanned`). The
/// frames go on (up to 20 s: the other tests of this binary may hold both cores for a while)
/// until three scans are back.
#[test]
fn background_scans_come_back_when_the_loop_leaves_idle_time() {
    let frames = replay_frames(20);
    let mut p = pipeline_with(PipelineConfig {
        models_dir: repo().join("models"),
        profile: Profile::Light,
        redetect_every: 10,
        ..PipelineConfig::default()
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    let (scanned, processed) = p.with_workers(|p| {
        let (mut scanned, mut processed) = (0, 0);
        for (i, f) in frames.iter().cycle().enumerate() {
            scanned += usize::from(p.process(&f.left, &f.right, i as u64 * 33_333).unwrap().scanned);
            processed += 1;
            if scanned >= 3 || Instant::now() > deadline {
                break;
            }
            // A 30 Hz camera's frame period, of which the light loop needs a third.
            std::thread::sleep(Duration::from_millis(25));
        }
        (scanned, processed)
    });
    println!("{scanned} scans back in {processed} paced frames");
    assert!(
        scanned >= 3,
        "only {scanned} background scans came back in {processed} paced frames"
    );
}
