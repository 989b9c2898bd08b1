#!/usr/bin/env python3
"""Which of AV1's intra tools make its lead over lfw on one view?

For each view folder: the centre view as one AV1 frame with the reference
README's settings (libaom 4:4:4, `-cpu-used 6 -row-mt 1 -tiles 2x2 -crf Q
-b:v 0 -f obu`, decoded by libdav1d), then with one group of tools
switched off through `-aom-params`, and lfw's coding of the same view as a
1 x 1 field (`lfw encode --bpp B`). Prints PSNR-YUV at 0.05, 0.1 and 0.3
bpp, each curve interpolated in log rate over its crf sweep, and the
difference of each variant to AV1 as configured by the peers.

    python3 tools/experiments/av1_tools.py target/release/lfw DIR [DIR ...]

Needs ffmpeg with libaom-av1 and libdav1d (`apt-get install ffmpeg`); no
Python packages. A diagnosis of where AV1's rate goes, not part of the
codec.
"""
import math
import os
import shutil
import subprocess
import sys

from intra_vs_av1 import centre_view, psnr_yuv

RATES = [0.05, 0.1, 0.3]
CRFS = [12, 18, 24, 30, 36, 42, 48, 54, 60]
VARIANTS = [
    ("AV1 (peers' settings)", ""),
    ("no CDEF", "enable-cdef=0"),
    ("no loop restoration", "enable-restoration=0"),
    ("no CDEF, no restoration", "enable-cdef=0:enable-restoration=0"),
    ("no chroma from luma", "enable-cfl-intra=0"),
    (
        "no directional, smooth, paeth, filter intra",
        "enable-directional-intra=0:enable-smooth-intra=0:enable-paeth-intra=0:"
        "enable-filter-intra=0:enable-intra-edge-filter=0",
    ),
    ("no palette, no intra block copy", "enable-palette=0:enable-intrabc=0"),
    ("no 64-point transforms", "enable-tx64=0"),
    (
        "DC prediction only, no in-loop filters",
        "enable-directional-intra=0:enable-smooth-intra=0:enable-paeth-intra=0:"
        "enable-filter-intra=0:enable-intra-edge-filter=0:enable-cfl-intra=0:"
        "enable-palette=0:enable-intrabc=0:enable-cdef=0:enable-restoration=0",
    ),
    (
        "the same, DCT only",
        "enable-directional-intra=0:enable-smooth-intra=0:enable-paeth-intra=0:"
        "enable-filter-intra=0:enable-intra-edge-filter=0:enable-cfl-intra=0:"
        "enable-palette=0:enable-intrabc=0:enable-cdef=0:enable-restoration=0:"
        "use-intra-dct-only=1",
    ),
    (
        "the same, no trellis quantisation",
        "enable-directional-intra=0:enable-smooth-intra=0:enable-paeth-intra=0:"
        "enable-filter-intra=0:enable-intra-edge-filter=0:enable-cfl-intra=0:"
        "enable-palette=0:enable-intrabc=0:enable-cdef=0:enable-restoration=0:"
        "use-intra-dct-only=1:disable-trellis-quant=1",
    ),
    (
        "the same, square 16 x 16 blocks only",
        "enable-directional-intra=0:enable-smooth-intra=0:enable-paeth-intra=0:"
        "enable-filter-intra=0:enable-intra-edge-filter=0:enable-cfl-intra=0:"
        "enable-palette=0:enable-intrabc=0:enable-cdef=0:enable-restoration=0:"
        "use-intra-dct-only=1:disable-trellis-quant=1:min-partition-size=16:"
        "max-partition-size=16:enable-rect-partitions=0:enable-tx64=0",
    ),
]


def at(points, r):
    points = sorted(points)
    for (b0, p0), (b1, p1) in zip(points, points[1:]):
        if b0 <= r <= b1:
            t = (math.log(r) - math.log(b0)) / (math.log(b1) - math.log(b0))
            return p0 + t * (p1 - p0)
    return None


def main():
    lfw, dirs = sys.argv[1], sys.argv[2:]
    for d in dirs:
        _, w, h, tmp, one, dec = centre_view(d)
        curves = []
        for name, params in VARIANTS:
            pts = []
            for q in CRFS:
                obu = os.path.join(tmp, "a.obu")
                extra = ["-aom-params", params] if params else []
                subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-i", os.path.join(one, "view_00_00.png"),
                                "-pix_fmt", "yuv444p", "-c:v", "libaom-av1", "-cpu-used", "6", "-row-mt", "1",
                                "-tiles", "2x2", "-crf", str(q), "-b:v", "0"] + extra + ["-f", "obu", obu],
                               check=True)
                subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-c:v", "libdav1d", "-i", obu,
                                "-pix_fmt", "rgb24", os.path.join(dec, "view_00_00.png")], check=True)
                pts.append((8 * os.path.getsize(obu) / (w * h), psnr_yuv(lfw, one, dec)))
            curves.append((name, pts))
        ours = []
        for bpp in [0.02, 0.05, 0.1, 0.3, 0.6]:
            s, n = os.path.join(tmp, "s.lfw"), os.path.join(tmp, "d.npy")
            subprocess.run([lfw, "encode", one, "-o", s, "--bpp", str(bpp), "--force"], check=True,
                           capture_output=True)
            subprocess.run([lfw, "decode", s, "-o", n, "--force"], check=True, capture_output=True)
            ours.append((8 * os.path.getsize(s) / (w * h), psnr_yuv(lfw, one, n)))
        curves.append(("lfw (one view)", ours))
        ref = curves[0][1]
        print(f"\n{os.path.basename(d.rstrip('/'))}, centre view {w} x {h}: PSNR-YUV (difference to AV1)")
        print("| coder | " + " | ".join(f"{r} bpp" for r in RATES) + " |")
        print("|---|" + "---:|" * len(RATES))
        for name, pts in curves:
            cells = []
            for r in RATES:
                p, p0 = at(pts, r), at(ref, r)
                if p is None or p0 is None:
                    cells.append("-")
                elif name == curves[0][0]:
                    cells.append(f"{p:.2f}")
                else:
                    cells.append(f"{p:.2f} ({p - p0:+.2f})")
            print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
        shutil.rmtree(tmp)


if __name__ == "__main__":
    main()
