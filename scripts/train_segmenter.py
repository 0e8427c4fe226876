#!/usr/bin/env python3
"""Trains ProAct's learned segmenter on a `proact dataset` folder and exports
it to ONNX in Ultralytics' YOLO-seg layout, which the edge's `onnx` segmenter
decodes (edge/src/perception/onnx/). See docs/perception.md, "A learned
segmenter", for the design, the commands and the measured results.

    proact dataset --out data/seg --frames 3000 --seed 1
    python3 scripts/train_segmenter.py --data data/seg --out models/proact-seg.onnx

The toolchain is JAX on CPU (PyPI's `jax` wheel is CPU-only, ~90 MB; PyPI's
default `torch` wheel pulls GBs of CUDA libraries), `onnx` to write the graph
by hand from the trained weights and `onnxruntime` to check the export
against the JAX forward pass. scripts/requirements-train.txt pins them.

The network (about 0.7 GFLOP at 320 x 240):
- a plain convolutional backbone (3x3 convolutions and ReLU) to stride 16,
  one nearest-neighbour upsampling back to stride 8 (a feature pyramid's
  top-down step, Lin et al. 2017);
- a detection head at stride 8 in the manner of CenterNet (Zhou et al.,
  "Objects as Points", 2019): a heatmap per class peaking at each object's
  box centre (penalty-reduced focal loss), and at the cells round the peak
  the box as distances to its four sides (L1 on their logarithms);
- instance masks as in YOLACT (Bolya et al., 2019), which Ultralytics'
  -seg models use too: NM prototype masks at stride 4 and, per cell, NM
  coefficients; an object's mask is sigmoid(coefficients . prototypes)
  inside its box (binary cross-entropy inside the true box).

The export adds the decoding Ultralytics' exports have in the graph: class
scores through a sigmoid, boxes as centre and size in input pixels, so
`output0` is [1, 4 + nc + NM, cells] and `output1` [1, NM, H/4, W/4], with
`names`, `stride`, `imgsz` and `task` metadata.
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np
from PIL import Image

IN_H, IN_W = 240, 320
STRIDE = 8
GH, GW = IN_H // STRIDE, IN_W // STRIDE
PSTRIDE = 4
PH, PW = IN_H // PSTRIDE, IN_W // PSTRIDE
NM = 16
MAX_OBJ = 12

# Depth (an optional 4th input channel, `--depth`): metres, 0 where the
# camera measured nothing; the network sees (d - DEPTH_MID) * DEPTH_GAIN where
# measured and 0 elsewhere (the graph does the same to its `depth` input).
DEPTH_MID = 1.1
DEPTH_GAIN = 3.0

# (name, in, out, stride) of each 3x3 convolution, in order; c1 reads 3
# channels, or 4 with depth.
BACKBONE = [
    ("c1", 3, 16, 2),
    ("c2a", 16, 32, 2),
    ("c2b", 32, 32, 1),
    ("c3a", 32, 64, 2),
    ("c3b", 64, 64, 1),
    ("c4a", 64, 96, 2),
    ("c4b", 96, 96, 1),
]


def read_names(data):
    names = {}
    in_names = False
    with open(os.path.join(data, "data.yaml")) as f:
        for line in f:
            if line.startswith("names:"):
                in_names = True
                continue
            if in_names:
                if not line.startswith("  "):
                    break
                k, v = line.strip().split(":", 1)
                names[int(k)] = v.strip()
    if not names or sorted(names) != list(range(len(names))):
        sys.exit(f"{data}/data.yaml: no `names` 0..n-1")
    return [names[i] for i in range(len(names))]


def half_depth(mm):
    """A 16-bit depth image in mm at the model's input size in metres: the
    mean of the measured pixels of each 2 x 2 block (0 where none is), as
    the edge's letterbox does (onnx/letterbox.rs `Letterbox::depth_input`)."""
    d = mm.astype(np.float32).reshape(IN_H, 2, IN_W, 2) / 1000.0
    n = (d > 0).sum((1, 3))
    return np.where(n > 0, d.sum((1, 3)) / np.maximum(n, 1), 0.0).astype(np.float32)


def depth_channel(d):
    """Metres (0: not measured) as the network's input channel."""
    return np.where(d > 0, (d - DEPTH_MID) * DEPTH_GAIN, 0.0).astype(np.float32)


def load_split(data, split, limit=None, depth=False):
    """Images at the model's input size (and with `depth` the depth in mm
    there, else None), and per object its class, box (input pixels) and
    mask at the prototypes' resolution (0..1)."""
    idir = os.path.join(data, "images", split)
    if not os.path.isdir(idir):
        sys.exit(f"{idir}: no such folder (is {data} a `proact dataset` folder?)")
    files = sorted(f for f in os.listdir(idir) if f.endswith(".png"))[:limit]
    n = len(files)
    imgs = np.zeros((n, IN_H, IN_W, 3), np.uint8)
    deps = np.zeros((n, IN_H, IN_W), np.uint16) if depth else None
    cls = np.zeros((n, MAX_OBJ), np.int32)
    box = np.zeros((n, MAX_OBJ, 4), np.float32)
    valid = np.zeros((n, MAX_OBJ), np.float32)
    pm = np.zeros((n, MAX_OBJ, PH, PW), np.uint8)
    full = []
    for i, f in enumerate(files):
        rgb = np.asarray(Image.open(os.path.join(idir, f)).convert("RGB"), np.float32)
        h, w = rgb.shape[:2]
        if (h, w) != (2 * IN_H, 2 * IN_W):
            sys.exit(f"{f}: {w}x{h}; this script trains at half of 640x480")
        imgs[i] = (rgb.reshape(IN_H, 2, IN_W, 2, 3).mean((1, 3)) + 0.5).astype(np.uint8)
        if depth:
            dpath = os.path.join(data, "depth", split, f)
            if not os.path.isfile(dpath):
                sys.exit(f"{dpath}: no depth image (--depth needs a `proact dataset` folder with depth/)")
            mm = np.asarray(Image.open(dpath))
            if mm.shape != (2 * IN_H, 2 * IN_W):
                sys.exit(f"{dpath}: {mm.shape[1]}x{mm.shape[0]}; expected 640x480")
            deps[i] = np.round(half_depth(mm) * 1000.0).astype(np.uint16)
        mask = np.asarray(Image.open(os.path.join(data, "masks", split, f)))
        with open(os.path.join(data, "labels", split, f[:-4] + ".txt")) as lf:
            classes = [int(l.split()[0]) for l in lf if l.strip()]
        full.append((mask, classes))
        for k, c in enumerate(classes[:MAX_OBJ]):
            m = mask == k + 1
            ys, xs = np.nonzero(m)
            if len(xs) == 0:
                continue
            cls[i, k] = c
            box[i, k] = [xs.min() / 2, ys.min() / 2, (xs.max() + 1) / 2, (ys.max() + 1) / 2]
            valid[i, k] = 1
            pm[i, k] = np.round(m.reshape(PH, 8, PW, 8).mean((1, 3)) * 255).astype(np.uint8)
    return files, imgs, deps, cls, box, valid, pm, full


def network_input(imgs, deps):
    """[B, H, W, 3 or 4] float32: RGB in 0..1, then the depth channel."""
    x = imgs.astype(np.float32) / 255.0
    if deps is None:
        return x
    d = depth_channel(deps.astype(np.float32) / 1000.0)
    return np.concatenate([x, d[..., None]], axis=-1)


def params_from_onnx(path, params):
    """The weights of an earlier export (`--init-from`), for fine-tuning: the
    same network, where a depth channel the earlier one lacks starts at
    zero weight, so the fine-tune starts from what that model computes."""
    import onnx
    from onnx import numpy_helper

    inits = {i.name: numpy_helper.to_array(i) for i in onnx.load(path).graph.initializer}
    out = {}
    for name, p in params.items():
        if name + ".w" not in inits:
            sys.exit(f"{path}: no weights {name}.w (not an export of this script?)")
        w = np.transpose(inits[name + ".w"], (2, 3, 1, 0))  # OIHW -> HWIO
        want = tuple(p["w"].shape)
        if w.shape != want:
            if w.shape[:2] == want[:2] and w.shape[3] == want[3] and w.shape[2] < want[2]:
                pad = np.zeros(want[:2] + (want[2] - w.shape[2], want[3]), np.float32)
                w = np.concatenate([w, pad], axis=2)
            else:
                sys.exit(f"{path}: {name}.w is {w.shape} (HWIO); this network needs {want}")
        out[name] = {"w": w.astype(np.float32), "b": inits[name + ".b"].astype(np.float32)}
    return out


def init_params(key, nc, cin=3):
    import jax

    params = {}
    def conv(name, k, cin, cout, key, bias=0.0):
        std = math.sqrt(2.0 / (k * k * cin))
        params[name] = {
            "w": jax.random.normal(key, (k, k, cin, cout)) * std,
            "b": np.full((cout,), bias, np.float32),
        }
    keys = iter(jax.random.split(key, 32))
    for name, ci, cout, _ in BACKBONE:
        conv(name, 3, cin if name == "c1" else ci, cout, next(keys))
    conv("p3", 3, 96 + 64, 48, next(keys))
    conv("h1", 3, 48, 48, next(keys))
    conv("hcls", 1, 48, nc, next(keys), bias=-2.19)
    conv("hbox", 1, 48, 4, next(keys), bias=1.0)
    conv("hcoef", 1, 48, NM, next(keys))
    conv("q1", 1, 48, 32, next(keys))
    conv("q2", 3, 32 + 32, 24, next(keys))
    conv("q3", 1, 24, NM, next(keys))
    return params


def forward(params, x):
    """x: [B, H, W, 3 or 4]: RGB in 0..1 (and the depth channel). Returns class logits [B, GH, GW, nc], box
    log-distances [B, GH, GW, 4] (stride units), coefficients [B, GH, GW, NM]
    and prototypes [B, PH, PW, NM]."""
    import jax
    import jax.numpy as jnp

    def conv(name, x, stride=1, relu=True):
        w = params[name]["w"]
        k = w.shape[0]
        pad = k // 2
        y = jax.lax.conv_general_dilated(
            x, w, (stride, stride), ((pad, pad), (pad, pad)),
            dimension_numbers=("NHWC", "HWIO", "NHWC"))
        y = y + params[name]["b"]
        return jax.nn.relu(y) if relu else y

    def up(x):
        return jnp.repeat(jnp.repeat(x, 2, axis=1), 2, axis=2)

    feats = {}
    y = x
    for name, _, _, s in BACKBONE:
        y = conv(name, y, s)
        feats[name] = y
    c2, c3, c4 = feats["c2b"], feats["c3b"], feats["c4b"]
    p3 = conv("p3", jnp.concatenate([up(c4), c3], axis=-1))
    h = conv("h1", p3)
    logits = conv("hcls", h, relu=False)
    boxes = conv("hbox", h, relu=False)
    coefs = conv("hcoef", h, relu=False)
    q = conv("q1", p3)
    q = conv("q2", jnp.concatenate([up(q), c2], axis=-1))
    protos = conv("q3", q, relu=False)
    return logits, boxes, coefs, protos


def cell_centres():
    gy, gx = np.meshgrid(np.arange(GH), np.arange(GW), indexing="ij")
    return ((gx + 0.5) * STRIDE).astype(np.float32), ((gy + 0.5) * STRIDE).astype(np.float32)


def make_loss(nc):
    import jax
    import jax.numpy as jnp

    cx_grid, cy_grid = cell_centres()
    # The 3x3 cells round an object's centre cell carry its box and mask.
    offsets = np.array([(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], np.int32)
    pys = (np.arange(PH) + 0.5) * PSTRIDE
    pxs = (np.arange(PW) + 0.5) * PSTRIDE

    def loss(params, x, cls, box, valid, pm):
        logits, lbox, coefs, protos = forward(params, x)
        B = x.shape[0]
        bcx = (box[..., 0] + box[..., 2]) / 2
        bcy = (box[..., 1] + box[..., 3]) / 2
        bw = box[..., 2] - box[..., 0]
        bh = box[..., 3] - box[..., 1]
        # Heatmap: a Gaussian per object, its width from the box's size.
        sigma = jnp.maximum(0.6, 0.18 * jnp.sqrt(bw * bh) / STRIDE)  # cells
        dx = (cx_grid[None, None] - bcx[..., None, None]) / STRIDE
        dy = (cy_grid[None, None] - bcy[..., None, None]) / STRIDE
        g = jnp.exp(-(dx**2 + dy**2) / (2 * sigma[..., None, None] ** 2)) * valid[..., None, None]
        # The centre cell is exactly 1.
        ci = jnp.clip((bcx // STRIDE).astype(jnp.int32), 0, GW - 1)
        cj = jnp.clip((bcy // STRIDE).astype(jnp.int32), 0, GH - 1)
        centre = (jnp.arange(GW)[None, None, None] == ci[..., None, None]) & (
            jnp.arange(GH)[None, None, :, None] == cj[..., None, None])
        g = jnp.where(centre & (valid[..., None, None] > 0), 1.0, g)
        onehot = jax.nn.one_hot(cls, nc) * valid[..., None]  # B, O, C
        hm = jnp.max(g[:, :, None] * onehot[..., None, None], axis=1)  # B, C, GH, GW
        hm = jnp.transpose(hm, (0, 2, 3, 1))
        p = jax.nn.sigmoid(logits)
        p = jnp.clip(p, 1e-4, 1 - 1e-4)
        pos = hm >= 1.0
        focal = jnp.where(
            pos,
            -((1 - p) ** 2) * jnp.log(p),
            -((1 - hm) ** 4) * (p**2) * jnp.log(1 - p))
        n_obj = jnp.maximum(valid.sum(), 1.0)
        l_hm = focal.sum() / n_obj
        # Box and mask at the cells round each centre.
        cells_j = jnp.clip(cj[..., None] + offsets[:, 0], 0, GH - 1)  # B, O, 9
        cells_i = jnp.clip(ci[..., None] + offsets[:, 1], 0, GW - 1)
        bidx = jnp.arange(B)[:, None, None]
        w9 = g[bidx, jnp.arange(MAX_OBJ)[None, :, None], cells_j, cells_i] * valid[..., None]
        w9 = jnp.where(w9 > 0.3, w9, 0.0)
        pb = lbox[bidx, cells_j, cells_i]  # B, O, 9, 4
        ccx = (cells_i + 0.5) * STRIDE
        ccy = (cells_j + 0.5) * STRIDE
        tl = jnp.maximum(ccx - box[..., None, 0], 0.5)
        tt = jnp.maximum(ccy - box[..., None, 1], 0.5)
        tr = jnp.maximum(box[..., None, 2] - ccx, 0.5)
        tb = jnp.maximum(box[..., None, 3] - ccy, 0.5)
        target = jnp.log(jnp.stack([tl, tt, tr, tb], -1) / STRIDE)
        l_box = (jnp.abs(pb - target).sum(-1) * w9).sum() / jnp.maximum(w9.sum(), 1.0)
        pc = coefs[bidx, cells_j, cells_i]  # B, O, 9, NM
        ml = jnp.einsum("bokm,bhwm->bokhw", pc, protos)
        t = pm.astype(jnp.float32)[:, :, None] / 255.0
        inbox = ((pxs[None, None, None, :] >= box[..., 0, None, None] - 2)
                 & (pxs[None, None, None, :] <= box[..., 2, None, None] + 2)
                 & (pys[None, None, :, None] >= box[..., 1, None, None] - 2)
                 & (pys[None, None, :, None] <= box[..., 3, None, None] + 2)).astype(jnp.float32)
        bce = jnp.maximum(ml, 0) - ml * t + jnp.log1p(jnp.exp(-jnp.abs(ml)))
        area = jnp.maximum(inbox.sum((-1, -2)), 1.0)  # B, O
        per = (bce * inbox[:, :, None]).sum((-1, -2)) / area[..., None]  # B, O, 9
        l_mask = (per * w9).sum() / jnp.maximum(w9.sum(), 1.0)
        total = l_hm + l_box + 2.0 * l_mask
        return total, (l_hm, l_box, l_mask)

    return loss


def adam(params, grads, state, lr, b1=0.9, b2=0.999, eps=1e-8):
    import jax
    import jax.numpy as jnp

    m, v, t = state
    t = t + 1
    m = jax.tree.map(lambda m, g: b1 * m + (1 - b1) * g, m, grads)
    v = jax.tree.map(lambda v, g: b2 * v + (1 - b2) * g * g, v, grads)
    mh = jax.tree.map(lambda m: m / (1 - b1**t), m)
    vh = jax.tree.map(lambda v: v / (1 - b2**t), v)
    params = jax.tree.map(lambda p, m, v: p - lr * m / (jnp.sqrt(v) + eps), params, mh, vh)
    return params, (m, v, t)


def export(params, names, path, meta, depth=False):
    """The ONNX graph of `forward` plus Ultralytics' in-graph decoding. With
    `depth`, a second input `depth` [1, 1, H, W] in metres (0: not
    measured), turned into the network's 4th channel in the graph."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nc = len(names)
    nodes, inits = [], []

    def init(name, arr):
        inits.append(numpy_helper.from_array(np.asarray(arr, np.float32), name))
        return name

    def conv(name, x, stride=1, relu=True):
        w = np.asarray(params[name]["w"])  # HWIO
        k = w.shape[0]
        pad = k // 2
        wn = init(name + ".w", np.transpose(w, (3, 2, 0, 1)))
        bn = init(name + ".b", params[name]["b"])
        out = name + ("_pre" if relu else "")
        nodes.append(helper.make_node(
            "Conv", [x, wn, bn], [out], kernel_shape=[k, k],
            strides=[stride, stride], pads=[pad] * 4))
        if relu:
            nodes.append(helper.make_node("Relu", [out], [name]))
        return name

    def up(x, name):
        scales = init(name + ".scales", [1, 1, 2, 2])
        nodes.append(helper.make_node(
            "Resize", [x, "", scales], [name], mode="nearest",
            coordinate_transformation_mode="asymmetric", nearest_mode="floor"))
        return name

    def concat(a, b, name):
        nodes.append(helper.make_node("Concat", [a, b], [name], axis=1))
        return name

    y = "images"
    inputs = [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, IN_H, IN_W])]
    if depth:
        inputs.append(helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 1, IN_H, IN_W]))
        zero = init("depth_zero", np.array(0.0, np.float32))
        mid = init("depth_mid", np.array(DEPTH_MID, np.float32))
        gain = init("depth_gain", np.array(DEPTH_GAIN, np.float32))
        nodes.append(helper.make_node("Greater", ["depth", zero], ["depth_valid"]))
        nodes.append(helper.make_node("Sub", ["depth", mid], ["depth_c"]))
        nodes.append(helper.make_node("Mul", ["depth_c", gain], ["depth_n"]))
        nodes.append(helper.make_node("Where", ["depth_valid", "depth_n", zero], ["depth_ch"]))
        y = concat("images", "depth_ch", "rgbd")
    for name, _, _, s in BACKBONE:
        y = conv(name, y, s)
    p3 = conv("p3", concat(up("c4b", "c4b_up"), "c3b", "p3_in"))
    h = conv("h1", p3)
    logits = conv("hcls", h, relu=False)
    lbox = conv("hbox", h, relu=False)
    coefs = conv("hcoef", h, relu=False)
    q = conv("q1", p3)
    q = conv("q2", concat(up(q, "q1_up"), "c2b", "q2_in"))
    conv("q3", q, relu=False)
    nodes.append(helper.make_node("Identity", ["q3"], ["output1"]))
    # Decoding: scores, and boxes as centre and size in input pixels.
    nodes.append(helper.make_node("Sigmoid", [logits], ["scores"]))
    nodes.append(helper.make_node("Exp", [lbox], ["dist_cells"]))
    stride = init("stride", np.array(STRIDE, np.float32))
    nodes.append(helper.make_node("Mul", ["dist_cells", stride], ["dist"]))
    inits.append(numpy_helper.from_array(np.array([1, 1, 1, 1], np.int64), "split4"))
    nodes.append(helper.make_node(
        "Split", ["dist", "split4"], ["d_l", "d_t", "d_r", "d_b"], axis=1))
    cxg, cyg = cell_centres()
    init("grid_x", cxg[None, None])
    init("grid_y", cyg[None, None])
    half = init("half", np.array(0.5, np.float32))
    for out, a, b, g in (("cx", "d_r", "d_l", "grid_x"), ("cy", "d_b", "d_t", "grid_y")):
        nodes.append(helper.make_node("Sub", [a, b], [out + "_d"]))
        nodes.append(helper.make_node("Mul", [out + "_d", half], [out + "_h"]))
        nodes.append(helper.make_node("Add", [out + "_h", g], [out]))
    nodes.append(helper.make_node("Add", ["d_l", "d_r"], ["bw"]))
    nodes.append(helper.make_node("Add", ["d_t", "d_b"], ["bh"]))
    nodes.append(helper.make_node(
        "Concat", ["cx", "cy", "bw", "bh", "scores", coefs], ["per_cell"], axis=1))
    shape = numpy_helper.from_array(np.array([1, 4 + nc + NM, GH * GW], np.int64), "out_shape")
    inits.append(shape)
    nodes.append(helper.make_node("Reshape", ["per_cell", "out_shape"], ["output0"]))
    graph = helper.make_graph(
        nodes, "proact-seg",
        inputs,
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 4 + nc + NM, GH * GW]),
         helper.make_tensor_value_info("output1", TensorProto.FLOAT, [1, NM, PH, PW])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)],
                              producer_name="proact scripts/train_segmenter.py")
    model.ir_version = 8
    props = {
        "names": "{" + ", ".join(f"{i}: '{n}'" for i, n in enumerate(names)) + "}",
        "task": "segment",
        "stride": str(STRIDE),
        "imgsz": f"[{IN_H}, {IN_W}]",
        "author": "ProAct",
        "license": "Apache-2.0",
        "description": "ProAct tabletop segmenter (CenterNet-style heatmap head, "
                       "YOLACT-style masks) in the YOLO-seg output layout"
                       + (", RGB-D: input `depth` [1, 1, H, W] in metres, 0 where not measured"
                          if depth else ""),
    }
    props.update({k: str(v) for k, v in meta.items()})
    helper.set_model_props(model, props)
    onnx.checker.check_model(model)
    onnx.save(model, path)


def decode(out0, out1, nc, score_thr=0.25, iou_thr=0.5):
    """The edge decoder's rule (onnx/decode.rs `decode`) at 640x480: detections as
    (class, score, mask [480, 640] bool)."""
    c = out0[0]  # 4 + nc + NM, cells
    protos = out1[0]  # NM, PH, PW
    scores = c[4:4 + nc]
    best = scores.argmax(0)
    conf = scores.max(0)
    keep = np.nonzero(conf >= score_thr)[0]
    order = keep[np.argsort(-conf[keep], kind="stable")]
    boxes = np.stack([c[0] - c[2] / 2, c[1] - c[3] / 2, c[0] + c[2] / 2, c[1] + c[3] / 2], 1)
    chosen = []
    for i in order:
        ok = True
        for j in chosen:
            if best[j] != best[i]:
                continue
            a, b = boxes[i], boxes[j]
            iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
            ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
            inter = iw * ih
            union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
            if union > 0 and inter / union > iou_thr:
                ok = False
                break
        if ok:
            chosen.append(i)
    # Prototype logits upsampled bilinearly to the frame (pixel centres).
    u = (np.arange(640) + 0.5) * 0.5 / PSTRIDE - 0.5
    v = (np.arange(480) + 0.5) * 0.5 / PSTRIDE - 0.5
    u = np.clip(u, 0, PW - 1)
    v = np.clip(v, 0, PH - 1)
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    u1, v1 = np.minimum(u0 + 1, PW - 1), np.minimum(v0 + 1, PH - 1)
    fu, fv = (u - u0)[None, :], (v - v0)[:, None]
    dets = []
    for i in chosen:
        lp = np.tensordot(c[4 + nc:, i], protos, axes=1)  # PH, PW
        top = lp[v0][:, u0] * (1 - fu) + lp[v0][:, u1] * fu
        bot = lp[v1][:, u0] * (1 - fu) + lp[v1][:, u1] * fu
        full = top * (1 - fv) + bot * fv
        ix = (np.arange(640) + 0.5) * 0.5
        iy = (np.arange(480) + 0.5) * 0.5
        b = boxes[i]
        inside = ((ix[None, :] >= b[0]) & (ix[None, :] <= b[2])
                  & (iy[:, None] >= b[1]) & (iy[:, None] <= b[3]))
        m = (full > 0) & inside
        if m.any():
            dets.append((int(best[i]), float(conf[i]), m))
    return dets


def feeds(imgs, deps, i):
    """The ONNX Runtime inputs for frame i."""
    x = {"images": (imgs[i:i + 1].astype(np.float32) / 255.0).transpose(0, 3, 1, 2)}
    if deps is not None:
        x["depth"] = (deps[i:i + 1].astype(np.float32) / 1000.0)[:, None]
    return x


def evaluate(session, imgs, deps, full, nc):
    """Mask AP at IoU 0.5 (per class, then the mean), and over matches by
    mask IoU >= 0.5 regardless of class: recall, label accuracy, mean IoU."""
    per_class = {k: [] for k in range(nc)}  # (score, true positive)
    n_true = np.zeros(nc, int)
    matched = labels_right = 0
    ious = []
    total_true = 0
    for i, (mask, classes) in enumerate(full):
        out0, out1 = session.run(None, feeds(imgs, deps, i))
        dets = decode(out0, out1, nc)
        truth = [(c, mask == k + 1) for k, c in enumerate(classes)]
        total_true += len(truth)
        for c, _ in truth:
            n_true[c] += 1
        iou = np.zeros((len(dets), len(truth)))
        for a, (_, _, m) in enumerate(dets):
            for b, (_, t) in enumerate(truth):
                inter = np.logical_and(m, t).sum()
                union = np.logical_or(m, t).sum()
                iou[a, b] = inter / union if union else 0.0
        used = set()
        for a in np.argsort([-d[1] for d in dets], kind="stable"):
            c, s, _ = dets[a]
            cands = [b for b in range(len(truth)) if b not in used and truth[b][0] == c]
            b = max(cands, key=lambda b: iou[a, b], default=None)
            tp = b is not None and iou[a, b] >= 0.5
            if tp:
                used.add(b)
            per_class[c].append((s, tp))
        used = set()
        for a in np.argsort([-d[1] for d in dets], kind="stable"):
            cands = [b for b in range(len(truth)) if b not in used]
            b = max(cands, key=lambda b: iou[a, b], default=None)
            if b is not None and iou[a, b] >= 0.5:
                used.add(b)
                matched += 1
                labels_right += int(dets[a][0] == truth[b][0])
                ious.append(iou[a, b])
    aps = []
    for k in range(nc):
        if n_true[k] == 0:
            continue
        hits = sorted(per_class[k], key=lambda t: -t[0])
        tp = np.cumsum([h[1] for h in hits]) if hits else np.zeros(0)
        fp = np.cumsum([not h[1] for h in hits]) if hits else np.zeros(0)
        recall = tp / n_true[k] if len(tp) else np.zeros(0)
        precision = tp / np.maximum(tp + fp, 1) if len(tp) else np.zeros(0)
        # 101-point interpolated AP, as COCO.
        ap = 0.0
        for r in np.linspace(0, 1, 101):
            p = precision[recall >= r]
            ap += (p.max() if len(p) else 0.0) / 101
        aps.append(ap)
    return {
        "mask_map50": float(np.mean(aps)) if aps else 0.0,
        "recall50": matched / max(total_true, 1),
        "label_accuracy": labels_right / max(matched, 1),
        "mean_mask_iou": float(np.mean(ious)) if ious else 0.0,
        "objects": int(total_true),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="a `proact dataset` folder")
    ap.add_argument("--out", required=True, help="the ONNX file to write")
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=0, help="weight initialisation and batch order")
    ap.add_argument("--limit", type=int, default=None, help="use only the first N training frames")
    ap.add_argument("--minutes", type=float, default=None, help="stop after this long (the schedule shortens to fit)")
    ap.add_argument("--depth", action="store_true", help="RGB-D: depth as a 4th input channel (a `depth` input in the export)")
    ap.add_argument("--init-from", default=None, help="start from the weights of an earlier export of this script (fine-tuning)")
    ap.add_argument("--warmup", type=int, default=200, help="learning-rate warm-up steps")
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp

    names = read_names(args.data)
    nc = len(names)
    t0 = time.time()
    _, imgs, deps, cls, box, valid, pm, _ = load_split(args.data, "train", args.limit, args.depth)
    vfiles, vimgs, vdeps, _, _, _, _, vfull = load_split(args.data, "val", None, args.depth)
    print(f"loaded {len(imgs)} train and {len(vimgs)} val frames in {time.time() - t0:.0f} s", flush=True)

    params = init_params(jax.random.PRNGKey(args.seed), nc, 4 if args.depth else 3)
    if args.init_from:
        params = params_from_onnx(args.init_from, params)
    params = jax.tree.map(jnp.asarray, params)
    state = (jax.tree.map(jnp.zeros_like, params), jax.tree.map(jnp.zeros_like, params), 0)
    loss_fn = make_loss(nc)

    @jax.jit
    def step(params, state, x, c, b, v, m, lr):
        (total, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, x, c, b, v, m)
        params, state = adam(params, grads, state, lr)
        return params, state, total, parts

    rng = np.random.default_rng(args.seed)
    n = len(imgs)
    steps_per_epoch = n // args.batch
    total_steps = args.epochs * steps_per_epoch
    warm = min(args.warmup, total_steps // 10)
    started = time.time()
    s = 0
    for epoch in range(args.epochs):
        order = rng.permutation(n)
        run = np.zeros(4)
        for bi in range(steps_per_epoch):
            idx = order[bi * args.batch:(bi + 1) * args.batch]
            x = network_input(imgs[idx], None if deps is None else deps[idx])
            b = box[idx].copy()
            m = pm[idx]
            flip = rng.random(len(idx)) < 0.5
            x[flip] = x[flip, :, ::-1]
            m = np.where(flip[:, None, None, None], m[..., ::-1], m)
            b[flip, :, 0], b[flip, :, 2] = IN_W - box[idx][flip, :, 2], IN_W - box[idx][flip, :, 0]
            if args.minutes:
                # The cosine schedule runs on elapsed time when it is capped.
                frac = min(1.0, (time.time() - started) / (60 * args.minutes))
            else:
                frac = s / max(total_steps, 1)
            lr = args.lr * (min(1.0, (s + 1) / max(warm, 1))) * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * frac)))
            params, state, total, parts = step(params, state, jnp.asarray(x), jnp.asarray(cls[idx]),
                                               jnp.asarray(b), jnp.asarray(valid[idx]), jnp.asarray(m),
                                               jnp.float32(lr))
            run += np.array([float(total), *map(float, parts)])
            s += 1
            if s % 50 == 0:
                r = run / (bi + 1)
                print(f"epoch {epoch + 1} step {s}/{total_steps}: loss {r[0]:.3f} "
                      f"(heatmap {r[1]:.3f}, box {r[2]:.3f}, mask {r[3]:.3f}) lr {lr:.2e} "
                      f"{(time.time() - started) / s:.2f} s/step", flush=True)
            if args.minutes and time.time() - started > 60 * args.minutes:
                break
        if args.minutes and time.time() - started > 60 * args.minutes:
            print(f"stopped at {args.minutes} min, epoch {epoch + 1}", flush=True)
            break
    train_s = time.time() - started

    import onnxruntime as ort

    meta = {
        "train_frames": len(imgs),
        "train_steps": s,
        "train_seconds": round(train_s),
        "init_seed": args.seed,
        "inputs": "rgb+depth" if args.depth else "rgb",
        "data": json.dumps(open(os.path.join(args.data, "data.yaml")).read().splitlines()[-1]),
    }
    export(params, names, args.out, meta, args.depth)
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    session = ort.InferenceSession(args.out, so, providers=["CPUExecutionProvider"])
    # The export computes what the JAX forward pass does.
    x = network_input(vimgs[:1], None if vdeps is None else vdeps[:1])
    lg, lb, co, pr = forward(params, jnp.asarray(x))
    out0, out1 = session.run(None, feeds(vimgs, vdeps, 0))
    assert np.allclose(out1[0], np.transpose(np.asarray(pr[0]), (2, 0, 1)), atol=1e-3), "prototypes differ"
    got = out0[0, 4:4 + nc].reshape(nc, GH, GW)
    want = np.transpose(np.asarray(jax.nn.sigmoid(lg[0])), (2, 0, 1))
    assert np.allclose(got, want, atol=1e-4), "scores differ"
    t = time.time()
    for _ in range(20):
        session.run(None, feeds(vimgs, vdeps, 0))
    infer_ms = (time.time() - t) / 20 * 1e3
    metrics = evaluate(session, vimgs, vdeps, vfull, nc)
    with open(os.path.join(args.data, "data.yaml")) as f:
        data_line = f.read().splitlines()[-1].lstrip("# ")
    report_head = {
        "model": args.out,
        "data": data_line,
        "train_command": " ".join(["scripts/train_segmenter.py", *sys.argv[1:]]),
        "train_frames": len(imgs),
        "init_seed": args.seed,
        "init_from": args.init_from,
        "inputs": "rgb+depth" if args.depth else "rgb",
        "batch": args.batch,
        "lr": args.lr,
        "versions": {"jax": jax.__version__, "onnxruntime": ort.__version__},
    }
    metrics = {**report_head, **metrics}
    metrics.update({"val_frames": len(vimgs), "inference_ms_1_thread": round(infer_ms, 1),
                    "train_seconds": round(train_s), "train_steps": s})
    report = os.path.splitext(args.out)[0] + ".json"
    with open(report, "w") as f:
        json.dump(metrics, f, indent=2)
    print(json.dumps(metrics, indent=2))
    print(f"wrote {args.out} ({os.path.getsize(args.out) / 1e6:.2f} MB) and {report}")


if __name__ == "__main__":
    main()
