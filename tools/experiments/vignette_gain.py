#!/usr/bin/env python3
"""What a per-view gain compensation would buy on a vignetted light field.

Darkens the views of a view folder by a per-view gain (1 - A r^2, r the
camera position's distance from the grid centre over the corner's, A =
0.35 by default), then encodes it twice with lfw at each rate: as it is,
and divided by the gains (what a codec that knows the gains would code),
the decode multiplied back. Prints the PSNR (RGB, whole field) of both
against the darkened field.

    python3 tools/experiments/vignette_gain.py ../shared/data/lytro-flowers1 \
        target/release/lfw [A]

Needs numpy and pillow. Writes under /tmp/vignette-gain.
"""
import glob
import os
import re
import subprocess
import sys

import numpy as np
from PIL import Image

src, lfw = sys.argv[1], sys.argv[2]
amount = float(sys.argv[3]) if len(sys.argv) > 3 else 0.35
out = "/tmp/vignette-gain"
for sub in ("dark", "compensated"):
    os.makedirs(f"{out}/{sub}", exist_ok=True)
files = sorted(glob.glob(f"{src}/view_*.png"))
pos = [tuple(map(int, re.findall(r"view_(\d+)_(\d+)", f)[0])) for f in files]
rows, cols = max(p[0] for p in pos) + 1, max(p[1] for p in pos) + 1
cr, cc = (rows - 1) / 2, (cols - 1) / 2
gains = []
for f, (r, c) in zip(files, pos):
    g = 1 - amount * ((r - cr) ** 2 + (c - cc) ** 2) / (cr**2 + cc**2)
    gains.append(g)
    a = np.asarray(Image.open(f).convert("RGB")).astype(np.float64)
    dark = np.clip(np.round(a * g), 0, 255).astype(np.uint8)
    Image.fromarray(dark).save(f"{out}/dark/{os.path.basename(f)}")
    comp = np.clip(np.round(dark / g), 0, 255).astype(np.uint8)
    Image.fromarray(comp).save(f"{out}/compensated/{os.path.basename(f)}")
gains = np.array(gains)
dark = np.stack([np.asarray(Image.open(f"{out}/dark/{os.path.basename(f)}")) for f in files])
dark = dark.astype(np.float64)


def decoded(sub, bpp):
    s, n = f"{out}/{sub}-{bpp}.lfw", f"{out}/{sub}-{bpp}.npy"
    subprocess.run([lfw, "encode", f"{out}/{sub}", "-o", s, "--bpp", bpp, "--force"],
                   check=True, capture_output=True)
    subprocess.run([lfw, "decode", s, "-o", n, "--force"], check=True, capture_output=True)
    return np.load(n).astype(np.float64).reshape(dark.shape)


def psnr(x):
    return 10 * np.log10(255.0**2 / np.mean((x - dark) ** 2))


print(f"gains {gains.min():.3f}..{gains.max():.3f}")
for bpp in ("0.05", "0.1", "0.3"):
    direct = decoded("dark", bpp)
    back = np.clip(np.round(decoded("compensated", bpp) * gains[:, None, None, None]), 0, 255)
    print(f"{bpp} bpp: as it is {psnr(direct):.2f} dB, gains compensated {psnr(back):.2f} dB")
