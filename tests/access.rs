//! Random access: the chunk-lazy decoder over a slice, a memory map and a
//! `Read + Seek` answers exactly what the in-memory decoder answers, its
//! cache stays inside its budget, and bad input gives clean errors.
mod common;

use lfw::decode::Decoder;
use lfw::field::LightField;
use lfw::stream::lazy::{LazyDecoder, LazyOptions, SeekSource};
use lfw::stream::{encode, mmap, EncodeOptions, Limits, Rate};
use lfw::{Error, RaySource};
use std::io::Cursor;

/// A smooth scene with some texture, so every level has coefficients.
fn field(dims: [usize; 4], c: usize) -> LightField {
    common::waves_u8(
        dims,
        c,
        &common::Waves {
            seed: 0x5eed,
            mean: 120.0,
            a: 60.0,
            a_view: 0.7,
            a_freq: 0.4,
            b: 40.0,
            b_view: 0.5,
            b_freq: 0.3,
            noise: 21,
        },
    )
}

fn opts(rate: Rate) -> EncodeOptions {
    EncodeOptions {
        rate,
        chunk_nodes: 7, // many chunks
        ..EncodeOptions::haar_tree()
    }
}

fn small_cache(bytes: usize) -> LazyOptions {
    LazyOptions {
        limits: Limits::default(),
        cache_bytes: bytes,
    }
}

fn assert_same(a: &[f32], b: &[f32], what: &str) {
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.to_bits(), y.to_bits(), "{what}: {a:?} vs {b:?}");
    }
}

#[test]
fn lazy_sources_equal_the_in_memory_decoder_on_random_queries() {
    let dir = tempfile::tempdir().unwrap();
    for (rate, c, what) in [
        (Rate::Step(6.0), 3, "lossy rgb"),
        (Rate::Lossless, 3, "lossless rgb"),
        (Rate::Step(3.0), 1, "lossy grey"),
        (Rate::Lossless, 1, "lossless grey"),
    ] {
        let lf = field([5, 6, 12, 10], c);
        let enc = encode(&lf, &opts(rate)).unwrap();
        assert!(enc.stats.chunks > 20, "{what}: {} chunks", enc.stats.chunks);
        let path = dir.path().join(format!("{}.lfw", what.replace(' ', "_")));
        std::fs::write(&path, &enc.bytes).unwrap();
        let mem = Decoder::new(&enc.bytes).unwrap();
        // A budget of a few chunks: queries evict and re-decode all the time.
        let cache = small_cache(4096);
        let slice = LazyDecoder::with_options(&enc.bytes[..], cache).unwrap();
        let mapped = mmap::open_with(&path, cache).unwrap();
        let seek = LazyDecoder::with_options(
            SeekSource::new(Cursor::new(enc.bytes.clone())).unwrap(),
            cache,
        )
        .unwrap();
        let file = mmap::open_read(&path, LazyOptions::default()).unwrap();
        let d = lf.dims();
        let mut rng = common::Rng(11);
        let (mut a, mut b) = ([0f32; 4], [0f32; 4]);
        for _ in 0..3000 {
            let i = [0, 1, 2, 3].map(|k| rng.below(d[k]));
            mem.query(i, &mut a).unwrap();
            slice.query(i, &mut b).unwrap();
            assert_same(&a, &b, what);
            mapped.query(i, &mut b).unwrap();
            assert_same(&a, &b, what);
            seek.query(i, &mut b).unwrap();
            assert_same(&a, &b, what);
            file.query(i, &mut b).unwrap();
            assert_same(&a, &b, what);
            mapped.sample(i, &mut b);
            assert_same(&a, &b, what);
            if rate == Rate::Lossless {
                for (ch, &v) in b.iter().enumerate().take(c) {
                    assert_eq!(v, lf.get(i, ch), "{what}: lossless query {i:?}");
                }
            }
        }
        assert!(
            slice.chunks_decoded() > enc.stats.chunks,
            "{what}: the small cache must have evicted"
        );
        // Regions and views agree too.
        let (lo, hi) = ([1, 2, 3, 0], [4, 5, 11, 7]);
        let r1 = mem.decode_region(lo, hi).unwrap();
        let r2 = mapped.decode_region(lo, hi).unwrap();
        assert_eq!(r1.samples(), r2.samples(), "{what}: region");
        assert_eq!(r1.geometry(), r2.geometry(), "{what}: region geometry");
        let v = seek.decode_view(4, 5).unwrap();
        let v1 = mem.decode_region([4, 5, 0, 0], [5, 6, 12, 10]).unwrap();
        assert_eq!(v.samples(), v1.samples(), "{what}: view");
        // Out-of-range queries are errors, not panics.
        assert!(matches!(
            mapped.query([5, 0, 0, 0], &mut b),
            Err(Error::Param(_))
        ));
        assert!(mapped.decode_region([0; 4], [6, 6, 12, 10]).is_err());
    }
}

#[test]
fn the_cache_stays_inside_its_budget() {
    let lf = field([6, 6, 16, 16], 3);
    let enc = encode(&lf, &opts(Rate::Step(2.0))).unwrap();
    // Measure one chunk's decoded size: a cache that can hold everything.
    let all = LazyDecoder::with_options(&enc.bytes[..], small_cache(1 << 30)).unwrap();
    // One thread: parallel queries may race to decode the same chunk, which
    // would make the count below depend on scheduling.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let full = one.install(|| all.decode_region([0; 4], lf.dims()).unwrap());
    let total = all.resident_bytes();
    assert!(total > 0);
    let decoded = all.chunks_decoded();
    assert!(
        decoded == enc.stats.chunks,
        "a big cache decodes each chunk about once: {decoded} decodes of {} chunks",
        enc.stats.chunks
    );
    for budget in [total / 10, total / 3, total / 2] {
        let dec = LazyDecoder::with_options(&enc.bytes[..], small_cache(budget)).unwrap();
        let d = lf.dims();
        let mut rng = common::Rng(3);
        let mut out = [0f32; 4];
        let mut peak = 0;
        for _ in 0..20_000 {
            let i = [0, 1, 2, 3].map(|k| rng.below(d[k]));
            dec.query(i, &mut out).unwrap();
            peak = peak.max(dec.resident_bytes());
            assert!(
                dec.resident_bytes() <= budget,
                "resident {} > budget {budget}",
                dec.resident_bytes()
            );
        }
        // The cache is used (not trivially empty) and had to evict.
        assert!(peak > budget / 2, "peak {peak} of budget {budget}");
        assert!(dec.chunks_decoded() > enc.stats.chunks);
        // Eviction does not change answers.
        let again = dec.decode_region([0; 4], d).unwrap();
        assert_eq!(again.samples(), full.samples());
        assert!(dec.resident_bytes() <= budget);
        dec.clear_cache();
        assert!(
            dec.resident_bytes() <= budget / 8 + 1,
            "only pinned levels stay"
        );
    }
}

#[test]
fn opening_reads_no_payload() {
    let lf = field([4, 4, 16, 16], 3);
    let enc = encode(&lf, &opts(Rate::Step(4.0))).unwrap();
    // Corrupt every payload byte but keep the chunk headers: opening still
    // works (only headers are read), and the first query reports the damage.
    let idx = lfw::stream::reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
    let mut bad = enc.bytes.clone();
    for ch in &idx.chunks {
        for b in &mut bad[ch.payload_range()] {
            *b ^= 0x5a;
        }
    }
    let dec = LazyDecoder::new(&bad[..]).unwrap();
    assert_eq!(dec.chunks_decoded(), 0);
    assert_eq!(dec.index().chunks.len() as u64, enc.stats.chunks);
    let mut out = [0f32; 3];
    assert!(matches!(
        dec.query([0, 0, 0, 0], &mut out),
        Err(Error::Checksum { .. })
    ));
    assert!(!dec.damaged().is_empty());
    // A render through it (RaySource cannot fail) does not panic either.
    let mut v = [0f32; 3];
    dec.sample([3, 3, 15, 15], &mut v);
    assert!(dec.decode_region([0; 4], [1, 1, 2, 2]).is_err());
}

#[test]
fn one_damaged_chunk_fails_only_the_queries_through_it() {
    let lf = field([4, 4, 16, 16], 3);
    let enc = encode(&lf, &opts(Rate::Step(4.0))).unwrap();
    let mem = Decoder::new(&enc.bytes).unwrap();
    let idx = lfw::stream::reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
    let last = idx.chunks.last().unwrap();
    let mut bad = enc.bytes.clone();
    bad[last.payload_range().start] ^= 1;
    let dec = LazyDecoder::new(&bad[..]).unwrap();
    let (mut a, mut b) = ([0f32; 3], [0f32; 3]);
    let (mut ok, mut failed) = (0, 0);
    let d = lf.dims();
    let mut rng = common::Rng(5);
    for _ in 0..2000 {
        let i = [0, 1, 2, 3].map(|k| rng.below(d[k]));
        match dec.query(i, &mut b) {
            Ok(()) => {
                mem.query(i, &mut a).unwrap();
                assert_same(&a, &b, "query off the damaged chunk");
                ok += 1;
            }
            Err(Error::Checksum { offset, .. }) => {
                assert_eq!(offset, last.offset);
                failed += 1;
            }
            Err(e) => panic!("unexpected {e}"),
        }
    }
    assert!(ok > 0 && failed > 0, "ok {ok} failed {failed}");
    assert_eq!(dec.damaged(), vec![last.index]);
}

#[test]
fn prefixes_open_and_match_the_in_memory_decoder() {
    let lf = field([4, 5, 8, 8], 3);
    let enc = encode(&lf, &opts(Rate::Step(3.0))).unwrap();
    let idx = lfw::stream::reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
    let hlen = idx.header.len;
    // Shorter than the header: a clear truncation error from every front door.
    for k in [0, 1, 15, 16, hlen - 1] {
        let p = &enc.bytes[..k];
        assert!(
            matches!(LazyDecoder::new(p), Err(Error::Truncated { .. })),
            "prefix {k}"
        );
        let s = SeekSource::new(Cursor::new(p.to_vec())).unwrap();
        assert!(
            matches!(LazyDecoder::new(s), Err(Error::Truncated { .. })),
            "seek prefix {k}"
        );
    }
    let d = lf.dims();
    let ends: Vec<usize> = std::iter::once(hlen)
        .chain(idx.chunks.iter().map(|c| c.end() as usize))
        .collect();
    for &end in &ends {
        // A chunk boundary, and one byte into the next chunk.
        for cut in [end, (end + 1).min(enc.bytes.len())] {
            let p = &enc.bytes[..cut];
            let mem = Decoder::new(p).unwrap();
            let lazy = LazyDecoder::new(p).unwrap();
            let seek = LazyDecoder::new(SeekSource::new(Cursor::new(p.to_vec())).unwrap()).unwrap();
            assert_eq!(lazy.index().bytes_used, mem.usage().bytes);
            assert_eq!(
                seek.index(),
                lazy.index(),
                "seek scan == slice scan at {cut}"
            );
            let a = mem.decode_region([0; 4], d).unwrap();
            let b = lazy.decode_region([0; 4], d).unwrap();
            assert_eq!(a.samples(), b.samples(), "prefix {cut}");
        }
    }
}

#[test]
fn shared_between_threads() {
    fn is_send_sync<T: Send + Sync>() {}
    is_send_sync::<LazyDecoder<mmap::MappedFile>>();
    is_send_sync::<LazyDecoder<SeekSource<std::fs::File>>>();
    let lf = field([6, 6, 12, 12], 3);
    let enc = encode(&lf, &opts(Rate::Step(3.0))).unwrap();
    let mem = Decoder::new(&enc.bytes).unwrap();
    let lazy = LazyDecoder::with_options(&enc.bytes[..], small_cache(8192)).unwrap();
    let d = lf.dims();
    std::thread::scope(|s| {
        for t in 0..4 {
            let (mem, lazy) = (&mem, &lazy);
            s.spawn(move || {
                let mut rng = common::Rng(100 + t);
                let (mut a, mut b) = ([0f32; 3], [0f32; 3]);
                for _ in 0..5000 {
                    let i = [0, 1, 2, 3].map(|k| rng.below(d[k]));
                    mem.query(i, &mut a).unwrap();
                    lazy.query(i, &mut b).unwrap();
                    assert_same(&a, &b, "threaded");
                }
            });
        }
    });
    assert!(lazy.resident_bytes() <= 8192);
}

#[test]
fn hostile_files_are_clean_errors() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.lfw");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(mmap::open(&empty), Err(Error::Truncated { .. })));
    let junk = dir.path().join("junk.lfw");
    std::fs::write(&junk, vec![0x41u8; 5000]).unwrap();
    assert!(matches!(mmap::open(&junk), Err(Error::Format { .. })));
    assert!(matches!(
        mmap::open(&dir.path().join("missing.lfw")),
        Err(Error::Io { .. })
    ));
    // A chunk header with a bad CRC is a checksum error at open.
    let lf = field([2, 2, 4, 4], 1);
    let enc = encode(&lf, &opts(Rate::Lossless)).unwrap();
    let idx = lfw::stream::reader::scan(&enc.bytes, &Limits::default(), false).unwrap();
    let mut bad = enc.bytes.clone();
    bad[idx.chunks[1].offset as usize + 5] ^= 0xff;
    assert!(matches!(
        LazyDecoder::new(&bad[..]),
        Err(Error::Checksum { .. })
    ));
    let s = SeekSource::new(Cursor::new(bad)).unwrap();
    assert!(matches!(LazyDecoder::new(s), Err(Error::Checksum { .. })));
}
