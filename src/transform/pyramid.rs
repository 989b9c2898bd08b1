//! The 4D non-standard pyramid: level by level, axis by axis, over the low block.
//!
//! Speed matters here (the paper scene is 16.8M samples per channel), so the
//! lines along an axis with inner stride > 1 are never gathered one by one.
//! Instead a *tile* of `m` whole rows (each `w` contiguous samples of the
//! inner hyperplane) is copied into a per-thread scratch with its even rows
//! first and odd rows after, lifted row-wise (the inner loops are plain
//! contiguous slices, which vectorise), and copied back. Tiles are spread
//! over threads with rayon: by outer block when there are enough blocks,
//! otherwise by column strips (each task owns the row segments of its
//! strip, which keeps everything in safe Rust). The two pixel axes of a
//! level are done together, one `(d1, d2)` plane at a time, while the plane
//! fits in L2, and axes 1-3 one `x1` slab at a time while a slab fits, so
//! a level costs two or three passes over memory, not four.

use super::{haar, levels, lifting, low_dims, Wavelet};
use rayon::prelude::*;

/// Samples per tile (about 64 KiB of f32): fits L2 with room to spare.
const TILE_ELEMS: usize = 16 * 1024;
/// Below this many samples an axis pass is not split into column strips.
const SMALL: usize = 1 << 15;
/// Largest `(d1, d2)` plane (samples) transformed along both axes in one visit.
const PLANE_ELEMS: usize = 256 * 1024;
/// Largest `x1` slab (samples) transformed along axes 1-3 in one visit.
const SLAB_ELEMS: usize = 512 * 1024;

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
pub(super) fn forward_line<T: Copy + Default>(
    x: &mut [T],
    tmp: &mut Vec<T>,
    f: impl FnOnce(&mut [T], &mut [T]),
) {
    let n = x.len();
    if n < 2 {
        return;
    }
    tmp.resize(n, T::default());
    let ns = n.div_ceil(2);
    let (s, d) = tmp.split_at_mut(ns);
    for ((p, a), b) in x.chunks_exact(2).zip(s.iter_mut()).zip(d.iter_mut()) {
        *a = p[0];
        *b = p[1];
    }
    if n % 2 == 1 {
        s[ns - 1] = x[n - 1];
    }
    f(s, d);
    x.copy_from_slice(&tmp[..n]);
}

/// Runs `f` on the low and high halves of deinterleaved line `x` (in `tmp`)
/// and interleaves the result back into `x`.
pub(super) fn inverse_line<T: Copy + Default>(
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
    let (s, d) = tmp.split_at_mut(ns);
    f(s, d);
    for ((p, a), b) in x.chunks_exact_mut(2).zip(s.iter()).zip(d.iter()) {
        p[0] = *a;
        p[1] = *b;
    }
    if n % 2 == 1 {
        x[n - 1] = s[ns - 1];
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
    let mut work = Vec::new();
    for level in 1..=levels(dims) {
        let lo = low_dims(dims, level - 1);
        with_low_block(data, dims, lo, &mut work, |blk| {
            level_pass(blk, lo, wav, true, k)
        });
    }
}

pub(super) fn inverse<K: Kernels>(data: &mut [K::T], dims: [usize; 4], wav: [Wavelet; 4], k: &K) {
    let mut work = Vec::new();
    for level in (1..=levels(dims)).rev() {
        let lo = low_dims(dims, level - 1);
        with_low_block(data, dims, lo, &mut work, |blk| {
            level_pass(blk, lo, wav, false, k)
        });
    }
}

/// One level on the compact low block `blk` of dims `lo`: forward axes
/// 0, 1, 2, 3, inverse 3, 2, 1, 0. Axis 0 is one pass over memory. Axes 1-3
/// are done one `x1` slab at a time while a slab fits in L2 and there are
/// slabs for every thread; else axis 1 is its own pass and the pixel axes
/// are done one `(d1, d2)` plane at a time while a plane fits, else axis by
/// axis.
fn level_pass<K: Kernels>(blk: &mut [K::T], lo: [usize; 4], wav: [Wavelet; 4], fwd: bool, k: &K) {
    let plane = lo[2] * lo[3];
    let slab = lo[1] * plane;
    let threads = rayon::current_num_threads();
    let slabs = slab <= SLAB_ELEMS && plane <= PLANE_ELEMS && lo[0] >= 2 * threads;
    if fwd && lo[0] > 1 {
        axis_pass(blk, lo, 0, wav[0], true, k);
    }
    if slabs {
        blk.par_chunks_mut(slab).for_each_init(
            || (Vec::new(), Vec::new()),
            |(tile, tmp), sl| {
                let axis1 = |sl: &mut [K::T], tile: &mut Vec<K::T>| {
                    if lo[1] > 1 {
                        let tw = tile_width(lo[1], plane);
                        let f = |s: &mut [K::T], d: &mut [K::T], w: usize| {
                            if fwd {
                                k.fwd(wav[1], s, d, w)
                            } else {
                                k.inv(wav[1], s, d, w)
                            }
                        };
                        block_tiles(sl, lo[1], plane, tw, tile, f, fwd);
                    }
                };
                if fwd {
                    axis1(sl, tile);
                }
                for pl in sl.chunks_exact_mut(plane) {
                    plane_pass(pl, lo[2], lo[3], [wav[2], wav[3]], fwd, k, tile, tmp);
                }
                if !fwd {
                    axis1(sl, tile);
                }
            },
        );
    } else {
        if fwd && lo[1] > 1 {
            axis_pass(blk, lo, 1, wav[1], true, k);
        }
        pixel_axes(blk, lo, [wav[2], wav[3]], fwd, k);
        if !fwd && lo[1] > 1 {
            axis_pass(blk, lo, 1, wav[1], false, k);
        }
    }
    if !fwd && lo[0] > 1 {
        axis_pass(blk, lo, 0, wav[0], false, k);
    }
}

/// Axes 2 and 3 of one `(d1, d2)` plane of `m x n3` samples, in cache.
#[allow(clippy::too_many_arguments)]
fn plane_pass<K: Kernels>(
    plane: &mut [K::T],
    m: usize,
    n3: usize,
    wav: [Wavelet; 2],
    fwd: bool,
    k: &K,
    tile: &mut Vec<K::T>,
    tmp: &mut Vec<K::T>,
) {
    let tw = tile_width(m, n3);
    if fwd {
        if m > 1 {
            block_tiles(
                plane,
                m,
                n3,
                tw,
                tile,
                |s, d, w| k.fwd(wav[0], s, d, w),
                true,
            );
        }
        if n3 > 1 {
            for line in plane.chunks_exact_mut(n3) {
                forward_line(line, tmp, |s, d| k.fwd(wav[1], s, d, 1));
            }
        }
    } else {
        if n3 > 1 {
            for line in plane.chunks_exact_mut(n3) {
                inverse_line(line, tmp, |s, d| k.inv(wav[1], s, d, 1));
            }
        }
        if m > 1 {
            block_tiles(
                plane,
                m,
                n3,
                tw,
                tile,
                |s, d, w| k.inv(wav[0], s, d, w),
                false,
            );
        }
    }
}

/// Axes 2 and 3 of one level (forward: 2 then 3; inverse: 3 then 2). When
/// both split and a `(d1, d2)` plane fits in L2, each plane is done in one
/// visit (saves a pass over memory); otherwise axis by axis.
pub(super) fn pixel_axes<K: Kernels>(
    blk: &mut [K::T],
    lo: [usize; 4],
    wav: [Wavelet; 2],
    fwd: bool,
    k: &K,
) {
    let (m, n3) = (lo[2], lo[3]);
    if m > 1 && n3 > 1 && m * n3 <= PLANE_ELEMS {
        blk.par_chunks_mut(m * n3).for_each_init(
            || (Vec::new(), Vec::new()),
            |(tile, tmp), plane| plane_pass(plane, m, n3, wav, fwd, k, tile, tmp),
        );
        return;
    }
    let order: [usize; 2] = if fwd { [2, 3] } else { [3, 2] };
    for axis in order {
        if lo[axis] > 1 {
            axis_pass(blk, lo, axis, wav[axis - 2], fwd, k);
        }
    }
}

/// Runs `f` on the low block `lo` of the plane as a compact C-order array:
/// the plane itself when `lo == dims`, otherwise a copy that is written back.
pub(super) fn with_low_block<T: Copy + Default + Send + Sync>(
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
    // One (x1, x2) pair of the low block is lo[2] runs of lo[3] samples.
    let st = [dims[1] * dims[2] * dims[3], dims[2] * dims[3], dims[3]];
    let per = lo[2] * lo[3];
    work.resize(lo.iter().product(), T::default());
    {
        let src: &[T] = data;
        work.par_chunks_mut(per).enumerate().for_each(|(ab, dst)| {
            let o = (ab / lo[1]) * st[0] + (ab % lo[1]) * st[1];
            for (c, run) in dst.chunks_exact_mut(lo[3]).enumerate() {
                run.copy_from_slice(&src[o + c * st[2]..o + c * st[2] + lo[3]]);
            }
        });
    }
    f(work);
    // Write back one x1 slab per task (slabs are disjoint in `data`).
    let work: &[T] = work;
    data.par_chunks_mut(st[0])
        .take(lo[0])
        .enumerate()
        .for_each(|(a, slab)| {
            for b in 0..lo[1] {
                let src = &work[(a * lo[1] + b) * per..(a * lo[1] + b + 1) * per];
                for (c, run) in src.chunks_exact(lo[3]).enumerate() {
                    let o = b * st[1] + c * st[2];
                    slab[o..o + lo[3]].copy_from_slice(run);
                }
            }
        });
}

/// Tile width (in samples of a row) for `m` rows of length `inner`.
fn tile_width(m: usize, inner: usize) -> usize {
    (TILE_ELEMS / m).max(8).min(inner)
}

/// Transforms the `m` rows (stride `inner`) of one block, tile by tile, with
/// the row kernel `f`. Forward: rows are gathered deinterleaved (even rows
/// first) and written back in order; inverse: gathered in order, lifted and
/// written back interleaved.
fn block_tiles<T: Copy + Default>(
    block: &mut [T],
    m: usize,
    inner: usize,
    tw: usize,
    tile: &mut Vec<T>,
    f: impl Fn(&mut [T], &mut [T], usize),
    fwd: bool,
) {
    let ns = m.div_ceil(2);
    tile.resize(m * tw, T::default());
    let mut c0 = 0;
    while c0 < inner {
        let w = tw.min(inner - c0);
        for i in 0..m {
            let r = if fwd { deint(i, ns) } else { i };
            tile[r * w..(r + 1) * w].copy_from_slice(&block[i * inner + c0..i * inner + c0 + w]);
        }
        let (s, d) = tile[..m * w].split_at_mut(ns * w);
        f(s, d, w);
        for i in 0..m {
            let r = if fwd { i } else { deint(i, ns) };
            block[i * inner + c0..i * inner + c0 + w].copy_from_slice(&tile[r * w..(r + 1) * w]);
        }
        c0 += w;
    }
}

/// The same as [`block_tiles`] on a column strip: `rows[i]` is row `i`
/// restricted to the strip.
fn strip_tiles<T: Copy + Default>(
    rows: &mut [&mut [T]],
    tw: usize,
    tile: &mut Vec<T>,
    f: impl Fn(&mut [T], &mut [T], usize),
    fwd: bool,
) {
    let m = rows.len();
    let width = rows.first().map_or(0, |r| r.len());
    let ns = m.div_ceil(2);
    tile.resize(m * tw, T::default());
    let mut c0 = 0;
    while c0 < width {
        let w = tw.min(width - c0);
        for (i, row) in rows.iter().enumerate() {
            let r = if fwd { deint(i, ns) } else { i };
            tile[r * w..(r + 1) * w].copy_from_slice(&row[c0..c0 + w]);
        }
        let (s, d) = tile[..m * w].split_at_mut(ns * w);
        f(s, d, w);
        for (i, row) in rows.iter_mut().enumerate() {
            let r = if fwd { i } else { deint(i, ns) };
            row[c0..c0 + w].copy_from_slice(&tile[r * w..(r + 1) * w]);
        }
        c0 += w;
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
) {
    let outer: usize = bd[..axis].iter().product();
    let m = bd[axis];
    let inner: usize = bd[axis + 1..].iter().product();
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

    let tw = tile_width(m, inner);
    let threads = rayon::current_num_threads();
    if outer >= 2 * threads || threads == 1 || buf.len() < SMALL {
        buf.par_chunks_mut(m * inner)
            .for_each_init(Vec::new, |tile, block| {
                block_tiles(block, m, inner, tw, tile, run, fwd)
            });
        return;
    }

    // Few outer blocks: split every block into column strips (a multiple
    // of the tile width) and hand each strip's row segments to a task.
    let parts = (4 * threads).min(inner.div_ceil(tw)).max(1);
    let pw = inner.div_ceil(parts).div_ceil(tw) * tw;
    let parts = inner.div_ceil(pw);
    let mut strips: Vec<Vec<&mut [K::T]>> =
        (0..outer * parts).map(|_| Vec::with_capacity(m)).collect();
    for (o, block) in buf.chunks_mut(m * inner).enumerate() {
        for row in block.chunks_mut(inner) {
            for (p, seg) in row.chunks_mut(pw).enumerate() {
                strips[o * parts + p].push(seg);
            }
        }
    }
    strips
        .par_iter_mut()
        .for_each_init(Vec::new, |tile, rows| strip_tiles(rows, tw, tile, run, fwd));
}
