#!/usr/bin/env bash
# tract and rten (1 and 2 threads each) vs onnxruntime on the same ONNX files, back to back in one
# run (docs/PERFORMANCE.md). Both Rust engines run inside the product (`nico-gaze bench models`,
# every network on each engine whatever its spec names); onnxruntime runs in the models venv
# (.venv/models, made on first use by scripts/venv.sh; NICO_VENV_MODELS puts it elsewhere).
# RUNS sets the timed runs per model (default 30).
set -euo pipefail
cd "$(dirname "$0")/../.."
py="$(bash scripts/venv.sh models)/bin/python"
runs="${RUNS:-30}"
echo "## tract and rten (nico-gaze bench models, 1 and 2 threads)"
cargo run -q -- bench models --runs "$runs" --threads 1,2
echo
echo "## onnxruntime (scripts/models/bench_onnxruntime.py)"
"$py" scripts/models/bench_onnxruntime.py --runs "$runs"
