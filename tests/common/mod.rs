//! Builders shared by the integration tests (`mod common;` in each): a
//! deterministic generator, small deterministic fields, the small streams
//! of the hostile-input sweeps, the error of decoded values against their
//! source, and the `lfw` binary. Each test file uses a part of it.
#![allow(dead_code)]

use lfw::field::{LightField, Samples};
use lfw::stream::{encode, EncodeOptions, Rate};
use lfw::transform::Wavelet;
use std::path::Path;
use std::process::{Command, Output, Stdio};

/// xorshift64: deterministic, no crate needed.
pub struct Rng(pub u64);
impl Rng {
    /// Next 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Uniform in `0..n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// An 8-bit field of two waves plus integer noise ([`waves_u8`]), sample
/// `mean + a sin((d1 + a_view x1) a_freq + ch) + b cos((d2 - b_view x2) b_freq) + u`
/// with `u` uniform in `-(noise / 2) ..= noise - 1 - noise / 2`, rounded
/// and clamped to 0..=255. The waves slide with the view (`a_view`,
/// `b_view` pixels per view step), so the camera axes carry detail too and
/// every level has coefficients.
pub struct Waves {
    /// Seed of the noise ([`Rng`]).
    pub seed: u64,
    /// Mean level.
    pub mean: f64,
    /// Amplitude, view slope and frequency of the sine along `d1`.
    pub a: f64,
    /// See [`Waves::a`].
    pub a_view: f64,
    /// See [`Waves::a`].
    pub a_freq: f64,
    /// Amplitude, view slope and frequency of the cosine along `d2`.
    pub b: f64,
    /// See [`Waves::b`].
    pub b_view: f64,
    /// See [`Waves::b`].
    pub b_freq: f64,
    /// Number of noise levels (odd: symmetric around 0).
    pub noise: usize,
}

/// The 8-bit field that `w` describes, channel-interleaved in the layout of
/// `src/lib.rs`.
pub fn waves_u8(dims: [usize; 4], c: usize, w: &Waves) -> LightField {
    let mut rng = Rng(w.seed);
    let n: usize = dims.iter().product();
    let mut v = Vec::with_capacity(n * c);
    for i in 0..n {
        let t3 = i % dims[3];
        let t2 = (i / dims[3]) % dims[2];
        let t1 = (i / (dims[3] * dims[2])) % dims[1];
        let t0 = i / (dims[3] * dims[2] * dims[1]);
        for ch in 0..c {
            let s = w.mean
                + w.a * ((t2 as f64 + w.a_view * t0 as f64) * w.a_freq + ch as f64).sin()
                + w.b * ((t3 as f64 - w.b_view * t1 as f64) * w.b_freq).cos()
                + (rng.below(w.noise) as f64 - (w.noise / 2) as f64);
            v.push(s.round().clamp(0.0, 255.0) as u8);
        }
    }
    LightField::new(dims, c, Samples::U8(v)).unwrap()
}

/// A smooth pattern plus a little noise, in `[0, 1]`, channel-interleaved.
pub fn pattern(dims: [usize; 4], c: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng(seed | 1);
    let n: usize = dims.iter().product();
    let mut v = Vec::with_capacity(n * c);
    for i in 0..n {
        let t3 = i % dims[3];
        let t2 = (i / dims[3]) % dims[2];
        let t1 = (i / (dims[3] * dims[2])) % dims[1];
        let t0 = i / (dims[3] * dims[2] * dims[1]);
        for ch in 0..c {
            let s = 0.5
                + 0.3
                    * ((t2 as f64 * 0.7 + ch as f64).sin()
                        * (t3 as f64 * 0.5 + t0 as f64 * 0.3).cos())
                + 0.05 * (t1 as f64 * 0.9).sin();
            let noise = (rng.next() % 1000) as f64 / 1000.0 - 0.5;
            v.push((s + 0.1 * noise).clamp(0.0, 1.0));
        }
    }
    v
}

/// An 8-bit field of [`pattern`].
pub fn field_u8(dims: [usize; 4], c: usize, seed: u64) -> LightField {
    let v = pattern(dims, c, seed);
    LightField::new(
        dims,
        c,
        Samples::U8(v.iter().map(|x| (x * 255.0).round() as u8).collect()),
    )
    .unwrap()
}

/// A float field of [`pattern`] (lossy f32 streams are not clamped: decoding is linear).
pub fn field_f32(dims: [usize; 4], c: usize, seed: u64) -> LightField {
    let v = pattern(dims, c, seed);
    LightField::new(dims, c, Samples::F32(v.iter().map(|&x| x as f32).collect())).unwrap()
}

/// Encoder options with small chunks, so that small streams have many.
pub fn opts(rate: Rate, wavelets: [Wavelet; 2]) -> EncodeOptions {
    EncodeOptions {
        rate,
        wavelets,
        chunk_nodes: 6,
        ..EncodeOptions::haar_tree()
    }
}

/// One named small stream and the field it was made from.
pub struct Case {
    /// Short name.
    pub name: &'static str,
    /// The source field.
    pub field: LightField,
    /// The encoded `.lfw` bytes.
    pub bytes: Vec<u8>,
    /// Lossless stream (decode must be exact).
    pub lossless: bool,
    /// Haar on both axis pairs (point queries defined, lfw §6.2).
    pub haar: bool,
}

fn case(name: &'static str, field: LightField, rate: Rate, w: [Wavelet; 2]) -> Case {
    let bytes = encode(&field, &opts(rate, w)).unwrap().bytes;
    Case {
        name,
        field,
        bytes,
        lossless: rate == Rate::Lossless,
        haar: w == [Wavelet::Haar; 2],
    }
}

/// The small streams every sweep runs over: Haar lossy, lossless (Haar and
/// 5/3), odd-sized, CDF 5/3 and 9/7 lossy, and a 16-bit-free f32 one.
pub fn cases() -> Vec<Case> {
    use Wavelet::*;
    vec![
        case(
            "haar-lossy",
            field_u8([4, 4, 8, 8], 3, 1),
            Rate::Quality(60),
            [Haar, Haar],
        ),
        case(
            "haar-lossless",
            field_u8([4, 4, 4, 8], 3, 2),
            Rate::Lossless,
            [Haar, Haar],
        ),
        case(
            "odd-lossy",
            field_u8([3, 5, 7, 9], 1, 3),
            Rate::Quality(70),
            [Haar, Haar],
        ),
        case(
            "cdf53-lossless",
            field_u8([2, 4, 8, 6], 1, 4),
            Rate::Lossless,
            [Cdf53, Cdf53],
        ),
        case(
            "cdf97-lossy",
            field_u8([4, 4, 8, 8], 1, 5),
            Rate::Quality(60),
            [Cdf97, Cdf97],
        ),
        case(
            "haar-f32",
            field_f32([4, 4, 8, 8], 1, 6),
            Rate::Step(0.02),
            [Haar, Haar],
        ),
    ]
}

/// Mean squared error between decoded values and the source field.
pub fn mse(values: &[f32], field: &LightField) -> f64 {
    assert_eq!(values.len(), field.samples().len());
    let s: f64 = values
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let e = x as f64 - field.samples().get(i) as f64;
            e * e
        })
        .sum();
    s / values.len() as f64
}

/// Runs the `lfw` binary with `args` in `dir`, `stdin` piped in when given
/// (else an empty stdin), and collects its output.
pub fn lfw_cli(dir: &Path, args: &[&str], stdin: Option<&[u8]>) -> Output {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_lfw"))
        .current_dir(dir)
        .args(args)
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if let Some(b) = stdin {
        // The child may stop reading early (a --bytes prefix): ignore a broken pipe.
        let _ = child.stdin.take().unwrap().write_all(b);
    }
    child.wait_with_output().unwrap()
}

/// Makes the header CRC of `bytes` (its last 4 bytes of `header_len`,
/// little-endian CRC-32 of the rest, lfw §2) valid again after a test
/// edited the header.
pub fn reseal(bytes: &mut [u8], header_len: usize) {
    let crc = crc32fast::hash(&bytes[..header_len - 4]);
    bytes[header_len - 4..header_len].copy_from_slice(&crc.to_le_bytes());
}
