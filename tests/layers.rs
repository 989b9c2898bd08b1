//! Quality layers (lfw §4.4): a layered stream decodes to exactly the
//! single-layer stream at the final step, every chunk-boundary prefix
//! decodes with quality growing, point queries agree with the full decode,
//! and bad layer counts are errors.
mod common;

use common::{lfw_cli, mse};
use lfw::decode::{DecodeOptions, Decoder};
use lfw::field::LightField;
use lfw::stream::lazy::LazyDecoder;
use lfw::stream::reader;
use lfw::stream::{encode, Coder, EncodeOptions, Limits, Rate};
use lfw::Error;

/// Smooth waves plus noise, 8-bit, odd sizes on some axes (edge nodes).
fn field(dims: [usize; 4], c: usize) -> LightField {
    common::waves_u8(
        dims,
        c,
        &common::Waves {
            seed: 0x1a7e,
            mean: 128.0,
            a: 60.0,
            a_view: 0.7,
            a_freq: 0.45,
            b: 35.0,
            b_view: 0.5,
            b_freq: 0.3,
            noise: 21,
        },
    )
}

/// Largest eigenvalue of `M^-T M^-1` for the inverse BT.601 YCbCr matrix
/// `M^-1 = [[1, 0, 1.402], [1, -0.344136, -0.714136], [1, 1.772, 0]]`
/// (power iteration by hand): RGB squared error per YCbCr squared error, at most.
const YCBCR_GAIN: f64 = 4.75;

fn opts(step: f32, layers: usize, coder: Coder) -> EncodeOptions {
    EncodeOptions {
        rate: Rate::Step(step),
        chunk_nodes: 7,
        coder,
        layers,
        // A fixed chroma ratio: the automatic one depends on the step, and
        // layer 0 is compared with an encode at its own (coarser) step.
        chroma: Some(1.0),
        ..EncodeOptions::haar_tree()
    }
}

#[test]
fn layered_full_decode_equals_single_layer_at_the_final_step() {
    let lf = field([5, 6, 12, 10], 3);
    use lfw::transform::Wavelet::{Cdf97, Haar};
    for (coder, wavelets, shear) in [
        (Coder::Zstd, [Haar; 2], Some([0, 0])),
        (Coder::Range, [Haar; 2], Some([1, -1])),
        (Coder::Zstd, [Haar, Cdf97], None),
    ] {
        let o = |step, layers| EncodeOptions {
            wavelets,
            shear,
            ..opts(step, layers, coder)
        };
        for step in [2.0f32, 7.5] {
            let one = encode(&lf, &o(step, 1)).unwrap();
            let single = Decoder::new(&one.bytes).unwrap().decode_values().unwrap();
            for layers in [2, 4, 6] {
                let enc = encode(&lf, &o(step, layers)).unwrap();
                assert_eq!(enc.bytes[60] as usize, layers);
                assert_eq!(enc.stats.layer_bytes.len(), layers);
                assert_eq!(
                    *enc.stats.layer_bytes.last().unwrap(),
                    enc.bytes.len() as u64
                );
                let dec = Decoder::new(&enc.bytes).unwrap();
                assert!(dec.usage().complete);
                assert_eq!(dec.usage().layers_complete, layers);
                let vals = dec.decode_values().unwrap();
                // The same indices at the same step: the same values, bit for bit.
                assert_eq!(
                    vals, single,
                    "{coder:?} {wavelets:?} step {step} layers {layers}"
                );
                // And within the quantiser's bound: MSE < step^2 per YCbCr
                // channel, times the largest eigenvalue of M^-T M^-1 of the
                // inverse BT.601 matrix (4.749, computed by hand) in RGB.
                let m = mse(&vals, &lf);
                assert!(
                    m < YCBCR_GAIN * (step * step) as f64,
                    "mse {m} at step {step}"
                );
            }
        }
    }
}

#[test]
fn layer_zero_is_the_encode_at_the_coarse_step() {
    let lf = field([4, 4, 8, 8], 3);
    let layered = encode(&lf, &opts(1.5, 4, Coder::Zstd)).unwrap();
    let coarse = encode(&lf, &opts(1.5 * 8.0, 1, Coder::Zstd)).unwrap();
    let end0 = layered.stats.layer_bytes[0] as usize;
    let a = Decoder::new(&layered.bytes[..end0]).unwrap();
    assert_eq!(a.usage().layers_complete, 1);
    // The header holds layer 0's step; the stats the final one.
    assert_eq!(a.header().steps[..3], [12.0; 3]);
    assert_eq!(layered.stats.step, 1.5);
    // A reader that predates layers sees layer 0 as a single-layer stream
    // (byte 60 ignored; here cleared, with T and K those of layer 0) and
    // decodes it to the same values.
    let mut old = layered.bytes[..end0].to_vec();
    let idx = reader::scan(&old, &Limits::default(), false).unwrap();
    let nodes: u64 = idx.chunks.iter().map(|c| c.header.nodes).sum();
    old[60] = 0;
    old[128..136].copy_from_slice(&nodes.to_le_bytes());
    old[136..140].copy_from_slice(&(idx.chunks.len() as u32).to_le_bytes());
    let crc = crc32fast::hash(&old[..140]);
    old[140..144].copy_from_slice(&crc.to_le_bytes());
    let o = Decoder::new(&old).unwrap();
    assert!(o.usage().complete);
    assert_eq!(o.decode_values().unwrap(), a.decode_values().unwrap());
    assert_eq!(
        Decoder::new(&layered.bytes[..end0 - 1])
            .unwrap()
            .usage()
            .layers_complete,
        0
    );
    let b = Decoder::new(&coarse.bytes).unwrap();
    let (va, vb) = (a.decode_values().unwrap(), b.decode_values().unwrap());
    // Floor of the index at step 1.5 halved three times vs the index at 12:
    // equal except within an ulp of a bin edge.
    let differ = va.iter().zip(&vb).filter(|(x, y)| x != y).count();
    assert!(differ * 100 <= va.len(), "{differ} of {} differ", va.len());
    // The coarse layer costs what the coarse stream costs (chunk by chunk
    // the same records; only the layer bytes of the chunk headers differ).
    let diff = end0 as i64 - coarse.bytes.len() as i64;
    assert!(
        diff.abs() * 50 <= coarse.bytes.len() as i64,
        "{end0} vs {}",
        coarse.bytes.len()
    );
}

#[test]
fn every_chunk_prefix_decodes_and_quality_never_drops() {
    let lf = field([4, 6, 8, 8], 3);
    let enc = encode(&lf, &opts(1.0, 4, Coder::Zstd)).unwrap();
    let index = reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
    assert!(index.complete);
    let mut ends: Vec<usize> = vec![index.header.len];
    ends.extend(index.chunks.iter().map(|c| c.end() as usize));
    let mut last = f64::INFINITY;
    let mut layer_seen = 0;
    for (i, &end) in ends.iter().enumerate() {
        // Cut inside the next chunk too: the partial chunk is ignored.
        for cut in [end, (end + 30).min(enc.bytes.len())] {
            let d = Decoder::new(&enc.bytes[..cut]).unwrap();
            assert_eq!(d.usage().chunks as usize, i);
            assert_eq!(d.usage().bytes as usize, end);
        }
        let d = Decoder::new(&enc.bytes[..end]).unwrap();
        let m = mse(&d.decode_values().unwrap(), &lf);
        // Refining one coefficient can move it away from its true value
        // (the reconstruction offset is below the bin centre), and the
        // inverse YCbCr matrix spreads a chroma error over RGB, so allow a
        // rise of 2 % of the MSE per chunk; at layer ends it must fall.
        assert!(m <= last * 1.02, "chunk {i}: mse {m} after {last}");
        if d.usage().layers_complete > layer_seen {
            layer_seen = d.usage().layers_complete;
        }
        last = last.min(m);
    }
    assert_eq!(layer_seen, 4);
    // At the layer ends the MSE falls strictly, and after all four it is
    // within the final step's bound.
    let mut at_ends = Vec::new();
    for &e in &enc.stats.layer_bytes {
        at_ends.push(mse(
            &Decoder::new(&enc.bytes[..e as usize])
                .unwrap()
                .decode_values()
                .unwrap(),
            &lf,
        ));
    }
    for w in at_ends.windows(2) {
        assert!(w[1] < w[0], "{at_ends:?}");
    }
    assert!(*at_ends.last().unwrap() < YCBCR_GAIN);
}

#[test]
fn point_queries_equal_the_full_decode_on_layered_streams_and_prefixes() {
    let lf = field([5, 6, 9, 8], 3);
    // With a view shear (lfw §3.5): queries remap, the full decode un-permutes.
    let o = EncodeOptions {
        shear: Some([1, 1]),
        ..opts(2.0, 5, Coder::Range)
    };
    let enc = encode(&lf, &o).unwrap();
    assert_eq!(enc.bytes[61..63], [1, 1]);
    let d = lf.dims();
    let c = 3;
    for cut in [
        enc.bytes.len(),
        enc.stats.layer_bytes[2] as usize + 200,
        enc.stats.layer_bytes[0] as usize,
    ] {
        let dec = Decoder::new(&enc.bytes[..cut]).unwrap();
        let full = dec.decode_values().unwrap();
        let mut rng = common::Rng(7);
        let idx: Vec<[usize; 4]> = (0..500)
            .map(|_| [0, 1, 2, 3].map(|k| rng.below(d[k])))
            .collect();
        let mut out = vec![0f32; idx.len() * c];
        dec.query_batch(&idx, &mut out).unwrap();
        for (j, i) in idx.iter().enumerate() {
            let o = (((i[0] * d[1] + i[1]) * d[2] + i[2]) * d[3] + i[3]) * c;
            for ch in 0..c {
                // The chain walk and the full inverse round differently.
                assert!(
                    (out[j * c + ch] - full[o + ch]).abs() <= 1e-5 * 255.0,
                    "cut {cut} {i:?} {ch}: {} vs {}",
                    out[j * c + ch],
                    full[o + ch]
                );
            }
        }
        let reg = dec.decode_region([1, 2, 3, 0], [4, 5, 9, 8]).unwrap();
        let f = dec.decode_field().unwrap();
        assert!((reg.get([0, 0, 0, 0], 1) - f.get([1, 2, 3, 0], 1)).abs() <= 1.0);
    }
}

/// The header with byte 60 set to `v` and its CRC fixed.
fn with_layer_byte(bytes: &[u8], v: u8) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[60] = v;
    let crc = crc32fast::hash(&b[..140]);
    b[140..144].copy_from_slice(&crc.to_le_bytes());
    b
}

#[test]
fn bad_layer_counts_and_orders_are_errors() {
    let lf = field([4, 4, 8, 8], 3);
    let enc = encode(&lf, &opts(2.0, 3, Coder::Zstd)).unwrap();
    for v in [17u8, 100, 255] {
        let b = with_layer_byte(&enc.bytes, v);
        assert!(
            matches!(Decoder::new(&b), Err(Error::Format { offset: 60, .. })),
            "{v}"
        );
    }
    // Fewer layers than the chunks claim: a chunk of a layer that does not exist.
    let b = with_layer_byte(&enc.bytes, 2);
    assert!(matches!(Decoder::new(&b), Err(Error::Format { .. })));
    // A single-layer header (0 or 1) over layered chunks.
    for v in [0, 1] {
        assert!(Decoder::new(&with_layer_byte(&enc.bytes, v)).is_err());
    }
    // Layers in lossless mode: rejected by the encoder and the reader.
    let lossless = EncodeOptions {
        rate: Rate::Lossless,
        layers: 2,
        ..EncodeOptions::haar_tree()
    };
    assert!(matches!(encode(&lf, &lossless), Err(Error::Param(_))));
    let ll = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Lossless,
            ..EncodeOptions::haar_tree()
        },
    )
    .unwrap();
    assert!(matches!(
        Decoder::new(&with_layer_byte(&ll.bytes, 2)),
        Err(Error::Format { offset: 60, .. })
    ));
    for layers in [0, 17] {
        assert!(matches!(
            encode(&lf, &opts(2.0, layers, Coder::Zstd)),
            Err(Error::Param(_))
        ));
    }
    // The chunk-lazy reader says what to use instead.
    match LazyDecoder::new(&enc.bytes[..]) {
        Err(Error::Param(m)) => assert!(m.contains("in-memory decoder"), "{m}"),
        other => panic!("{other:?}"),
    }
    let mut inc = lfw::stream::incremental::IncrementalDecoder::default();
    match inc.feed(&enc.bytes) {
        Err(Error::Param(m)) => assert!(m.contains("in-memory decoder"), "{m}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn single_layer_streams_are_unchanged() {
    let lf = field([3, 5, 6, 7], 3);
    let a = encode(&lf, &opts(3.0, 1, EncodeOptions::haar_tree().coder)).unwrap();
    let b = encode(
        &lf,
        &EncodeOptions {
            rate: Rate::Step(3.0),
            chunk_nodes: 7,
            chroma: Some(1.0),
            ..EncodeOptions::haar_tree()
        },
    )
    .unwrap();
    assert_eq!(a.bytes, b.bytes);
    // Byte 60 (layers) stays 0; 61-62 are the view shear (lfw §3.5).
    assert_eq!(a.bytes[60], 0);
    assert!(a.stats.layer_bytes.is_empty());
}

/// A layered stream says minor version 1 (lfw §3.1, bytes 10-11), the
/// version that introduced layers, so a 1.0 reader (which stops at layer 1's
/// root chunk, §4.4) is told; a single-layer unsheared stream stays at 0.
#[test]
fn layered_streams_say_minor_version_1() {
    let lf = field([3, 5, 6, 7], 3);
    let minor = |b: &[u8]| u16::from_le_bytes([b[10], b[11]]);
    // No shear (the other 1.1 feature, which says minor 1 by itself) and
    // no disparity (1.2, minor 2).
    let unsheared = |layers| EncodeOptions {
        shear: Some([0, 0]),
        disparity: Some([0.0, 0.0]),
        ..opts(3.0, layers, Coder::Range)
    };
    for layers in [2, 3] {
        let e = encode(&lf, &unsheared(layers)).unwrap();
        assert_eq!(&e.bytes[61..63], &[0, 0], "no shear");
        assert_eq!(minor(&e.bytes), 1, "{layers} layers");
        let h = lfw::stream::Header::parse(&e.bytes, &Limits::default()).unwrap();
        assert_eq!((h.version_minor, h.layers), (1, layers));
    }
    let e = encode(&lf, &unsheared(1)).unwrap();
    assert_eq!(minor(&e.bytes), 0, "single layer, no shear");
    // Layers do not lower the minor version of a 1.2 feature.
    let e = encode(
        &lf,
        &EncodeOptions {
            wavelets: [lfw::transform::Wavelet::Cdf53; 2],
            disparity: Some([1.0, 0.0]),
            ..unsheared(2)
        },
    )
    .unwrap();
    assert_eq!(e.bytes[60], 2, "two layers");
    assert_eq!(minor(&e.bytes), 2, "layers with a disparity");
}

/// Damaged layered streams: strict decoding fails cleanly, salvage decodes,
/// and no corruption panics.
#[test]
fn damaged_layered_streams_fail_cleanly_or_salvage() {
    let lf = field([4, 4, 8, 8], 3);
    let enc = encode(&lf, &opts(2.0, 3, Coder::Range)).unwrap();
    let salvage = DecodeOptions {
        salvage: true,
        ..DecodeOptions::default()
    };
    let index = reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
    // Flip a payload byte of a chunk of layer 1: strict fails, salvage loses it.
    let ch = index.chunks.iter().find(|c| c.header.layer == 1).unwrap();
    let mut b = enc.bytes.clone();
    b[ch.payload_range().start] ^= 0x40;
    assert!(matches!(Decoder::new(&b), Err(Error::Checksum { .. })));
    let d = Decoder::with_options(&b, salvage).unwrap();
    assert_eq!(d.usage().lost_chunks, vec![ch.offset]);
    assert!(!d.usage().complete);
    let m = mse(&d.decode_values().unwrap(), &lf);
    assert!(m.is_finite() && m < 200.0, "{m}");
    // Random byte flips anywhere: an error or a decode, never a panic.
    let mut rng = common::Rng(3);
    for _ in 0..300 {
        let mut b = enc.bytes.clone();
        for _ in 0..1 + rng.below(3) {
            let p = 144 + rng.below(b.len() - 144);
            b[p] ^= 1 << rng.below(8);
        }
        for o in [DecodeOptions::default(), salvage] {
            if let Ok(d) = Decoder::with_options(&b, o) {
                let _ = d.decode_values();
            }
        }
    }
}

fn json_of(o: &std::process::Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap()
}

/// `encode --layers`, then `decode --bytes` at the end of layer 0 equals
/// the encode at the coarse step (within an ulp-edge fraction of samples),
/// `render --bytes` and `progressive` take layered streams.
#[test]
fn cli_encode_layers_decode_render_and_progressive_prefixes() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let src = "synth:planes@4,4,32,32";
    let j = json_of(&lfw_cli(
        p,
        &[
            "encode",
            src,
            "-o",
            "l.lfw",
            "--step",
            "2",
            "--layers",
            "4",
            "--json",
            "--wavelet",
            "haar",
            "--coder",
            "range",
        ],
        None,
    ));
    let ends: Vec<u64> = j["layer_bytes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(ends.len(), 4);
    assert_eq!(ends[3], j["bytes"].as_u64().unwrap());
    // --layers 1 prints no layer_bytes; 17 and --lossless are refused.
    let j1 = json_of(&lfw_cli(
        p,
        &[
            "encode",
            src,
            "-o",
            "s.lfw",
            "--step",
            "2",
            "--json",
            "--wavelet",
            "haar",
            "--coder",
            "range",
        ],
        None,
    ));
    assert!(j1.get("layer_bytes").is_none());
    assert!(j1["bytes"].as_u64().unwrap() < ends[3]);
    for bad in [
        &["--layers", "17", "--step", "2"][..],
        &["--layers", "2", "--lossless"][..],
    ] {
        let mut a = vec!["encode", src, "-o", "bad.lfw", "--coder", "range"];
        a.extend_from_slice(bad);
        let o = lfw_cli(p, &a, None);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
    }
    let b0 = ends[0].to_string();
    let dj = json_of(&lfw_cli(
        p,
        &["decode", "l.lfw", "-o", "l0.npy", "--bytes", &b0, "--json"],
        None,
    ));
    assert_eq!(dj["bytes_used"].as_u64(), Some(ends[0]));
    assert_eq!(dj["layers_complete"].as_u64(), Some(1));
    json_of(&lfw_cli(
        p,
        &[
            "encode",
            src,
            "-o",
            "c.lfw",
            "--step",
            "16",
            "--json",
            "--wavelet",
            "haar",
            "--coder",
            "range",
        ],
        None,
    ));
    json_of(&lfw_cli(
        p,
        &["decode", "c.lfw", "-o", "c.npy", "--json"],
        None,
    ));
    let cj = json_of(&lfw_cli(p, &["compare", "c.npy", "l0.npy", "--json"], None));
    assert!(cj["max_abs_error"].as_f64().unwrap() <= 1.0, "{cj}");
    let bench = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/formats/benches/perspective.toml"
    );
    let rj = json_of(&lfw_cli(
        p,
        &[
            "render", "l.lfw", "--bench", bench, "--size", "32x32", "-o", "r.png", "--bytes", &b0,
            "--json",
        ],
        None,
    ));
    assert_eq!(rj["bytes_used"].as_u64(), Some(ends[0]));
    let pj = json_of(&lfw_cli(
        p,
        &[
            "progressive",
            "l.lfw",
            "--bench",
            bench,
            "-o",
            "frames",
            "--json",
        ],
        None,
    ));
    let frames = pj["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 7);
    let last = frames.last().unwrap();
    assert_eq!(last["bytes_used"].as_u64(), Some(ends[3]));
    // The whole stream renders the full-stream frame: infinite PSNR
    // (serde_json writes it as null); the 1 % prefix a finite one.
    assert!(last["psnr_full"].is_null(), "{last}");
    assert!(frames[0]["psnr_full"].as_f64().is_some_and(f64::is_finite));
}

/// Odd dims (9 views) give subband weights other than 1 in weighted mode
/// (lfw §3.3): the merged layers must be dequantised with them too.
#[test]
fn layered_decode_with_odd_dims_equals_single_layer() {
    let lf = field([5, 3, 9, 6], 3);
    use lfw::transform::Wavelet;
    for wavelets in [[Wavelet::Haar; 2], [Wavelet::Cdf53, Wavelet::Cdf97]] {
        let o = |layers| EncodeOptions {
            wavelets,
            ..opts(2.0, layers, Coder::Range)
        };
        let one = encode(&lf, &o(1)).unwrap();
        let three = encode(&lf, &o(3)).unwrap();
        assert_eq!(
            Decoder::new(&three.bytes).unwrap().decode_values().unwrap(),
            Decoder::new(&one.bytes).unwrap().decode_values().unwrap(),
            "{wavelets:?}"
        );
    }
}
