//! Random access into a `.lfw` file without loading it: open (chunk index
//! only), sample random rays, decode one view, and print timings.
//!
//! ```text
//! cargo run --release --example random_access -- scene.lfw [RAYS]
//! ```
use lfw::stream::mmap;
use std::time::Instant;

fn main() -> lfw::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or_else(|| lfw::Error::param("usage: random_access FILE.lfw [RAYS]"))?;
    let rays: usize = args
        .next()
        .map_or(Ok(5000), |s| s.parse())
        .map_err(|_| lfw::Error::param("RAYS must be a number"))?;

    // Open: maps the file and reads the chunk headers, no payload.
    let t = Instant::now();
    let dec = mmap::open(path.as_ref())?;
    let h = dec.header();
    println!(
        "opened {path}: dims {:?} x {} channels, {} chunks, in {:.2} ms",
        h.dims,
        h.channels,
        dec.index().chunks.len(),
        ms(t)
    );

    // Random rays: each query decodes only the chunks on its chain (cached).
    let d = h.dims;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = |n: usize| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed % n as u64) as usize
    };
    let idx: Vec<[usize; 4]> = (0..rays)
        .map(|_| [next(d[0]), next(d[1]), next(d[2]), next(d[3])])
        .collect();
    let mut rgb = [0f32; 4];
    let t = Instant::now();
    for &i in &idx {
        dec.query(i, &mut rgb)?;
    }
    println!(
        "{rays} random rays (cold cache): {:.2} ms, last = {:?}",
        ms(t),
        &rgb[..h.channels]
    );
    let t = Instant::now();
    for &i in &idx {
        dec.query(i, &mut rgb)?;
    }
    println!("{rays} random rays (warm cache): {:.2} ms", ms(t));

    // One whole view (x1, x2) = centre of the camera grid.
    let t = Instant::now();
    let view = dec.decode_view(d[0] / 2, d[1] / 2)?;
    println!(
        "view ({}, {}): {}x{} in {:.2} ms",
        d[0] / 2,
        d[1] / 2,
        d[3],
        d[2],
        ms(t)
    );
    println!(
        "decoded chunks resident: {:.1} MiB (budget {} MiB)",
        dec.resident_bytes() as f64 / 1048576.0,
        dec.cache_budget() >> 20
    );
    let _ = view;
    Ok(())
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
