#!/usr/bin/env python3
"""Two lifting phases for a camera axis of three views, by their residuals.

Along the middle row of a 3 x 3 view folder: per 8 x 8 block of the
predicted view, the mean absolute luma residual of the best prediction
over shifts of up to 9 px in quarter pixels (linear interpolation):

- today's phase: view 1 from views 0 and 2 (both, or one where that is
  better), then view 2 from view 0 at twice the shift (each block free to
  pick its own shift, which flatters it);
- the odd phase: views 0 and 2 each from view 1.

    python3 tools/experiments/camera_phase.py ../shared/data/hci-dino

Needs numpy and pillow. A sketch of the prediction alone, not the codec.
"""
import sys

import numpy as np
from PIL import Image

src = sys.argv[1]
B, R = 8, 9


def luma(r, c):
    a = np.asarray(Image.open(f"{src}/view_{r:02d}_{c:02d}.png").convert("RGB"))
    return a.astype(np.float64) @ [0.299, 0.587, 0.114]


def shift(img, d):
    """`img` read at x + d, linearly interpolated, clamped to the view."""
    w = img.shape[1]
    x = np.clip(np.arange(w) + d, 0, w - 1)
    x0 = np.floor(x).astype(int)
    x1, f = np.minimum(x0 + 1, w - 1), x - x0
    return img[:, x0] * (1 - f) + img[:, x1] * f


def best(target, preds):
    h, w = target.shape
    e = np.stack([np.abs(target - p) for p in preds])
    e = e.reshape(len(preds), h // B, B, w // B, B).sum(axis=(2, 4))
    return e.min(axis=0).sum() / (h * w)


v = [luma(1, c) for c in range(3)]
ds = [q / 4 for q in range(-4 * R, 4 * R + 1)]
first = best(v[1], [0.5 * (shift(v[0], -d) + shift(v[2], d)) for d in ds]
             + [shift(v[0], -d) for d in ds] + [shift(v[2], d) for d in ds])
second = best(v[2], [shift(v[0], -2 * d) for d in ds])
odd = [best(v[0], [shift(v[1], d) for d in ds]), best(v[2], [shift(v[1], -d) for d in ds])]
print(f"today: {first:.2f} + {second:.2f} = {first + second:.2f}; "
      f"odd phase: {odd[0]:.2f} + {odd[1]:.2f} = {sum(odd):.2f}")
