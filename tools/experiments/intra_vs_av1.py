#!/usr/bin/env python3
"""How far is lfw's coding of one view from AV1's intra coding of it?

For each view folder: the centre view alone, as a 1 x 1 light field coded
by lfw at --bpp 0.05, 0.1, 0.3 and 1, and as one AV1 frame (libaom 4:4:4,
`-cpu-used 6 -row-mt 1 -tiles 2x2 -crf Q -b:v 0 -f obu`, the reference
README's settings, crf 20..60, decoded by libdav1d). Prints both curves and
the PSNR-YUV gap at each lfw point, AV1 interpolated in log rate.

    python3 tools/experiments/intra_vs_av1.py target/release/lfw DIR [DIR ...]

Needs ffmpeg with libaom-av1 and libdav1d (`apt-get install ffmpeg`); no
Python packages. A diagnosis of where the rate goes, not part of the codec.
"""
import glob
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile


def psnr_yuv(lfw, ref, test):
    out = subprocess.run([lfw, "compare", ref, test], capture_output=True, text=True).stdout
    return float(re.search(r"psnr_yuv\s+([0-9.]+)", out).group(1))


def centre_view(d):
    """The centre view of folder `d` copied alone into a fresh temporary
    folder as a 1 x 1 field: (its path, width, height, temporary folder,
    the 1 x 1 folder, an empty folder for decoded views)."""
    views = sorted(glob.glob(os.path.join(d, "view_*_*.png")))
    rows = sorted({re.search(r"view_(\d+)_", v).group(1) for v in views})
    cols = sorted({re.search(r"view_\d+_(\d+)", v).group(1) for v in views})
    centre = os.path.join(d, f"view_{rows[len(rows) // 2]}_{cols[len(cols) // 2]}.png")
    with open(centre, "rb") as f:
        w, h = struct.unpack(">II", f.read(24)[16:24])
    tmp = tempfile.mkdtemp()
    one, dec = os.path.join(tmp, "one"), os.path.join(tmp, "dec")
    os.makedirs(one)
    os.makedirs(dec)
    shutil.copy(centre, os.path.join(one, "view_00_00.png"))
    return centre, w, h, tmp, one, dec


def main():
    lfw, dirs = sys.argv[1], sys.argv[2:]
    for d in dirs:
        centre, w, h, tmp, one, dec = centre_view(d)
        ours = []
        for bpp in [0.05, 0.1, 0.3, 1.0]:
            s, n = os.path.join(tmp, "s.lfw"), os.path.join(tmp, "d.npy")
            subprocess.run([lfw, "encode", one, "-o", s, "--bpp", str(bpp), "--force"], check=True, capture_output=True)
            subprocess.run([lfw, "decode", s, "-o", n, "--force"], check=True, capture_output=True)
            ours.append((8 * os.path.getsize(s) / (w * h), psnr_yuv(lfw, one, n)))
        av1 = []
        for q in [20, 28, 36, 44, 52, 60]:
            obu = os.path.join(tmp, "a.obu")
            subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-i", os.path.join(one, "view_00_00.png"),
                            "-pix_fmt", "yuv444p", "-c:v", "libaom-av1", "-cpu-used", "6", "-row-mt", "1",
                            "-tiles", "2x2", "-crf", str(q), "-b:v", "0", "-f", "obu", obu], check=True)
            subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-c:v", "libdav1d", "-i", obu,
                            "-pix_fmt", "rgb24", os.path.join(dec, "view_00_00.png")], check=True)
            av1.append((8 * os.path.getsize(obu) / (w * h), psnr_yuv(lfw, one, dec)))
        av1.sort()
        print(f"{d} (centre view {os.path.basename(centre)}, {w} x {h})")
        print("  av1  " + "  ".join(f"{b:.3f} bpp {p:.2f} dB" for b, p in av1))
        for b, p in ours:
            gap = ""
            for (b0, p0), (b1, p1) in zip(av1, av1[1:]):
                if b0 <= b <= b1:
                    t = (math.log(b) - math.log(b0)) / (math.log(b1) - math.log(b0))
                    gap = f", AV1 {p0 + t * (p1 - p0):.2f} dB there: {p - (p0 + t * (p1 - p0)):+.2f} dB"
            print(f"  lfw  {b:.3f} bpp {p:.2f} dB{gap}")
        shutil.rmtree(tmp)


if __name__ == "__main__":
    main()
