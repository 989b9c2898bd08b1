//! The 4D non-standard pyramid: level by level, axis by axis, over the low block.
//!
//! Speed matters here (the paper scene is 16.8M samples per channel), so the
//! lines along an axis with inner stride > 1 are never gathered one by one.
//! Instead a *tile* of `m` whole rows (each `w` contiguous samples of the
//! inner hyperplane) is copied into a per-thread scratch with its even rows
//! first and odd rows after, lifted row-wise (the inner loops are plain
//! contiguous slices, which vectorise), and copied back. Tiles are spread
//! over threads with rayon: by outer block when there are enough blocks,
//! otherwise through a tile-major buffer in two passes (tiles in parallel,
//! then rows back in parallel), which keeps everything in safe Rust.

use super::{haar, levels, lifting, low_dims, Wavelet};
use rayon::prelude::*;

/// Samples per tile (about 64 KiB of f32): fits L2 with room to spare.
const TILE_ELEMS: usize = 16 * 1024;
/// Below this many samples an axis pass runs without the two-pass buffer.
const SMALL: usize = 1 << 15;

/// The row kernels of one sample type.
pub(super) trait Kernels: Sync {
    /// The sample type.
    type T: Copy + Default + Send + Sync;
    /// Forward kernel on even rows `s` and odd rows `d` of width `w`.
    fn fwd(&self, wav: Wavelet, s: &mut [Self::T], d: &mut [Self::T], w: usize);
    /// Inverse kernel.
    fn inv(&self, wav: Wavelet, s: &mut [Self::T], d: &mut [Self::T], w: usize);
}

/// Float kernels (orthonormal Haar, normalised 5/3 and 9/7).
pub(super) struct F32Kernels;
/// Integer kernels (S-transform, reversible 5/3).
pub(super) struct I32Kernels;

pub(super) fn fwd_rows_f32(wav: Wavelet, s: &mut [f32], d: &mut [f32], w: usize) {
    match wav {
        Wavelet::Haar => haar::fwd_f32(s, d, w),
        Wavelet::Cdf53 => lifting::fwd53_f32(s, d, w),
        Wavelet::Cdf97 => lifting::fwd97_f32(s, d, w),
    }
}

pub(super) fn inv_rows_f32(wav: Wavelet, s: &mut [f32], d: &mut [f32], w: usize) {
    match wav {
        Wavelet::Haar => haar::inv_f32(s, d, w),
        Wavelet::Cdf53 => lifting::inv53_f32(s, d, w),
        Wavelet::Cdf97 => lifting::inv97_f32(s, d, w),
    }
}

/// Integer rows; callers have rejected `Cdf97` (it falls back to nothing here).
pub(super) fn fwd_rows_i32(wav: Wavelet, s: &mut [i32], d: &mut [i32], w: usize) {
    match wav {
        Wavelet::Haar => haar::fwd_i32(s, d, w),
        Wavelet::Cdf53 => lifting::fwd53_i32(s, d, w),
        Wavelet::Cdf97 => {}
    }
}

pub(super) fn inv_rows_i32(wav: Wavelet, s: &mut [i32], d: &mut [i32], w: usize) {
    match wav {
        Wavelet::Haar => haar::inv_i32(s, d, w),
        Wavelet::Cdf53 => lifting::inv53_i32(s, d, w),
        Wavelet::Cdf97 => {}
    }
}

impl Kernels for F32Kernels {
    type T = f32;
    fn fwd(&self, wav: Wavelet, s: &mut [f32], d: &mut [f32], w: usize) {
        fwd_rows_f32(wav, s, d, w)
    }
    fn inv(&self, wav: Wavelet, s: &mut [f32], d: &mut [f32], w: usize) {
        inv_rows_f32(wav, s, d, w)
    }
}

impl Kernels for I32Kernels {
    type T = i32;
    fn fwd(&self, wav: Wavelet, s: &mut [i32], d: &mut [i32], w: usize) {
        fwd_rows_i32(wav, s, d, w)
    }
    fn inv(&self, wav: Wavelet, s: &mut [i32], d: &mut [i32], w: usize) {
        inv_rows_i32(wav, s, d, w)
    }
}

/// Deinterleaves line `x` into `tmp` (even samples first), runs `f` on the
/// two halves and copies the result back.
pub(super) fn forward_line<T: Copy>(
    x: &mut [T],
    tmp: &mut Vec<T>,
    f: impl FnOnce(&mut [T], &mut [T]),
) {
    let n = x.len();
    if n < 2 {
        return;
    }
    tmp.clear();
    tmp.extend(x.iter().step_by(2));
    tmp.extend(x.iter().skip(1).step_by(2));
    let (s, d) = tmp.split_at_mut(n.div_ceil(2));
    f(s, d);
    x.copy_from_slice(tmp);
}

/// Runs `f` on the low and high halves of deinterleaved line `x` (in `tmp`)
/// and interleaves the result back into `x`.
pub(super) fn inverse_line<T: Copy>(
    x: &mut [T],
    tmp: &mut Vec<T>,
    f: impl FnOnce(&mut [T], &mut [T]),
) {
    let n = x.len();
    if n < 2 {
        return;
    }
    tmp.clear();
    tmp.extend_from_slice(x);
    let ns = n.div_ceil(2);
    {
        let (s, d) = tmp.split_at_mut(ns);
        f(s, d);
    }
    for (i, v) in x.iter_mut().enumerate() {
        *v = tmp[deint(i, ns)];
    }
}

/// Position in the deinterleaved layout of interleaved index `i`.
#[inline]
fn deint(i: usize, ns: usize) -> usize {
    if i % 2 == 0 {
        i / 2
    } else {
        ns + i / 2
    }
}

pub(super) fn forward<K: Kernels>(data: &mut [K::T], dims: [usize; 4], wav: [Wavelet; 4], k: &K) {
    let mut big = Vec::new();
    let mut work = Vec::new();
    for level in 1..=levels(dims) {
        let lo = low_dims(dims, level - 1);
        with_low_block(data, dims, lo, &mut work, |blk| {
            for axis in 0..4 {
                if lo[axis] > 1 {
                    axis_pass(blk, lo, axis, wav[axis], true, k, &mut big);
                }
            }
        });
    }
}

pub(super) fn inverse<K: Kernels>(data: &mut [K::T], dims: [usize; 4], wav: [Wavelet; 4], k: &K) {
    let mut big = Vec::new();
    let mut work = Vec::new();
    for level in (1..=levels(dims)).rev() {
        let lo = low_dims(dims, level - 1);
        with_low_block(data, dims, lo, &mut work, |blk| {
            for axis in (0..4).rev() {
                if lo[axis] > 1 {
                    axis_pass(blk, lo, axis, wav[axis], false, k, &mut big);
                }
            }
        });
    }
}

/// Runs `f` on the low block `lo` of the plane as a compact C-order array:
/// the plane itself when `lo == dims`, otherwise a copy that is written back.
fn with_low_block<T: Copy + Default>(
    data: &mut [T],
    dims: [usize; 4],
    lo: [usize; 4],
    work: &mut Vec<T>,
    f: impl FnOnce(&mut [T]),
) {
    if lo == dims {
        f(data);
        return;
    }
    let st = [dims[1] * dims[2] * dims[3], dims[2] * dims[3], dims[3]];
    work.clear();
    for a in 0..lo[0] {
        for b in 0..lo[1] {
            for c in 0..lo[2] {
                let o = a * st[0] + b * st[1] + c * st[2];
                work.extend_from_slice(&data[o..o + lo[3]]);
            }
        }
    }
    f(work);
    let mut runs = work.chunks_exact(lo[3]);
    for a in 0..lo[0] {
        for b in 0..lo[1] {
            for c in 0..lo[2] {
                let o = a * st[0] + b * st[1] + c * st[2];
                if let Some(run) = runs.next() {
                    data[o..o + lo[3]].copy_from_slice(run);
                }
            }
        }
    }
}

/// Transforms (forward or inverse) every line along `axis` of the compact
/// array `buf` of dims `bd`.
fn axis_pass<K: Kernels>(
    buf: &mut [K::T],
    bd: [usize; 4],
    axis: usize,
    wav: Wavelet,
    fwd: bool,
    k: &K,
    big: &mut Vec<K::T>,
) {
    let outer: usize = bd[..axis].iter().product();
    let m = bd[axis];
    let inner: usize = bd[axis + 1..].iter().product();
    let ns = m.div_ceil(2);
    let run = |s: &mut [K::T], d: &mut [K::T], w: usize| {
        if fwd {
            k.fwd(wav, s, d, w)
        } else {
            k.inv(wav, s, d, w)
        }
    };

    if inner == 1 {
        // Contiguous lines.
        let per_task = m * (4096 / m).max(1);
        buf.par_chunks_mut(per_task)
            .for_each_init(Vec::new, |tmp, chunk| {
                for line in chunk.chunks_exact_mut(m) {
                    if fwd {
                        forward_line(line, tmp, |s, d| run(s, d, 1));
                    } else {
                        inverse_line(line, tmp, |s, d| run(s, d, 1));
                    }
                }
            });
        return;
    }

    let tw = (TILE_ELEMS / m).max(8).min(inner);
    // One tile: rows of `src` (block-local, stride `inner`) at columns
    // [c0, c0 + w) into `tile` (stride w), deinterleaved when forward.
    let gather = |src: &[K::T], tile: &mut [K::T], c0: usize, w: usize| {
        for i in 0..m {
            let r = if fwd { deint(i, ns) } else { i };
            tile[r * w..(r + 1) * w].copy_from_slice(&src[i * inner + c0..i * inner + c0 + w]);
        }
        let (s, d) = tile[..m * w].split_at_mut(ns * w);
        run(s, d, w);
    };
    // Tile row that lands in block row `i`.
    let tile_row = |i: usize| if fwd { i } else { deint(i, ns) };

    let threads = rayon::current_num_threads();
    if outer >= 2 * threads || threads == 1 || buf.len() < SMALL {
        buf.par_chunks_mut(m * inner)
            .for_each_init(Vec::new, |tile: &mut Vec<K::T>, block| {
                tile.resize(m * tw, K::T::default());
                let mut c0 = 0;
                while c0 < inner {
                    let w = tw.min(inner - c0);
                    gather(block, tile, c0, w);
                    for i in 0..m {
                        let r = tile_row(i);
                        block[i * inner + c0..i * inner + c0 + w]
                            .copy_from_slice(&tile[r * w..(r + 1) * w]);
                    }
                    c0 += w;
                }
            });
        return;
    }

    // Few outer blocks: tiles in parallel into a tile-major buffer, then
    // rows back in parallel.
    big.resize(buf.len(), K::T::default());
    let big = &mut big[..buf.len()];
    {
        let src: &[K::T] = buf;
        big.par_chunks_mut(m * inner)
            .enumerate()
            .for_each(|(o, bblk)| {
                let block = &src[o * m * inner..(o + 1) * m * inner];
                bblk.par_chunks_mut(m * tw)
                    .enumerate()
                    .for_each(|(t, tile)| {
                        let w = tile.len() / m;
                        gather(block, tile, t * tw, w);
                    });
            });
    }
    let big: &[K::T] = big;
    buf.par_chunks_mut(inner).enumerate().for_each(|(g, row)| {
        let (o, i) = (g / m, g % m);
        let r = tile_row(i);
        let bblk = &big[o * m * inner..(o + 1) * m * inner];
        for (t, tile) in bblk.chunks(m * tw).enumerate() {
            let w = tile.len() / m;
            row[t * tw..t * tw + w].copy_from_slice(&tile[r * w..(r + 1) * w]);
        }
    });
}
