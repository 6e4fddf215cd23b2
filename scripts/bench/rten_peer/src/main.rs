//! rten_peer: puts `rten` (a pure-Rust ONNX runtime) beside tract and onnxruntime.
//!
//! For every model in the parity-fixture manifest it loads the `.onnx` file in rten,
//! runs it on the fixture inputs, reports the max |Δ| against each fixture output
//! (and whether it is within that output's atol), then times it: 5 warm-up runs,
//! then N timed runs, median and p90, on a 1-thread and a 2-thread rten pool.
//! Prints a Markdown table. Standalone: not part of the nico-gaze build.
//!
//! Run from the repository root (the manifest's `onnx` paths are relative to it):
//! `rten_peer --manifest tests/fixtures/models/manifest.json --runs 30`

use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use rten::{Model, NodeId, RunOptions, ThreadPool, Value, ValueView};
use rten_tensor::prelude::*;
use serde::Deserialize;

type Res<T> = Result<T, Box<dyn Error>>;

const WARMUP: usize = 5;

#[derive(Deserialize)]
struct Manifest {
    models: Vec<Entry>,
}

#[derive(Deserialize)]
struct Entry {
    name: String,
    onnx: PathBuf,
    inputs: Vec<Spec>,
    outputs: Vec<Spec>,
}

/// One fixture tensor: raw little-endian f32, row-major, path relative to the manifest.
#[derive(Deserialize)]
struct Spec {
    name: String,
    shape: Vec<usize>,
    bin: PathBuf,
    #[serde(default)]
    atol: f32,
}

fn read_f32(path: &Path, shape: &[usize]) -> Res<Vec<f32>> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let want: usize = shape.iter().product();
    if bytes.len() != 4 * want {
        return Err(format!(
            "{}: {} bytes, shape {shape:?} needs {}",
            path.display(),
            bytes.len(),
            4 * want
        )
        .into());
    }
    Ok(bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

/// A loaded model with its fixture inputs, ready to run.
struct Bench {
    model: Model,
    inputs: Vec<(NodeId, Vec<usize>, Vec<f32>)>,
    outputs: Vec<NodeId>,
}

impl Bench {
    fn run(&self, opts: &RunOptions) -> Res<Vec<Value>> {
        let inputs = self
            .inputs
            .iter()
            .map(|(id, shape, data)| Ok((*id, ValueView::from_shape(shape, data)?.into())))
            .collect::<Res<Vec<_>>>()?;
        Ok(self.model.run(inputs, &self.outputs, Some(opts.clone()))?)
    }

    /// Median and p90 ms of `runs` timed runs after the warm-up, on an n-thread pool.
    fn time(&self, threads: usize, runs: usize) -> Res<(f64, f64)> {
        let opts = on_threads(threads);
        for _ in 0..WARMUP {
            self.run(&opts)?;
        }
        let mut ms = (0..runs)
            .map(|_| {
                let start = Instant::now();
                self.run(&opts).map(|_| start.elapsed().as_secs_f64() * 1e3)
            })
            .collect::<Res<Vec<f64>>>()?;
        ms.sort_by(f64::total_cmp);
        Ok((quantile(&ms, 0.5), quantile(&ms, 0.9)))
    }
}

/// Run options on a pool of its own with `threads` threads (rten's global pool would be
/// sized by `RTEN_NUM_THREADS` or the physical core count; `RAYON_NUM_THREADS` is ignored).
fn on_threads(threads: usize) -> RunOptions {
    RunOptions::default().with_thread_pool(Some(Arc::new(ThreadPool::with_num_threads(threads))))
}

/// Nearest-rank quantile of sorted samples (the same rule as nico-gaze's `bench models`).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

/// "name max|Δ| (ok|OVER atol)" per output, and whether all are within atol.
fn parity(outs: Vec<Value>, specs: &[Spec], dir: &Path) -> Res<(String, bool)> {
    let mut cells = Vec::new();
    let mut all_ok = true;
    for (out, spec) in outs.into_iter().zip(specs) {
        let got = out
            .into_tensor::<f32>()
            .ok_or_else(|| format!("{}: output is not f32", spec.name))?;
        if got.shape() != spec.shape.as_slice() {
            return Err(format!("{}: shape {:?}, fixture {:?}", spec.name, got.shape(), spec.shape).into());
        }
        let want = read_f32(&dir.join(&spec.bin), &spec.shape)?;
        let delta = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        let ok = delta <= spec.atol;
        all_ok &= ok;
        cells.push(format!(
            "{} {delta:.2e} ({} atol {:.1e})",
            spec.name,
            if ok { "ok" } else { "OVER" },
            spec.atol
        ));
    }
    Ok((cells.join("; "), all_ok))
}

fn load(entry: &Entry, dir: &Path) -> Res<Bench> {
    let model = Model::load_file(&entry.onnx)?;
    let inputs = entry
        .inputs
        .iter()
        .map(|s| {
            Ok((
                model.node_id(&s.name)?,
                s.shape.clone(),
                read_f32(&dir.join(&s.bin), &s.shape)?,
            ))
        })
        .collect::<Res<_>>()?;
    let outputs = entry
        .outputs
        .iter()
        .map(|s| model.node_id(&s.name))
        .collect::<Result<_, _>>()?;
    Ok(Bench {
        model,
        inputs,
        outputs,
    })
}

/// One table row; a model that fails to load or run gets the error text.
fn row(entry: &Entry, dir: &Path, runs: usize) -> String {
    let bench = match load(entry, dir) {
        Ok(b) => b,
        Err(e) => return format!("| {} | no: `{}` | – | – | – | – |", entry.name, one_line(&*e)),
    };
    let measured = (|| -> Res<String> {
        let (cells, ok) = parity(bench.run(&on_threads(1))?, &entry.outputs, dir)?;
        let (med1, p90) = bench.time(1, runs)?;
        let (med2, _) = bench.time(2, runs)?;
        let verdict = if ok { "within atol" } else { "**NOT within atol**" };
        Ok(format!(
            "{cells} — {verdict} | {med1:.2} | {p90:.2} | {med2:.2} |"
        ))
    })();
    match measured {
        Ok(rest) => format!("| {} | yes | {rest}", entry.name),
        Err(e) => format!(
            "| {} | yes, but run failed: `{}` | – | – | – | – |",
            entry.name,
            one_line(&*e)
        ),
    }
}

fn one_line(e: &dyn Error) -> String {
    e.to_string().replace(['\n', '|'], " ")
}

fn main() -> Res<()> {
    let mut manifest = PathBuf::from("tests/fixtures/models/manifest.json");
    let mut runs = 30usize;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--manifest" => manifest = args.next().ok_or("--manifest needs a path")?.into(),
            "--runs" => runs = args.next().ok_or("--runs needs a number")?.parse()?,
            _ => {
                return Err(format!(
                    "unknown argument {arg:?}; usage: rten_peer [--manifest PATH] [--runs N]"
                )
                .into());
            }
        }
    }
    if runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    let parsed: Manifest = serde_json::from_str(&std::fs::read_to_string(&manifest)?)?;
    let dir = manifest.parent().unwrap_or(Path::new("."));

    println!("rten 0.27.0: {WARMUP} warm-up runs, then median and p90 of {runs} runs, batch 1\n");
    println!(
        "| model | loads in rten? | max \\|Δ\\| vs fixture (within atol?) | median ms | p90 ms (1 thread) | median ms (2 threads) |"
    );
    println!("|---|---|---|---|---|---|");
    for entry in &parsed.models {
        println!("{}", row(entry, dir, runs));
    }
    Ok(())
}
