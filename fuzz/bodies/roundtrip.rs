//! Encode/decode round trip of small arbitrary fields: lossless streams
//! decode bit-exact (whole field and point queries); lossy streams decode
//! within the sample range, and every prefix of a stream opens.
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::decode::{DecodeOptions, Decoder};
use lfw::field::{LightField, Samples};
use lfw::stream::{encode, EncodeOptions, Limits, Rate};
use lfw::transform::Wavelet;

/// The target: any input may fail; none may panic.
pub fn run(data: &[u8]) {
    // 6 bytes of shape and settings, then the samples (repeated to fill).
    if data.len() < 7 {
        return;
    }
    let dims = [0, 1, 2, 3].map(|k| 1 + (data[k] % 6) as usize);
    let channels = 1 + (data[4] % 4) as usize;
    let s = data[5];
    let wavelet = |b: u8| match b % 3 {
        0 => Wavelet::Haar,
        1 => Wavelet::Cdf53,
        _ => Wavelet::Cdf97,
    };
    let wavelets = [wavelet(s), wavelet(s / 3)];
    let lossless = s & 0x80 != 0;
    let body = &data[6..];
    let n = dims.iter().product::<usize>() * channels;
    let (samples, rate) = if lossless {
        if wavelets.contains(&Wavelet::Cdf97) {
            return;
        }
        let wide = s & 0x40 != 0;
        let samples = if wide {
            Samples::U16(
                (0..n)
                    .map(|i| {
                        u16::from_le_bytes([
                            body[(2 * i) % body.len()],
                            body[(2 * i + 1) % body.len()],
                        ])
                    })
                    .collect(),
            )
        } else {
            Samples::U8((0..n).map(|i| body[i % body.len()]).collect())
        };
        (samples, Rate::Lossless)
    } else {
        let q = 1 + (s as u16 * 7 % 100) as u8;
        (
            Samples::U8((0..n).map(|i| body[i % body.len()]).collect()),
            Rate::Quality(q),
        )
    };
    let field = LightField::new(dims, channels, samples).expect("valid small field");
    let opts = EncodeOptions {
        wavelets,
        rate,
        chunk_nodes: 1 + (data[6] % 8) as usize,
        ..EncodeOptions::default()
    };
    let enc = encode(&field, &opts).expect("encoding a valid field succeeds");
    let dopts = DecodeOptions {
        limits: Limits::tight(),
        salvage: false,
    };
    let dec = Decoder::with_options(&enc.bytes, dopts).expect("own stream decodes");
    assert!(dec.usage().complete);
    let back = dec.decode_field().expect("own stream decodes whole");
    assert_eq!(back.dims(), dims);
    if lossless {
        assert_eq!(back.samples(), field.samples(), "lossless round trip");
        if wavelets == [Wavelet::Haar; 2] {
            let mut out = [0f32; 4];
            for i in 0..n / channels {
                let idx = [
                    i / (dims[1] * dims[2] * dims[3]),
                    i / (dims[2] * dims[3]) % dims[1],
                    i / dims[3] % dims[2],
                    i % dims[3],
                ];
                dec.query(idx, &mut out).unwrap();
                for (c, &o) in out.iter().enumerate().take(channels) {
                    assert_eq!(o, field.get(idx, c), "lossless query {idx:?} ch {c}");
                }
            }
        }
    } else {
        let v = dec.decode_values().unwrap();
        assert!(v.iter().all(|x| (0.0..=255.0).contains(x)));
    }
    // Every prefix from the header on opens (an approximation); a map or
    // per-view gains lengthen the header.
    let step = (enc.bytes.len() / 16).max(1);
    for len in (dec.header().len..enc.bytes.len()).step_by(step) {
        let d = Decoder::with_options(&enc.bytes[..len], dopts).expect("prefix opens");
        assert!(!d.usage().complete);
    }
}
