#!/usr/bin/env python3
"""Would a rule on neighbour residuals tell vignetting from parallax?

For each view folder: per-view gains (each view's mean luma over the
brightest view's), then along the middle row of views the mean absolute
luma residual of predicting each view from its left neighbour
(in sample units), per 8 x 8
block at its best whole-pixel shift (up to 16 px), without and with the
gains divided out. Prints the gain range and the residual ratio.

    python3 tools/experiments/gain_rule.py DIR [DIR ...]

Needs numpy and pillow. A sketch for the encoder's decision, not the codec.
"""
import glob
import re
import sys

import numpy as np
from PIL import Image

B, R = 8, 16


def shift(img, d):
    w = img.shape[1]
    return img[:, np.clip(np.arange(w) + d, 0, w - 1)]


def residual(a, b):
    """`b` predicted from `a`, each block at its best shift."""
    h, w = b.shape
    h, w = h - h % B, w - w % B
    e = np.stack([np.abs(b - shift(a, d))[:h, :w] for d in range(-R, R + 1)])
    e = e.reshape(2 * R + 1, h // B, B, w // B, B).sum(axis=(2, 4))
    return e.min(axis=0).sum() / (h * w)


for src in sys.argv[1:]:
    files = sorted(glob.glob(f"{src}/view_*.png"))
    pos = [tuple(map(int, re.findall(r"view_(\d+)_(\d+)", f)[0])) for f in files]
    luma = {p: np.asarray(Image.open(f).convert("RGB")).astype(np.float64)
            @ [0.299, 0.587, 0.114] for f, p in zip(files, pos)}
    top = max(v.mean() for v in luma.values())
    gain = {p: v.mean() / top for p, v in luma.items()}
    row = max(p[0] for p in pos) // 2
    cols = sorted(p[1] for p in pos if p[0] == row)
    plain = sum(residual(luma[(row, a)], luma[(row, b)]) for a, b in zip(cols, cols[1:]))
    # In the units of the samples: the residual of the divided views times
    # the predicted view's gain (what the decoder's multiply gives back).
    gained = sum(residual(luma[(row, a)] / gain[(row, a)], luma[(row, b)] / gain[(row, b)])
                 * gain[(row, b)] for a, b in zip(cols, cols[1:]))
    print(f"{src}: gains {min(gain.values()):.3f}..1, residual with gains / without "
          f"{gained / plain:.3f}")
