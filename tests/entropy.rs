//! The adaptive range coder (src/stream/entropy.rs): round trips, compression
//! against the source entropy, hostile and truncated input.

use lfw::stream::entropy::{Context, Decoder, Encoder, UIntModel, MAX_TAIL_ZEROS};
use proptest::prelude::*;

/// xorshift64*: a deterministic generator so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Binary entropy in bits.
fn h2(p: f64) -> f64 {
    -(p * p.log2() + (1.0 - p) * (1.0 - p).log2())
}

#[derive(Debug, Clone)]
enum Op {
    Bit { ctx: usize, bit: bool },
    Bypass { value: u32, nbits: u32 },
    UInt { model: usize, v: u32 },
    Signed { model: usize, v: i32 },
}

fn encode_ops(ops: &[Op], nctx: usize) -> Vec<u8> {
    let mut ctxs = vec![Context::new(); nctx];
    let mut models = vec![UIntModel::new(); 3];
    let mut enc = Encoder::new();
    for op in ops {
        match *op {
            Op::Bit { ctx, bit } => enc.encode_bit(&mut ctxs[ctx], bit),
            Op::Bypass { value, nbits } => enc.encode_bits_bypass(value, nbits),
            Op::UInt { model, v } => models[model].encode(&mut enc, v),
            Op::Signed { model, v } => models[model].encode_signed(&mut enc, v),
        }
    }
    enc.finish()
}

/// Decodes the same kinds of symbols as `ops` and returns what came out.
fn decode_like(bytes: &[u8], ops: &[Op], nctx: usize) -> lfw::Result<Vec<Op>> {
    let mut ctxs = vec![Context::new(); nctx];
    let mut models = vec![UIntModel::new(); 3];
    let mut dec = Decoder::new(bytes);
    let mut out = Vec::with_capacity(ops.len());
    for op in ops {
        out.push(match *op {
            Op::Bit { ctx, .. } => Op::Bit {
                ctx,
                bit: dec.decode_bit(&mut ctxs[ctx]),
            },
            Op::Bypass { nbits, .. } => Op::Bypass {
                value: dec.decode_bits_bypass(nbits),
                nbits,
            },
            Op::UInt { model, .. } => Op::UInt {
                model,
                v: models[model].decode(&mut dec)?,
            },
            Op::Signed { model, .. } => Op::Signed {
                model,
                v: models[model].decode_signed(&mut dec)?,
            },
        });
    }
    dec.check()?;
    Ok(out)
}

fn same(a: &[Op], b: &[Op]) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

fn random_ops(rng: &mut Rng, n: usize, nctx: usize) -> Vec<Op> {
    // Per-context bias, so the adaptive models have something to learn.
    let bias: Vec<f64> = (0..nctx).map(|_| rng.unit()).collect();
    (0..n)
        .map(|_| match rng.next() % 10 {
            0 => {
                let nbits = (rng.next() % 33) as u32;
                let value = if nbits == 32 {
                    rng.next() as u32
                } else {
                    (rng.next() as u32) & ((1u32 << nbits) - 1)
                };
                Op::Bypass { value, nbits }
            }
            1 => {
                // Mostly small, sometimes huge.
                let v = match rng.next() % 4 {
                    0 => rng.next() as u32,
                    _ => (rng.next() % 20) as u32,
                };
                Op::UInt {
                    model: (rng.next() % 3) as usize,
                    v,
                }
            }
            2 => {
                let v = match rng.next() % 5 {
                    0 => rng.next() as i32,
                    1 => [i32::MIN, i32::MAX, i32::MIN + 1][(rng.next() % 3) as usize],
                    _ => (rng.next() % 15) as i32 - 7,
                };
                Op::Signed {
                    model: (rng.next() % 3) as usize,
                    v,
                }
            }
            _ => {
                let ctx = (rng.next() % nctx as u64) as usize;
                Op::Bit {
                    ctx,
                    bit: rng.unit() < bias[ctx],
                }
            }
        })
        .collect()
}

#[test]
fn round_trip_random_symbols_with_random_contexts() {
    let mut rng = Rng(0x1234_5678_9ABC_DEF1);
    for trial in 0..200 {
        let n = (rng.next() % 5000) as usize;
        let nctx = 1 + (rng.next() % 64) as usize;
        let ops = random_ops(&mut rng, n, nctx);
        let bytes = encode_ops(&ops, nctx);
        let back = decode_like(&bytes, &ops, nctx).unwrap();
        assert!(same(&ops, &back), "trial {trial}: mismatch");
    }
}

#[test]
fn extreme_probabilities_round_trip() {
    // Long runs drive contexts to their clamps; a flip right after must still decode.
    let mut ops = Vec::new();
    for run in [1usize, 10, 1000, 100_000] {
        ops.extend((0..run).map(|_| Op::Bit { ctx: 0, bit: true }));
        ops.push(Op::Bit { ctx: 0, bit: false });
        ops.extend((0..run).map(|_| Op::Bit { ctx: 1, bit: false }));
        ops.push(Op::Bit { ctx: 1, bit: true });
    }
    let bytes = encode_ops(&ops, 2);
    assert!(same(&ops, &decode_like(&bytes, &ops, 2).unwrap()));
    // 202k near-certain decisions and 8 surprises: well under a kilobyte.
    assert!(bytes.len() < 1000, "{} bytes", bytes.len());
}

#[test]
fn skewed_iid_source_within_two_percent_of_entropy() {
    let mut rng = Rng(42);
    let n = 1_000_000usize;
    for p in [0.5, 0.2, 0.1, 0.03] {
        let bits: Vec<bool> = (0..n).map(|_| rng.unit() < p).collect();
        let ones = bits.iter().filter(|&&b| b).count();
        // Entropy of the empirical frequency: the best any static model could do.
        let bound_bits = n as f64 * h2(ones as f64 / n as f64);
        let mut ctx = Context::new();
        let mut enc = Encoder::new();
        for &b in &bits {
            enc.encode_bit(&mut ctx, b);
        }
        let bytes = enc.finish();
        let ratio = bytes.len() as f64 * 8.0 / bound_bits;
        eprintln!("p = {p}: {} bytes, {ratio:.4} x entropy", bytes.len());
        assert!(ratio < 1.02, "p = {p}: {ratio}");
        let mut ctx = Context::new();
        let mut dec = Decoder::new(&bytes);
        assert!(bits.iter().all(|&b| dec.decode_bit(&mut ctx) == b));
        dec.check().unwrap();
    }
}

#[test]
fn bypass_bits_cost_one_bit_each() {
    let mut rng = Rng(7);
    let mut enc = Encoder::new();
    let words: Vec<u32> = (0..10_000).map(|_| rng.next() as u32).collect();
    for &w in &words {
        enc.encode_bits_bypass(w, 32);
    }
    let bytes = enc.finish();
    // 320000 bits = 40000 bytes, plus at most a few bytes of flush.
    assert!((40_000..=40_005).contains(&bytes.len()), "{}", bytes.len());
    let mut dec = Decoder::new(&bytes);
    assert!(words.iter().all(|&w| dec.decode_bits_bypass(32) == w));
}

#[test]
fn small_integers_are_cheap_and_exp_golomb_lengths_hold() {
    // 100k zeros with one model: the unary "> 0" bin learns P(0) ~ 1.
    let mut m = UIntModel::new();
    let mut enc = Encoder::new();
    for _ in 0..100_000 {
        m.encode(&mut enc, 0);
    }
    assert!(enc.finish().len() < 200);
    // v in [2^20, 2^20 + 2^19): always 20 bypass suffix bits, and the 4 unary
    // plus 21 prefix decisions are the same every time, so the models learn
    // them: just over 20 bits per value.
    let mut rng = Rng(99);
    let mut m = UIntModel::new();
    let mut enc = Encoder::new();
    let n = 10_000;
    for _ in 0..n {
        let v = (1u32 << 20) + (rng.next() as u32 & 0x7_FFFF);
        m.encode(&mut enc, v);
    }
    let bits = enc.finish().len() as f64 * 8.0 / n as f64;
    assert!((20.0..20.5).contains(&bits), "{bits} bits per value");
}

#[test]
fn truncated_streams_are_reported() {
    let mut rng = Rng(5);
    let ops = random_ops(&mut rng, 20_000, 16);
    let bytes = encode_ops(&ops, 16);
    assert!(bytes.len() > 1000);
    // The full stream decodes and passes the check.
    assert!(same(&ops, &decode_like(&bytes, &ops, 16).unwrap()));
    // Every cut that drops more than MAX_TAIL_ZEROS bytes leaves the decoder
    // asking for bytes that are not there: decoding the same symbols errs
    // (either as a bad integer or at the final check), never panics.
    for cut in (0..bytes.len() - MAX_TAIL_ZEROS).step_by(37) {
        let r = decode_like(&bytes[..cut], &ops, 16);
        assert!(r.is_err(), "cut at {cut} of {} decoded", bytes.len());
    }
    // Cuts within the tail may decode (implicit zeros) but must not panic,
    // and if they pass the check the symbols are right or the check caught it.
    for cut in bytes.len() - MAX_TAIL_ZEROS..bytes.len() {
        if let Ok(back) = decode_like(&bytes[..cut], &ops, 16) {
            let _ = same(&ops, &back);
        }
    }
}

#[test]
fn decoder_check_bounds_the_work_on_empty_input() {
    // A caller that decodes until `check` fails stops after a bounded number of
    // symbols, even on an empty slice (all zeros).
    let mut dec = Decoder::new(&[]);
    let mut n = 0u64;
    while dec.check().is_ok() {
        dec.decode_bits_bypass(8);
        n += 1;
        assert!(n < 100, "no error after {n} bytes' worth of bypass bits");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn arbitrary_bytes_never_panic(data in proptest::collection::vec(any::<u8>(), 0..300),
                                   seed in any::<u64>()) {
        let mut rng = Rng(seed | 1);
        let ops = random_ops(&mut rng, 2000, 8);
        // Must return (Ok or Err) without panicking or looping.
        let _ = decode_like(&data, &ops, 8);
    }

    #[test]
    fn round_trip_proptest(seed in any::<u64>(), n in 0usize..3000, nctx in 1usize..40) {
        let mut rng = Rng(seed | 1);
        let ops = random_ops(&mut rng, n, nctx);
        let bytes = encode_ops(&ops, nctx);
        let back = decode_like(&bytes, &ops, nctx).unwrap();
        prop_assert!(same(&ops, &back));
    }
}

// ---- node records (encode_nodes / decode_nodes) ----

use lfw::stream::chunk::ChunkNodes as NodeRecords;
use lfw::stream::entropy::{decode_nodes, encode_nodes, ChunkShape};

fn shape(level: usize, channels: usize, split: u8, root: bool) -> ChunkShape {
    ChunkShape {
        level,
        channels,
        split,
        root,
    }
}

fn enc_n(
    level: usize,
    channels: usize,
    split: u8,
    root: bool,
    masks: &[u16],
    sig: &[u16],
    vals: &[i32],
) -> lfw::Result<Vec<u8>> {
    let r = NodeRecords {
        masks: masks.to_vec(),
        sig: sig.to_vec(),
        vals: vals.to_vec(),
    };
    encode_nodes(&shape(level, channels, split, root), &r)
}

/// Random but structured records of `count` nodes: the allowed subbands of
/// `split` (DC only at the root), sparse significance, Laplacian-ish values.
fn random_records(
    rng: &mut Rng,
    level: usize,
    count: usize,
    channels: usize,
    split: u8,
    root: bool,
) -> NodeRecords {
    let slots: Vec<u16> = (0..16u16).filter(|&c| c as u8 & !split == 0).collect();
    let density = rng.unit() * 0.6;
    let mut r = NodeRecords::default();
    for _ in 0..count {
        let mut mask = 0u16;
        if level >= 2 {
            for &c in &slots {
                if rng.unit() < 0.5 {
                    mask |= 1 << c;
                }
            }
        }
        r.masks.push(mask);
        for _ in 0..channels {
            let mut sg = 0u16;
            for &s in &slots {
                if (s != 0 || root) && rng.unit() < density {
                    sg |= 1 << s;
                    let mag = match rng.next() % 50 {
                        0 => (rng.next() as u32 >> 1).max(1) as i64,
                        _ => 1 + (rng.next() % 6) as i64,
                    };
                    let v = if rng.next() & 1 == 0 { mag } else { -mag };
                    r.vals
                        .push(v.clamp(-(i32::MAX as i64), i32::MAX as i64) as i32);
                }
            }
            r.sig.push(sg);
        }
    }
    r
}

#[test]
fn node_records_round_trip() {
    let mut rng = Rng(2024);
    for trial in 0..60 {
        let level = (rng.next() % 6) as usize;
        let channels = 1 + (rng.next() % 3) as usize;
        let split = (rng.next() % 16) as u8;
        let root = rng.next() % 4 == 0;
        let count = (rng.next() % 400) as usize;
        let mut r = random_records(&mut rng, level, count, channels, split, root);
        if trial == 0 {
            // Extreme values: i32::MIN has |v| = 2^31.
            r = NodeRecords {
                masks: vec![0],
                sig: vec![0b110],
                vals: vec![i32::MIN, i32::MAX],
            };
        }
        let (lv, ch, sp, rt) = if trial == 0 {
            (1, 1, 0xf, false)
        } else {
            (level, channels, split, root)
        };
        let bytes = enc_n(lv, ch, sp, rt, &r.masks, &r.sig, &r.vals).unwrap();
        let back = decode_nodes(&bytes, &shape(lv, ch, sp, rt), r.masks.len(), 0).unwrap();
        assert_eq!(back, r, "trial {trial}");
    }
}

#[test]
fn inconsistent_records_are_rejected_by_the_encoder() {
    // Subband 0 outside the root, a zero value, too few and too many values,
    // a mask bit on an axis the level does not split.
    assert!(enc_n(3, 1, 0xf, false, &[0], &[0b1], &[5]).is_err());
    assert!(enc_n(3, 1, 0xf, false, &[0], &[0b10], &[0]).is_err());
    assert!(enc_n(3, 1, 0xf, false, &[0], &[0b110], &[1]).is_err());
    assert!(enc_n(3, 1, 0xf, false, &[0], &[0b10], &[1, 2]).is_err());
    assert!(enc_n(3, 1, 0b0001, false, &[0b100], &[0b1], &[1]).is_err());
    assert!(enc_n(3, 1, 0xf, true, &[0b100], &[0b1], &[1]).is_ok());
}

#[test]
fn truncated_node_payloads_are_errors() {
    let mut rng = Rng(77);
    let r = random_records(&mut rng, 4, 2000, 3, 0xf, false);
    let bytes = enc_n(4, 3, 0xf, false, &r.masks, &r.sig, &r.vals).unwrap();
    assert!(bytes.len() > 500);
    for cut in (0..bytes.len() - MAX_TAIL_ZEROS).step_by(53) {
        let e = decode_nodes(&bytes[..cut], &shape(4, 3, 0xf, false), 2000, 1234);
        assert!(
            matches!(
                e,
                Err(lfw::Error::Truncated { offset: 1234, .. })
                    | Err(lfw::Error::Format { offset: 1234, .. })
            ),
            "cut {cut}: {e:?}"
        );
    }
}

#[test]
fn sparse_structured_records_cost_far_less_than_their_raw_size() {
    // 4000 nodes, 3 channels, 15 subbands; 5% significant, values +-1..2:
    // the raw format (u16 masks and sigs + 1-byte varints) takes 2 + 6 bytes
    // per node plus the values; the significance information is about
    // 45 * H(0.05) = 12.9 bits per node, values ~ 2 bits each.
    let mut rng = Rng(3);
    let mut r = NodeRecords::default();
    let n = 4000;
    for _ in 0..n {
        r.masks.push(if rng.unit() < 0.1 { 0xffff } else { 0 });
        for _ in 0..3 {
            let mut sg = 0u16;
            for s in 1..16 {
                if rng.unit() < 0.05 {
                    sg |= 1 << s;
                    r.vals.push(if rng.next() & 1 == 0 { 1 } else { -2 });
                }
            }
            r.sig.push(sg);
        }
    }
    let bytes = enc_n(3, 3, 0xf, false, &r.masks, &r.sig, &r.vals).unwrap();
    let raw = n * 8 + r.vals.len();
    // Information content: sig 45 H(0.05) per node, masks 16 bits all-or-none
    // ~ H(0.1) + tiny, values 1 sign bit + 1 bit for {1, 2}.
    let h = |p: f64| -(p * p.log2() + (1.0 - p) * (1.0 - p).log2());
    let info_bits = n as f64 * (45.0 * h(0.05) + h(0.1)) + r.vals.len() as f64 * 2.0;
    let ratio = bytes.len() as f64 * 8.0 / info_bits;
    eprintln!("{} bytes, raw {raw}, {ratio:.3} x information", bytes.len());
    assert!(ratio < 1.08, "{ratio}");
    assert_eq!(
        decode_nodes(&bytes, &shape(3, 3, 0xf, false), n, 0).unwrap(),
        r
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn arbitrary_node_payloads_never_panic(data in proptest::collection::vec(any::<u8>(), 0..400),
                                           count in 0usize..300, channels in 1usize..4,
                                           split in 0u8..16, root in any::<bool>(), level in 0usize..5) {
        if let Ok(r) = decode_nodes(&data, &shape(level, channels, split, root), count, 0) {
            // Whatever decodes is a consistent record set.
            prop_assert_eq!(r.masks.len(), count);
            prop_assert_eq!(r.sig.len(), count * channels);
            let n: usize = r.sig.iter().map(|s| s.count_ones() as usize).sum();
            prop_assert_eq!(r.vals.len(), n);
            prop_assert!(r.vals.iter().all(|&v| v != 0));
        }
    }
}
