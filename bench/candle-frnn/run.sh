#!/usr/bin/env bash
# Builds and runs the candle F-RNN-EL benchmark; prints one JSON object.
#
#   bench/candle-frnn/run.sh [--epochs N] [--updates N] [--model FILE]
#
# Standalone cargo project (its own [workspace]), built in its own target
# dir so it never touches the b4c workspace build:
#   CARGO_TARGET_DIR (default /work/candle-target, or $TMPDIR/candle-target
#   when /work is not writable). Build output goes to stderr.
#   PARITY=1 builds with --features parity (compiles b4c's anticipator
#   crate): the JSON's "parity" then holds the check of candle's outputs,
#   loss and gradient against b4c's implementation.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
if [[ -z "${CARGO_TARGET_DIR:-}" ]]; then
    if [[ -w /work ]]; then CARGO_TARGET_DIR=/work/candle-target; else CARGO_TARGET_DIR="${TMPDIR:-/tmp}/candle-target"; fi
fi
export CARGO_TARGET_DIR
features=()
if [[ "${PARITY:-0}" == 1 ]]; then features=(--features parity); fi
# Shared 2-core machine: build at low priority.
nice -n 10 cargo build --release --manifest-path "$here/Cargo.toml" "${features[@]}" >&2
bin="$CARGO_TARGET_DIR/release/candle-frnn"
# Default: the shipped model for the streaming timing, as `b4c bench infer`.
args=("$@")
if [[ " ${args[*]-} " != *" --model "* && -f "$here/../../anticipator/models/f-rnn-el.safetensors" ]]; then
    args+=(--model "$here/../../anticipator/models/f-rnn-el.safetensors")
fi
exec "$bin" all "${args[@]}"
