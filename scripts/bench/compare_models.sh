#!/usr/bin/env bash
# tract (1 and 2 threads) vs onnxruntime vs rten on the same ONNX files, back to back in one run
# (docs/PERFORMANCE.md). Needs a venv with onnxruntime + numpy: NICO_VENV_MODELS (default
# /work/venv-models), see scripts/models/requirements-*.txt. rten is built from
# scripts/bench/rten_peer (its own workspace) into RTEN_TARGET (default /tmp/rten-target).
set -euo pipefail
cd "$(dirname "$0")/../.."
py="${NICO_VENV_MODELS:-/work/venv-models}/bin/python"
runs="${RUNS:-30}"
rten_target="${RTEN_TARGET:-/tmp/rten-target}"
(cd scripts/bench/rten_peer && CARGO_TARGET_DIR="$rten_target" cargo build --release --locked -q)
echo "## tract (nico-gaze bench models, 1 and 2 threads)"
cargo run -q -- bench models --runs "$runs" --threads 1,2
echo
echo "## onnxruntime (scripts/models/bench_onnxruntime.py)"
"$py" scripts/models/bench_onnxruntime.py --runs "$runs"
echo
echo "## rten (scripts/bench/rten_peer)"
"$rten_target/release/rten_peer" --manifest tests/fixtures/models/manifest.json --runs "$runs"
