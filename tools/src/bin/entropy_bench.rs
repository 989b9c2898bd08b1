//! Speed of the adaptive range coder (src/stream/entropy.rs), single thread.
//!
//! `cargo run --release -p lfw-tools --bin entropy_bench [-- DECISIONS]`
//! codes DECISIONS (default 50 million) context-modelled binary decisions
//! drawn from 64 contexts with skewed probabilities, then decodes them, and
//! prints millions of decisions per second for each direction.

use lfw::stream::entropy::{Context, Decoder, Encoder};
use std::time::Instant;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(50_000_000);
    // xorshift64*: a context index and a bit per decision, precomputed so
    // the timing covers the coder only.
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        s.wrapping_mul(0x2545_F491_4F6C_DD1D)
    };
    let mut ctx_of = Vec::with_capacity(n);
    let mut bits = Vec::with_capacity(n);
    for _ in 0..n {
        let r = next();
        let c = (r & 63) as u8;
        // Context c has P(1) = (c + 1) / 130: from 0.8% to 49%.
        let p = (u64::from(c) + 1) * (u64::from(u32::MAX) / 130);
        ctx_of.push(c);
        bits.push((r >> 32) < p);
    }
    let entropy: f64 = (0..64)
        .map(|c| {
            let p = (c as f64 + 1.0) / 130.0;
            -(p * p.log2() + (1.0 - p) * (1.0 - p).log2())
        })
        .sum::<f64>()
        / 64.0;

    let t = Instant::now();
    let mut ctxs = [Context::new(); 64];
    let mut enc = Encoder::new();
    for (&c, &b) in ctx_of.iter().zip(&bits) {
        enc.encode_bit(&mut ctxs[c as usize], b);
    }
    let bytes = enc.finish();
    let enc_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let mut ctxs = [Context::new(); 64];
    let mut dec = Decoder::new(&bytes);
    let mut wrong = 0usize;
    for (&c, &b) in ctx_of.iter().zip(&bits) {
        wrong += usize::from(dec.decode_bit(&mut ctxs[c as usize]) != b);
    }
    let dec_s = t.elapsed().as_secs_f64();
    assert_eq!(wrong, 0, "decode mismatch");

    let bpd = bytes.len() as f64 * 8.0 / n as f64;
    println!(
        "{n} decisions, 64 contexts: {} bytes, {bpd:.4} bits/decision (source entropy {entropy:.4}, {:.2}% over)",
        bytes.len(),
        100.0 * (bpd / entropy - 1.0)
    );
    println!(
        "encode {:.1} M decisions/s, decode {:.1} M decisions/s",
        n as f64 / enc_s / 1e6,
        n as f64 / dec_s / 1e6
    );
}
