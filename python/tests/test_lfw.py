"""The Python bindings: round trips, queries, prefixes, renders, errors."""

import math
import pathlib

import numpy as np
import pytest

import lfw

ROOT = pathlib.Path(__file__).resolve().parents[2]
PERSPECTIVE = ROOT / "formats" / "benches" / "perspective.toml"
REFOCUS = ROOT / "formats" / "benches" / "refocus.toml"


def psnr(a, b, peak=255.0):
    mse = np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2)
    return math.inf if mse == 0 else 10 * math.log10(peak * peak / mse)


@pytest.fixture(scope="module")
def field():
    """A smooth 4 x 5 x 24 x 32 RGB field whose views shift 1 px per view
    step (a plane at one disparity, -1 px in the README's convention): uint8."""
    n1, n2, n3, n4 = 4, 5, 24, 32
    i1, i2, y, x = np.meshgrid(
        np.arange(n1), np.arange(n2), np.arange(n3), np.arange(n4), indexing="ij"
    )
    u, v = y + i1, x + i2
    base = 128 + 60 * np.sin(u / 5.0) * np.cos(v / 7.0) + 2.0 * (u + v)
    rgb = np.stack([base, 0.8 * base + 20, 255 - base], axis=-1)
    return np.clip(np.round(rgb), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def lossy(field):
    return lfw.encode(field, step=2.0)


@pytest.fixture(scope="module")
def lossless(field):
    return lfw.encode(field, lossless=True)


def test_lossless_round_trip_is_bit_exact(field, lossless):
    s = lfw.open(lossless)
    assert s.shape == field.shape
    assert s.dtype == "uint8"
    out = s.decode()
    assert out.dtype == np.uint8
    assert out.shape == field.shape
    np.testing.assert_array_equal(out, field)
    assert s.header["mode"] == "lossless"
    assert s.usage["complete"] is True


def test_lossy_round_trip_within_psnr(field, lossy, lossless):
    out = lfw.open(lossy).decode()
    p = psnr(out, field)
    # Step 2 on smooth content: well above 35 dB, but not exact.
    assert 35.0 < p < math.inf, p
    assert len(lossy) < len(lossless)


def test_gray_four_dimensional_array_gets_one_channel():
    a = (np.arange(2 * 3 * 8 * 8) % 251).astype(np.uint8).reshape(2, 3, 8, 8)
    s = lfw.open(lfw.encode(a, lossless=True))
    assert s.shape == (2, 3, 8, 8, 1)
    np.testing.assert_array_equal(s.decode()[..., 0], a)


def test_uint16_and_float32_round_trip(field):
    a16 = field.astype(np.uint16) * 200
    s = lfw.open(lfw.encode(a16, lossless=True))
    assert s.dtype == "uint16"
    np.testing.assert_array_equal(s.decode(), a16)
    f = field.astype(np.float32) / 255.0
    out = lfw.open(lfw.encode(f, psnr=40.0)).decode()
    assert out.dtype == np.float32
    assert psnr(out, f, peak=1.0) > 35.0


def test_encode_to_a_file_returns_figures(tmp_path, field):
    out = tmp_path / "f.lfw"
    st = lfw.encode(field, out, bpp=1.0)
    assert out.stat().st_size == st["bytes"]
    n = field.shape[0] * field.shape[1] * field.shape[2] * field.shape[3]
    assert st["bpp"] == pytest.approx(8 * st["bytes"] / n)
    assert st["bpp"] <= 1.0
    s = lfw.open(out)
    assert s.nbytes == st["bytes"]
    assert s.to_bytes() == out.read_bytes()
    # A path as a str, a spec string as the source.
    st2 = lfw.encode("synth:planes@2,2,8,8", str(tmp_path / "p.lfw"), quality=60)
    assert st2["bytes"] > 0


def test_region_equals_crop_of_decode(lossy):
    s = lfw.open(lossy)
    full = s.decode()
    lo, hi = (1, 0, 3, 5), (3, 4, 20, 29)
    r = s.region(lo, hi)
    assert r.shape == (2, 4, 17, 24, 3)
    np.testing.assert_array_equal(r, full[1:3, 0:4, 3:20, 5:29])
    with pytest.raises(lfw.LfwError, match="bad region"):
        s.region((0, 0, 0, 0), (5, 5, 24, 32))


@pytest.mark.parametrize("coder", ["embedded", "haar-range"])
def test_sample_equals_decode_at_the_indices(field, coder):
    if coder == "embedded":
        data = lfw.encode(field, step=3.0)
    else:
        data = lfw.encode(field, wavelet="haar", coder="range", lossless=True)
    s = lfw.open(data)
    full = s.decode()
    rng = np.random.default_rng(7)
    idx = np.stack([rng.integers(0, n, 500) for n in field.shape[:4]], axis=1)
    v = s.sample(idx)
    assert v.shape == (500, 3)
    assert v.dtype == full.dtype
    np.testing.assert_array_equal(v, full[idx[:, 0], idx[:, 1], idx[:, 2], idx[:, 3]])
    # Any integer dtype, or a list.
    np.testing.assert_array_equal(s.sample(idx.astype(np.int32)), v)
    np.testing.assert_array_equal(s.sample(idx[:2].tolist()), v[:2])
    with pytest.raises(IndexError):
        s.sample(np.array([[0, 0, 0, 32]]))
    with pytest.raises(ValueError):
        s.sample(np.zeros((3, 3), np.int64))


def test_prefix_is_worse_but_finite(field, lossy):
    s = lfw.open(lossy)
    full = psnr(s.decode(), field)
    half = s.prefix(len(lossy) // 2)
    assert half.nbytes == len(lossy) // 2
    assert half.shape == s.shape
    assert half.usage["bytes"] <= len(lossy) // 2
    assert half.usage["complete"] is False
    out = half.decode()
    assert np.isfinite(out.astype(np.float64)).all()
    p = psnr(out, field)
    assert 10.0 < p < full, (p, full)
    # A shorter prefix is no better.
    q = psnr(s.prefix(len(lossy) // 5).decode(), field)
    assert q <= p
    with pytest.raises(lfw.LfwError):
        s.prefix(len(lossy) + 1)


def test_render_shape_and_values(field, lossless, lossy):
    img = lfw.render(field, PERSPECTIVE, size=(40, 30))
    assert img.shape == (30, 40, 3)
    assert img.dtype == np.uint8
    assert img.std() > 5, "a flat image: the render missed the field"
    # A lossless stream renders exactly as its field; a lossy one closely.
    np.testing.assert_array_equal(lfw.render(lfw.open(lossless), PERSPECTIVE, size=(40, 30)), img)
    np.testing.assert_array_equal(lfw.render(lossless, str(PERSPECTIVE), size=(40, 30)), img)
    assert psnr(lfw.render(lossy, PERSPECTIVE, size=(40, 30)), img) > 30.0
    # Float fields render to float32 in their range; the bench as TOML text.
    f = field.astype(np.float32) / 255.0
    imf = lfw.render(f, PERSPECTIVE.read_text(), size=(40, 30), aa="none")
    assert imf.dtype == np.float32
    assert np.isfinite(imf).all()
    assert 0.0 <= imf.min() and imf.max() <= 1.0
    assert imf.std() > 0.01
    # Refocusing with an aperture: the field's disparity is sharper than the
    # opposite one. Its content moves to lower pixel indices as the view
    # index grows (value(i1, y) = f(y + i1)): disparity -1 in the README's
    # convention.
    sharp = {}
    for d in (1.0, -1.0):
        im = lfw.render(field, REFOCUS, size=(40, 30), aperture_samples=8, focus_disparity=d)
        assert im.shape == img.shape
        sharp[d] = np.abs(np.diff(im.astype(np.float64), axis=1)).mean()
    assert sharp[-1.0] > 1.1 * sharp[1.0], sharp
    with pytest.raises(lfw.LfwError, match="first element must be a transport"):
        lfw.render(field, PERSPECTIVE, focus_depth=2.0)


def test_render_from_a_stream_file(tmp_path, field):
    p = tmp_path / "f.lfw"
    lfw.encode(field, p, lossless=True)
    img = lfw.render(str(p), PERSPECTIVE, size=(16, 16))
    np.testing.assert_array_equal(img, lfw.render(field, PERSPECTIVE, size=(16, 16)))


def test_corrupt_bytes_raise_lfw_error(lossless):
    with pytest.raises(lfw.LfwError, match="bad magic"):
        lfw.open(b"certainly not a light field stream")
    with pytest.raises(lfw.LfwError):
        lfw.open(lossless[:10])
    bad = bytearray(lossless)
    bad[len(bad) // 2] ^= 0xFF
    with pytest.raises(lfw.LfwError):
        lfw.open(bytes(bad)).decode()
    assert issubclass(lfw.LfwError, Exception)


def test_bad_arguments(tmp_path, field):
    with pytest.raises(lfw.LfwError, match="at most one"):
        lfw.encode(field, bpp=1.0, lossless=True)
    with pytest.raises(lfw.LfwError, match="unknown wavelet"):
        lfw.encode(field, wavelet="db4")
    with pytest.raises(TypeError, match="uint8, uint16 or float32"):
        lfw.encode(field.astype(np.float64))
    with pytest.raises(lfw.LfwError, match="shape"):
        lfw.encode(np.zeros((4, 4, 4), np.uint8))
    with pytest.raises(lfw.LfwError):
        lfw.open(tmp_path / "missing.lfw")
    with pytest.raises(lfw.LfwError, match="no such file"):
        lfw.render(field, "missing.toml")
    with pytest.raises(lfw.LfwError):
        lfw.render(field, "[camera]\npixels = [0, 0]\n")
