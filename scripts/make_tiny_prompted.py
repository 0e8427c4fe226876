#!/usr/bin/env python3
"""Writes tiny ONNX models with the signatures of the second ONNX path —
detector boxes prompting a mask decoder (edge/src/perception/prompted.rs) —
for its end-to-end tests (edge/tests/onnx.rs):

    python3 scripts/make_tiny_prompted.py OUT_DIR

tiny-detect.onnx     an Ultralytics YOLO *detection* export's layout: input
                     "images" [1, 3, 64, 64], "output0" [1, 4 + 2, 5]
                     (constants), names {0: cube, 1: banana}. On a 640 x 480
                     frame (letterbox scale 0.1, 8 px padding top and bottom):
                       cube 0.90 box frame (120,80)-(280,240)
                       cube 0.80 nearly the same box      -> removed by NMS
                       banana 0.70 box frame (380,140)-(500,340)
                       banana 0.60 the cube's box          -> its mask repeats the cube's: dropped
                       cube 0.20                           -> below the threshold
tiny-sam-encoder.onnx       SAM's encoder signature: [1, 3, 256, 256] -> [1, 3, 16, 16]
tiny-sam-encoder-hwc.onnx   SAM's encoder exported with its preprocessing: [h, w, 3]
tiny-sam-decoder.onnx       SAM's decoder signature (segment-anything's export):
                     image_embeddings, point_coords [1, n, 2], point_labels
                     [1, n], mask_input [1, 1, 64, 64], has_mask_input [1],
                     orig_im_size [2] -> masks, iou_predictions [1, 3],
                     low_res_masks [1, 3, 64, 64]. Candidate 1 (IoU 0.8, the
                     best) is the prompted box itself: logits = the distance
                     inside the box, in the encoder's frame (longer side 256),
                     plus a blob far from any box that the box margin must
                     cut off; candidates 0 and 2 are all negative / all
                     positive. `masks` is deliberately 10 x 10 (as the
                     official export's is for another aspect ratio): the
                     segmenter must read low_res_masks. Every logit drops by
                     1000 unless the labels are 2, 3, has_mask_input is 0 and
                     orig_im_size is [480, 640].
tiny-sam-decoder-full.onnx  the same without low_res_masks: masks [1, 1, 480, 640].
tiny-esam-encoder.onnx      EfficientSAM's encoder: [1, 3, H, W] -> [1, 3, 1, 1]
tiny-esam-decoder.onnx      EfficientSAM's decoder: image_embeddings,
                     batched_point_coords [1, q, n, 2] (frame pixels),
                     batched_point_labels [1, q, n], orig_im_size int64 [2]
                     -> masks [1, q, 2, 480, 640], iou_predictions [1, q, 2]:
                     candidate 1 (0.7) is each box, candidate 0 (0.3) the box
                     100 px to the right. The same 1000 penalty.
bad-decoder-signature.onnx  a decoder with inputs a prompted path cannot feed.
bad-sam-encoder-pair.onnx   a SAM encoder whose embedding ([1, 8, 16, 16]) the
                     tiny decoder does not take.
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

W, H = 640, 480
S = 256          # the tiny SAM encoder's side
LOW = S // 4     # low-res mask side
R = S / max(W, H)


class Graph:
    def __init__(self):
        self.nodes, self.inits, self.n = [], [], 0

    def const(self, value, dtype=np.float32):
        self.n += 1
        name = f"k{self.n}"
        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def op(self, kind, inputs, out=None, **attrs):
        self.n += 1
        out = out or f"t{self.n}"
        self.nodes.append(helper.make_node(kind, inputs, [out], **attrs))
        return out

    def pick(self, x, starts, ends, axes, shape):
        s = self.op("Slice", [x, self.const(starts, np.int64), self.const(ends, np.int64),
                              self.const(axes, np.int64)])
        return self.op("Reshape", [s, self.const(shape, np.int64)])

    def zero_of(self, x, keep_dims=False):
        """0 x mean(x): makes an output depend on an input."""
        m = self.op("ReduceMean", [x], keepdims=0)
        return self.op("Mul", [m, self.const(0.0)])

    def save(self, path, inputs, outputs, name, meta=None):
        graph = helper.make_graph(self.nodes, name, inputs, outputs, self.inits)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
        model.ir_version = 8
        for k, v in (meta or {}).items():
            model.metadata_props.add(key=k, value=v)
        onnx.checker.check_model(model)
        onnx.save(model, path)


def vi(name, dims, t=TensorProto.FLOAT):
    return helper.make_tensor_value_info(name, t, dims)


def detector(path):
    g = Graph()
    nc, n = 2, 5
    o0 = np.zeros((1, 4 + nc, n), dtype=np.float32)
    for i, (cx, cy, w, h, sc) in enumerate([
        (20, 24, 16, 16, [0.90, 0.05]),
        (21, 24, 16, 16, [0.80, 0.05]),
        (44, 32, 12, 20, [0.10, 0.70]),
        (20, 24, 16, 16, [0.10, 0.60]),
        (44, 50, 6, 6, [0.20, 0.05]),
    ]):
        o0[0, :, i] = [cx, cy, w, h] + sc
    z = g.zero_of("images")
    g.op("Add", [g.const(o0), z], "output0")
    g.save(path, [vi("images", [1, 3, 64, 64])], [vi("output0", list(o0.shape))],
           "tiny-detect", {"names": "{0: 'cube', 1: 'banana'}", "imgsz": "[64, 64]",
                           "task": "detect", "stride": "4"})


def sam_encoder(path, channels=3, hwc=False):
    g = Graph()
    if hwc:
        z = g.zero_of("input_image")
        g.op("Add", [g.const(np.zeros((1, channels, 16, 16))), z], "image_embeddings")
        inp = vi("input_image", ["h", "w", 3])
    else:
        pooled = g.op("AveragePool", ["input_image"], kernel_shape=[16, 16], strides=[16, 16])
        if channels == 3:
            g.op("Identity", [pooled], "image_embeddings")
        else:
            g.op("Concat", [pooled] * 3, "cat", axis=1)
            g.op("Slice", ["cat", g.const([0], np.int64), g.const([channels], np.int64),
                           g.const([1], np.int64)], "image_embeddings")
        inp = vi("input_image", [1, 3, S, S])
    g.save(path, [inp], [vi("image_embeddings", [1, channels, 16, 16])], "tiny-sam-encoder")


def penalty(g, l0, l1, h, w, has=None):
    """1000 x (|l0 - 2| + |l1 - 3| + |h - 480| + |w - 640| (+ |has|))."""
    terms = [g.op("Abs", [g.op("Sub", [l0, g.const([2.0])])]),
             g.op("Abs", [g.op("Sub", [l1, g.const([3.0])])]),
             g.op("Abs", [g.op("Sub", [h, g.const([float(H)])])]),
             g.op("Abs", [g.op("Sub", [w, g.const([float(W)])])])]
    if has is not None:
        terms.append(g.op("Abs", [has]))
    total = terms[0]
    for t in terms[1:]:
        total = g.op("Add", [total, t])
    return g.op("Mul", [total, g.const([1000.0])])


def box_logits(g, x0, y0, x1, y1, cx, cy):
    ax = g.op("Min", [g.op("Sub", [cx, x0]), g.op("Sub", [x1, cx])])
    ay = g.op("Min", [g.op("Sub", [cy, y0]), g.op("Sub", [y1, cy])])
    return g.op("Min", [ax, ay])


def sam_decoder(path, low_res=True):
    g = Graph()
    pc, pl = "point_coords", "point_labels"
    x0 = g.pick(pc, [0, 0, 0], [1, 1, 1], [0, 1, 2], [1])
    y0 = g.pick(pc, [0, 0, 1], [1, 1, 2], [0, 1, 2], [1])
    x1 = g.pick(pc, [0, 1, 0], [1, 2, 1], [0, 1, 2], [1])
    y1 = g.pick(pc, [0, 1, 1], [1, 2, 2], [0, 1, 2], [1])
    l0 = g.pick(pl, [0, 0], [1, 1], [0, 1], [1])
    l1 = g.pick(pl, [0, 1], [1, 2], [0, 1], [1])
    h = g.pick("orig_im_size", [0], [1], [0], [1])
    w = g.pick("orig_im_size", [1], [2], [0], [1])
    pen = penalty(g, l0, l1, h, w, "has_mask_input")
    pen = g.op("Add", [pen, g.zero_of("image_embeddings")])
    pen = g.op("Add", [pen, g.zero_of("mask_input")])
    outs = []
    if low_res:
        cx = g.const(((np.arange(LOW) + 0.5) * (S / LOW)).reshape(1, 1, 1, LOW))
        cy = g.const(((np.arange(LOW) + 0.5) * (S / LOW)).reshape(1, 1, LOW, 1))
        box = box_logits(g, x0, y0, x1, y1, cx, cy)
        blob = np.full((1, 1, LOW, LOW), -1000.0, dtype=np.float32)
        blob[0, 0, 0:8, 56:64] = 50.0
        good = g.op("Sub", [g.op("Max", [box, g.const(blob)]), pen])
        neg = g.op("Sub", [g.const(np.full((1, 1, LOW, LOW), -10.0)), pen])
        pos = g.op("Sub", [g.const(np.full((1, 1, LOW, LOW), 10.0)), pen])
        g.op("Concat", [neg, good, pos], "low_res_masks", axis=1)
        g.op("Add", [g.const(np.full((1, 3, 10, 10), 10.0)), pen], "masks")
        g.op("Add", [g.const([[0.1, 0.8, 0.5]]), pen], "iou_predictions")
        outs = [vi("masks", [1, 3, 10, 10]), vi("iou_predictions", [1, 3]),
                vi("low_res_masks", [1, 3, LOW, LOW])]
    else:
        # Full-size masks at the frame's pixels, prompted in the encoder's frame.
        cx = g.const(((np.arange(W) + 0.5) * R).reshape(1, 1, 1, W))
        cy = g.const(((np.arange(H) + 0.5) * R).reshape(1, 1, H, 1))
        box = box_logits(g, x0, y0, x1, y1, cx, cy)
        g.op("Sub", [box, pen], "masks")
        g.op("Add", [g.const([[0.9]]), pen], "iou_predictions")
        outs = [vi("masks", [1, 1, H, W]), vi("iou_predictions", [1, 1])]
    inputs = [vi("image_embeddings", [1, 3, 16, 16]), vi(pc, [1, "n", 2]), vi(pl, [1, "n"]),
              vi("mask_input", [1, 1, LOW, LOW]), vi("has_mask_input", [1]),
              vi("orig_im_size", [2])]
    g.save(path, inputs, outs, "tiny-sam-decoder")


def esam_encoder(path):
    g = Graph()
    g.op("GlobalAveragePool", ["batched_images"], "image_embeddings")
    g.save(path, [vi("batched_images", [1, 3, "H", "W"])],
           [vi("image_embeddings", [1, 3, 1, 1])], "tiny-esam-encoder")


def esam_decoder(path):
    g = Graph()
    pc, pl = "batched_point_coords", "batched_point_labels"

    def corner(p, c):  # [1, q, 1, 1, 1]
        s = g.op("Slice", [pc, g.const([p, c], np.int64), g.const([p + 1, c + 1], np.int64),
                           g.const([2, 3], np.int64)])
        return g.op("Unsqueeze", [s, g.const([4], np.int64)])

    x0, y0, x1, y1 = corner(0, 0), corner(0, 1), corner(1, 0), corner(1, 1)

    def label(p):  # [1, q, 1, 1, 1]
        s = g.op("Slice", [pl, g.const([p], np.int64), g.const([p + 1], np.int64),
                           g.const([2], np.int64)])
        return g.op("Unsqueeze", [s, g.const([3, 4], np.int64)])

    size = g.op("Cast", ["orig_im_size"], to=TensorProto.FLOAT)
    h = g.pick(size, [0], [1], [0], [1])
    w = g.pick(size, [1], [2], [0], [1])
    pen = penalty(g, label(0), label(1), h, w)
    pen = g.op("Add", [pen, g.zero_of("image_embeddings")])
    cx = g.const((np.arange(W) + 0.5).reshape(1, 1, 1, 1, W))
    cy = g.const((np.arange(H) + 0.5).reshape(1, 1, 1, H, 1))
    box = box_logits(g, x0, y0, x1, y1, cx, cy)
    off = g.const([100.0])
    shifted = box_logits(g, g.op("Add", [x0, off]), y0, g.op("Add", [x1, off]), y1, cx, cy)
    both = g.op("Concat", [shifted, box], axis=2)
    g.op("Sub", [both, pen], "masks")
    l0 = g.op("Slice", [pl, g.const([0], np.int64), g.const([1], np.int64),
                        g.const([2], np.int64)])  # [1, q, 1]
    g.op("Add", [g.op("Mul", [l0, g.const([0.0])]), g.const([[[0.3, 0.7]]])], "iou_predictions")
    inputs = [vi("image_embeddings", [1, 3, 1, 1]), vi(pc, [1, "q", "n", 2]),
              vi(pl, [1, "q", "n"]), vi("orig_im_size", [2], TensorProto.INT64)]
    g.save(path, inputs, [vi("masks", [1, "q", 2, H, W]), vi("iou_predictions", [1, "q", 2])],
           "tiny-esam-decoder")


def bad_decoder(path):
    g = Graph()
    g.op("Add", ["image_embeddings", "points"], "masks")
    g.save(path, [vi("image_embeddings", [1, 3, 16, 16]), vi("points", [1, 3, 16, 16])],
           [vi("masks", [1, 3, 16, 16])], "bad-decoder")


def main(out):
    os.makedirs(out, exist_ok=True)
    detector(os.path.join(out, "tiny-detect.onnx"))
    sam_encoder(os.path.join(out, "tiny-sam-encoder.onnx"))
    sam_encoder(os.path.join(out, "tiny-sam-encoder-hwc.onnx"), hwc=True)
    sam_decoder(os.path.join(out, "tiny-sam-decoder.onnx"))
    sam_decoder(os.path.join(out, "tiny-sam-decoder-full.onnx"), low_res=False)
    esam_encoder(os.path.join(out, "tiny-esam-encoder.onnx"))
    esam_decoder(os.path.join(out, "tiny-esam-decoder.onnx"))
    bad_decoder(os.path.join(out, "bad-decoder-signature.onnx"))
    sam_encoder(os.path.join(out, "bad-sam-encoder-pair.onnx"), channels=8)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: make_tiny_prompted.py OUT_DIR")
    main(sys.argv[1])
