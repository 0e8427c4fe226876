#!/usr/bin/env python3
"""Writes a tiny ONNX model in the Ultralytics YOLO-seg export format, with
known outputs, for the ONNX segmenter's end-to-end tests.

    python3 scripts/make_tiny_yoloseg.py OUT.onnx
    python3 scripts/make_tiny_yoloseg.py --bad DIR    (models to refuse)
    python3 scripts/make_tiny_yoloseg.py --rgbd DIR   (tiny-rgbd.onnx, below)

Input  "images"  float32 [1, 3, 64, 64] (RGB, 0..1, letterboxed).
Output "output0" float32 [1, 4 + nc + nm, N]: per anchor cx, cy, w, h (input
                 pixels), nc class scores, nm mask coefficients.
Output "output1" float32 [1, nm, 16, 16]: mask prototypes (stride 4).
Metadata: names, imgsz, stride, task — as Ultralytics writes them.

The outputs are constants (plus 0 x the input's mean, so ONNX Runtime runs
the graph on the input). What the decoder must make of them, on a 640 x 480
frame (letterbox scale 0.1, 8 px padding top and bottom):
  anchor 0: cube 0.90, box input (12,16)-(28,32)  -> frame (120,80)-(280,240), full mask
  anchor 1: cube 0.80, nearly the same box        -> removed by NMS
  anchor 2: banana 0.70, box input (38,22)-(50,42) -> frame (380,140)-(500,340), full mask
  anchor 3: cube 0.20                              -> below the 0.25 score threshold
  anchor 4: all scores 0.10                        -> below the threshold
  anchor 5: cube 0.60 with an all-negative mask    -> empty mask, dropped
"""
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

NC, NM, N, S, P = 2, 4, 6, 64, 16


def constants():
    o0 = np.zeros((1, 4 + NC + NM, N), dtype=np.float32)
    anchors = [
        # cx, cy, w, h, scores, coefficients
        (20, 24, 16, 16, [0.90, 0.05], [1, 0, 0, 0]),
        (21, 24, 16, 16, [0.80, 0.05], [1, 0, 0, 0]),
        (44, 32, 12, 20, [0.10, 0.70], [0, 1, 0, 0]),
        (44, 32, 12, 20, [0.20, 0.05], [0, 1, 0, 0]),
        (10, 50, 4, 4, [0.10, 0.10], [0, 0, 0, 1]),
        (50, 16, 10, 10, [0.60, 0.00], [0, 0, 1, 0]),
    ]
    for i, (cx, cy, w, h, sc, co) in enumerate(anchors):
        o0[0, 0:4, i] = [cx, cy, w, h]
        o0[0, 4:4 + NC, i] = sc
        o0[0, 4 + NC:, i] = co
    o1 = np.full((1, NM, P, P), -4.0, dtype=np.float32)
    o1[0, 0, 4:8, 3:7] = 4.0    # rows y 4..7, columns x 3..6: anchor 0's box
    o1[0, 1, 5:11, 9:13] = 4.0  # anchor 2's box
    o1[0, 3, :, :] = 0.0
    return o0, o1


def main(out):
    o0, o1 = constants()
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, S, S])
    out0 = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(o0.shape))
    out1 = helper.make_tensor_value_info("output1", TensorProto.FLOAT, list(o1.shape))
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
        helper.make_node("Add", ["c0", "nothing"], ["output0"]),
        helper.make_node("Add", ["c1", "nothing"], ["output1"]),
    ]
    inits = [
        numpy_helper.from_array(o0, "c0"),
        numpy_helper.from_array(o1, "c1"),
        numpy_helper.from_array(np.array(0.0, dtype=np.float32), "zero"),
    ]
    graph = helper.make_graph(nodes, "tiny-yoloseg", [images], [out0, out1], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for k, v in {
        "names": "{0: 'cube', 1: 'banana'}",
        "imgsz": f"[{S}, {S}]",
        "stride": "4",
        "task": "segment",
        "description": "ProAct test model (constants), Ultralytics YOLO-seg layout",
    }.items():
        model.metadata_props.add(key=k, value=v)
    onnx.checker.check_model(model)
    onnx.save(model, out)


def bad(out_dir):
    """Models the loader must refuse, each for one reason:
    bad-dynamic.onnx  the input's height and width are symbolic;
    bad-detect.onnx   one output (a detection export, not -seg);
    bad-nonames.onnx  no `names` metadata;
    bad-classes.onnx  `names` has 3 classes, the outputs 4 + 2 + 4 channels;
    bad-depth.onnx    a second input `depth` at half the image's size."""
    import os

    def write(name, dims, outputs, names):
        images = helper.make_tensor_value_info("images", TensorProto.FLOAT, dims)
        nodes = [helper.make_node("ReduceMean", ["images"], ["mean"], keepdims=0),
                 helper.make_node("Mul", ["mean", "zero"], ["nothing"])]
        inits = [numpy_helper.from_array(np.array(0.0, dtype=np.float32), "zero")]
        vis = []
        for i, shape in enumerate(outputs):
            c = np.zeros(shape, dtype=np.float32)
            inits.append(numpy_helper.from_array(c, f"c{i}"))
            nodes.append(helper.make_node("Add", [f"c{i}", "nothing"], [f"output{i}"]))
            vis.append(helper.make_tensor_value_info(f"output{i}", TensorProto.FLOAT, list(shape)))
        graph = helper.make_graph(nodes, name, [images], vis, inits)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
        model.ir_version = 8
        if names is not None:
            model.metadata_props.add(key="names", value=names)
        onnx.checker.check_model(model)
        onnx.save(model, os.path.join(out_dir, name))

    two = "{0: 'cube', 1: 'banana'}"
    seg = [(1, 4 + NC + NM, N), (1, NM, P, P)]
    write("bad-dynamic.onnx", [1, 3, "height", "width"], seg, two)
    write("bad-detect.onnx", [1, 3, S, S], seg[:1], two)
    write("bad-nonames.onnx", [1, 3, S, S], seg, None)
    write("bad-classes.onnx", [1, 3, S, S], seg, "{0: 'cube', 1: 'banana', 2: 'mug'}")
    # A second input that is not a `depth` of the image's size.
    depth_model(os.path.join(out_dir, "bad-depth.onnx"), [1, 1, S // 2, S // 2])


def depth_model(out, depth_dims):
    """The tiny model with a second input `depth` of `depth_dims`, whose
    anchor-0 cube score is 1.2 x mean(depth) - 0.9 + 0.9: on a 640 x 480
    frame with depth 1 m everywhere the letterbox's 8 px of padding top and
    bottom (depth 0) leave a mean of 0.75, so the cube scores 0.90 as in the
    RGB model; at depth 0 it scores 0 (and anchor 1's 0.8 cube is found)."""
    o0, o1 = constants()
    onehot = np.zeros_like(o0)
    onehot[0, 4, 0] = 1.0
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, S, S])
    depth = helper.make_tensor_value_info("depth", TensorProto.FLOAT, depth_dims)
    out0 = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(o0.shape))
    out1 = helper.make_tensor_value_info("output1", TensorProto.FLOAT, list(o1.shape))
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
        helper.make_node("ReduceMean", ["depth"], ["dmean"], keepdims=0),
        helper.make_node("Mul", ["dmean", "gain"], ["dgain"]),
        helper.make_node("Sub", ["dgain", "base"], ["dterm"]),
        helper.make_node("Mul", ["onehot", "dterm"], ["shift"]),
        helper.make_node("Add", ["c0", "shift"], ["c0d"]),
        helper.make_node("Add", ["c0d", "nothing"], ["output0"]),
        helper.make_node("Add", ["c1", "nothing"], ["output1"]),
    ]
    inits = [
        numpy_helper.from_array(o0, "c0"),
        numpy_helper.from_array(o1, "c1"),
        numpy_helper.from_array(onehot, "onehot"),
        numpy_helper.from_array(np.array(0.0, dtype=np.float32), "zero"),
        numpy_helper.from_array(np.array(1.2, dtype=np.float32), "gain"),
        numpy_helper.from_array(np.array(0.9, dtype=np.float32), "base"),
    ]
    graph = helper.make_graph(nodes, "tiny-rgbd", [images, depth], [out0, out1], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    model.metadata_props.add(key="names", value="{0: 'cube', 1: 'banana'}")
    onnx.checker.check_model(model)
    onnx.save(model, out)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--bad":
        bad(sys.argv[2])
    elif len(sys.argv) == 3 and sys.argv[1] == "--rgbd":
        import os

        depth_model(os.path.join(sys.argv[2], "tiny-rgbd.onnx"), [1, 1, S, S])
    elif len(sys.argv) == 2:
        main(sys.argv[1])
    else:
        sys.exit("usage: make_tiny_yoloseg.py OUT.onnx | --bad DIR | --rgbd DIR")
