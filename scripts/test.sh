#!/usr/bin/env bash
# The test command: every test of the workspace, as CI runs it.
#   scripts/test.sh            # all tests
#   scripts/test.sh -E 'package(proact-protocol)'   # extra args go to nextest
set -euo pipefail
cd "$(dirname "$0")/.."

# ONNX Runtime (pinned PyPI wheel in .venv) and the tiny test model, so the
# ONNX segmenter's tests run instead of skipping.
eval "$(scripts/setup-onnx.sh)"
export PROACT_REQUIRE_ONNX=1
# The rosbag2 replay test needs rosbags from .venv: fail, do not skip.
export PROACT_REQUIRE_ROSBAGS=1

if cargo nextest --version >/dev/null 2>&1; then
    cargo nextest run --workspace --no-fail-fast "$@"
else
    echo "cargo-nextest not found (cargo install cargo-nextest --locked); using cargo test" >&2
    cargo test --workspace --no-fail-fast
fi
# nextest does not run doctests.
cargo test --workspace --doc --quiet
