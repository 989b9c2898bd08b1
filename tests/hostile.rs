//! Hostile input: every-byte truncation, bit-flip and block-overwrite
//! sweeps with salvage, and hand-crafted streams that claim absurd sizes
//! (formats/lfw.md §3, §4, §6, §7).

mod common;

use common::{cases, field_f32, mse, opts, Case};
use lfw::decode::{DecodeOptions, Decoder};
use lfw::stream::chunk::{ChunkHeader, CHUNK_HEADER_LEN};
use lfw::stream::header::HEADER_LEN;
use lfw::stream::reader::{scan, ChunkInfo};
use lfw::stream::{encode, Header, Limits, Rate};
use lfw::transform::Wavelet;
use lfw::Error;

/// Largest relative MSE rise accepted when a chunk is added to a stream
/// whose transform is not orthonormal (see the truncation test).
const MAX_RISE: f64 = 0.05;

fn strict() -> DecodeOptions {
    DecodeOptions {
        limits: Limits::tight(),
        salvage: false,
    }
}

fn salvage() -> DecodeOptions {
    DecodeOptions {
        limits: Limits::tight(),
        salvage: true,
    }
}

fn chunks_of(bytes: &[u8]) -> Vec<ChunkInfo> {
    scan(bytes, &Limits::tight(), false).unwrap().chunks
}

fn values(dec: &Decoder) -> Vec<f32> {
    dec.decode_values().unwrap()
}

/// Every prefix length 0..=len: shorter than the header is `Truncated`;
/// from the header on it opens and decodes to an approximation made of the
/// complete chunks it holds (lfw §6.3); the error never increases when a
/// chunk is added (lossy streams: orthonormal Haar or biorthogonal lifting
/// with a deadzone quantiser whose error per kept coefficient is below the
/// coefficient itself); the full stream is exact for lossless ones.
#[test]
fn every_prefix_decodes_or_is_a_clear_error() {
    for case in cases() {
        let Case {
            name,
            field,
            bytes,
            lossless,
            haar,
        } = &case;
        let n = bytes.len();
        let total_chunks = chunks_of(bytes).len();
        let mut prev_chunks = u64::MAX;
        let mut prev_mse = f64::INFINITY;
        let mut mses = Vec::new();
        let (mut errors, mut opened, mut rises, mut worst) = (0, 0, 0, 0f64);
        // Orthonormal: Haar with no unpaired sample (every axis a power of
        // two), lossy. There a kept coefficient's error is below the
        // coefficient (deadzone, offset < 1) and Parseval carries that to
        // the samples, so adding a chunk can only lower the MSE. The integer
        // S-transform, odd lengths (the unpaired sample is scaled by sqrt 2)
        // and the biorthogonal 5/3 and 9/7 are not orthonormal: there a
        // chunk may raise the MSE slightly, and clamping adds to that.
        let orthonormal = *haar && !*lossless && field.dims().iter().all(|d| d.is_power_of_two());
        for len in 0..=n {
            let prefix = &bytes[..len];
            let dec = match Decoder::with_options(prefix, strict()) {
                Err(Error::Truncated { offset: 0, .. }) if len < HEADER_LEN => {
                    errors += 1;
                    continue;
                }
                Err(e) => panic!("{name}: prefix {len}/{n}: unexpected error {e}"),
                Ok(_) if len < HEADER_LEN => {
                    panic!("{name}: prefix {len} shorter than the header opened")
                }
                Ok(d) => d,
            };
            opened += 1;
            let u = dec.usage();
            assert!(
                u.bytes <= len as u64,
                "{name}: prefix {len} uses {} bytes",
                u.bytes
            );
            assert_eq!(u.complete, len == n, "{name}: prefix {len}: complete flag");
            assert!(u.lost_chunks.is_empty());
            if u.chunks == prev_chunks {
                continue; // same chunks as the previous prefix: same decode
            }
            assert!(
                prev_chunks == u64::MAX || u.chunks == prev_chunks + 1,
                "{name}: prefix {len} skipped a chunk"
            );
            prev_chunks = u.chunks;
            let v = values(&dec);
            let e = mse(&v, field);
            if e > prev_mse * (1.0 + 1e-6) + 1e-9 {
                rises += 1;
                worst = worst.max(e / prev_mse - 1.0);
                assert!(
                    !orthonormal,
                    "{name}: MSE rose from {prev_mse} to {e} at chunk {} (prefix {len})",
                    u.chunks
                );
                assert!(
                    e <= prev_mse * (1.0 + MAX_RISE),
                    "{name}: MSE rose by more than {MAX_RISE} from {prev_mse} to {e} at chunk {} (prefix {len})",
                    u.chunks
                );
            }
            prev_mse = e;
            mses.push(e);
            if *haar {
                // Point queries on the prefix agree with its whole-field decode.
                let d = field.dims();
                let c = field.channels();
                let mut out = [0f32; 4];
                for (j, idx) in [
                    [0, 0, 0, 0],
                    [d[0] - 1, d[1] / 2, d[2] - 1, d[3] / 3],
                    [d[0] / 2, d[1] - 1, 1 % d[2], d[3] - 1],
                ]
                .into_iter()
                .enumerate()
                {
                    dec.query(idx, &mut out).unwrap();
                    let at = field.offset(idx);
                    for ch in 0..c {
                        let tol = if *lossless { 0.0 } else { 1e-3 };
                        assert!(
                            (out[ch] - v[at + ch]).abs() <= tol,
                            "{name}: prefix {len}: query {j} ch {ch}"
                        );
                    }
                }
            }
        }
        assert_eq!(
            prev_chunks as usize, total_chunks,
            "{name}: the full stream uses every chunk"
        );
        if *lossless {
            assert_eq!(prev_mse, 0.0, "{name}: full lossless decode is exact");
        }
        eprintln!(
            "truncation {name}: {} bytes, {total_chunks} chunks, {} prefixes: {errors} Truncated errors (< header), \
             {opened} decoded; MSE first/last {:.3}/{:.4}; MSE rises at chunk boundaries: {rises} \
             (largest {:.3}%, orthonormal: {orthonormal})",
            n,
            n + 1,
            mses[0],
            mses[mses.len() - 1],
            100.0 * worst
        );
    }
}

/// Which checksummed region a byte is in: the stream header, or a chunk
/// (header or payload), with the chunk's index and offset.
fn region(chunks: &[ChunkInfo], at: usize) -> Option<&ChunkInfo> {
    chunks
        .iter()
        .find(|c| (c.offset as usize..c.end() as usize).contains(&at))
}

/// One bit flipped at every byte offset (bit `offset * 5 mod 8`) of every
/// small stream. Every byte of a stream lies in a checksummed region (the
/// header CRC covers bytes 0..140, each chunk header its 40 bytes, each
/// payload its own CRC), so every flip must be detected by the strict
/// decoder: in the header as a format error, in a chunk as a checksum error
/// naming that chunk's offset. In salvage mode a payload flip loses exactly
/// that chunk and the rest decodes, with an error between the intact
/// decode's and that of the prefix that stops before the damaged chunk.
#[test]
fn bit_flip_sweep_detects_every_flip() {
    let (mut total, mut detected, mut in_header, mut in_chunk_header, mut in_payload) =
        (0, 0, 0, 0, 0);
    for case in cases() {
        let bytes = &case.bytes;
        let chunks = chunks_of(bytes);
        let full = mse(
            &values(&Decoder::with_options(bytes, strict()).unwrap()),
            &case.field,
        );
        // MSE of the prefix ending just before chunk k (the same for every flip in k).
        let before: Vec<f64> = chunks
            .iter()
            .map(|c| {
                let d = Decoder::with_options(&bytes[..c.offset as usize], strict()).unwrap();
                mse(&values(&d), &case.field)
            })
            .collect();
        for at in 0..bytes.len() {
            let mut b = bytes.clone();
            b[at] ^= 1 << (at * 5 % 8);
            total += 1;
            let r = Decoder::with_options(&b, strict());
            match (region(&chunks, at), &r) {
                (
                    None,
                    Err(Error::Format { .. } | Error::Truncated { .. } | Error::Limit { .. }),
                ) => {
                    assert!(
                        at < HEADER_LEN,
                        "{}: flip at {at} outside header and chunks",
                        case.name
                    );
                    in_header += 1;
                    detected += 1;
                    // A corrupt header stays an error in salvage mode.
                    assert!(
                        Decoder::with_options(&b, salvage()).is_err(),
                        "{}: header flip {at} salvaged",
                        case.name
                    );
                }
                (Some(c), Err(Error::Checksum { chunk, offset })) => {
                    assert_eq!(
                        (*chunk, *offset),
                        (c.index, c.offset),
                        "{}: flip at {at}",
                        case.name
                    );
                    detected += 1;
                    let s = Decoder::with_options(&b, salvage())
                        .unwrap_or_else(|e| panic!("{}: salvage of flip {at}: {e}", case.name));
                    let u = s.usage();
                    assert!(!u.complete);
                    assert_eq!(
                        u.lost_chunks,
                        vec![c.offset],
                        "{}: flip {at}: lost chunks",
                        case.name
                    );
                    let in_hdr = (at - c.offset as usize) < CHUNK_HEADER_LEN;
                    if in_hdr {
                        in_chunk_header += 1;
                    } else {
                        in_payload += 1;
                        assert_eq!(
                            u.chunks as usize,
                            chunks.len() - 1,
                            "{}: flip {at}",
                            case.name
                        );
                        assert_eq!(
                            u.nodes,
                            chunks.iter().map(|x| x.header.nodes).sum::<u64>() - c.header.nodes
                        );
                    }
                    if !case.lossless {
                        let e = mse(&values(&s), &case.field);
                        let lo = full * (1.0 - 1e-6) - 1e-9;
                        let hi = before[c.index as usize] * (1.0 + 1e-6) + 1e-9;
                        assert!(
                            e >= lo && e <= hi,
                            "{}: flip {at} in chunk {}: MSE {e} not in [{full}, {hi}]",
                            case.name,
                            c.index
                        );
                    }
                }
                (reg, r) => panic!(
                    "{}: flip at byte {at} (chunk {:?}) not detected: {:?}",
                    case.name,
                    reg.map(|c| c.index),
                    r.as_ref().map(|d| d.usage().clone())
                ),
            }
        }
    }
    eprintln!(
        "bit-flip sweep: {total} flips, {detected} detected ({in_header} in stream headers, \
         {in_chunk_header} in chunk headers, {in_payload} in payloads); all bytes are checksummed"
    );
    assert_eq!(
        detected, total,
        "every flip in a checksummed region is detected"
    );
}

/// A 16-byte block overwritten inside each chunk's payload: a checksum error
/// at that chunk's offset; in salvage mode only that chunk is lost.
#[test]
fn overwritten_block_is_detected_and_salvaged() {
    let case = &cases()[0];
    let chunks = chunks_of(&case.bytes);
    let mut hit = 0;
    for c in chunks.iter().filter(|c| c.header.payload_len >= 16) {
        let mut b = case.bytes.clone();
        let start = c.payload_range().start + (c.header.payload_len as usize - 16) / 2;
        b[start..start + 16].copy_from_slice(&[0xA5; 16]);
        match Decoder::with_options(&b, strict()) {
            Err(Error::Checksum { chunk, offset }) => {
                assert_eq!((chunk, offset), (c.index, c.offset))
            }
            other => panic!(
                "block in chunk {} not detected: {:?}",
                c.index,
                other.map(|d| d.usage().clone())
            ),
        }
        let s = Decoder::with_options(&b, salvage()).unwrap();
        assert_eq!(s.usage().lost_chunks, vec![c.offset]);
        assert_eq!(s.usage().chunks as usize, chunks.len() - 1);
        hit += 1;
    }
    assert!(hit >= 3, "the stream has chunks with 16-byte payloads");
}

/// Salvage loses that chunk's nodes and nothing else. A lossy f32 stream
/// decodes linearly (no clamping), so for a damaged level-1 chunk (no
/// descendants) `salvaged = full - (prefix_after - prefix_before)`, where
/// the two prefixes end just after and just before that chunk.
#[test]
fn salvage_keeps_every_other_chunk_intact() {
    let field = field_f32([4, 4, 8, 8], 2, 9);
    let bytes = encode(&field, &opts(Rate::Step(0.01), [Wavelet::Haar; 2]))
        .unwrap()
        .bytes;
    let chunks = chunks_of(&bytes);
    let full = values(&Decoder::with_options(&bytes, strict()).unwrap());
    let leaves: Vec<&ChunkInfo> = chunks.iter().filter(|c| c.header.level == 1).collect();
    assert!(leaves.len() >= 3, "{} level-1 chunks", leaves.len());
    for c in leaves {
        let mut b = bytes.clone();
        b[c.payload_range().start] ^= 0x10;
        let s = Decoder::with_options(&b, salvage()).unwrap();
        assert_eq!(s.usage().lost_chunks, vec![c.offset]);
        let got = values(&s);
        let after = values(&Decoder::with_options(&bytes[..c.end() as usize], strict()).unwrap());
        let before = values(&Decoder::with_options(&bytes[..c.offset as usize], strict()).unwrap());
        let mut changed = 0;
        for i in 0..full.len() {
            let want = full[i] - (after[i] - before[i]);
            assert!(
                (got[i] - want).abs() < 1e-4,
                "chunk {}: value {i}: {} vs {want}",
                c.index,
                got[i]
            );
            changed += (got[i] != full[i]) as usize;
        }
        assert!(
            changed > 0 && changed < full.len(),
            "chunk {}: {changed} values changed",
            c.index
        );
    }
}

/// A damaged chunk header: strict decoding names the chunk and its offset;
/// salvage resynchronises on the next valid chunk header (lfw §6.4) and
/// reports the damaged one as lost.
#[test]
fn damaged_chunk_header_is_skipped_in_salvage_mode() {
    let case = &cases()[0];
    let chunks = chunks_of(&case.bytes);
    for c in &chunks[1..chunks.len() - 1] {
        let mut b = case.bytes.clone();
        b[c.offset as usize + 17] ^= 0x40; // node count
        match Decoder::with_options(&b, strict()) {
            Err(Error::Checksum { chunk, offset }) => {
                assert_eq!((chunk, offset), (c.index, c.offset))
            }
            other => panic!(
                "chunk header {} not detected: {:?}",
                c.index,
                other.map(|d| d.usage().clone())
            ),
        }
        let s = Decoder::with_options(&b, salvage()).unwrap();
        let u = s.usage();
        assert_eq!(u.chunks as usize, chunks.len() - 1, "chunk {}", c.index);
        assert_eq!(
            u.lost_chunks,
            vec![c.offset],
            "chunk {}: damaged header reported",
            c.index
        );
        assert!(!u.complete);
        let e = mse(&values(&s), &case.field);
        assert!(e.is_finite());
    }
}

// ---- Limits: hand-made streams that claim absurd sizes (lfw §7) ----

/// The header of a real small stream, re-serialised after `edit` (so its
/// CRC is valid and only the edited field is absurd).
fn crafted_header(edit: impl FnOnce(&mut Header)) -> Vec<u8> {
    let bytes = &cases()[0].bytes;
    let mut h = Header::parse(bytes, &Limits::default()).unwrap();
    // The crafted chunks below carry zstd frames (coder 0, lfw §4.2).
    h.coder = lfw::stream::Coder::Zstd;
    edit(&mut h);
    h.to_bytes()
}

fn chunk_header(
    level: usize,
    first_node: u64,
    nodes: u64,
    children_before: u64,
    payload: &[u8],
    raw_len: u64,
) -> Vec<u8> {
    ChunkHeader {
        level,
        first_node,
        nodes,
        children_before,
        payload_len: payload.len() as u64,
        raw_len,
        payload_crc: crc32fast::hash(payload),
        layer: 0,
    }
    .to_bytes()
    .to_vec()
}

/// The inputs of [`absurd_claims_are_errors_in_bounded_memory`]: name, bytes,
/// and whether the decoder must fail (`true`) or open a partial stream.
fn absurd_streams() -> Vec<(&'static str, Vec<u8>, bool)> {
    let mut v = Vec::new();
    // 2^60 samples: (2^15)^4 x 1 channel.
    v.push((
        "2^60 samples",
        crafted_header(|h| {
            h.dims = [1 << 15; 4];
            h.channels = 1;
            h.levels = 15;
        }),
        true,
    ));
    // 10^12 nodes in a header of a small field (and of the largest one the
    // sample limit allows).
    v.push((
        "10^12 nodes",
        crafted_header(|h| h.total_nodes = 1_000_000_000_000),
        true,
    ));
    v.push((
        "10^12 nodes, big dims",
        crafted_header(|h| {
            h.dims = [256, 256, 256, 1024];
            h.channels = 1;
            h.levels = 10;
            h.total_nodes = 1_000_000_000_000;
        }),
        true,
    ));
    // 2^32 - 1 chunks for 1 node.
    v.push((
        "2^32 chunks",
        crafted_header(|h| h.total_chunks = u32::MAX as u64),
        true,
    ));
    // A header length of 4 GiB.
    let mut b = crafted_header(|_| {});
    b[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    v.push(("4 GiB header", b, true));
    // A big field (2^30 nodes of 24 bytes each in memory) whose chunks claim
    // 2^28 nodes each but hold no payload: contiguous (strict) and with a
    // gap (salvage order) — the nodes must not be allocated before the
    // payloads prove they exist.
    let big = |h: &mut Header| {
        h.dims = [256, 256, 256, 1024];
        h.channels = 1;
        h.levels = 10;
        h.colour = lfw::stream::Colour::None;
        h.total_nodes = 1 << 30;
        h.total_chunks = 1 << 20;
    };
    let root = {
        // A real root chunk: no children, DC only.
        let raw = [0u8, 0, 1, 0, 2];
        let payload = zstd::bulk::compress(&raw, 3).unwrap();
        let mut c = chunk_header(10, 0, 1, 0, &payload, raw.len() as u64);
        c.extend_from_slice(&payload);
        c
    };
    let mut b = crafted_header(big);
    b.extend_from_slice(&root);
    for i in 0..3u64 {
        b.extend(chunk_header(9, 1 + i * (1 << 28), 1 << 28, 0, &[], 1 << 30));
    }
    v.push(("3 x 2^28 empty nodes", b, true));
    // The same claims in a range-coded stream (coder 1, lfw §4.2a): the
    // range decoder must not reserve the claimed nodes either.
    let range_big = |h: &mut Header| {
        big(h);
        h.coder = lfw::stream::Coder::Range;
    };
    let range_root = {
        let shape = lfw::stream::entropy::ChunkShape {
            level: 10,
            channels: 1,
            split: lfw::tree::Layout::new([256, 256, 256, 1024]).split_mask(10),
            root: true,
        };
        let nodes = lfw::stream::chunk::ChunkNodes {
            masks: vec![0],
            sig: vec![1],
            vals: vec![1],
        };
        let payload = lfw::stream::entropy::encode_nodes(&shape, &nodes).unwrap();
        let raw = lfw::stream::chunk::raw_len(10, &nodes);
        let mut c = chunk_header(10, 0, 1, 0, &payload, raw);
        c.extend_from_slice(&payload);
        c
    };
    let mut b = crafted_header(range_big);
    b.extend_from_slice(&range_root);
    for i in 0..3u64 {
        let payload = [0u8; 8];
        b.extend(chunk_header(
            9,
            1 + i * (1 << 28),
            1 << 28,
            0,
            &payload,
            1 << 30,
        ));
        b.extend_from_slice(&payload);
    }
    v.push(("3 x 2^28 range-coded nodes in 8 bytes", b, true));
    // A chunk longer than the file, within the limits: a partial stream
    // (lfw §6.3), nothing allocated for it.
    let mut b = crafted_header(big);
    b.extend_from_slice(&root);
    let mut c = chunk_header(9, 1, 1 << 20, 0, &[0; 16], 1 << 22);
    c[28..32].copy_from_slice(&(1u32 << 29).to_le_bytes());
    let crc = crc32fast::hash(&c[..40]);
    c[40..44].copy_from_slice(&crc.to_le_bytes());
    b.extend(c);
    b.extend_from_slice(&[0; 16]);
    v.push(("chunk longer than the file", b, false));
    // A chunk payload over the chunk limit (2^32 - 1 bytes > 1 GiB).
    let mut b = crafted_header(big);
    b.extend_from_slice(&root);
    let mut c = chunk_header(9, 1, 1, 0, &[], 100);
    c[28..32].copy_from_slice(&u32::MAX.to_le_bytes());
    let crc = crc32fast::hash(&c[..40]);
    c[40..44].copy_from_slice(&crc.to_le_bytes());
    b.extend(c);
    v.push(("4 GiB chunk payload", b, true));
    // A zstd frame whose header claims 2^29 bytes but which holds none.
    let mut b = crafted_header(big);
    b.extend_from_slice(&root);
    let frame = zstd::bulk::compress(&[7u8; 64], 1).unwrap();
    b.extend(chunk_header(9, 1, 1 << 28, 0, &frame, 1 << 30));
    b.extend_from_slice(&frame);
    v.push(("zstd frame shorter than its raw length", b, true));
    v
}

/// Runs every absurd stream through the decoder with the default limits.
/// Called in a child process with its address space capped at 1 GiB (see
/// below): honouring any of the claims would need from 1 GiB to 24 TiB,
/// so an allocation sized by a claim aborts the child.
#[test]
#[ignore = "run by absurd_claims_are_errors_in_bounded_memory in a memory-capped child"]
fn absurd_claims_child() {
    for (name, bytes, must_fail) in absurd_streams() {
        let r = Decoder::with_options(&bytes, DecodeOptions::default());
        let r2 = Decoder::with_options(
            &bytes,
            DecodeOptions {
                salvage: true,
                ..DecodeOptions::default()
            },
        );
        match (&r, must_fail) {
            (Err(e), true) => eprintln!("absurd stream '{name}' ({} bytes): {e}", bytes.len()),
            (Ok(d), false) => {
                assert!(!d.usage().complete, "{name}");
                assert_eq!(d.usage().chunks, 1, "{name}: only the root chunk");
                eprintln!(
                    "absurd stream '{name}' ({} bytes): partial stream, {:?}",
                    bytes.len(),
                    d.usage()
                );
            }
            (r, _) => panic!("{name}: {:?}", r.as_ref().map(|d| d.usage().clone())),
        }
        if must_fail {
            // Salvage mode loses the bogus chunks but must not allocate for them either.
            if let Ok(d) = &r2 {
                assert!(!d.usage().complete, "{name}: salvaged as complete");
            }
        }
    }
}

#[test]
fn absurd_claims_are_errors_in_bounded_memory() {
    // The crafted streams are what they claim to be (checked here, in the
    // parent, with no memory cap).
    let streams = absurd_streams();
    assert!(streams.iter().all(|(_, b, _)| b.len() < 4096));
    assert!(matches!(
        Header::parse(&streams[0].1, &Limits::default()),
        Err(Error::Format { offset: 16, .. } | Error::Limit { .. })
    ));
    if !cfg!(target_os = "linux") || !std::path::Path::new("/bin/sh").exists() {
        eprintln!("skipping the memory-capped run: needs Linux and /bin/sh (ulimit -v)");
        return absurd_claims_child();
    }
    let exe = std::env::current_exe().unwrap();
    let out = std::process::Command::new("/bin/sh")
        .arg("-c")
        .arg("ulimit -v 1048576 && exec \"$0\" --exact absurd_claims_child --ignored --nocapture --test-threads=1")
        .arg(&exe)
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .unwrap();
    let log =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    eprintln!("{log}");
    assert!(
        out.status.success(),
        "the memory-capped child failed (an allocation sized by a claim?): {log}"
    );
    assert!(log.contains("1 passed"), "the child ran the test: {log}");
}

/// A chunk after the root that claims `first_node = 2^64 - 1` (a gap, which
/// salvage mode allows past damage): `first_node + nodes` overflows u64. Both
/// modes must reject it as out of range, never panic on the sum (lfw §4.3).
#[test]
fn chunk_node_range_overflow_is_a_format_error() {
    let mut b = crafted_header(|h| {
        h.dims = [256, 256, 256, 1024];
        h.channels = 1;
        h.levels = 10;
        h.colour = lfw::stream::Colour::None;
        h.total_nodes = 1 << 30;
        h.total_chunks = 1 << 20;
    });
    let raw = [0u8, 0, 1, 0, 2];
    let payload = zstd::bulk::compress(&raw, 3).unwrap();
    b.extend(chunk_header(10, 0, 1, 0, &payload, raw.len() as u64));
    b.extend_from_slice(&payload);
    let at = b.len() as u64;
    // Level 9 below the root, one node of one channel: raw_len 4 is the minimum.
    b.extend(chunk_header(9, u64::MAX, 1, 0, &[0; 8], 4));
    b.extend_from_slice(&[0; 8]);
    for salvage in [false, true] {
        match scan(&b, &Limits::default(), salvage) {
            Err(Error::Format { offset, .. }) => assert_eq!(offset, at, "salvage {salvage}"),
            r => panic!("salvage {salvage}: {r:?}"),
        }
        let opts = DecodeOptions {
            salvage,
            ..DecodeOptions::default()
        };
        assert!(
            Decoder::with_options(&b, opts).is_err(),
            "salvage {salvage}"
        );
    }
}
