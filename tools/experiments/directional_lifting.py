#!/usr/bin/env python3
"""What direction-adaptive lifting on the pixel axes would buy one view.

Issue 15's gap to AV1 is intra coding (docs/DISPARITY.md, "Where hci-dino
loses"): one view coded by lfw is 0.5-2.4 dB behind AV1 intra. This sketch
measures the candidate fix before any format work: the 2D CDF 9/7 lifting
of the centre view's luma (5 levels, the separable pyramid lfw uses on the
pixel axes) against the same lifting with a direction per block (adaptive
directional lifting, Ding, Wu and Xu, IEEE TIP 2007; Chang and Girod, IEEE
TIP 2007): each lifting step of the vertical pass reads the rows above and
below along a line of slope `s` pixels per row (`s` in quarter pixels up to
+-4, Lanczos-3 interpolation, lfw's compensation filter), and the
horizontal pass does the same with columns; `s` per 16 x 16 block of each
level, picked by the L1 norm of the residual of a linear prediction along the
slope (the 5/3 predict step) plus
the direction's bits. Both are perfectly invertible, so distortion is
measured on the decoded view.

Rate is a proxy: the zeroth-order entropy of each subband's deadzone
indices (steps divided by the subband's synthesis norm, offset 0.375 as
lfw), plus the directions' entropy per level for the adaptive one. The
same proxy scores both transforms, so the difference is the transform's.

    python3 tools/experiments/directional_lifting.py ../shared/data/hci-dino ../shared/data/hci-antinous ../shared/data/blender-shop ../shared/data/lytro-flowers1

Needs numpy and pillow. A sketch of the transform alone, not the codec.
"""
import glob
import sys

import numpy as np
from PIL import Image

A, B, C, D = -1.586134342, -0.05298011854, 0.8829110762, 0.4435068522
K = 1.149604398
LEVELS, BLOCK = 5, 16
SHIFTS = [q / 4 for q in range(-16, 17)]


def centre_luma(folder):
    names = sorted(glob.glob(f"{folder}/view_*_*.png"))
    rows = 1 + max(int(n[-9:-7]) for n in names)
    cols = 1 + max(int(n[-6:-4]) for n in names)
    a = np.asarray(
        Image.open(f"{folder}/view_{rows // 2:02d}_{cols // 2:02d}.png").convert("RGB")
    )
    return a.astype(np.float64) @ [0.299, 0.587, 0.114]


def lanczos(x):
    x = np.asarray(x, dtype=np.float64)
    out = np.sinc(x) * np.sinc(x / 3)
    return np.where(np.abs(x) < 3, out, 0.0)


def read(rows, t):
    """rows[i, j + t[i, j]] by Lanczos-3, columns clamped to the row."""
    n, w = rows.shape
    x = np.arange(w)[None, :] + t
    x0 = np.floor(x)
    f = x - x0
    x0 = x0.astype(int)
    out = np.zeros_like(rows)
    ii = np.arange(n)[:, None]
    whole = f == 0
    for k in range(-2, 4):
        wk = np.where(whole, 1.0 * (k == 0), lanczos(f - k))
        out += wk * rows[ii, np.clip(x0 + k, 0, w - 1)]
    return out


def lift(x, s, forward=True):
    """One level of 9/7 lifting along axis 0 of `x`, each step reading the
    other phase along slope `s` (per even-row pixel of the output: the
    direction of the block the updated sample lies in). Returns (low, high)
    when forward, else the image from (low, high) = x."""
    if forward:
        e, o = x[0::2].copy(), x[1::2].copy()
    else:
        e, o = x[0].copy(), x[1].copy()
    ne, no = len(e), len(o)
    se = s[0::2][:ne] if s is not None else None
    so = s[1::2][:no] if s is not None else None

    def nb_e(i_shift, t):
        # e[i + i_shift] for odd row i; past the end the mirror is e[i].
        rows = e[np.minimum(np.arange(no) + i_shift, ne - 1)]
        return rows if t is None else read(rows, t)

    def nb_o(i_shift, t):
        # o[i + i_shift] for even row i; the mirrors are o[0] before the
        # start and o[i - 1] past the end.
        idx = np.arange(ne) + i_shift
        idx = np.where(idx < 0, 0, idx)
        idx = np.where(idx >= no, no - 1, idx)
        rows = o[idx]
        return rows if t is None else read(rows, t)

    def pred(c):
        return c * (nb_e(0, None if so is None else -so) + nb_e(1, None if so is None else so))

    def upd(c):
        return c * (nb_o(-1, None if se is None else -se) + nb_o(0, None if se is None else se))

    if forward:
        o += pred(A)
        e += upd(B)
        o += pred(C)
        e += upd(D)
        return e / K, o * K
    e, o = e * K, o / K
    e -= upd(D)
    o -= pred(C)
    e -= upd(B)
    o -= pred(A)
    x = np.empty((ne + no,) + e.shape[1:])
    x[0::2], x[1::2] = e, o
    return x


def pick(x, penalty):
    """A slope per BLOCK x BLOCK block of `x` for the lifting along axis 0:
    the L1 residual of the linear prediction along it plus `penalty` times the
    direction's bits; the map per pixel and the indices per block."""
    h, w = x.shape
    bh, bw = -(-h // BLOCK), -(-w // BLOCK)
    e, o = x[0::2], x[1::2]
    no = len(o)
    idx = np.minimum(np.arange(no) + 1, len(e) - 1)
    costs = []
    for s in SHIFTS:
        t = np.full((no, w), s)
        r = np.abs(o - 0.5 * (read(e[:no], -t) + read(e[idx], t)))
        full = np.zeros((h, w))
        full[1::2] = r
        pad = np.zeros((bh * BLOCK, bw * BLOCK))
        pad[:h, :w] = full
        c = pad.reshape(bh, BLOCK, bw, BLOCK).sum(axis=(1, 3))
        costs.append(c + penalty * (1.0 if s == 0 else 5.0))
    best = np.argmin(np.stack(costs), axis=0)
    sl = np.array(SHIFTS)[best]
    per_px = np.repeat(np.repeat(sl, BLOCK, axis=0), BLOCK, axis=1)[:h, :w]
    return per_px, best


def analyse(img, adaptive, penalty):
    """The 2D pyramid: per level the vertical lift of the low image, then the
    horizontal lift of both halves. Returns the subbands and the maps."""
    bands, maps = [], []
    low = img
    for _ in range(LEVELS):
        sv, iv = pick(low, penalty) if adaptive else (None, None)
        lo, hi = lift(low, sv)
        out = []
        for part in (lo, hi):
            sh, ih = pick(part.T, penalty) if adaptive else (None, None)
            a, b = lift(part.T, sh)
            out.append((a.T, b.T, sh, ih))
        (ll, lh, s1, i1), (hl, hh, s2, i2) = out
        bands.append((lh, hl, hh))
        maps.append((sv, s1, s2, [iv, i1, i2]))
        low = ll
    return low, bands, maps


def synthesise(low, bands, maps):
    for (lh, hl, hh), (sv, s1, s2, _) in zip(reversed(bands), reversed(maps)):
        lo = lift((low.T, lh.T), s1, forward=False).T
        hi = lift((hl.T, hh.T), s2, forward=False).T
        low = lift((lo, hi), sv, forward=False)
    return low


def norms(shape):
    """Synthesis L2 norm of each subband (an impulse at its middle)."""
    z = np.zeros(shape)
    low, bands, maps = analyse(z, False, 0)
    out = []

    def unit(sel):
        l2, b2 = np.zeros_like(low), [tuple(np.zeros_like(b) for b in t) for t in bands]
        if sel is None:
            l2[l2.shape[0] // 2, l2.shape[1] // 2] = 1
        else:
            lv, k = sel
            b = b2[lv][k]
            b[b.shape[0] // 2, b.shape[1] // 2] = 1
        return np.sqrt((synthesise(l2, b2, maps) ** 2).sum())

    out_low = unit(None)
    for lv in range(LEVELS):
        out.append([unit((lv, k)) for k in range(3)])
    return out_low, out


def entropy_bits(q):
    _, counts = np.unique(q, return_counts=True)
    p = counts / counts.sum()
    return -(counts * np.log2(p)).sum()


def code(img, adaptive, step, nl, nb):
    penalty = step * 1.0
    low, bands, maps = analyse(img, adaptive, penalty)
    bits = 0.0

    def q(c, n):
        nonlocal bits
        d = step / n
        qi = np.sign(c) * np.floor(np.abs(c) / d)
        bits += entropy_bits(qi)
        return np.sign(qi) * (np.abs(qi) + 0.375) * d * (qi != 0)

    low_hat = q(low, nl)
    bands_hat = [tuple(q(b, nb[lv][k]) for k, b in enumerate(t)) for lv, t in enumerate(bands)]
    if adaptive:
        for _, _, _, idxs in maps:
            for i in idxs:
                bits += entropy_bits(i)
    rec = synthesise(low_hat, bands_hat, maps)
    mse = ((rec - img) ** 2).mean()
    return bits / img.size, 10 * np.log10(255 ** 2 / mse)


def at_rate(points, r):
    """PSNR at rate `r`, linear in log rate between measured points."""
    points = sorted(points)
    rs = np.log([p[0] for p in points])
    ps = [p[1] for p in points]
    if not rs[0] <= np.log(r) <= rs[-1]:
        return None
    return float(np.interp(np.log(r), rs, ps))


def main():
    steps = [2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64]
    print("| field (centre view, luma) | 0.1 bpp | 0.2 bpp | 0.5 bpp | 1 bpp |")
    print("|---|---:|---:|---:|---:|")
    for folder in sys.argv[1:]:
        img = centre_luma(folder)
        h, w = img.shape
        img = img[: h - h % 32, : w - w % 32]
        nl, nb = norms(img.shape)
        # Check: the adaptive transform inverts exactly.
        low, bands, maps = analyse(img, True, 8.0)
        err = np.abs(synthesise(low, bands, maps) - img).max()
        assert err < 1e-6, err
        base = [code(img, False, s, nl, nb) for s in steps]
        adl = [code(img, True, s, nl, nb) for s in steps]
        cells = []
        for r in (0.1, 0.2, 0.5, 1.0):
            a, b = at_rate(base, r), at_rate(adl, r)
            cells.append("-" if a is None or b is None else f"{b - a:+.2f} ({a:.2f})")
        name = folder.rstrip("/").split("/")[-1]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
