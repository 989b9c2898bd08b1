"""The `lfw demo` table from Python: speed against error of renders from the
raw samples, from the whole stream and from a prefix of it.

    python python/examples/demo.py                      # synth:planes@9,9,128,128
    python python/examples/demo.py ../shared/data/hci-antinous --prefix 5

Like `lfw demo`: encode at the default (cdf53 x cdf97, quality 75), render
SIZE x SIZE pixels through the paper's perspective camera
(formats/benches/perspective.toml), and give each render's PSNR against
the render of the raw samples. Render times are the median of 3 after one
warm-up; the stream rows add one "open + first render" column, which counts
the decode (a stream with CDF axes is decoded whole once, as `lfw render`
does, then sampled).
"""

import argparse
import pathlib
import statistics
import sys
import tempfile
import time

import numpy as np

import lfw

ROOT = pathlib.Path(__file__).resolve().parents[2]
PERSPECTIVE = ROOT / "formats" / "benches" / "perspective.toml"


def psnr_u8(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return None if mse == 0 else 10 * np.log10(255.0**2 / mse)


def timed(f):
    t = time.perf_counter()
    r = f()
    return r, time.perf_counter() - t


def render_timed(source, size):
    """(image, seconds of the first call, median seconds of 3 more)."""
    img, first = timed(lambda: lfw.render(source, PERSPECTIVE, size=(size, size)))
    times = [timed(lambda: lfw.render(source, PERSPECTIVE, size=(size, size)))[1] for _ in range(3)]
    return img, first, statistics.median(times)


def fmt_time(s):
    return "" if s is None else (f"{s * 1e3:.1f} ms" if s < 1 else f"{s:.2f} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("source", nargs="?", default="synth:planes@9,9,128,128")
    ap.add_argument("--size", type=int, default=256, help="frame side in pixels")
    ap.add_argument("--prefix", type=float, default=10.0, help="percent of the stream's bytes")
    a = ap.parse_args(argv)
    if not 0 < a.prefix <= 100:
        ap.error("--prefix must be in (0, 100]")

    rows = []
    field, t = timed(lambda: lfw.load(a.source))
    n1, n2, n3, n4, c = field.shape
    rays = n1 * n2 * n3 * n4
    rows.append((f"load {a.source} {n1}x{n2}x{n3}x{n4} x {c} channels", field.nbytes, None, t, None, ""))

    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "scene.lfw"
        stats, t = timed(lambda: lfw.encode(field, path))
        data = path.read_bytes()
    stream = lfw.open(data)
    rows.append(("encode (cdf53 x cdf97, quality 75)", len(data), stats["bpp"], t, None, stats["psnr_estimate"]))

    px = f"{a.size}x{a.size}"
    direct, _, t_direct = render_timed(field, a.size)
    rows.append((f"render {px} from the raw samples", None, None, t_direct, None, "reference"))

    full, first, t_full = render_timed(lfw.open(data), a.size)
    rows.append((f"render {px} from the whole stream", len(data), 8 * len(data) / rays, t_full, first, psnr_u8(full, direct)))

    n = min(len(data), round(len(data) * a.prefix / 100))
    part_stream = stream.prefix(n)
    used = part_stream.usage["bytes"]
    part, first, t_part = render_timed(part_stream, a.size)
    rows.append((f"render {px} from a {a.prefix:g}% prefix", used, 8 * used / rays, t_part, first, psnr_u8(part, direct)))

    print(f"{'step':<52} {'bytes':>10} {'bpp':>8} {'time':>10} {'first':>10} {'error':>10}")
    for what, nbytes, bpp, t, first, err in rows:
        if isinstance(err, (float, np.floating)):
            err = f"{err:.1f} dB"
        elif err is None:
            err = "identical"
        print(
            f"{what:<52} {'' if nbytes is None else nbytes:>10} "
            f"{'' if bpp is None else f'{bpp:.3f}':>8} {fmt_time(t):>10} {fmt_time(first):>10} {err:>10}"
        )
    print(
        "(error: PSNR against the render from the raw samples; encode: the encoder's "
        "estimate for the whole field; first: the first render, with the decode it needs)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
