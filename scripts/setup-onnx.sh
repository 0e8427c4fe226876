#!/usr/bin/env bash
# ONNX Runtime for the ONNX segmenter and its tests, in a project-local
# virtual environment (.venv, git-ignored): the pinned PyPI wheels, then the
# tiny test model. Prints the variables to export.
#   eval "$(scripts/setup-onnx.sh)"
set -euo pipefail
cd "$(dirname "$0")/.."

ORT_VERSION=1.31.1
ONNX_VERSION=1.23.2
# An outside ROS 2 codec and rosbag2 writer for the ROS 2 tests.
ROSBAGS_VERSION=0.11.9
VENV=.venv

if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV" >&2
fi
if ! "$VENV/bin/python" -c "import onnxruntime, onnx, sys; sys.exit(onnxruntime.__version__ != '$ORT_VERSION')" 2>/dev/null; then
    "$VENV/bin/pip" install --quiet --disable-pip-version-check \
        "onnxruntime==$ORT_VERSION" "onnx==$ONNX_VERSION" numpy >&2
fi
if ! "$VENV/bin/python" -c "import importlib.metadata as m, sys; sys.exit(m.version('rosbags') != '$ROSBAGS_VERSION')" 2>/dev/null; then
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "rosbags==$ROSBAGS_VERSION" >&2
fi
LIB=$("$VENV/bin/python" - <<'PY'
import glob, os, onnxruntime
capi = os.path.join(os.path.dirname(onnxruntime.__file__), "capi")
libs = sorted(glob.glob(os.path.join(capi, "libonnxruntime.so.*")) + glob.glob(os.path.join(capi, "libonnxruntime.*.dylib")) + glob.glob(os.path.join(capi, "onnxruntime.dll")))
print(os.path.abspath(libs[0]) if libs else "")
PY
)
if [ -z "$LIB" ]; then
    echo "setup-onnx: the onnxruntime wheel has no shared library" >&2
    exit 1
fi
mkdir -p target/onnx
MODEL=target/onnx/tiny-yoloseg.onnx
"$VENV/bin/python" scripts/make_tiny_yoloseg.py "$MODEL"
# Beside it, models the loader must refuse (edge/tests/onnx.rs).
"$VENV/bin/python" scripts/make_tiny_yoloseg.py --bad target/onnx
# An RGB-D model: a second input `depth` its output depends on.
"$VENV/bin/python" scripts/make_tiny_yoloseg.py --rgbd target/onnx
# And the detector + box-prompted mask decoder signatures (SAM, EfficientSAM).
"$VENV/bin/python" scripts/make_tiny_prompted.py target/onnx
echo "export ORT_DYLIB_PATH='$LIB'"
echo "export PROACT_TEST_ONNX_MODEL='$PWD/$MODEL'"
