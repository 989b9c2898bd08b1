//! A decoded-block cache in front of the renderer: the stream renderer's fast path.
//!
//! The field is cut into 4D blocks of `2^s` samples per axis (8 on every
//! axis that long). Before a frame, [`BlockCache::prepare`] finds the
//! blocks the frame's rays can read (the pixel-to-sample map is affine, so
//! this is a few multiply-adds per pixel), decodes those not yet decoded
//! (by point queries down the Haar tree, eqs. 21-22, rounded to the stored
//! sample type as a whole-field decode would, blocks in parallel) into a
//! field-sized buffer, and returns that buffer as a [`LightField`] that
//! the renderer reads through its in-memory fast path. Every sample a
//! frame reads therefore comes from the stream; samples of blocks no frame
//! has touched stay zero and are never read.
//!
//! A pinhole frame is a 2D slice through 4D ray space and touches a small
//! fraction of the blocks: the first frame pays for decoding those, later
//! frames of a moving camera only for blocks they newly touch, and a
//! repeated frame for the touch pass alone. The benchmark reports the first
//! frame (empty cache) and the steady state separately. Memory: one
//! field-sized buffer, allocated zeroed (the OS maps pages on first write).
//!
//! Streams whose point queries are not a single chain (CDF 5/3, 9/7) are
//! decoded whole when the cache is made, and that time is reported as the
//! first-frame cost.

use super::{pixel_ray, Frame};
use crate::decode::Decoder;
use crate::field::Samples;
use crate::transform::Wavelet;
use crate::{LightField, RaySource, Result, SampleType};
use rayon::prelude::*;

/// See the module docs.
pub struct BlockCache<'a> {
    dec: &'a Decoder,
    dims: [usize; 4],
    channels: usize,
    shift: [u32; 4],
    blocks_per_axis: [usize; 4],
    filled: Vec<bool>,
    field: LightField,
}

/// Rounds as a whole-field decode stores the value. Decoded integer-type
/// values are already clamped to `0..=peak`, so truncating `v + 0.5`
/// rounds half up without a libm call (`f32::round` is one on baseline x86-64).
#[inline]
fn round_to(ty: SampleType, v: f32) -> f32 {
    match ty {
        SampleType::F32 => v,
        _ => (v.max(0.0) + 0.5) as u32 as f32,
    }
}

impl<'a> BlockCache<'a> {
    /// An empty cache over `dec` (a whole-field decode here for non-Haar streams).
    pub fn new(dec: &'a Decoder) -> Result<Self> {
        let h = dec.header();
        let dims = h.dims;
        let shift = dims.map(|d| (usize::BITS - (d.max(1) - 1).leading_zeros()).min(3));
        let blocks_per_axis = [0, 1, 2, 3].map(|k| dims[k].div_ceil(1 << shift[k]));
        let n: usize = blocks_per_axis.iter().product();
        let haar = h.wavelets == [Wavelet::Haar; 2];
        let field = if haar {
            LightField::zeros(dims, h.channels, h.sample_type)?
        } else {
            dec.decode_field()?
        }
        .with_geometry(h.geometry)?;
        Ok(BlockCache {
            dec,
            dims,
            channels: h.channels,
            shift,
            blocks_per_axis,
            filled: crate::field::memory::try_vec(
                "bytes of the block cache (memory budget)",
                n,
                !haar,
            )?,
            field,
        })
    }

    /// Blocks decoded so far, and the total.
    pub fn filled(&self) -> (usize, usize) {
        (
            self.filled.iter().filter(|&&b| b).count(),
            self.filled.len(),
        )
    }

    /// Decodes every block `frame` can read and returns the field to render it from.
    pub fn prepare(&mut self, frame: &Frame) -> Result<&LightField> {
        if self.filled.iter().all(|&b| b) {
            return Ok(&self.field);
        }
        let need = if frame.aperture > 0.0 && frame.aperture_samples > 1 {
            (0..self.filled.len()).collect()
        } else {
            self.touched(frame)
        };
        let missing: Vec<usize> = need.into_iter().filter(|&b| !self.filled[b]).collect();
        let decoded: Vec<(usize, Vec<f32>)> = missing
            .par_iter()
            .map(|&b| (b, self.decode_block(b)))
            .collect();
        for (b, vals) in decoded {
            self.store_block(b, &vals);
            self.filled[b] = true;
        }
        Ok(&self.field)
    }

    /// The blocks holding the samples a pinhole frame may read: on every
    /// axis, the samples on both sides of the ray's fractional index (which
    /// covers the nearest sample and the bilinear neighbours).
    fn touched(&self, frame: &Frame) -> Vec<usize> {
        let geom = frame.geometry.unwrap_or(self.field.geometry);
        let d = self.dims;
        let at = |i: usize, j: usize| -> [f64; 4] {
            let a = pixel_ray(frame, i, j, [0.0; 2]).to_array();
            [0, 1, 2, 3].map(|k| geom.index(d, k, a[k]))
        };
        // The map from pixel to fractional sample index is affine.
        let c = at(0, 0);
        let ci = at(1, 0);
        let cj = at(0, 1);
        let a = [0, 1, 2, 3].map(|k| ci[k] - c[k]);
        let b = [0, 1, 2, 3].map(|k| cj[k] - c[k]);
        let n = d.map(|x| x as f64);
        // Along a row the index moves by `b` per pixel. Stepping so that no
        // axis moves more than one sample between evaluated pixels, the
        // samples `floor(v)` and `floor(v) + 1` at the evaluated pixels
        // cover every sample the pixels in between read.
        let fastest = b.iter().fold(0f64, |m, x| m.max(x.abs()));
        let step = if fastest > 0.0 {
            ((1.0 / fastest).floor() as usize).clamp(1, frame.width.max(1))
        } else {
            frame.width.max(1)
        };
        let mut ids: Vec<usize> = (0..frame.height)
            .into_par_iter()
            .flat_map_iter(|i| {
                let mut out = Vec::new();
                let mut last = ([usize::MAX; 4], [usize::MAX; 4]);
                let bp = self.blocks_per_axis;
                let mut j = 0;
                loop {
                    let mut lo = [0usize; 4];
                    let mut hi = [0usize; 4];
                    let mut near = true;
                    for k in 0..4 {
                        let v = c[k] + i as f64 * a[k] + j as f64 * b[k];
                        // Points over a sample outside the field cannot
                        // neighbour a hit (see `step`); others are clamped.
                        if !(v + 0.5 >= -1.0 && v + 0.5 < n[k] + 1.0) {
                            near = false;
                            break;
                        }
                        let f = v.max(0.0) as usize;
                        lo[k] = f.min(d[k] - 1) >> self.shift[k];
                        hi[k] = (f + 1).min(d[k] - 1) >> self.shift[k];
                    }
                    if near && (lo, hi) != last {
                        last = (lo, hi);
                        for m in 0..16u32 {
                            if (0..4).any(|k| m >> k & 1 == 1 && lo[k] == hi[k]) {
                                continue;
                            }
                            let p =
                                [0, 1, 2, 3].map(|k| if m >> k & 1 == 0 { lo[k] } else { hi[k] });
                            out.push(((p[0] * bp[1] + p[1]) * bp[2] + p[2]) * bp[3] + p[3]);
                        }
                    }
                    if j + 1 >= frame.width {
                        break;
                    }
                    j = (j + step).min(frame.width - 1);
                }
                out
            })
            .collect();
        ids.par_sort_unstable();
        ids.dedup();
        ids
    }

    /// The first sample of block `b` and the samples per axis it holds.
    fn block_box(&self, b: usize) -> ([usize; 4], [usize; 4]) {
        let bpa = self.blocks_per_axis;
        let mut r = b;
        let mut lo = [0usize; 4];
        for k in (0..4).rev() {
            lo[k] = (r % bpa[k]) << self.shift[k];
            r /= bpa[k];
        }
        let len = [0, 1, 2, 3].map(|k| (self.dims[k] - lo[k]).min(1 << self.shift[k]));
        (lo, len)
    }

    /// Decodes block `b` by point queries, in C order of the block.
    fn decode_block(&self, b: usize) -> Vec<f32> {
        let (lo, len) = self.block_box(b);
        let c = self.channels;
        let ty = self.field.sample_type();
        let mut out = Vec::with_capacity(len.iter().product::<usize>() * c);
        let mut v = [0f32; 4];
        for i0 in lo[0]..lo[0] + len[0] {
            for i1 in lo[1]..lo[1] + len[1] {
                for i2 in lo[2]..lo[2] + len[2] {
                    for i3 in lo[3]..lo[3] + len[3] {
                        self.dec.sample([i0, i1, i2, i3], &mut v[..c]);
                        out.extend(v[..c].iter().map(|&x| round_to(ty, x)));
                    }
                }
            }
        }
        out
    }

    /// Copies a decoded block into the field buffer, one d2 run at a time.
    fn store_block(&mut self, b: usize, vals: &[f32]) {
        let (lo, len) = self.block_box(b);
        let c = self.channels;
        let run = len[3] * c;
        let mut src = 0;
        let strides = self.field.strides();
        let samples = self.field.samples_mut();
        for i0 in lo[0]..lo[0] + len[0] {
            for i1 in lo[1]..lo[1] + len[1] {
                for i2 in lo[2]..lo[2] + len[2] {
                    let o =
                        i0 * strides[0] + i1 * strides[1] + i2 * strides[2] + lo[3] * strides[3];
                    let v = &vals[src..src + run];
                    match samples {
                        Samples::U8(d) => d[o..o + run]
                            .iter_mut()
                            .zip(v)
                            .for_each(|(x, &y)| *x = y as u8),
                        Samples::U16(d) => d[o..o + run]
                            .iter_mut()
                            .zip(v)
                            .for_each(|(x, &y)| *x = y as u16),
                        Samples::F32(d) => d[o..o + run].copy_from_slice(v),
                    }
                    src += run;
                }
            }
        }
    }
}
