//! What gaze reuse costs in accuracy and saves in time, on a simulated stream with truth
//! (`nico-gaze sim stream`): the live pipeline runs over the stream twice, reuse off and on,
//! frames in order at their capture times, and prints one Markdown row per run (docs/PERFORMANCE.md,
//! "Gaze reuse").
//!
//! `cargo run --example gaze_reuse_truth -- DIR [accurate|light] [calib.toml] [gaze model]`
//! (the last names another gaze network for the profile, e.g. `ethxgaze_resnet18_f32` against
//! the accurate default, to compare their errors on the same frames).

use anyhow::{bail, Context, Result};
use nalgebra::{Point2, Vector3};
use nico_gaze::calib::Calibration;
use nico_gaze::geometry::metrics::angular_error_3d_deg;
use nico_gaze::image::RgbImage;
use nico_gaze::pipeline::{FrameOutcome, GazePipeline, ModelSet, PipelineConfig, Profile};
use nico_gaze::sim::stream::StreamManifest;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn decode(img: image::DynamicImage) -> Result<RgbImage> {
    let rgb = img.to_rgb8();
    let (w, h) = rgb.dimensions();
    Ok(RgbImage::from_raw(w, h, rgb.into_raw())?)
}

/// One pass over the stream: every frame's outcome and the wall time `process` took, ms.
fn pass(
    dir: &Path,
    manifest: &StreamManifest,
    config: PipelineConfig,
    calib: &Calibration,
) -> Result<Vec<(FrameOutcome, f64)>> {
    let models = ModelSet::load(&config)?;
    let mut pipeline = GazePipeline::new(config, calib.clone(), models)?;
    let mut outs = Vec::with_capacity(manifest.frames.len());
    for (i, frame) in manifest.frames.iter().enumerate() {
        let (l, r) = manifest.load_pair(dir, i)?;
        let (l, r) = (decode(l)?, decode(r)?);
        let t_us = (frame.timestamp_s * 1e6).round() as u64;
        let start = Instant::now();
        let out = pipeline.with_workers(|p| p.process(&l, &r, t_us))?;
        outs.push((out, start.elapsed().as_secs_f64() * 1e3));
    }
    Ok(outs)
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first().map(PathBuf::from) else {
        bail!("usage: gaze_reuse_truth DIR [accurate|light] [calib.toml] [gaze model]");
    };
    let profile = match args.get(1).map(String::as_str) {
        None | Some("accurate") => Profile::Accurate,
        Some("light") => Profile::Light,
        Some(other) => bail!("profile `{other}` is not accurate or light"),
    };
    let calib_path = args.get(2).map_or("calib/example-nico.toml", String::as_str);
    let calib = Calibration::load(Path::new(calib_path)).with_context(|| calib_path.to_owned())?;
    let manifest = StreamManifest::load(&dir)?;
    let mut base = PipelineConfig::with_profile(profile);
    if let Some(model) = args.get(3) {
        match profile {
            Profile::Accurate => base.accurate_gaze = model.clone(),
            Profile::Light => base.light_gaze = model.clone(),
        }
    }
    let runs = [false, true].map(|reuse| {
        let config = PipelineConfig {
            gaze_reuse: reuse,
            ..base.clone()
        };
        pass(&dir, &manifest, config, &calib)
    });
    let [off, on] = runs;
    let (off, on) = (off?, on?);
    println!(
        "{} frames at {} fps, {profile:?}, reuse bounds: change ≤ {} grey levels, turn ≤ {}°, age ≤ {} ms",
        manifest.frames.len(),
        manifest.fps,
        base.gaze_reuse_max_change,
        base.gaze_reuse_max_turn_deg,
        base.gaze_reuse_max_age_ms
    );
    println!("| profile | reuse | frames with a gaze | reused | gaze error median / p90 ° | smoothed hit to target median mm | raw hit median mm | gaze stage mean ms | frame mean ms | vs reuse off: median / p95 / max ° |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (label, outs) in [("off", &off), ("on", &on)] {
        let mut errors = Vec::new();
        let (mut hits, mut raw_hits) = (Vec::new(), Vec::new());
        let mut with_gaze = 0;
        for ((out, _), frame) in outs.iter().zip(&manifest.frames) {
            let truth = &frame.truth;
            let Some(d) = out.direction else { continue };
            with_gaze += 1;
            if truth.blink >= 0.5 {
                continue;
            }
            errors.push(angular_error_3d_deg(&d, &Vector3::from(truth.gaze_dir)));
            if truth.target > 0 {
                let target = Point2::from(truth.target_centre_table_mm);
                hits.extend(out.hit.map(|h| (h - target).norm()));
                raw_hits.extend(out.raw_hit.map(|h| (h - target).norm()));
            }
        }
        let vs_off: Vec<f64> = outs
            .iter()
            .zip(&off)
            .filter_map(|((a, _), (b, _))| Some(angular_error_3d_deg(&a.direction?, &b.direction?)))
            .collect();
        let reused = outs.iter().filter(|(o, _)| o.gaze_reused).count();
        let n = outs.len().max(1) as f64;
        let gaze_ms = outs
            .iter()
            .map(|(o, _)| o.times.gaze_us as f64 / 1e3)
            .sum::<f64>()
            / n;
        let frame_ms = outs.iter().map(|(_, ms)| ms).sum::<f64>() / n;
        println!(
            "| {profile:?} | {label} | {with_gaze} / {} | {reused} ({:.0} %) | {:.2} / {:.2} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} / {:.2} / {:.2} |",
            outs.len(),
            100.0 * reused as f64 / n,
            median(errors.clone()),
            quantile(errors, 0.9),
            median(hits),
            median(raw_hits),
            gaze_ms,
            frame_ms,
            median(vs_off.clone()),
            quantile(vs_off.clone(), 0.95),
            vs_off.iter().copied().fold(0.0, f64::max),
        );
    }
    let changes = |reused: bool| -> Vec<f64> {
        on.iter()
            .filter(|(o, _)| o.gaze_reused == reused)
            .filter_map(|(o, _)| o.gaze_change.map(f64::from))
            .collect()
    };
    for (label, reused) in [("reused", true), ("ran", false)] {
        let c = changes(reused);
        println!(
            "eye change on {label} frames (grey levels, vs the kept run): {} frames, p10 {:.2} / p50 {:.2} / p90 {:.2} / max {:.2}",
            c.len(),
            quantile(c.clone(), 0.1),
            median(c.clone()),
            quantile(c.clone(), 0.9),
            c.iter().copied().fold(0.0, f64::max)
        );
    }
    Ok(())
}
