//! `nico-gaze bench models`: each network on each engine (tract, rten), timed the same way as
//! scripts/models/bench_onnxruntime.py times onnxruntime (warm-up, then median and p90 of N runs of
//! one batch-1 inference on the parity fixture's input), with the engine's allocations per run; and
//! the measurements `bench pipeline` ([`matrix`]) runs per configuration.

pub mod matrix;
pub mod profile;

use crate::alloc_count;
use crate::infer::{Engine, InferError, ModelSpec, Network};
use std::path::Path;
use std::time::Instant;

#[derive(Debug, Clone, PartialEq)]
pub struct ModelTiming {
    pub name: String,
    pub precision: String,
    pub engine: Engine,
    /// Threads the engine split each run over.
    pub threads: usize,
    pub median_ms: f64,
    pub p90_ms: f64,
    /// Heap allocations per inference (all inside the engine), when the counting allocator is installed.
    pub allocations_per_run: f64,
    pub bytes_per_run: f64,
    /// Heap the loaded network holds (weights, plan, state), MiB.
    pub model_heap_mib: f64,
    /// Peak heap a run needs on top of that (activations, scratch), MiB.
    pub run_peak_mib: f64,
}

/// A network an engine would not load (e.g. rten and the int8 QLinearConv graph), and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub name: String,
    pub engine: Engine,
    pub reason: String,
}

/// `bench models`' result: every (network, engine, threads) timed, and what an engine refused.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelBench {
    pub timings: Vec<ModelTiming>,
    pub refused: Vec<Refusal>,
}

/// The `q` quantile of sorted samples; NaN (reported as such) when there are none, e.g. a library
/// caller asking for 0 runs (the command line refuses `--runs 0` and `--frames 0`).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

/// Deterministic input in [-1, 1] for networks without a fixture input.
fn fill_pattern(data: &mut [f32]) {
    let mut state = 0x2545_f491u32;
    for v in data {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        *v = (state as f32 / u32::MAX as f32) * 2.0 - 1.0;
    }
}

/// The specs in `models_dir` whose name contains `filter`, sorted by file name.
fn specs_matching(models_dir: &Path, filter: &str) -> Result<Vec<ModelSpec>, InferError> {
    let mut paths: Vec<_> = std::fs::read_dir(models_dir)
        .map_err(|source| InferError::Read {
            path: models_dir.to_owned(),
            source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    let specs = paths
        .iter()
        .map(|p| ModelSpec::load(p))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(specs.into_iter().filter(|s| s.name.contains(filter)).collect())
}

/// Runs `f` on `net` split over `threads` (one: the calling thread or rten's own one-thread pool),
/// then puts the network back on one thread.
fn on_threads<T>(
    net: &mut Network,
    threads: usize,
    f: impl FnOnce(&mut Network) -> Result<T, InferError>,
) -> Result<T, InferError> {
    let pool = if threads > 1 {
        Some(net.start_pool(threads)?)
    } else {
        None
    };
    net.use_pool(pool.as_ref())?;
    let result = f(net);
    net.use_pool(None)?;
    result
}

/// Times every spec in `models_dir` whose name contains `filter` on each of `engines`, once per
/// entry of `threads`, the same input on all. A network an engine will not load is listed in
/// [`ModelBench::refused`].
pub fn bench_models(
    models_dir: &Path,
    filter: &str,
    warmup: usize,
    runs: usize,
    threads: &[usize],
    engines: &[Engine],
) -> Result<ModelBench, InferError> {
    let mut out = ModelBench::default();
    for spec in specs_matching(models_dir, filter)? {
        for &engine in engines {
            let live_before = alloc_count::live_bytes();
            let mut net = match Network::load(spec.clone().on_engine(engine)) {
                Ok(net) => net,
                Err(e) => {
                    out.refused.push(Refusal {
                        name: spec.name.clone(),
                        engine,
                        reason: e.to_string(),
                    });
                    continue;
                }
            };
            let model_heap_mib = (alloc_count::live_bytes() - live_before) as f64 / 1048576.0;
            for i in 0..net.spec().inputs().count() {
                fill_pattern(net.input_mut(i));
            }
            for &threads in threads {
                let timing = on_threads(&mut net, threads.max(1), |net| time_network(net, warmup, runs))?;
                out.timings.push(ModelTiming {
                    model_heap_mib,
                    ..timing
                });
            }
        }
    }
    Ok(out)
}

fn time_network(net: &mut Network, warmup: usize, runs: usize) -> Result<ModelTiming, InferError> {
    for _ in 0..warmup {
        net.run()?;
    }
    let mut times = Vec::with_capacity(runs);
    let live = alloc_count::live_bytes();
    alloc_count::reset_peak();
    let before = alloc_count::snapshot();
    for _ in 0..runs {
        let start = Instant::now();
        net.run()?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let used = alloc_count::snapshot() - before;
    times.sort_by(f64::total_cmp);
    Ok(ModelTiming {
        name: net.spec().name.clone(),
        precision: net.spec().precision.clone(),
        engine: net.spec().engine(),
        threads: net.threads(),
        median_ms: quantile(&times, 0.5),
        p90_ms: quantile(&times, 0.9),
        allocations_per_run: used.engine as f64 / runs as f64,
        bytes_per_run: used.engine_bytes as f64 / runs as f64,
        model_heap_mib: 0.0,
        run_peak_mib: (used.peak_bytes - live) as f64 / 1048576.0,
    })
}

/// A Markdown table of timings, each row with its median against the same network's fastest
/// tract median in `bench` (below 1: faster than tract at its best), then the refusals.
pub fn table(bench: &ModelBench) -> String {
    let mut s = String::from("| model | precision | engine | threads | median ms | vs tract's best | p90 ms | allocations/run | KiB allocated/run | model heap MiB | run peak MiB |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for t in &bench.timings {
        let tract_best = bench
            .timings
            .iter()
            .filter(|o| o.name == t.name && o.engine == Engine::Tract)
            .map(|o| o.median_ms)
            .fold(f64::NAN, f64::min);
        s += &format!(
            "| {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.0} | {:.0} | {:.1} | {:.1} |\n",
            t.name,
            t.precision,
            t.engine,
            t.threads,
            t.median_ms,
            t.median_ms / tract_best,
            t.p90_ms,
            t.allocations_per_run,
            t.bytes_per_run / 1024.0,
            t.model_heap_mib,
            t.run_peak_mib
        );
    }
    for r in &bench.refused {
        s += &format!("\n{} on {}: not loaded: {}\n", r.name, r.engine, r.reason);
    }
    s
}

/// What `nico-gaze bench pipeline` measures for one configuration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PipelineBench {
    pub label: String,
    pub frames: u64,
    pub fps: f64,
    pub latency_p50_ms: f64,
    pub latency_p99_ms: f64,
    /// p50 / p99 per stage, ms: detect, landmarks, gaze, geometry.
    pub stages_ms: [(f64, f64); 4],
    pub detections: u64,
    /// Background scans that came back during the measured frames.
    pub scans: u64,
    /// Frames that reused the last gaze run (`PipelineConfig::gaze_reuse`).
    pub gaze_reused: u64,
    pub no_face: u64,
    /// CPU time (user + system, all threads) per frame, ms.
    pub cpu_ms_per_frame: f64,
    pub rss_start_mib: f64,
    pub rss_end_mib: f64,
    /// RSS sampled every [`RSS_SAMPLE_EVERY`] during the run, MiB: flat means fixed memory.
    pub rss_trace_mib: Vec<f64>,
    /// All our allocations in the measured run, the buffers `run` sizes at its start included.
    pub ours_allocations: u64,
    pub engine_allocations_per_frame: f64,
}

/// Resident set size of this process, MiB (Linux /proc).
pub fn rss_mib() -> f64 {
    let pages = std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1).and_then(|v| v.parse::<f64>().ok()))
        .unwrap_or(0.0);
    pages * 4096.0 / 1048576.0
}

fn cpu_seconds() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage fills the struct it is given; RUSAGE_SELF covers every thread.
    let usage = unsafe {
        libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr());
        usage.assume_init()
    };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

/// A source that stamps each pair when it is handed over, like a camera whose newest frame the
/// loop always takes (latest-frame-wins): latency is then the loop's own, capture → sink. It
/// always has a pair, so the overlapped loop reads it ahead; a pair read ahead is stamped then,
/// and its wait in hand is in its latency.
struct StampedOnDelivery<S>(S);

impl<S: crate::capture::FrameSource> crate::capture::FrameSource for StampedOnDelivery<S> {
    fn next_pair(
        &mut self,
        out: &mut crate::capture::StereoFrame,
    ) -> Result<(), crate::capture::CaptureError> {
        self.0.next_pair(out)?;
        out.timestamp_us = crate::clock::monotonic_us();
        Ok(())
    }

    fn health(&self) -> crate::capture::SourceHealth {
        self.0.health()
    }

    fn dimensions(&self) -> (u32, u32) {
        self.0.dimensions()
    }

    fn never_waits(&self) -> bool {
        true
    }
}

/// A camera running at a fixed rate whose newest frame the loop takes: a loop that is early
/// waits for the next tick; a late one gets the latest tick's frame (the ones between are
/// dropped), stamped with that tick, so latency includes the wait in the camera's buffer.
/// The frame is ready in a buffer of its own before the tick and handed over by swapping
/// buffers, as [`crate::capture::latest::LatestFrame`] hands over a camera's frame: the copy out
/// of the replay is the capture thread's work, not the loop's.
struct PacedCamera<S> {
    inner: S,
    period_us: f64,
    start_us: Option<u64>,
    next_tick: u64,
    staged: crate::capture::StereoFrame,
}

impl<S: crate::capture::FrameSource> crate::capture::FrameSource for PacedCamera<S> {
    fn next_pair(
        &mut self,
        out: &mut crate::capture::StereoFrame,
    ) -> Result<(), crate::capture::CaptureError> {
        use crate::clock::monotonic_us;
        // The next frame is copied out of the replay before the wait (a loop that is late pays
        // for it inside its latency: conservative).
        self.inner.next_pair(&mut self.staged)?;
        let start = *self.start_us.get_or_insert_with(monotonic_us);
        let tick_at = |k: u64| start + (k as f64 * self.period_us) as u64;
        let now = monotonic_us();
        let latest = ((now - start) as f64 / self.period_us) as u64;
        let tick = if latest < self.next_tick {
            std::thread::sleep(std::time::Duration::from_micros(tick_at(self.next_tick) - now));
            self.next_tick
        } else {
            latest
        };
        std::mem::swap(out, &mut self.staged);
        out.timestamp_us = tick_at(tick);
        self.next_tick = tick + 1;
        Ok(())
    }

    fn health(&self) -> crate::capture::SourceHealth {
        self.inner.health()
    }

    fn dimensions(&self) -> (u32, u32) {
        self.inner.dimensions()
    }

    /// The next tick has come (a loop that is late takes its frame at once).
    fn pair_ready(&self) -> bool {
        self.start_us.is_none_or(|start| {
            let due = start + (self.next_tick as f64 * self.period_us) as u64;
            crate::clock::monotonic_us() >= due
        })
    }
}

/// How often a long run's RSS is sampled.
pub const RSS_SAMPLE_EVERY: std::time::Duration = std::time::Duration::from_secs(60);

/// Samples this process's RSS on a thread of its own (charged to nobody) until `stop` is set.
fn sample_rss(stop: &std::sync::atomic::AtomicBool) -> Vec<f64> {
    let mut trace = Vec::new();
    let mut next = Instant::now() + RSS_SAMPLE_EVERY;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(200));
        if Instant::now() >= next {
            trace.push(rss_mib());
            next += RSS_SAMPLE_EVERY;
        }
    }
    trace
}

/// Frames run through the loop before measuring.
const WARMUP_FRAMES: u64 = 40;

/// Runs the live loop over pre-decoded frames (no decoding) into a null sink: as fast as it
/// takes them, or paced like a camera at `rate_hz`, after a warm-up of [`WARMUP_FRAMES`].
pub fn bench_pipeline(
    label: &str,
    pipeline: &mut crate::pipeline::GazePipeline,
    frames: Vec<crate::capture::StereoFrame>,
    count: u64,
    rate_hz: Option<f64>,
) -> Result<PipelineBench, crate::pipeline::runner::RunError> {
    use crate::pipeline::runner::{run, RunOptions};
    let mut sink = crate::link::FrameWriter::new(std::io::sink());
    let stop = std::sync::atomic::AtomicBool::new(false);
    // Warm-up, not measured: first detection, tracing call sites, the scout's buffers.
    let warm_frames = frames.iter().take(2).cloned().collect();
    let mut warm = StampedOnDelivery(crate::capture::memory::MemorySource::new(warm_frames, 30.0));
    let warm_options = RunOptions {
        max_frames: Some(WARMUP_FRAMES),
        status_every: std::time::Duration::from_secs(3600),
    };
    run(pipeline, &mut warm, &mut sink, &stop, warm_options)?;
    let memory = crate::capture::memory::MemorySource::new(frames, 30.0).with_limit(count);
    let mut source: Box<dyn crate::capture::FrameSource + Send> = match rate_hz {
        Some(hz) => Box::new(PacedCamera {
            staged: crate::capture::StereoFrame::for_source(&memory),
            inner: memory,
            period_us: 1e6 / hz,
            start_us: None,
            next_tick: 0,
        }),
        None => Box::new(StampedOnDelivery(memory)),
    };
    let rss_start_mib = rss_mib();
    let cpu_start = cpu_seconds();
    let before = alloc_count::snapshot();
    let options = RunOptions {
        max_frames: Some(count),
        status_every: std::time::Duration::from_secs(10),
    };
    let sampling = std::sync::atomic::AtomicBool::new(false);
    let (stats, rss_trace_mib) = std::thread::scope(|scope| {
        let sampler = scope.spawn(|| sample_rss(&sampling));
        let stats = run(pipeline, source.as_mut(), &mut sink, &stop, options);
        sampling.store(true, std::sync::atomic::Ordering::Relaxed);
        (stats, sampler.join().unwrap_or_default())
    });
    let mut stats = stats?;
    let used = alloc_count::snapshot() - before;
    let n = stats.frames.max(1) as f64;
    let ms = |w: &mut crate::pipeline::stats::LatencyWindow| {
        (w.quantile(0.5) as f64 / 1e3, w.quantile(0.99) as f64 / 1e3)
    };
    Ok(PipelineBench {
        label: label.to_owned(),
        frames: stats.frames,
        fps: stats.fps(),
        latency_p50_ms: stats.end_to_end.quantile(0.5) as f64 / 1e3,
        latency_p99_ms: stats.end_to_end.quantile(0.99) as f64 / 1e3,
        stages_ms: [
            ms(&mut stats.detect),
            ms(&mut stats.landmarks),
            ms(&mut stats.gaze),
            ms(&mut stats.geometry),
        ],
        detections: stats.detections,
        scans: stats.scans,
        gaze_reused: stats.gaze_reused,
        no_face: stats.no_face,
        cpu_ms_per_frame: (cpu_seconds() - cpu_start) * 1e3 / n,
        rss_start_mib,
        rss_end_mib: rss_mib(),
        rss_trace_mib,
        ours_allocations: used.ours,
        engine_allocations_per_frame: used.engine as f64 / n,
    })
}

/// The machine's own noise, measured like a run: `work_ms` of plain single-thread arithmetic per
/// frame, paced at `rate_hz` (or back to back), `frames` times. Returns its (p50, p99, max) ms.
/// A run's p99 far above its p50 means little when this control's is too: on a shared virtual
/// machine the stalls are the host's, not the pipeline's.
pub fn jitter_control(work_ms: f64, frames: u64, rate_hz: Option<f64>) -> (f64, f64, f64) {
    fn spin(rounds: u64) -> u64 {
        (0..rounds).fold(1u64, |x, i| {
            std::hint::black_box(x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(i))
        })
    }
    let probe = Instant::now();
    std::hint::black_box(spin(1_000_000));
    let rounds = (work_ms / (probe.elapsed().as_secs_f64() * 1e3) * 1e6) as u64;
    let start = Instant::now();
    let mut times = Vec::with_capacity(frames as usize);
    for i in 0..frames {
        if let Some(hz) = rate_hz {
            let tick = start + std::time::Duration::from_secs_f64(i as f64 / hz);
            if let Some(wait) = tick.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let t = Instant::now();
        std::hint::black_box(spin(rounds));
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    (
        quantile(&times, 0.5),
        quantile(&times, 0.99),
        times.last().copied().unwrap_or(0.0),
    )
}

/// One line per run that lasted long enough to sample its RSS.
pub fn rss_traces(runs: &[PipelineBench]) -> String {
    let mut s = String::new();
    for r in runs.iter().filter(|r| !r.rss_trace_mib.is_empty()) {
        let trace: Vec<String> = r.rss_trace_mib.iter().map(|m| format!("{m:.0}")).collect();
        s += &format!(
            "RSS of {} every {} s, MiB: {:.0} (start) {} {:.0} (end)\n",
            r.label,
            RSS_SAMPLE_EVERY.as_secs(),
            r.rss_start_mib,
            trace.join(" "),
            r.rss_end_mib
        );
    }
    s
}

/// A Markdown table of pipeline runs.
pub fn pipeline_table(runs: &[PipelineBench]) -> String {
    let mut s = String::from(
        "| run | frames | fps | latency p50 / p99 ms | detect p50 / p99 | landmarks p50 / p99 | gaze p50 / p99 | geometry p50 | detections | scans back | gaze reused | CPU ms/frame | RSS start → end MiB | our allocations (run start-up incl.) | engine allocs/frame |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in runs {
        let [d, l, g, geo] = r.stages_ms;
        s += &format!(
            "| {} | {} | {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.2} | {} | {} | {} | {:.1} | {:.0} → {:.0} | {} | {:.0} |\n",
            r.label, r.frames, r.fps, r.latency_p50_ms, r.latency_p99_ms, d.0, d.1, l.0, l.1, g.0, g.1, geo.0, r.detections, r.scans, r.gaze_reused,
            r.cpu_ms_per_frame, r.rss_start_mib, r.rss_end_mib, r.ours_allocations, r.engine_allocations_per_frame
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::quantile;

    /// Issue #14: `bench models --runs 0` indexed an empty list of timings.
    #[test]
    fn quantiles_of_no_samples_are_nan_not_a_panic() {
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.5), 2.0);
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.99), 3.0);
    }
}
