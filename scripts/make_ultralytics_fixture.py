#!/usr/bin/env python3
"""Writes a genuine Ultralytics YOLO11-seg ONNX export with random weights:
the model built from Ultralytics' own `yolo11-seg.yaml` (its layers and
head, only narrower and with 3 classes, so the file is small, 1.7 MB) and
exported by Ultralytics' exporter at a fixed 128 x 160 input. Nothing is
downloaded: no weights, only the model config that ships in the package.

edge/tests/onnx.rs `a_genuine_ultralytics_export_loads_and_decodes` runs on
it when PROACT_TEST_ULTRALYTICS_MODEL names it:

    python3 -m venv .venv-ultralytics
    .venv-ultralytics/bin/pip install ultralytics==8.4.190 onnx==1.23.2
    .venv-ultralytics/bin/python scripts/make_ultralytics_fixture.py [OUT]
    PROACT_TEST_ULTRALYTICS_MODEL=target/onnx/yolo11-seg-tiny.onnx scripts/test.sh -E 'test(/genuine/)'

The file is not committed and CI does not make it: PyPI's torch wheel
brings ~4 GB of CUDA libraries, and the export carries Ultralytics'
AGPL-3.0 licence notice in its metadata. The tiny model CI uses
(scripts/make_tiny_yoloseg.py) has the same signature.
"""

import os
import shutil
import sys
import tempfile
from pathlib import Path

import yaml
import torch
import ultralytics
from ultralytics import YOLO

OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else (
    Path(__file__).resolve().parent.parent / "target/onnx/yolo11-seg-tiny.onnx")
NAMES = {0: "cube", 1: "banana", 2: "mug"}


def main():
    torch.manual_seed(0)
    cfg = Path(ultralytics.__file__).parent / "cfg/models/11/yolo11-seg.yaml"
    d = yaml.safe_load(open(cfg))
    d["nc"] = len(NAMES)
    # The 'n' scale's depth, a sixteenth of the width: every layer and the
    # Segment head as in yolo11n-seg, with 8-16 channels.
    d["scales"] = {"n": [0.5, 0.0625, 1024]}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "yolo11n-seg.yaml"
        with open(path, "w") as f:
            yaml.safe_dump(d, f)
        model = YOLO(str(path), task="segment")
        model.model.names = NAMES
        exported = model.export(format="onnx", imgsz=[128, 160], simplify=False, dynamic=False)
        OUT.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(exported, OUT)
    print(f"wrote {OUT} ({os.path.getsize(OUT) / 1e3:.0f} kB), ultralytics {ultralytics.__version__}")


if __name__ == "__main__":
    sys.exit(main())
