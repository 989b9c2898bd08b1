//! Arbitrary bytes into the slice decoder, with tight limits: header, whole
//! field, point queries, a tiny render. Anything may fail; nothing may panic,
//! hang or allocate beyond `Limits::tight()`.
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::decode::{DecodeOptions, Decoder};
use lfw::stream::Limits;

/// The target: any input may fail; none may panic.
pub fn run(data: &[u8]) {
    // The first byte picks strict or salvage mode; the rest is the stream.
    let Some((&mode, bytes)) = data.split_first() else {
        return;
    };
    lfw_fuzz_decode(bytes, mode & 1 == 1);
}

fn lfw_fuzz_decode(bytes: &[u8], salvage: bool) {
    let opts = DecodeOptions {
        limits: Limits::tight(),
        salvage,
    };
    let Ok(dec) = Decoder::with_options(bytes, opts) else {
        return;
    };
    let h = dec.header().clone();
    let usage = dec.usage();
    assert!(usage.bytes <= bytes.len() as u64);
    assert!(usage.nodes <= h.total_nodes);
    // The whole-field decode is bounded by the (tight) sample limit; above
    // 2^16 samples it only costs fuzzing speed.
    let n = h.dims.iter().product::<usize>() * h.channels;
    if n <= 1 << 16 {
        if let Ok(values) = dec.decode_values() {
            assert_eq!(values.len(), n);
        }
    }
    let d = h.dims;
    let mut out = [0f32; 4];
    for corner in 0..16usize {
        let idx = [0, 1, 2, 3].map(|k| {
            if corner >> k & 1 == 1 {
                d[k] - 1
            } else {
                d[k] / 2
            }
        });
        let _ = dec.query(idx, &mut out);
    }
    // Out of range must be an error, not a panic.
    assert!(dec.query([d[0], 0, 0, 0], &mut out).is_err());
    // A 4x3 pinhole render of the decoder as a ray source.
    let frame = lfw::render::Frame::new(lfw::optics::RayOp::IDENTITY, 4, 3, 0.25);
    let mut img = vec![0f32; 4 * 3 * h.channels];
    let _ = lfw::render::render_f32(&dec, &frame, &mut img);
}
