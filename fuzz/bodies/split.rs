//! Split-input equivalence (issue 8): the incremental decoder fed a stream
//! in arbitrary pieces must end where it ends when fed the whole stream in
//! one call (lfw::stream::incremental: "however it was split"), and, where
//! it accepts the whole stream, agree with the whole-buffer
//! `Decoder::with_options` (strict, `Limits::tight()`): same chunks, same
//! bytes used, same sample values (missing nodes contribute zero, lfw §6.2).
//!
//! Input: byte 0 & 7 = how many piece-size bytes follow (0: one piece);
//! those bytes are the piece sizes in bytes, used in turn (0 = an empty
//! feed); the rest is the stream.
//!
//! Shared by the fuzz target and `tests/fuzz_regressions.rs`.
use lfw::decode::{DecodeOptions, Decoder};
use lfw::stream::incremental::{IncrementalDecoder, Status};
use lfw::stream::Limits;

/// The target: the assertions below are the equivalence; input may fail.
pub fn run(data: &[u8]) {
    let Some((&k, rest)) = data.split_first() else {
        return;
    };
    let k = (k & 7) as usize;
    if rest.len() < k {
        return;
    }
    let (sizes, stream) = rest.split_at(k);
    let mut sizes: Vec<usize> = sizes.iter().map(|&b| b as usize).collect();
    if sizes.iter().all(|&s| s == 0) {
        sizes = vec![stream.len().max(1)];
    }

    // Fed in pieces; once a feed fails, every later one must fail too.
    let mut split = IncrementalDecoder::new(Limits::tight());
    let mut split_err = false;
    let (mut pos, mut i) = (0usize, 0usize);
    while pos < stream.len() {
        let n = sizes[i % sizes.len()].min(stream.len() - pos);
        i += 1;
        let r = split.feed(&stream[pos..pos + n]);
        assert!(!split_err || r.is_err(), "a feed after an error succeeded");
        split_err |= r.is_err();
        pos += n;
    }
    // A failed decoder refuses (and does not count) later bytes.
    if !split_err {
        assert_eq!(split.received(), stream.len() as u64);
    }

    // Fed at once.
    let mut whole = IncrementalDecoder::new(Limits::tight());
    let whole_err = whole.feed(stream).is_err();
    assert_eq!(split_err, whole_err, "error depends on the split");
    assert_eq!(
        split.status(),
        whole.status(),
        "status depends on the split"
    );
    assert_eq!(split.chunks(), whole.chunks());
    assert_eq!(split.bytes_used(), whole.bytes_used());
    assert_eq!(split.header(), whole.header());
    let (Ok(sv), Ok(wv)) = (split.view(), whole.view()) else {
        assert_eq!(split.view().is_ok(), whole.view().is_ok());
        return;
    };
    let h = wv.header().clone();
    let (d, c) = (h.dims, h.channels);
    let points: Vec<[usize; 4]> = (0..16usize)
        .map(|corner| {
            [0, 1, 2, 3].map(|a| {
                if corner >> a & 1 == 1 {
                    d[a] - 1
                } else {
                    d[a] / 2
                }
            })
        })
        .chain([[0; 4]])
        .collect();
    let (mut a, mut b) = (vec![0f32; c], vec![0f32; c]);
    for &p in &points {
        let (ra, rb) = (sv.query(p, &mut a), wv.query(p, &mut b));
        assert_eq!(ra.is_ok(), rb.is_ok());
        assert!(
            same(&a, &b),
            "query {p:?} depends on the split: {a:?} vs {b:?}"
        );
    }

    // Against the whole-buffer decoder, where the incremental one accepted
    // the stream. Trailing bytes after the last chunk are an error for the
    // incremental decoder only, so they are not compared.
    if whole_err {
        return;
    }
    let opts = DecodeOptions {
        limits: Limits::tight(),
        salvage: false,
    };
    let dec = match Decoder::with_options(stream, opts) {
        Ok(dec) => dec,
        Err(e) => panic!(
            "the incremental decoder accepts ({:?}) what Decoder refuses: {e}",
            whole.status()
        ),
    };
    let usage = dec.usage();
    assert_eq!(usage.bytes, whole.bytes_used());
    assert_eq!(usage.chunks as usize, whole.chunks());
    assert_eq!(usage.complete, whole.status() == Status::Complete);
    for &p in &points {
        let (ra, rb) = (dec.query(p, &mut a), wv.query(p, &mut b));
        assert_eq!(ra.is_ok(), rb.is_ok());
        assert!(
            close(&a, &b),
            "query {p:?}: Decoder {a:?} vs incremental {b:?}"
        );
    }
    let n = d.iter().product::<usize>() * c;
    if n <= 1 << 12 {
        // Raw values (before rounding to the sample type), in layout order.
        if let Ok(x) = dec.decode_values() {
            let mut y = vec![0f32; n];
            for (j, o) in y.chunks_mut(c).enumerate() {
                let p = [
                    j / (d[1] * d[2] * d[3]),
                    j / (d[2] * d[3]) % d[1],
                    j / d[3] % d[2],
                    j % d[3],
                ];
                assert!(wv.query(p, o).is_ok());
            }
            assert!(close(&x, &y), "whole field differs");
        }
    }
}

/// Bit for bit (NaN equal to NaN): the split cannot change the arithmetic.
fn same(a: &[f32], b: &[f32]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Two decoders of the same query engine: equal up to rounding order.
fn close(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.to_bits() == y.to_bits() || (x - y).abs() <= 1e-5 * (1.0 + x.abs().max(y.abs()))
        })
}
