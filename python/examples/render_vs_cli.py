"""Python's lfw.render against the CLI's `lfw render`, same stream, same bench.

    cargo build --release
    target/release/lfw encode ../shared/data/hci-antinous -o antinous.lfw
    python python/examples/render_vs_cli.py antinous.lfw

Alternates the two (so both see the same machine load), 7 times each, and
prints the median wall time of each: the CLI's as a process (spawn, read,
decode, render, PNG), Python's as the call (open, decode, render).
"""

import argparse
import pathlib
import statistics
import subprocess
import tempfile
import time

import lfw

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("stream", help="a .lfw file")
    ap.add_argument("--bench", default=str(ROOT / "formats" / "benches" / "perspective.toml"))
    ap.add_argument("--lfw", default=str(ROOT / "target" / "release" / "lfw"), help="the CLI binary")
    ap.add_argument("--runs", type=int, default=7)
    a = ap.parse_args()
    cli, py = [], []
    with tempfile.TemporaryDirectory() as tmp:
        png = str(pathlib.Path(tmp) / "cli.png")
        for _ in range(a.runs):
            t = time.perf_counter()
            cmd = [a.lfw, "render", a.stream, "--bench", a.bench, "-o", png, "--force"]
            subprocess.run(cmd, check=True, stderr=subprocess.DEVNULL)
            cli.append(time.perf_counter() - t)
            t = time.perf_counter()
            img = lfw.render(a.stream, a.bench)
            py.append(time.perf_counter() - t)
            print(f"cli {cli[-1]:.3f} s   python {py[-1]:.3f} s   {img.shape}", flush=True)
    c, p = statistics.median(cli), statistics.median(py)
    print(f"median: cli {c:.3f} s, python {p:.3f} s, python / cli = {p / c:.3f}")


if __name__ == "__main__":
    main()
