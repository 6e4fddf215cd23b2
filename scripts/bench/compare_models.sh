#!/usr/bin/env bash
# tract (1 and 2 threads) vs onnxruntime vs rten on the same ONNX files, back to back in one run
# (docs/PERFORMANCE.md). onnxruntime runs in the models venv (.venv/models, made on first use by
# scripts/venv.sh; NICO_VENV_MODELS puts it elsewhere). rten is built from scripts/bench/rten_peer
# (its own workspace) into RTEN_TARGET (default target/rten-peer; relative paths are taken from
# the checkout's root).
set -euo pipefail
cd "$(dirname "$0")/../.."
root="$(pwd)"
py="$(bash scripts/venv.sh models)/bin/python"
runs="${RUNS:-30}"
rten_target="${RTEN_TARGET:-target/rten-peer}"
[[ "$rten_target" == /* ]] || rten_target="$root/$rten_target"
cargo build --manifest-path scripts/bench/rten_peer/Cargo.toml --target-dir "$rten_target" --release --locked -q
echo "## tract (nico-gaze bench models, 1 and 2 threads)"
cargo run -q -- bench models --runs "$runs" --threads 1,2
echo
echo "## onnxruntime (scripts/models/bench_onnxruntime.py)"
"$py" scripts/models/bench_onnxruntime.py --runs "$runs"
echo
echo "## rten (scripts/bench/rten_peer)"
"$rten_target/release/rten_peer" --manifest tests/fixtures/models/manifest.json --runs "$runs"
