#!/usr/bin/env bash
# Trains the built-in segmenter on a `proact dataset` folder and writes
# edge/models/proact-seg.onnx and its report edge/models/proact-seg.json
# (docs/perception.md, "A learned segmenter"). Extra arguments go to
# scripts/train_segmenter.py (e.g. --out FILE; --minutes M caps the time, which
# makes the result depend on the machine; --rgb trains the RGB-only network).
# RGB-D, 40 epochs: ~50 min on 2 cores.
#   cargo run --release -- dataset --out data/seg --frames 3000 --seed 1 --paint-containers --fill-containers
#   scripts/train-segmenter.sh data/seg
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 1 ]; then
    echo "usage: scripts/train-segmenter.sh DATASET_DIR [train_segmenter.py options]" >&2
    exit 2
fi
DATA=$1
shift
DEPTH=--depth
if [ "${1:-}" = "--rgb" ]; then
    DEPTH=
    shift
fi
VENV=.venv-train
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
"$VENV/bin/pip" install --quiet --disable-pip-version-check -r scripts/requirements-train.txt
exec "$VENV/bin/python" scripts/train_segmenter.py --data "$DATA" --out edge/models/proact-seg.onnx --epochs 40 ${DEPTH:+"$DEPTH"} "$@"
