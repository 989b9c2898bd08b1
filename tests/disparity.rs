//! Disparity-compensated lifting (lfw §3.6): estimation, round trips,
//! queries, header checks.

mod common;
use lfw::decode::Decoder;
use lfw::field::{LightField, Samples};
use lfw::stream::{encode, EncodeOptions, Header, Limits, Rate};
use lfw::transform::shear::estimate_disparity;
use lfw::transform::Wavelet;
use std::path::Path;

/// A smooth texture (a sum of sinusoids) evaluated anywhere.
fn texture(y: f64, x: f64, ch: usize) -> f64 {
    let c = ch as f64;
    128.0
        + 50.0 * (0.41 * y + 0.3 * c).sin() * (0.37 * x).cos()
        + 30.0 * (0.23 * x - 0.19 * y + c).sin()
        + 20.0 * (0.71 * x + 0.53 * y).cos()
}

/// Views of one textured plane at disparity `p` pixels per view step, by
/// plain geometry: view `(i1, i2)` at pixel `(y, x)` sees the texture at
/// `(y - p0 i1, x - p1 i2)`, so content moves by `+p` per view step.
fn plane(dims: [usize; 4], p: [f64; 2]) -> LightField {
    let [n1, n2, h, w] = dims;
    let mut v = Vec::with_capacity(n1 * n2 * h * w * 3);
    for i1 in 0..n1 {
        for i2 in 0..n2 {
            for y in 0..h {
                for x in 0..w {
                    for ch in 0..3 {
                        let t =
                            texture(y as f64 - p[0] * i1 as f64, x as f64 - p[1] * i2 as f64, ch);
                        v.push(t.round().clamp(0.0, 255.0) as u8);
                    }
                }
            }
        }
    }
    LightField::new(dims, 3, Samples::U8(v)).unwrap()
}

fn opts(step: f32, disparity: Option<[f64; 2]>) -> EncodeOptions {
    EncodeOptions {
        wavelets: [Wavelet::Cdf53, Wavelet::Cdf97],
        rate: Rate::Step(step),
        disparity,
        ..EncodeOptions::default()
    }
}

#[test]
fn estimate_finds_a_fractional_disparity() {
    for p in [[0.625, -1.375], [-0.25, 2.5]] {
        let lf = plane([5, 6, 40, 48], p);
        let e = estimate_disparity(&lf);
        for a in 0..2 {
            let want = p[a] * 8.0;
            assert!(
                (e[a] as f64 - want).abs() <= 1.0,
                "disparity {p:?}: estimated {e:?} eighths"
            );
        }
    }
}

/// Whether the stream is in the hybrid order (lfw §3.6: some but not all
/// camera levels on whole views).
fn hybrid(h: &Header) -> bool {
    let lc = lfw::transform::levels([h.dims[0], h.dims[1], 1, 1]);
    h.camera_levels > 0 && h.camera_levels < lc
}

#[test]
fn compensated_streams_are_smaller_and_queries_equal_the_decode() {
    let dims = [6, 5, 32, 40];
    let lf = plane(dims, [0.625, -0.75]);
    let plain = encode(&lf, &opts(4.0, Some([0.0, 0.0]))).unwrap();
    let comp = encode(&lf, &opts(4.0, None)).unwrap();
    let h = Header::parse(&comp.bytes, &Limits::default()).unwrap();
    assert_eq!(
        h.disparity,
        [5, -6],
        "the estimate is written to the header"
    );
    assert_eq!(h.shear, [0, 0]);
    // The order is the rate proxy's pick; a hybrid one makes the stream 2.2.
    assert_eq!(
        (h.version_major(), h.version_minor),
        (2, if hybrid(&h) { 2 } else { 0 }),
        "a 2.0 stream carries the 1.2 features"
    );
    assert!(
        comp.bytes.len() * 10 < plain.bytes.len() * 7,
        "compensated {} bytes vs plain {}",
        comp.bytes.len(),
        plain.bytes.len()
    );
    let dec = Decoder::new(&comp.bytes).unwrap();
    let m = lfw::metrics::compare(&lf, &dec.decode_field().unwrap()).unwrap();
    let mp = lfw::metrics::compare(
        &lf,
        &Decoder::new(&plain.bytes).unwrap().decode_field().unwrap(),
    )
    .unwrap();
    let (yc, yp) = (m.psnr_yuv.unwrap(), mp.psnr_yuv.unwrap());
    assert!(
        yc > 40.0 && yc > yp - 0.3,
        "PSNR-YUV {yc} dB (plain {yp} dB)"
    );
    let vals = dec.decode_values().unwrap();
    let mut a = [0f32; 3];
    let n = dims.iter().product::<usize>();
    for k in (0..n).step_by(13) {
        let idx = [
            k / (dims[1] * dims[2] * dims[3]),
            (k / (dims[2] * dims[3])) % dims[1],
            (k / dims[3]) % dims[2],
            k % dims[3],
        ];
        dec.query(idx, &mut a).unwrap();
        assert_eq!(a[..], vals[3 * k..3 * k + 3], "query {idx:?}");
    }
}

#[test]
fn explicit_disparity_is_checked() {
    let lf = plane([3, 3, 16, 16], [0.5, 0.5]);
    let haar = EncodeOptions {
        wavelets: [Wavelet::Haar; 2],
        ..opts(4.0, Some([0.5, 0.5]))
    };
    assert!(encode(&lf, &haar).is_err(), "Haar camera axes");
    let lossless97 = EncodeOptions {
        rate: Rate::Lossless,
        wavelets: [Wavelet::Cdf97; 2],
        ..opts(4.0, Some([0.5, 0.5]))
    };
    assert!(encode(&lf, &lossless97).is_err(), "lossless 9/7");
    assert!(encode(&lf, &opts(4.0, Some([f64::NAN, 0.0]))).is_err());
    assert!(encode(&lf, &opts(4.0, Some([100.0, 0.0]))).is_err());
    let both = EncodeOptions {
        shear: Some([1, 1]),
        ..opts(4.0, Some([0.5, 0.5]))
    };
    assert!(encode(&lf, &both).is_err(), "a shear and a disparity");
    // Rounded to eighths of a pixel.
    let e = encode(&lf, &opts(4.0, Some([0.3, -0.2]))).unwrap();
    assert_eq!(
        Header::parse(&e.bytes, &Limits::default())
            .unwrap()
            .disparity,
        [2, -2]
    );
}

/// Rewrites header byte `at` and the header CRC (lfw §3.1).
fn patch(bytes: &[u8], at: usize, v: u8) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[at] = v;
    common::reseal(&mut b, 144);
    b
}

#[test]
fn header_mismatches_are_errors() {
    let lf = plane([3, 3, 16, 16], [0.5, 0.5]);
    let comp = encode(&lf, &opts(4.0, Some([0.5, 0.5]))).unwrap();
    assert!(Decoder::new(&comp.bytes).is_ok());
    // An unknown alignment code.
    assert!(Decoder::new(&patch(&comp.bytes, 63, 2)).is_err());
    // A disparity on Haar camera axes (byte 36 = 0); lossless mode (byte 35
    // = 1) with this lossy stream's 9/7 pixel axes and BT.601 colour.
    assert!(Decoder::new(&patch(&comp.bytes, 36, 0)).is_err());
    assert!(Decoder::new(&patch(&comp.bytes, 35, 1)).is_err());
    // The order's weights (bit 3) without camera levels on whole views; a
    // hybrid count without them, or as large as the camera grid's levels
    // (2 for 3 x 3 views: camera first is bit 2), or with bit 2.
    let base = comp.bytes[63] & 3;
    assert!(comp.bytes[63] & 8 == 8);
    assert!(Decoder::new(&patch(&comp.bytes, 63, base | 8)).is_err());
    assert!(Decoder::new(&patch(&comp.bytes, 63, base | 0x10)).is_err());
    assert!(Decoder::new(&patch(&comp.bytes, 63, base | 8 | 0x20)).is_err());
    assert!(Decoder::new(&patch(&comp.bytes, 63, base | 12 | 0x10)).is_err());
    for order in [8 | 0x10, 12] {
        assert!(
            Decoder::new(&patch(&comp.bytes, 63, base | order)).is_ok(),
            "byte 63 = {}",
            base | order
        );
    }
    // Another decomposition order (the 4D pyramid) decodes to something else.
    let other = patch(&comp.bytes, 63, base);
    let o = Decoder::new(&other).unwrap().decode_values().unwrap();
    let a0 = Decoder::new(&comp.bytes).unwrap().decode_values().unwrap();
    assert!(a0.iter().zip(&o).any(|(x, y)| (x - y).abs() > 1.0));
    // The same stream read without compensation decodes to something else.
    let plain = patch(&comp.bytes, 63, 0);
    let a = Decoder::new(&comp.bytes).unwrap().decode_values().unwrap();
    let b = Decoder::new(&plain).unwrap().decode_values().unwrap();
    assert!(a.iter().zip(&b).any(|(x, y)| (x - y).abs() > 1.0));
}

/// The Lytro capture's README measured content moving by 0.63-0.72 px per
/// view step on both camera axes (block matching, independent of lfw).
#[test]
fn lytro_disparity_matches_block_matching() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/lytro-flowers1");
    if !dir.exists() {
        eprintln!(
            "SKIP lytro_disparity_matches_block_matching: {} is absent",
            dir.display()
        );
        return;
    }
    let lf = lfw::field::open(dir.to_str().unwrap()).unwrap();
    let e = estimate_disparity(&lf);
    for v in e {
        let px = v as f64 / 8.0;
        assert!((0.5..=0.8).contains(&px), "estimated {e:?} eighths");
    }
}

/// Two planes at different depths: rows above `split` at disparity `p`,
/// the rest at `q`, pixels per view step on both camera axes.
fn two_planes(dims: [usize; 4], split: usize, p: f64, q: f64) -> LightField {
    let [n1, n2, h, w] = dims;
    let mut v = Vec::with_capacity(n1 * n2 * h * w * 3);
    for i1 in 0..n1 {
        for i2 in 0..n2 {
            for y in 0..h {
                for x in 0..w {
                    let (d, off) = if y < split { (p, 0.0) } else { (q, 57.0) };
                    for ch in 0..3 {
                        let t =
                            texture(y as f64 - d * i1 as f64 + off, x as f64 - d * i2 as f64, ch);
                        v.push(t.round().clamp(0.0, 255.0) as u8);
                    }
                }
            }
        }
    }
    LightField::new(dims, 3, Samples::U8(v)).unwrap()
}

#[test]
fn a_disparity_map_follows_the_depths_and_pays() {
    let dims = [5, 5, 64, 64];
    let lf = two_planes(dims, 32, 1.5, -1.0);
    let auto = encode(&lf, &opts(4.0, None)).unwrap();
    let h = Header::parse(&auto.bytes, &Limits::default()).unwrap();
    let m = h.disparity_map.clone().expect("a map for two depths");
    // The encoder's one-pass estimate is the two estimates in turn.
    let g = lfw::transform::shear::estimate_disparity(&lf);
    let (g2, maps) = lfw::transform::shear::estimate_alignment(&lf);
    assert_eq!(g, g2);
    assert_eq!(
        maps.iter().find(|x| x.block == 16),
        lfw::transform::shear::estimate_disparity_map(&lf, g).as_ref()
    );
    assert!(
        maps.windows(2).all(|w| w[0].block < w[1].block),
        "candidates finest first"
    );
    // The encoder codes one of the candidates, picked by rate.
    assert!(
        maps.iter().any(|x| x.px == m.px && x.block == m.block),
        "the coded map is a candidate"
    );
    assert_eq!(
        (m.rows, m.cols),
        (64usize.div_ceil(m.block), 64usize.div_ceil(m.block))
    );
    assert_eq!(
        (h.version_major(), h.version_minor),
        (2, 4),
        "a 2.x stream with a map has range-coded map frames read warped: 2.4"
    );
    assert!(h.len > 144, "the map extends the header: {} bytes", h.len);
    // Blocks wholly in one plane (the seam is at row 32) carry its
    // disparity, but for a few at the views' edges, whose reads fall
    // outside; a block's row band is [r * block, (r + 1) * block).
    let (mut good, mut all) = (0, 0);
    for axis in 0..2 {
        for r in 0..m.rows {
            let (y0, y1) = (r * m.block, (r + 1) * m.block);
            let want = if y1 <= 32 - 4 {
                1.5
            } else if y0 >= 32 + 4 {
                -1.0
            } else {
                continue;
            };
            for c in 0..m.cols {
                all += 1;
                good += usize::from((m.px[axis][r * m.cols + c] - want).abs() <= 0.25);
            }
        }
    }
    assert!(
        all > 0 && good * 10 >= all * 9,
        "{good} of {all} blocks of {} px follow their plane",
        m.block
    );
    // One disparity for both planes (explicit: no map) costs more bytes.
    let global = encode(&lf, &opts(4.0, Some([0.25, 0.25]))).unwrap();
    assert!(
        auto.bytes.len() * 10 < global.bytes.len() * 8,
        "map {} bytes vs one disparity {}",
        auto.bytes.len(),
        global.bytes.len()
    );
    let dec = Decoder::new(&auto.bytes).unwrap();
    let y = lfw::metrics::compare(&lf, &dec.decode_field().unwrap())
        .unwrap()
        .psnr_yuv
        .unwrap();
    assert!(y > 40.0, "PSNR-YUV {y} dB");
    let vals = dec.decode_values().unwrap();
    let mut a = [0f32; 3];
    for k in (0..dims.iter().product::<usize>()).step_by(97) {
        let idx = [
            k / (5 * 64 * 64),
            (k / (64 * 64)) % 5,
            (k / 64) % 64,
            k % 64,
        ];
        dec.query(idx, &mut a).unwrap();
        assert_eq!(a[..], vals[3 * k..3 * k + 3], "query {idx:?}");
    }
    // A truncated stream still opens and decodes (prefixes keep the map).
    let cut = &auto.bytes[..h.len + (auto.bytes.len() - h.len) / 2];
    assert!(Decoder::new(cut).unwrap().decode_field().is_ok());
}

#[test]
fn no_finer_map_than_the_depths_need() {
    // The seam at row 32 lies on a block edge of every candidate side, so
    // blocks finer than 16 px buy nothing but header bytes, at any rate
    // (the walk compares the maps at equal error, and a coarser map within
    // 1% of rate at the step is taken).
    let dims = [5, 5, 64, 64];
    let lf = two_planes(dims, 32, 1.5, -1.0);
    for step in [0.25, 1.0, 4.0, 16.0] {
        let e = encode(&lf, &opts(step, None)).unwrap();
        let h = Header::parse(&e.bytes, &Limits::default()).unwrap();
        let m = h.disparity_map.expect("a map for two depths");
        assert!(m.block >= 16, "step {step}: a map of {} px blocks", m.block);
    }
}

#[test]
fn a_corrupt_disparity_map_is_an_error() {
    let lf = two_planes([5, 5, 64, 64], 32, 1.5, -1.0);
    let enc = encode(&lf, &opts(4.0, None)).unwrap();
    let h = Header::parse(&enc.bytes, &Limits::default()).unwrap();
    assert!(h.disparity_map.is_some());
    let hl = h.len;
    // Rewrites bytes of the header and its CRC (at H - 4).
    let patched = |at: usize, v: &[u8]| {
        let mut b = enc.bytes.clone();
        b[at..at + v.len()].copy_from_slice(v);
        common::reseal(&mut b, hl);
        b
    };
    for (what, at, v) in [
        ("block of 3 px", 140, vec![3u8, 0]),
        ("rows disagree", 142, vec![9, 0]),
        ("frame length", 146, vec![1, 0, 0, 0]),
        ("a shear beside the map", 61, vec![1]),
    ] {
        let b = patched(at, &v);
        assert!(Decoder::new(&b).is_err(), "{what}");
        assert!(Header::parse(&b, &Limits::default()).is_err(), "{what}");
    }
    // A garbage frame: zstd's refuses its bytes (2.0-2.2), the range
    // coded one of 2.3 decodes residuals out of range from zeros.
    assert_eq!(h.version_minor, 4);
    let zlen = u32::from_le_bytes(enc.bytes[146..150].try_into().unwrap()) as usize;
    let b = patched(150, &vec![0u8; zlen]);
    assert!(Header::parse(&b, &Limits::default()).is_err(), "zero frame");
    let mut old = h.clone();
    old.version_minor = 0;
    // A 2.0 map is read unwarped (lfw §3.6 "Deeper levels").
    old.disparity_map.as_mut().unwrap().warped = false;
    old.len = old.to_bytes().len();
    let zstd_frame = old.to_bytes();
    assert_eq!(zstd_frame[150..154], [0x28, 0xb5, 0x2f, 0xfd], "2.0: zstd");
    assert_eq!(
        Header::parse(&zstd_frame, &Limits::default())
            .unwrap()
            .disparity_map,
        old.disparity_map,
        "the same map either way"
    );
    let mut g = zstd_frame.clone();
    g[150..154].copy_from_slice(&[0xde, 0xad, 0xbe, 0xef]);
    let crc = crc32fast::hash(&g[..old.len - 4]);
    let at = old.len - 4;
    g[at..at + 4].copy_from_slice(&crc.to_le_bytes());
    assert!(
        Header::parse(&g, &Limits::default()).is_err(),
        "garbage zstd frame"
    );
    // Header bytes without the map's: truncated.
    assert!(Decoder::new(&enc.bytes[..150]).is_err());
}

/// On the Lytro capture (uniform disparity) the encoder picks the
/// camera-first order, which codes it far better than the 4D pyramid did
/// (session 3: 0.0937 bpp at 34.3 dB PSNR-YUV with the pyramid at step 32;
/// camera first 0.0723 bpp at 40.1 dB; with separable weights 40.9 dB at
/// that rate).
#[test]
fn lytro_codes_camera_first() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/lytro-flowers1");
    if !dir.exists() {
        eprintln!("SKIP lytro_codes_camera_first: {} is absent", dir.display());
        return;
    }
    let lf = lfw::field::open(dir.to_str().unwrap()).unwrap();
    let enc = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Bpp(0.0723),
            ..opts(32.0, None)
        },
    )
    .unwrap();
    let h = Header::parse(&enc.bytes, &Limits::default()).unwrap();
    // Camera first (the grid's 4 levels) on whole views: the rate proxy's
    // pick on this capture.
    assert!(
        h.camera_levels >= 4 && h.separable_weights && h.compensated(),
        "camera levels {}",
        h.camera_levels
    );
    let y = lfw::metrics::compare(
        &lf,
        &Decoder::new(&enc.bytes).unwrap().decode_field().unwrap(),
    )
    .unwrap()
    .psnr_yuv
    .unwrap();
    let bpp = enc.stats.bpp;
    assert!(bpp < 0.0731 && y > 40.5, "{bpp} bpp at {y} dB");
}

/// Lossless mode compensates with the reversible 5/3 (lfw §3.6): bit-exact,
/// and fewer bytes than the whole-pixel shear on a fractional disparity.
#[test]
fn lossless_compensated_streams_are_exact_and_smaller() {
    let dims = [6, 5, 32, 40];
    let lf = plane(dims, [0.625, -0.75]);
    let lossless = |disparity| EncodeOptions {
        rate: Rate::Lossless,
        wavelets: [Wavelet::Cdf53; 2],
        disparity,
        // The transform's gain, measured with the version 1 coder.
        coder: lfw::stream::Coder::Range,
        ..EncodeOptions::default()
    };
    let comp = encode(&lf, &lossless(None)).unwrap();
    let plain = encode(&lf, &lossless(Some([0.0, 0.0]))).unwrap();
    let h = Header::parse(&comp.bytes, &Limits::default()).unwrap();
    assert!(h.compensated(), "auto compensates in lossless mode too");
    let dec = Decoder::new(&comp.bytes).unwrap();
    let out = dec.decode_field().unwrap();
    assert_eq!(out.samples(), lf.samples(), "bit-exact");
    let mut a = [0f32; 3];
    dec.query([3, 2, 17, 29], &mut a).unwrap();
    let o = lf.offset([3, 2, 17, 29]);
    let Samples::U8(v) = lf.samples() else {
        unreachable!()
    };
    assert_eq!(a, [v[o] as f32, v[o + 1] as f32, v[o + 2] as f32]);
    assert!(
        comp.bytes.len() * 10 < plain.bytes.len() * 9,
        "compensated {} bytes vs plain {}",
        comp.bytes.len(),
        plain.bytes.len()
    );
}

/// The map search on small views, whose candidate shifts reach past the
/// view, neither panics nor returns a map that does not fit.
#[test]
fn map_search_on_small_views_is_safe() {
    for side in [8, 12, 16, 20] {
        let dims = [4, 4, side, side];
        let lf = two_planes(dims, side / 2, 3.0, -2.0);
        let (_, maps) = lfw::transform::shear::estimate_alignment(&lf);
        for m in &maps {
            m.validate(dims).unwrap();
        }
        let e = encode(&lf, &opts(2.0, None)).unwrap();
        assert!(Decoder::new(&e.bytes).unwrap().decode_values().is_ok());
    }
}

/// A textured background at disparity 0 behind a square moving `+4` px per
/// view step along `d2` (camera axis `x2`), drawn by plain geometry: view
/// `i2` shows the square at columns `16 + 4 i2 .. 32 + 4 i2`, rows 16..32.
fn occluder(dims: [usize; 4]) -> Vec<f32> {
    let [n1, n2, h, w] = dims;
    let mut v = Vec::with_capacity(n1 * n2 * h * w);
    for _ in 0..n1 {
        for i2 in 0..n2 {
            for y in 0..h {
                for x in 0..w {
                    let x0 = 16 + 4 * i2;
                    let fg = (16..32).contains(&y) && (x0..x0 + 16).contains(&x);
                    v.push(if fg {
                        texture(y as f64 + 40.0, (x - 4 * i2) as f64 * 1.7, 1) as f32
                    } else {
                        texture(y as f64, x as f64, 0) as f32
                    });
                }
            }
        }
    }
    v
}

/// Where one neighbour view does not see what a block of the predicted
/// view shows, the block is predicted from the other alone (lfw §3.6): the
/// background strip the square uncovers on its left is hidden in the lower
/// view and seen in the higher, the strip it covers on its right the reverse.
#[test]
fn one_sided_blocks_follow_an_occluding_edge() {
    use lfw::transform::{DisparityMap, Side};
    let dims = [1, 3, 48, 64];
    let plane = occluder(dims);
    let (rows, cols) = (12, 16);
    let map = DisparityMap {
        warped: false,
        block: 4,
        rows,
        cols,
        px: [vec![0.0; rows * cols], vec![0.0; rows * cols]],
        camera_levels: 0,
        sides: [Vec::new(), Vec::new()],
    };
    let sides = lfw::transform::shear::estimate_sides(&plane, dims, &map, 0.9);
    assert!(sides[0].is_empty(), "one view on x1: nothing to choose");
    let s = &sides[1];
    assert_eq!(s.len(), rows * cols);
    // View 1 shows the square at columns 20..36: background columns 16..20
    // (block column 4) are under the square in view 0 and clear in view 2;
    // columns 36..40 (block column 9) the other way round.
    for r in 4..8 {
        assert_eq!(s[r * cols + 4], Side::Higher, "row {r} left strip");
        assert_eq!(s[r * cols + 9], Side::Lower, "row {r} right strip");
    }
    // Rows the square never reaches see the same background in all views.
    for r in (0..4).chain(8..rows) {
        for c in 0..cols {
            assert_eq!(s[r * cols + c], Side::Both, "block {r},{c}");
        }
    }
}

/// One-sided blocks travel in the map's header extension: they round-trip,
/// the stream decodes to the same values as its in-memory transform says,
/// and a bad side code or frame is an error.
#[test]
fn one_sided_maps_round_trip_and_bad_ones_are_errors() {
    use lfw::transform::Side;
    let lf = two_planes([5, 5, 64, 64], 32, 1.5, -1.0);
    let enc = encode(&lf, &opts(4.0, None)).unwrap();
    let mut h = Header::parse(&enc.bytes, &Limits::default()).unwrap();
    let m = h.disparity_map.as_mut().unwrap();
    let n = m.rows * m.cols;
    m.sides = [
        (0..n)
            .map(|b| [Side::Both, Side::Lower, Side::Higher][b % 3])
            .collect(),
        Vec::new(),
    ];
    // The range-coded frames of 2.3 round trip.
    h.len = h.to_bytes().len();
    let coded = Header::parse(&h.to_bytes(), &Limits::default()).unwrap();
    let cm = coded.disparity_map.as_ref().unwrap();
    let hm = h.disparity_map.as_ref().unwrap();
    assert_eq!((&cm.px, &cm.sides[0]), (&hm.px, &hm.sides[0]));
    assert!(cm.sides[1].iter().all(|&s| s == Side::Both));
    // The zstd frames of 2.1 do too (a 2.1 map is read unwarped); the
    // damage below is done to them.
    h.version_minor = 1;
    h.disparity_map.as_mut().unwrap().warped = false;
    h.len = h.to_bytes().len();
    let bytes = h.to_bytes();
    let back = Header::parse(&bytes, &Limits::default()).unwrap();
    let bm = back.disparity_map.as_ref().unwrap();
    assert_eq!(bm.sides[0], h.disparity_map.as_ref().unwrap().sides[0]);
    // An axis with no side given reads as both neighbours everywhere.
    assert!(bm.sides[1].iter().all(|&s| s == Side::Both));
    // The sides frame is the last thing before the CRC: replace it with
    // one that holds a code 3.
    let hl = bytes.len();
    let zlen = u32::from_le_bytes(bytes[146..150].try_into().unwrap()) as usize;
    let mut codes = vec![0u8; 2 * n];
    codes[5] = 3;
    let z = zstd::bulk::compress(&codes, 3).unwrap();
    let mut bad = bytes[..150 + zlen].to_vec();
    bad.extend_from_slice(&(z.len() as u32).to_le_bytes());
    bad.extend_from_slice(&z);
    bad.extend_from_slice(&[0; 4]);
    let len = bad.len() as u32;
    bad[12..16].copy_from_slice(&len.to_le_bytes());
    let crc = crc32fast::hash(&bad[..bad.len() - 4]);
    let at = bad.len() - 4;
    bad[at..].copy_from_slice(&crc.to_le_bytes());
    let e = Header::parse(&bad, &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("side code"), "{e}");
    // A sides frame length that overruns the header.
    let mut over = bytes.clone();
    let so = 150 + zlen;
    over[so..so + 4].copy_from_slice(&(1u32 << 20).to_le_bytes());
    common::reseal(&mut over, hl);
    assert!(Header::parse(&over, &Limits::default()).is_err());
}

/// Version 2 streams with camera levels on whole views weight each
/// position as their order does (byte 63 bit 3, lfw §3.6: the product of
/// its camera and pixel pyramid weights on those levels); the bit is what
/// the decoder goes by, a hybrid order needs it, and a version 1 stream
/// may not set it.
#[test]
fn ordered_streams_weight_by_their_order() {
    let lf = plane([6, 5, 32, 40], [0.625, -0.75]);
    let v2 = encode(&lf, &opts(4.0, None)).unwrap();
    let h = Header::parse(&v2.bytes, &Limits::default()).unwrap();
    assert!(
        h.camera_levels > 0 && h.separable_weights,
        "one disparity: camera levels on whole views, {}",
        h.camera_levels
    );
    assert_eq!(v2.bytes[63] & 8, 8);
    let dec = Decoder::new(&v2.bytes).unwrap().decode_field().unwrap();
    let y = lfw::metrics::compare(&lf, &dec).unwrap().psnr_yuv.unwrap();
    assert!(y > 40.0, "PSNR-YUV {y}");
    // Without the bit the same coefficients are weighted as the 4D
    // pyramid's: other values.
    let hl = h.len;
    let mut off = v2.bytes.clone();
    off[63] &= !8;
    common::reseal(&mut off, hl);
    if hybrid(&h) {
        assert!(Decoder::new(&off).is_err(), "a hybrid order without bit 3");
        // Camera first with the 4D weights: other values.
        off[63] = (v2.bytes[63] & 3) | 4;
        common::reseal(&mut off, hl);
    }
    let other = Decoder::new(&off).unwrap().decode_values().unwrap();
    assert_ne!(
        other,
        Decoder::new(&v2.bytes).unwrap().decode_values().unwrap()
    );
    // Version 1 (the range coder) keeps the 4D weights and refuses the bit.
    let v1 = encode(
        &lf,
        &EncodeOptions {
            coder: lfw::stream::Coder::Range,
            ..opts(4.0, None)
        },
    )
    .unwrap();
    let h1 = Header::parse(&v1.bytes, &Limits::default()).unwrap();
    assert!(h1.camera_levels == 3 && !h1.separable_weights);
    let mut b = v1.bytes.clone();
    b[63] |= 8;
    common::reseal(&mut b, h1.len);
    let e = Header::parse(&b, &Limits::default()).unwrap_err();
    assert!(e.to_string().contains("version 2"), "{e}");
}

/// A focal plane at disparity 0 over most of the view and a nearer plane
/// at +2 px per view step below it: no one disparity beats none, yet a map
/// pays (lfw §3.6), and the encoder, weighing it against no compensation,
/// codes it.
#[test]
fn a_map_compensates_depths_around_a_focal_plane_at_zero() {
    let dims = [5, 5, 64, 64];
    let lf = two_planes(dims, 40, 0.0, 2.0);
    assert_eq!(estimate_disparity(&lf), [0, 0], "the focal plane dominates");
    let auto = encode(&lf, &opts(4.0, None)).unwrap();
    let h = Header::parse(&auto.bytes, &Limits::default()).unwrap();
    assert!(h.disparity_map.is_some() && h.disparity == [0, 0] && h.shear == [0, 0]);
    let plain = encode(&lf, &opts(4.0, Some([0.0, 0.0]))).unwrap();
    let psnr = |b: &[u8]| {
        let f = Decoder::new(b).unwrap().decode_field().unwrap();
        lfw::metrics::compare(&lf, &f).unwrap().psnr_yuv.unwrap()
    };
    let (pa, pp) = (psnr(&auto.bytes), psnr(&plain.bytes));
    assert!(
        auto.bytes.len() * 10 < plain.bytes.len() * 9 && pa > pp - 0.3,
        "map {} bytes at {pa} dB, plain {} at {pp}",
        auto.bytes.len(),
        plain.bytes.len()
    );
}

/// lfw §3.6 "Deeper levels", against plain geometry: a textured bar 8 px
/// wide moves `D` = 12 px per view step over a still textured background,
/// three views along `x2`. The map holds the disparity of what view 1
/// (the first level's odd view) shows per 4-px block: `D` on the bar's
/// columns 36-43 there. The second camera level predicts view 2 from view
/// 0, two steps apart. View 2 shows background on those columns (its bar
/// is at 48-55), and so does view 0 (its bar is at 24-31): read per block
/// of view 2's own pixels they would take `D` and read view 0 24 px away;
/// read warped they take what view 1 shows 12 px back (background, 0) and
/// read view 0 in place, exactly. (The bar's own columns in view 2 read 0
/// either way.) The second level's detail view (camera index 1 after
/// camera first) holds far less energy warped.
#[test]
fn a_warped_map_follows_the_bar_at_the_second_camera_level() {
    use lfw::transform::{forward_f32_compensated, DisparityMap};
    const D: usize = 12;
    let (h, w, x0, bar) = (32usize, 96usize, 24usize, 8usize);
    let dims = [1, 3, h, w];
    let at = |v: usize, y: usize, x: usize| -> f32 {
        let start = x0 + D * v;
        if (start..start + bar).contains(&x) {
            texture(y as f64, (x - start) as f64, 1) as f32
        } else {
            texture(y as f64 * 0.7, x as f64, 2) as f32
        }
    };
    let base: Vec<f32> = (0..3)
        .flat_map(|v| (0..h).flat_map(move |y| (0..w).map(move |x| at(v, y, x))))
        .collect();
    let block = 4;
    let (rows, cols) = (h / block, w / block);
    // What view 1 shows at each block's centre.
    let px1: Vec<f32> = (0..rows * cols)
        .map(|b| {
            let cx = (b % cols) * block + block / 2;
            if (x0 + D..x0 + D + bar).contains(&cx) {
                D as f32
            } else {
                0.0
            }
        })
        .collect();
    let energy = |warped: bool| -> f64 {
        let map = DisparityMap {
            block,
            rows,
            cols,
            px: [vec![0.0; rows * cols], px1.clone()],
            camera_levels: 9,
            sides: [Vec::new(), Vec::new()],
            warped,
        };
        let mut p = base.clone();
        forward_f32_compensated(
            &mut p,
            dims,
            [
                Wavelet::Cdf53,
                Wavelet::Cdf53,
                Wavelet::Cdf97,
                Wavelet::Cdf97,
            ],
            &map,
        )
        .unwrap();
        p[h * w..2 * h * w]
            .iter()
            .map(|&v| (v as f64).powi(2))
            .sum()
    };
    let (plain, warped) = (energy(false), energy(true));
    eprintln!("second-level detail energy {warped:.0} warped, {plain:.0} per block");
    assert!(
        warped < 0.75 * plain,
        "second-level detail energy {warped:.0} warped against {plain:.0}"
    );
}
