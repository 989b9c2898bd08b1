//! Conformance streams in `formats/vectors/`: small `.lfw` files and a
//! manifest of what a decoder must make of each (formats/vectors/README.md).
//!
//! `cargo test --test conformance` decodes every file and compares it with
//! the manifest. `LFW_BLESS=1 cargo test --test conformance` regenerates the
//! files and the manifest from the deterministic fields below; do that only
//! on purpose (a format change), since a later lfw must keep decoding the
//! committed files exactly as recorded.

mod common;

use common::{field_u8, opts};
use lfw::decode::{DecodeOptions, Decoder};
use lfw::field::{LightField, Samples};
use lfw::stream::reader::scan;
use lfw::stream::{encode, Coder, EncodeOptions, Limits, Rate};
use lfw::transform::Wavelet;
use lfw::Error;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("formats/vectors")
}

/// The decoded samples as bytes: u8 as they are, u16 and f32 little-endian.
fn sample_bytes(lf: &LightField) -> Vec<u8> {
    match lf.samples() {
        Samples::U8(v) => v.clone(),
        Samples::U16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        Samples::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

/// SHA-256 of a whole vector file, as 64 hex digits. Not CRC-32: the CRC of
/// bytes followed by their own CRC-32 (the header, lfw §3.1 byte 140) is a
/// constant, so a file CRC-32 cannot see a header change that keeps the
/// header CRC valid.
fn file_sha256(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Whether `bytes` are the file that the manifest entry `v` records.
fn is_recorded_file(v: &Value, bytes: &[u8]) -> bool {
    v["bytes"].as_u64() == Some(bytes.len() as u64)
        && v["file_sha256"].as_str() == Some(file_sha256(bytes).as_str())
}

/// CRC-32 (ISO-HDLC, as in lfw §1.3) of the decoded samples, as 8 hex digits.
fn decoded_crc(lf: &LightField) -> String {
    format!("{:08x}", crc32fast::hash(&sample_bytes(lf)))
}

fn error_kind(e: &Error) -> (&'static str, Option<u64>) {
    match e {
        Error::Truncated { offset, .. } => ("truncated", Some(*offset)),
        Error::Format { offset, .. } => ("format", Some(*offset)),
        Error::Checksum { offset, .. } => ("checksum", Some(*offset)),
        Error::Limit { .. } => ("limit", None),
        _ => ("other", None),
    }
}

fn wavelet_name(w: Wavelet) -> &'static str {
    match w {
        Wavelet::Haar => "haar",
        Wavelet::Cdf53 => "cdf53",
        Wavelet::Cdf97 => "cdf97",
    }
}

/// A field that is zero but for a small bright box, so pruning (lfw §5.3)
/// removes most of the tree.
fn sparse_field() -> LightField {
    let dims = [4, 4, 8, 8];
    let n: usize = dims.iter().product();
    let v: Vec<u8> = (0..n)
        .map(|i| {
            let (d2, d1) = (i % 8, (i / 8) % 8);
            if (2..4).contains(&d1) && (5..7).contains(&d2) && i / 64 == 5 {
                250
            } else {
                128
            }
        })
        .collect();
    LightField::new(dims, 1, Samples::U8(v)).unwrap()
}

fn u16_field() -> LightField {
    let f = field_u8([2, 4, 8, 6], 1, 4);
    let Samples::U8(v) = f.samples() else {
        unreachable!()
    };
    let w = v
        .iter()
        .enumerate()
        .map(|(i, &x)| (x as u16) << 8 | (i as u16 * 37) & 0xff)
        .collect();
    LightField::new(f.dims(), 1, Samples::U16(w)).unwrap()
}

/// Views of textured planes moving by `p` pixels per view step on both
/// camera axes above row `split` and by `q` below (lfw §3.6 vectors).
fn two_depths(dims: [usize; 4], split: usize, p: f64, q: f64) -> LightField {
    let [n1, n2, h, w] = dims;
    let mut v = Vec::with_capacity(n1 * n2 * h * w);
    for i1 in 0..n1 {
        for i2 in 0..n2 {
            for y in 0..h {
                for x in 0..w {
                    let (d, off) = if y < split { (p, 0.0) } else { (q, 31.0) };
                    let (yy, xx) = (y as f64 - d * i1 as f64 + off, x as f64 - d * i2 as f64);
                    let t = 128.0
                        + 60.0 * (0.45 * yy).sin() * (0.33 * xx).cos()
                        + 30.0 * (0.8 * xx + 0.2 * yy).sin();
                    v.push(t.round().clamp(0.0, 255.0) as u8);
                }
            }
        }
    }
    LightField::new(dims, 1, Samples::U8(v)).unwrap()
}

/// What each vector is made of: name, description, field, rate, wavelets.
fn sources() -> Vec<(&'static str, &'static str, LightField, Rate, [Wavelet; 2])> {
    use Wavelet::*;
    vec![
        (
            "haar-lossy",
            "u8 RGB 4x4x8x8, Haar, quality 60",
            field_u8([4, 4, 8, 8], 3, 1),
            Rate::Quality(60),
            [Haar, Haar],
        ),
        (
            "cdf53-lossy",
            "u8 grey 4x4x8x8, CDF 5/3 float, quality 60",
            field_u8([4, 4, 8, 8], 1, 7),
            Rate::Quality(60),
            [Cdf53, Cdf53],
        ),
        (
            "cdf97-lossy",
            "u8 grey 4x4x8x8, CDF 9/7, quality 60",
            field_u8([4, 4, 8, 8], 1, 5),
            Rate::Quality(60),
            [Cdf97, Cdf97],
        ),
        (
            "mixed-lossy",
            "u8 grey 3x3x8x8, Haar on x1x2, CDF 9/7 on d1d2, quality 70",
            field_u8([3, 3, 8, 8], 1, 11),
            Rate::Quality(70),
            [Haar, Cdf97],
        ),
        (
            "haar-lossless",
            "u8 RGB 4x4x4x8, S-transform, YCoCg-R",
            field_u8([4, 4, 4, 8], 3, 2),
            Rate::Lossless,
            [Haar, Haar],
        ),
        (
            "cdf53-lossless",
            "u16 grey 2x4x8x6, reversible 5/3",
            u16_field(),
            Rate::Lossless,
            [Cdf53, Cdf53],
        ),
        (
            "odd-sized",
            "u8 grey 3x5x7x9 (odd on every axis), Haar, quality 70",
            field_u8([3, 5, 7, 9], 1, 3),
            Rate::Quality(70),
            [Haar, Haar],
        ),
        (
            "rgb-lossy-range",
            "u8 RGB 4x4x8x8, CDF 5/3 on x1x2, CDF 9/7 on d1d2, quality 60, range coder",
            field_u8([4, 4, 8, 8], 3, 9),
            Rate::Quality(60),
            [Cdf53, Cdf97],
        ),
        (
            "disparity-map",
            "u8 grey 3x3x32x32, two planes at disparities +1.5 and -1.0 px per view step: CDF 5/3 x 9/7 with a 2x2 disparity map (lfw §3.6, byte 63 = 2, 4D pyramid order), quality 40",
            two_depths([3, 3, 32, 32], 16, 1.5, -1.0),
            Rate::Quality(40),
            [Cdf53, Cdf97],
        ),
        (
            "disparity-lossless",
            "u8 grey 4x3x16x16, one plane at 0.625 px per view step: reversible 5/3 with one disparity, camera-first order (lfw §3.6, byte 63 = 5)",
            two_depths([4, 3, 16, 16], 16, 0.625, 0.625),
            Rate::Lossless,
            [Cdf53, Cdf53],
        ),
        (
            "pruned",
            "u8 grey 4x4x8x8, flat but for a 2x2 box in one view: most nodes pruned",
            sparse_field(),
            Rate::Quality(80),
            [Haar, Haar],
        ),
    ]
}

/// Writes every vector and the manifest.
fn bless() {
    let d = dir();
    std::fs::create_dir_all(&d).unwrap();
    let mut entries = Vec::new();
    let mut haar_lossy = Vec::new();
    for (name, what, field, rate, w) in sources() {
        // zstd payloads (coder 0) but for the `-range` vector (coder 1, lfw §4.2a).
        let coder = if name.ends_with("-range") {
            Coder::Range
        } else {
            Coder::Zstd
        };
        let o = EncodeOptions {
            coder,
            ..opts(rate, w)
        };
        let bytes = encode(&field, &o).unwrap().bytes;
        let dec = Decoder::new(&bytes).unwrap();
        let h = dec.header();
        let file = format!("{name}.lfw");
        std::fs::write(d.join(&file), &bytes).unwrap();
        entries.push(json!({
            "file": file,
            "what": what,
            "bytes": bytes.len(),
            "file_sha256": file_sha256(&bytes),
            "dims": h.dims,
            "channels": h.channels,
            "wavelets": w.map(wavelet_name),
            "mode": if rate == Rate::Lossless { "lossless" } else { "lossy" },
            "nodes": h.total_nodes,
            "full_nodes": h.layout().full_nodes(),
            "chunks": h.total_chunks,
            "complete": true,
            "source_crc32": decoded_crc(&field),
            "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
        }));
        if name == "haar-lossy" {
            haar_lossy = bytes;
        }
    }
    let chunks = scan(&haar_lossy, &Limits::default(), false).unwrap().chunks;
    // Truncated: cut in the middle of a chunk's payload, past half the stream.
    let cut = chunks
        .iter()
        .find(|c| c.offset as usize > haar_lossy.len() / 2)
        .unwrap();
    let t = &haar_lossy[..cut.offset as usize + 44 + cut.header.payload_len as usize / 2];
    let dec = Decoder::new(t).unwrap();
    std::fs::write(d.join("truncated.lfw"), t).unwrap();
    entries.push(json!({
        "file": "truncated.lfw",
        "what": format!("haar-lossy.lfw cut inside chunk {} ({} of {} bytes): a prefix decodes to the complete chunks before the cut", cut.index, t.len(), haar_lossy.len()),
        "bytes": t.len(),
        "file_sha256": file_sha256(t),
        "complete": false,
        "chunks_used": dec.usage().chunks,
        "bytes_used": dec.usage().bytes,
        "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
    }));
    // Corrupt payload: one bit of a middle chunk's payload.
    let mid = &chunks[chunks.len() / 2];
    let mut c = haar_lossy.clone();
    c[mid.payload_range().start + 3] ^= 0x08;
    let salv = Decoder::with_options(
        &c,
        DecodeOptions {
            salvage: true,
            ..DecodeOptions::default()
        },
    )
    .unwrap();
    std::fs::write(d.join("corrupt-payload.lfw"), &c).unwrap();
    entries.push(json!({
        "file": "corrupt-payload.lfw",
        "what": format!("haar-lossy.lfw with bit 3 of payload byte 3 of chunk {} flipped", mid.index),
        "bytes": c.len(),
        "file_sha256": file_sha256(&c),
        "error": "checksum",
        "error_offset": mid.offset,
        "salvage": {
            "lost_chunks": salv.usage().lost_chunks,
            "decoded_crc32": decoded_crc(&salv.decode_field().unwrap()),
        },
    }));
    // Corrupt header: one bit of the dims.
    let mut c = haar_lossy.clone();
    c[20] ^= 0x01;
    std::fs::write(d.join("corrupt-header.lfw"), &c).unwrap();
    entries.push(json!({
        "file": "corrupt-header.lfw",
        "what": "haar-lossy.lfw with bit 0 of header byte 20 (N2) flipped: the header CRC fails, in salvage mode too",
        "bytes": c.len(),
        "file_sha256": file_sha256(&c),
        "error": "format",
        "error_offset": 140,
    }));
    entries.extend(layered_vectors(&d));
    let manifest = json!({
        "format": "lfw 1.0 (formats/lfw.md)",
        "decoded_crc32": "CRC-32 (ISO-HDLC, lfw §1.3) of the decoded samples in the stream's sample type: u8 as bytes, u16 little-endian, in the layout of src/lib.rs; lossy values rounded to nearest as lfw::decode::Decoder::decode_field does",
        "source_crc32": "the same CRC of the field that was encoded (equal to decoded_crc32 for lossless vectors)",
        "error": "kind of the strict decoder's error (truncated, format, checksum, limit) and error_offset, the byte offset it reports",
        "vectors": entries,
    });
    std::fs::write(
        d.join("manifest.json"),
        serde_json::to_string_pretty(&manifest).unwrap() + "\n",
    )
    .unwrap();
}

/// Writes the quality-layer vectors (lfw §4.4) and returns their entries:
/// `layered.lfw`, the haar-lossy field in 3 layers, and `layered-prefix.lfw`,
/// that stream cut inside the first chunk of layer 2 past its root.
fn layered_vectors(d: &Path) -> Vec<Value> {
    let field = field_u8([4, 4, 8, 8], 3, 1);
    let o = lfw::stream::EncodeOptions {
        layers: 3,
        ..opts(Rate::Quality(60), [Wavelet::Haar; 2])
    };
    let bytes = encode(&field, &o).unwrap().bytes;
    let dec = Decoder::new(&bytes).unwrap();
    let h = dec.header();
    std::fs::write(d.join("layered.lfw"), &bytes).unwrap();
    let full = json!({
        "file": "layered.lfw",
        "what": "u8 RGB 4x4x8x8, Haar, quality 60, 3 quality layers (lfw §4.4): decodes to the same samples as the single-layer stream at the final step",
        "bytes": bytes.len(),
        "file_sha256": file_sha256(&bytes),
        "dims": h.dims,
        "channels": h.channels,
        "wavelets": h.wavelets.map(wavelet_name),
        "mode": "lossy",
        "layers": h.layers,
        "nodes": h.total_nodes,
        "full_nodes": h.layout().full_nodes(),
        "chunks": h.total_chunks,
        "complete": true,
        "source_crc32": decoded_crc(&field),
        "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
    });
    let chunks = scan(&bytes, &Limits::default(), false).unwrap().chunks;
    let cut = chunks
        .iter()
        .find(|c| c.header.layer == 2 && c.header.first_node > 0)
        .unwrap();
    let t = &bytes[..cut.offset as usize + 44 + cut.header.payload_len as usize / 2];
    let dec = Decoder::new(t).unwrap();
    std::fs::write(d.join("layered-prefix.lfw"), t).unwrap();
    let prefix = json!({
        "file": "layered-prefix.lfw",
        "what": format!("layered.lfw cut inside chunk {} (layer 2): layers 0 and 1 complete, the root level of layer 2 refined", cut.index),
        "bytes": t.len(),
        "file_sha256": file_sha256(t),
        "complete": false,
        "chunks_used": dec.usage().chunks,
        "bytes_used": dec.usage().bytes,
        "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
    });
    vec![full, prefix]
}

#[test]
fn conformance_vectors_decode_as_recorded() {
    if std::env::var_os("LFW_BLESS").is_some() {
        bless();
        eprintln!("LFW_BLESS: regenerated {}", dir().display());
    }
    let text = std::fs::read_to_string(dir().join("manifest.json"))
        .expect("formats/vectors/manifest.json");
    let m: Value = serde_json::from_str(&text).unwrap();
    let vectors = m["vectors"].as_array().unwrap();
    assert!(vectors.len() >= 11, "{} vectors", vectors.len());
    let s = |v: &Value, k: &str| {
        v[k].as_str()
            .unwrap_or_else(|| panic!("{k}: {v}"))
            .to_string()
    };
    let u = |v: &Value, k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k}: {v}"));
    for v in vectors {
        let file = s(v, "file");
        let bytes = std::fs::read(dir().join(&file)).unwrap();
        assert_eq!(bytes.len() as u64, u(v, "bytes"), "{file}");
        assert!(bytes.len() <= 8192, "{file}: keep vectors small");
        assert!(
            is_recorded_file(v, &bytes),
            "{file}: the file itself changed"
        );
        if let Some(kind) = v["error"].as_str() {
            let e = Decoder::new(&bytes)
                .err()
                .unwrap_or_else(|| panic!("{file}: decoded, expected a {kind} error"));
            let (k, off) = error_kind(&e);
            assert_eq!(k, kind, "{file}: {e}");
            assert_eq!(off, v["error_offset"].as_u64(), "{file}: {e}");
            let salv = Decoder::with_options(
                &bytes,
                DecodeOptions {
                    salvage: true,
                    ..DecodeOptions::default()
                },
            );
            match v.get("salvage") {
                Some(sv) => {
                    let d = salv.unwrap_or_else(|e| panic!("{file}: salvage: {e}"));
                    let lost: Vec<u64> = sv["lost_chunks"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_u64().unwrap())
                        .collect();
                    assert_eq!(d.usage().lost_chunks, lost, "{file}");
                    assert_eq!(
                        lost,
                        vec![u(v, "error_offset")],
                        "{file}: the damaged chunk is the one reported"
                    );
                    assert_eq!(
                        decoded_crc(&d.decode_field().unwrap()),
                        s(sv, "decoded_crc32"),
                        "{file}: salvaged decode"
                    );
                }
                None => assert!(salv.is_err(), "{file}: salvage must fail too"),
            }
            eprintln!("conformance {file}: {kind} error at byte {off:?} as recorded");
            continue;
        }
        let dec = Decoder::new(&bytes).unwrap_or_else(|e| panic!("{file}: {e}"));
        let complete = v["complete"].as_bool().unwrap();
        assert_eq!(dec.usage().complete, complete, "{file}");
        if complete {
            let h = dec.header();
            assert_eq!(
                h.dims.to_vec(),
                v["dims"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_u64().unwrap() as usize)
                    .collect::<Vec<_>>(),
                "{file}"
            );
            assert_eq!(h.channels as u64, u(v, "channels"), "{file}");
            assert_eq!(
                h.wavelets.map(wavelet_name).to_vec(),
                v["wavelets"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_str().unwrap())
                    .collect::<Vec<_>>(),
                "{file}"
            );
            assert_eq!(h.total_nodes, u(v, "nodes"), "{file}");
            assert_eq!(h.layers as u64, v["layers"].as_u64().unwrap_or(1), "{file}");
            if h.layers > 1 {
                assert_eq!(h.version_minor, 1, "{file}: layers are 1.1 (lfw §3.1)");
            }
            assert_eq!(h.layout().full_nodes(), u(v, "full_nodes"), "{file}");
            if s(v, "mode") == "lossless" {
                assert_eq!(
                    s(v, "decoded_crc32"),
                    s(v, "source_crc32"),
                    "{file}: lossless manifest entry"
                );
            }
        } else {
            assert_eq!(dec.usage().chunks, u(v, "chunks_used"), "{file}");
            assert_eq!(dec.usage().bytes, u(v, "bytes_used"), "{file}");
        }
        let got = decoded_crc(&dec.decode_field().unwrap());
        assert_eq!(
            got,
            s(v, "decoded_crc32"),
            "{file}: decoded samples differ from the recorded ones"
        );
        eprintln!(
            "conformance {file}: {} bytes, decoded CRC {got} as recorded",
            bytes.len()
        );
    }
    // The set covers what the format promises.
    let names: Vec<String> = vectors.iter().map(|v| s(v, "file")).collect();
    for want in [
        "haar-lossy",
        "cdf53-lossy",
        "cdf97-lossy",
        "haar-lossless",
        "cdf53-lossless",
        "odd-sized",
        "pruned",
        "truncated",
        "corrupt-payload",
        "corrupt-header",
        "layered",
        "layered-prefix",
        "disparity-map",
        "disparity-lossless",
    ] {
        assert!(
            names.contains(&format!("{want}.lfw")),
            "missing vector {want}"
        );
    }
    let pruned = vectors.iter().find(|v| v["file"] == "pruned.lfw").unwrap();
    assert!(
        u(pruned, "nodes") * 4 < u(pruned, "full_nodes"),
        "pruned.lfw keeps under a quarter of the tree"
    );
}

/// A header edited with its CRC fixed (here the minor version, bytes 10-11)
/// is still a valid header, and a CRC-32 of the whole file does not change
/// (the CRC of bytes followed by their own CRC is a constant), so the
/// manifest records a SHA-256, which sees it.
#[test]
fn the_manifest_sees_a_header_change_with_a_valid_header_crc() {
    let text = std::fs::read_to_string(dir().join("manifest.json")).unwrap();
    let m: Value = serde_json::from_str(&text).unwrap();
    let v = m["vectors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["file"] == "haar-lossy.lfw")
        .unwrap();
    let bytes = std::fs::read(dir().join("haar-lossy.lfw")).unwrap();
    assert!(is_recorded_file(v, &bytes));
    let mut edited = bytes.clone();
    edited[10] ^= 1;
    common::reseal(&mut edited, 144);
    assert_ne!(edited, bytes);
    let h = lfw::stream::Header::parse(&edited, &Limits::default()).unwrap();
    assert_ne!(h.version_minor, u16::from_le_bytes([bytes[10], bytes[11]]));
    assert_eq!(
        crc32fast::hash(&edited),
        crc32fast::hash(&bytes),
        "CRC-32 residue: a file CRC-32 cannot tell these apart"
    );
    assert!(
        !is_recorded_file(v, &edited),
        "the manifest must see the edit"
    );
}

/// Writes the manifest of a set of version 2 vectors in `d`.
fn write_manifest(d: &Path, format: &str, entries: Vec<Value>) {
    let manifest = json!({
        "format": format,
        "decoded_crc32": "as in ../manifest.json",
        "vectors": entries,
    });
    std::fs::write(
        d.join("manifest.json"),
        serde_json::to_string_pretty(&manifest).unwrap() + "\n",
    )
    .unwrap();
}

/// The vector entries of the manifest in `d`.
fn read_manifest(d: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(d.join("manifest.json"))
        .unwrap_or_else(|e| panic!("{}/manifest.json: {e}", d.display()));
    let m: Value = serde_json::from_str(&text).unwrap();
    m["vectors"].as_array().unwrap().clone()
}

fn dir_v2() -> PathBuf {
    dir().join("v2")
}

/// Writes the version 2 vectors (lfw §9) and their manifest. Kept apart
/// from the 1.x vectors so that blessing one never rewrites the other.
fn bless_v2() {
    use Wavelet::*;
    let d = dir_v2();
    std::fs::create_dir_all(&d).unwrap();
    let best = EncodeOptions::default().wavelets;
    let sources: Vec<(&str, &str, LightField, Rate, [Wavelet; 2])> = vec![
        (
            "v2-lossy",
            "u8 RGB 4x4x16x16, CDF 5/3 x 9/7 (the default), step 4",
            field_u8([4, 4, 16, 16], 3, 21),
            Rate::Step(4.0),
            best,
        ),
        (
            "v2-haar",
            "u8 grey 3x5x7x9 (odd on every axis), Haar, step 2",
            field_u8([3, 5, 7, 9], 1, 22),
            Rate::Step(2.0),
            [Haar, Haar],
        ),
        (
            "v2-lossless",
            "u8 RGB 4x3x16x16, reversible 5/3, YCoCg-R",
            field_u8([4, 3, 16, 16], 3, 23),
            Rate::Lossless,
            [Cdf53, Cdf53],
        ),
        (
            "v2-lossless-u16",
            "u16 grey 2x4x8x6, reversible 5/3",
            u16_field(),
            Rate::Lossless,
            [Cdf53, Cdf53],
        ),
        (
            "v2-disparity-map",
            "u8 grey 3x3x32x32, two planes at +1.5 and -1.0 px per view step: a disparity map (byte 63 = 2), quality 40",
            two_depths([3, 3, 32, 32], 16, 1.5, -1.0),
            Rate::Quality(40),
            best,
        ),
        (
            "v2-bpp",
            "u8 RGB 4x4x16x16, CDF 5/3 x 9/7, cut at 0.5 bpp",
            field_u8([4, 4, 16, 16], 3, 24),
            Rate::Bpp(0.5),
            best,
        ),
    ];
    let mut entries = Vec::new();
    let mut lossy = Vec::new();
    for (name, what, field, rate, w) in sources {
        let e = encode(
            &field,
            &EncodeOptions {
                rate,
                wavelets: w,
                ..EncodeOptions::default()
            },
        )
        .unwrap();
        let bytes = e.bytes;
        let dec = Decoder::new(&bytes).unwrap();
        let file = format!("{name}.lfw");
        std::fs::write(d.join(&file), &bytes).unwrap();
        entries.push(json!({
            "file": file,
            "what": what,
            "bytes": bytes.len(),
            "file_sha256": file_sha256(&bytes),
            "blocks": dec.header().total_nodes,
            "layers": dec.header().total_chunks,
            "layer_bytes": e.stats.layer_bytes,
            "complete": true,
            "source_crc32": decoded_crc(&field),
            "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
        }));
        if name == "v2-lossy" {
            lossy = bytes;
        }
    }
    // A prefix cut between two layer ends.
    let t = &lossy[..lossy.len() * 2 / 5];
    let dec = Decoder::new(t).unwrap();
    std::fs::write(d.join("v2-prefix.lfw"), t).unwrap();
    entries.push(json!({
        "file": "v2-prefix.lfw",
        "what": format!("v2-lossy.lfw cut to {} of {} bytes: decodes the complete packets before the cut", t.len(), lossy.len()),
        "bytes": t.len(),
        "file_sha256": file_sha256(t),
        "complete": false,
        "bytes_used": dec.usage().bytes,
        "layers_complete": dec.usage().layers_complete,
        "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
    }));
    // A damaged packet: one bit of the last byte.
    let mut c = lossy.clone();
    let at = c.len() - 1;
    c[at] ^= 0x10;
    let salv = Decoder::with_options(
        &c,
        DecodeOptions {
            salvage: true,
            ..DecodeOptions::default()
        },
    )
    .unwrap();
    std::fs::write(d.join("v2-corrupt-packet.lfw"), &c).unwrap();
    entries.push(json!({
        "file": "v2-corrupt-packet.lfw",
        "what": "v2-lossy.lfw with bit 4 of its last byte flipped: the last packet's CRC fails",
        "bytes": c.len(),
        "file_sha256": file_sha256(&c),
        "error": "checksum",
        "salvage": {
            "lost_chunks": salv.usage().lost_chunks,
            "decoded_crc32": decoded_crc(&salv.decode_field().unwrap()),
        },
    }));
    write_manifest(&d, "lfw 2.0 (formats/lfw.md §9)", entries);
}

#[test]
fn version_2_vectors_decode_as_recorded() {
    if std::env::var_os("LFW_BLESS_V2").is_some() {
        bless_v2();
        eprintln!("LFW_BLESS_V2: regenerated {}", dir_v2().display());
    }
    let vectors = &read_manifest(&dir_v2());
    assert!(vectors.len() >= 8, "{} vectors", vectors.len());
    for v in vectors {
        let (file, bytes) = recorded_vector(&dir_v2(), v);
        let file = file.as_str();
        assert_eq!(&bytes[8..10], &[2, 0], "{file}: major version 2");
        if v["error"].is_string() {
            let e = Decoder::new(&bytes)
                .err()
                .unwrap_or_else(|| panic!("{file} decoded"));
            assert_eq!(
                error_kind(&e).0,
                v["error"].as_str().unwrap(),
                "{file}: {e}"
            );
            let s = Decoder::with_options(
                &bytes,
                DecodeOptions {
                    salvage: true,
                    ..DecodeOptions::default()
                },
            )
            .unwrap();
            assert_eq!(
                serde_json::to_value(&s.usage().lost_chunks).unwrap(),
                v["salvage"]["lost_chunks"],
                "{file}"
            );
            assert_eq!(
                decoded_crc(&s.decode_field().unwrap()),
                v["salvage"]["decoded_crc32"].as_str().unwrap(),
                "{file}"
            );
            continue;
        }
        let dec = Decoder::new(&bytes).unwrap();
        assert_eq!(
            dec.usage().complete,
            v["complete"].as_bool().unwrap(),
            "{file}"
        );
        if let Some(b) = v["bytes_used"].as_u64() {
            assert_eq!(dec.usage().bytes, b, "{file}");
        }
        let out = dec.decode_field().unwrap();
        assert_eq!(
            decoded_crc(&out),
            v["decoded_crc32"].as_str().unwrap(),
            "{file}"
        );
        if file.contains("lossless") {
            assert_eq!(v["decoded_crc32"], v["source_crc32"], "{file}: lossless");
        }
    }
}

fn dir_v2_1() -> PathBuf {
    dir().join("v2.1")
}

/// A textured background at disparity 1 behind a textured square moving
/// by `+4` px per view step on both camera axes: occlusions at its edges.
fn occluded(dims: [usize; 4]) -> LightField {
    let [n1, n2, h, w] = dims;
    let mut v = Vec::with_capacity(n1 * n2 * h * w);
    for i1 in 0..n1 {
        for i2 in 0..n2 {
            for y in 0..h {
                for x in 0..w {
                    let (y0, x0) = (8 + 4 * i1, 12 + 4 * i2);
                    let fg = (y0..y0 + 14).contains(&y) && (x0..x0 + 16).contains(&x);
                    let (yy, xx, a) = if fg {
                        (y as f64 - 4.0 * i1 as f64, x as f64 - 4.0 * i2 as f64, 1.3)
                    } else {
                        (y as f64 - i1 as f64, x as f64 - i2 as f64, 0.35)
                    };
                    let t = 128.0 + 70.0 * (a * yy).sin() * (0.5 * a * xx + 0.4).cos();
                    v.push(t.round().clamp(0.0, 255.0) as u8);
                }
            }
        }
    }
    LightField::new(dims, 1, Samples::U8(v)).unwrap()
}

/// Writes the version 2.1 vectors (lfw §3.6: separable camera-first
/// weights, one-sided blocks) and their manifest, apart from the 2.0 ones.
fn bless_v2_1() {
    let d = dir_v2_1();
    std::fs::create_dir_all(&d).unwrap();
    let best = EncodeOptions::default().wavelets;
    let sources: Vec<(&str, &str, LightField, Rate)> = vec![
        (
            "v2.1-camera-first",
            "u8 grey 4x3x16x24, one plane at 0.75 px per view step: one disparity, camera first with separable weights (byte 63 = 13), quality 40",
            two_depths([4, 3, 16, 24], 16, 0.75, 0.75),
            Rate::Quality(40),
        ),
        (
            "v2.1-occlusion",
            "u8 grey 3x3x48x64, a square at +4 px per view step over a background at +1: a disparity map with one-sided blocks (minor 1), quality 90",
            occluded([3, 3, 48, 64]),
            Rate::Quality(90),
        ),
    ];
    let mut entries = Vec::new();
    for (name, what, field, rate) in sources {
        let e = encode(
            &field,
            &EncodeOptions {
                rate,
                wavelets: best,
                ..EncodeOptions::default()
            },
        )
        .unwrap();
        let bytes = e.bytes;
        let dec = Decoder::new(&bytes).unwrap();
        let file = format!("{name}.lfw");
        std::fs::write(d.join(&file), &bytes).unwrap();
        let h = dec.header();
        entries.push(json!({
            "file": file,
            "what": what,
            "bytes": bytes.len(),
            "file_sha256": file_sha256(&bytes),
            "version_minor": h.version_minor,
            "byte_63": bytes[63],
            "complete": true,
            "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
        }));
    }
    write_manifest(&d, "lfw 2.1 (formats/lfw.md §3.6, §9)", entries);
}

#[test]
fn version_2_1_vectors_decode_as_recorded() {
    if std::env::var_os("LFW_BLESS_V2_1").is_some() {
        bless_v2_1();
        eprintln!("LFW_BLESS_V2_1: regenerated {}", dir_v2_1().display());
    }
    let vectors = &read_manifest(&dir_v2_1());
    assert_eq!(vectors.len(), 2);
    for v in vectors {
        let (file, bytes) = recorded_vector(&dir_v2_1(), v);
        let file = file.as_str();
        let dec = Decoder::new(&bytes).unwrap();
        let h = dec.header();
        assert_eq!(h.version_major(), 2, "{file}");
        assert_eq!(
            u64::from(h.version_minor),
            v["version_minor"].as_u64().unwrap()
        );
        assert_eq!(u64::from(bytes[63]), v["byte_63"].as_u64().unwrap());
        let sided = h
            .disparity_map
            .as_ref()
            .is_some_and(|m| m.sides.iter().any(|s| !s.is_empty()));
        if file.contains("camera-first") {
            let lc = lfw::transform::levels([h.dims[0], h.dims[1], 1, 1]);
            assert!(h.camera_levels >= lc && h.separable_weights, "{file}");
        } else {
            assert!(sided && h.version_minor == 1, "{file}: one-sided blocks");
        }
        assert_eq!(
            decoded_crc(&dec.decode_field().unwrap()),
            v["decoded_crc32"].as_str().unwrap(),
            "{file}"
        );
    }
}

fn dir_v2_2() -> PathBuf {
    dir().join("v2.2")
}

/// Writes the version 2.2 vector (lfw §3.6: the hybrid order, byte 63
/// bits 4-7) and its manifest, apart from the earlier sets.
fn bless_v2_2() {
    let d = dir_v2_2();
    std::fs::create_dir_all(&d).unwrap();
    let field = two_depths([9, 9, 32, 32], 16, 0.75, 1.5);
    let e = encode(
        &field,
        &EncodeOptions {
            rate: Rate::Quality(40),
            ..EncodeOptions::default()
        },
    )
    .unwrap();
    let bytes = e.bytes;
    let dec = Decoder::new(&bytes).unwrap();
    let h = dec.header();
    let lc = lfw::transform::levels([h.dims[0], h.dims[1], 1, 1]);
    assert!(
        h.camera_levels > 0 && h.camera_levels < lc,
        "the encoder picked {} of {lc} camera levels: not a hybrid vector",
        h.camera_levels
    );
    let file = "v2.2-hybrid.lfw".to_string();
    std::fs::write(d.join(&file), &bytes).unwrap();
    let entries = vec![json!({
        "file": file,
        "what": "u8 grey 9x9x32x32, two planes at 0.75 and 1.5 px per view step: the hybrid order, camera levels on whole views then the 4D pyramid (byte 63 bits 4-7, minor 2), quality 40",
        "bytes": bytes.len(),
        "file_sha256": file_sha256(&bytes),
        "version_minor": h.version_minor,
        "byte_63": bytes[63],
        "camera_levels": h.camera_levels,
        "complete": true,
        "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
    })];
    write_manifest(&d, "lfw 2.2 (formats/lfw.md §3.6, §9)", entries);
}

#[test]
fn version_2_2_vectors_decode_as_recorded() {
    if std::env::var_os("LFW_BLESS_V2_2").is_some() {
        bless_v2_2();
        eprintln!("LFW_BLESS_V2_2: regenerated {}", dir_v2_2().display());
    }
    let vectors = &read_manifest(&dir_v2_2());
    assert_eq!(vectors.len(), 1);
    for v in vectors {
        let (file, bytes) = recorded_vector(&dir_v2_2(), v);
        let file = file.as_str();
        let dec = Decoder::new(&bytes).unwrap();
        let h = dec.header();
        assert_eq!((h.version_major(), h.version_minor), (2, 2), "{file}");
        assert_eq!(u64::from(bytes[63]), v["byte_63"].as_u64().unwrap());
        let lc = lfw::transform::levels([h.dims[0], h.dims[1], 1, 1]);
        assert_eq!(h.camera_levels as u64, v["camera_levels"].as_u64().unwrap());
        assert!(h.camera_levels > 0 && h.camera_levels < lc && h.separable_weights);
        assert_eq!(usize::from(bytes[63] >> 4), h.camera_levels, "{file}");
        assert_eq!(
            decoded_crc(&dec.decode_field().unwrap()),
            v["decoded_crc32"].as_str().unwrap(),
            "{file}"
        );
        // A view decoded alone (the windowed inverse of the hybrid order)
        // is the same view of the whole decode, bit for bit.
        let whole = dec.decode_field().unwrap().samples().to_f32();
        let d = h.dims;
        let n = d[2] * d[3] * h.channels;
        let view = dec.decode_region([4, 5, 0, 0], [5, 6, d[2], d[3]]).unwrap();
        let at = (4 * d[1] + 5) * n;
        assert_eq!(
            view.samples().to_f32(),
            whole[at..at + n],
            "{file}: view (4, 5)"
        );
    }
}

/// The file of manifest entry `v` in `dir`: small, and the bytes the
/// manifest recorded.
fn recorded_vector(dir: &Path, v: &Value) -> (String, Vec<u8>) {
    let file = v["file"].as_str().unwrap().to_string();
    let bytes = std::fs::read(dir.join(&file)).unwrap();
    assert!(bytes.len() <= 16384, "{file}: keep vectors small");
    assert!(
        is_recorded_file(v, &bytes),
        "{file}: the file itself changed"
    );
    (file, bytes)
}

fn dir_v2_3() -> PathBuf {
    dir().join("v2.3")
}

/// Writes the version 2.3 vector (lfw §3.6 "Map frames": the disparity
/// map and its sides range coded) and its manifest, apart from the
/// earlier sets.
fn bless_v2_3() {
    let d = dir_v2_3();
    std::fs::create_dir_all(&d).unwrap();
    let field = occluded([3, 3, 48, 64]);
    let e = encode(
        &field,
        &EncodeOptions {
            rate: Rate::Quality(90),
            ..EncodeOptions::default()
        },
    )
    .unwrap();
    let bytes = e.bytes;
    let dec = Decoder::new(&bytes).unwrap();
    let h = dec.header();
    let map = h.disparity_map.as_ref().expect("a map vector needs a map");
    assert!(
        map.sides.iter().any(|s| !s.is_empty()),
        "the encoder kept no one-sided block: not a sides vector"
    );
    let file = "v2.3-map-frames.lfw".to_string();
    std::fs::write(d.join(&file), &bytes).unwrap();
    let entries = vec![json!({
        "file": file,
        "what": "u8 grey 3x3x48x64, a square at +4 px per view step over a background at +1: a disparity map with one-sided blocks, both frames range coded (minor 3), quality 90",
        "bytes": bytes.len(),
        "file_sha256": file_sha256(&bytes),
        "version_minor": h.version_minor,
        "byte_63": bytes[63],
        "map_block": map.block,
        "complete": true,
        "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
    })];
    write_manifest(&d, "lfw 2.3 (formats/lfw.md §3.6, §9)", entries);
}

#[test]
fn version_2_3_vectors_decode_as_recorded() {
    if std::env::var_os("LFW_BLESS_V2_3").is_some() {
        bless_v2_3();
        eprintln!("LFW_BLESS_V2_3: regenerated {}", dir_v2_3().display());
    }
    let vectors = &read_manifest(&dir_v2_3());
    assert_eq!(vectors.len(), 1);
    for v in vectors {
        let (file, bytes) = recorded_vector(&dir_v2_3(), v);
        let file = file.as_str();
        let dec = Decoder::new(&bytes).unwrap();
        let h = dec.header();
        assert_eq!((h.version_major(), h.version_minor), (2, 3), "{file}");
        let map = h.disparity_map.as_ref().expect("a map");
        assert_eq!(map.block as u64, v["map_block"].as_u64().unwrap());
        assert!(map.sides.iter().any(|s| !s.is_empty()), "{file}: sides");
        // The map's frames are not zstd frames (magic 28 b5 2f fd).
        assert_ne!(bytes[150..154], [0x28, 0xb5, 0x2f, 0xfd], "{file}");
        assert_eq!(
            decoded_crc(&dec.decode_field().unwrap()),
            v["decoded_crc32"].as_str().unwrap(),
            "{file}"
        );
        // The header says again what it parsed, byte for byte.
        assert_eq!(h.to_bytes(), bytes[..h.len], "{file}: header round trip");
    }
}

fn dir_v2_4() -> PathBuf {
    dir().join("v2.4")
}

/// Writes the version 2.4 vector (lfw §3.6 "Deeper levels": the map read
/// warped at the camera levels whose neighbours are two view steps apart)
/// and its manifest, apart from the earlier sets.
fn bless_v2_4() {
    let d = dir_v2_4();
    std::fs::create_dir_all(&d).unwrap();
    let field = occluded([3, 3, 48, 64]);
    let e = encode(
        &field,
        &EncodeOptions {
            rate: Rate::Quality(90),
            ..EncodeOptions::default()
        },
    )
    .unwrap();
    let bytes = e.bytes;
    let dec = Decoder::new(&bytes).unwrap();
    let h = dec.header();
    let map = h.disparity_map.as_ref().expect("a map vector needs a map");
    assert!(map.warped, "the encoder wrote an unwarped map");
    let file = "v2.4-map-warped.lfw".to_string();
    std::fs::write(d.join(&file), &bytes).unwrap();
    let entries = vec![json!({
        "file": file,
        "what": "u8 grey 3x3x48x64, a square at +4 px per view step over a background at +1: a disparity map read warped at the second camera level (byte 63 alignment 3, minor 4), quality 90",
        "bytes": bytes.len(),
        "file_sha256": file_sha256(&bytes),
        "version_minor": h.version_minor,
        "byte_63": bytes[63],
        "map_block": map.block,
        "complete": true,
        "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
    })];
    write_manifest(&d, "lfw 2.4 (formats/lfw.md §3.6, §9)", entries);
}

/// `bytes` with byte 63 and the minor version replaced, the header CRC
/// made valid again.
fn with_alignment(bytes: &[u8], b63: u8, minor: u16) -> Vec<u8> {
    let len = lfw::stream::Header::parse(bytes, &Limits::default())
        .unwrap()
        .len;
    let mut b = bytes.to_vec();
    b[63] = b63;
    b[10..12].copy_from_slice(&minor.to_le_bytes());
    common::reseal(&mut b, len);
    b
}

#[test]
fn version_2_4_vectors_decode_as_recorded() {
    if std::env::var_os("LFW_BLESS_V2_4").is_some() {
        bless_v2_4();
        eprintln!("LFW_BLESS_V2_4: regenerated {}", dir_v2_4().display());
    }
    let vectors = &read_manifest(&dir_v2_4());
    assert_eq!(vectors.len(), 1);
    for v in vectors {
        let (file, bytes) = recorded_vector(&dir_v2_4(), v);
        let file = file.as_str();
        let dec = Decoder::new(&bytes).unwrap();
        let h = dec.header();
        assert_eq!((h.version_major(), h.version_minor), (2, 4), "{file}");
        assert_eq!(bytes[63] & 3, 3, "{file}: alignment 3");
        let map = h.disparity_map.as_ref().expect("a map");
        assert!(map.warped, "{file}");
        assert_eq!(map.block as u64, v["map_block"].as_u64().unwrap());
        let crc = decoded_crc(&dec.decode_field().unwrap());
        assert_eq!(crc, v["decoded_crc32"].as_str().unwrap(), "{file}");
        assert_eq!(h.to_bytes(), bytes[..h.len], "{file}: header round trip");
        // Read unwarped (as 2.3 with alignment 2), the same bytes decode to
        // another field: the vector exercises the warped reading.
        let plain = with_alignment(&bytes, bytes[63] & !1, 3);
        let other = Decoder::new(&plain).unwrap().decode_field().unwrap();
        assert_ne!(decoded_crc(&other), crc, "{file}: the warp changed nothing");
        // Alignment 3 in a stream that says minor 3 is refused.
        let old = with_alignment(&bytes, bytes[63], 3);
        assert!(
            Decoder::new(&old).is_err(),
            "{file}: alignment 3 at minor 3"
        );
    }
}

fn dir_v2_5() -> PathBuf {
    dir().join("v2.5")
}

/// [`occluded`] with view `(i1, i2)` of its 3 x 3 grid darkened by `1 -
/// 0.35 r^2` (`r` the distance from the centre view over the corner's).
fn vignetted() -> LightField {
    let field = occluded([3, 3, 48, 64]);
    let Samples::U8(v) = field.samples() else {
        unreachable!("occluded is u8")
    };
    let dark = v
        .chunks(48 * 64)
        .enumerate()
        .flat_map(|(k, view)| {
            let (a, b) = ((k / 3) as f64 - 1.0, (k % 3) as f64 - 1.0);
            let g = 1.0 - 0.35 * (a * a + b * b) / 2.0;
            view.iter().map(move |&x| (x as f64 * g).round() as u8)
        })
        .collect();
    LightField::new(field.dims(), 1, Samples::U8(dark)).unwrap()
}

/// Writes the version 2.5 vector (lfw §3.7: per-view gains, mode byte 3)
/// and its manifest, apart from the earlier sets.
fn bless_v2_5() {
    let d = dir_v2_5();
    std::fs::create_dir_all(&d).unwrap();
    let opts = EncodeOptions {
        rate: Rate::Quality(90),
        ..EncodeOptions::default()
    };
    let bytes = encode(&vignetted(), &opts).unwrap().bytes;
    let dec = Decoder::new(&bytes).unwrap();
    let h = dec.header();
    assert_eq!(h.view_gains.len(), 9, "a gains vector needs gains");
    let file = "v2.5-view-gains.lfw".to_string();
    std::fs::write(d.join(&file), &bytes).unwrap();
    let entries = vec![json!({
        "file": file,
        "what": "the v2.4 vector's field with its views darkened by 1 - 0.35 r^2 across the camera grid: a table of 9 per-view gains (mode byte 3, minor 5), quality 90",
        "bytes": bytes.len(),
        "file_sha256": file_sha256(&bytes),
        "version_minor": h.version_minor,
        "byte_35": bytes[35],
        "view_gains": h.view_gains,
        "complete": true,
        "decoded_crc32": decoded_crc(&dec.decode_field().unwrap()),
    })];
    write_manifest(&d, "lfw 2.5 (formats/lfw.md §3.7, §9)", entries);
}

#[test]
fn version_2_5_vectors_decode_as_recorded() {
    if std::env::var_os("LFW_BLESS_V2_5").is_some() {
        bless_v2_5();
        eprintln!("LFW_BLESS_V2_5: regenerated {}", dir_v2_5().display());
    }
    let vectors = &read_manifest(&dir_v2_5());
    assert_eq!(vectors.len(), 1);
    for v in vectors {
        let (file, bytes) = recorded_vector(&dir_v2_5(), v);
        let file = file.as_str();
        let dec = Decoder::new(&bytes).unwrap();
        let h = dec.header();
        assert_eq!((h.version_major(), h.version_minor), (2, 5), "{file}");
        assert_eq!(bytes[35], 3, "{file}: mode byte 3");
        let gains: Vec<u64> = h.view_gains.iter().map(|&g| g as u64).collect();
        let recorded: Vec<u64> = v["view_gains"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| g.as_u64().unwrap())
            .collect();
        assert_eq!(gains, recorded, "{file}");
        let crc = decoded_crc(&dec.decode_field().unwrap());
        assert_eq!(crc, v["decoded_crc32"].as_str().unwrap(), "{file}");
        assert_eq!(h.to_bytes(), bytes[..h.len], "{file}: header round trip");
        // Mode 3 in a stream that says minor 4 is refused, as a 2.4 reader
        // refuses the unknown mode.
        let mut old = bytes.clone();
        old[10..12].copy_from_slice(&4u16.to_le_bytes());
        common::reseal(&mut old, h.len);
        assert!(Decoder::new(&old).is_err(), "{file}: mode 3 at minor 4");
    }
}
