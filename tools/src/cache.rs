//! A decoded-block cache behind [`RaySource`]: the stream renderer's fast path.
//!
//! The field is cut into 4D blocks of `2^s` samples per axis (8 on every
//! axis that long). A block is decoded on the first ray that lands in it,
//! by point queries down the Haar tree (eqs. 21-22), rounded to the stored
//! sample type as a whole-field decode would, and kept; later rays read it
//! like an in-memory field. A pinhole frame is a 2D slice through 4D ray
//! space, so it touches a small fraction of the blocks: the first frame
//! pays for decoding those, the following frames of a moving camera only
//! for the blocks they newly touch. The benchmark reports the first frame
//! (empty cache) and the steady state separately.
//!
//! Streams whose point queries are not a single chain (CDF 5/3, 9/7) are
//! decoded whole when the cache is made, and that time is reported as the
//! first-frame cost.

use lfw::decode::Decoder;
use lfw::transform::Wavelet;
use lfw::{Geometry, RaySource, SampleType};
use std::sync::OnceLock;

/// See the module docs.
pub struct BlockCache<'a> {
    dec: &'a Decoder,
    dims: [usize; 4],
    channels: usize,
    ty: SampleType,
    shift: [u32; 4],
    blocks_per_axis: [usize; 4],
    blocks: Vec<OnceLock<Box<[f32]>>>,
}

fn round_to(ty: SampleType, v: f32) -> f32 {
    match ty {
        SampleType::F32 => v,
        _ => v.round(),
    }
}

impl<'a> BlockCache<'a> {
    /// An empty cache over `dec` (a whole-field decode here for non-Haar streams).
    pub fn new(dec: &'a Decoder) -> lfw::Result<Self> {
        let h = dec.header();
        let dims = h.dims;
        let haar = h.wavelets == [Wavelet::Haar; 2];
        // Non-Haar: one block holding the whole field, filled now.
        let shift = dims.map(|d| {
            let full = usize::BITS - (d.max(1) - 1).leading_zeros();
            if haar {
                full.min(3)
            } else {
                full
            }
        });
        let blocks_per_axis = [0, 1, 2, 3].map(|k| dims[k].div_ceil(1 << shift[k]));
        let n: usize = blocks_per_axis.iter().product();
        let cache = BlockCache {
            dec,
            dims,
            channels: h.channels,
            ty: h.sample_type,
            shift,
            blocks_per_axis,
            blocks: (0..n).map(|_| OnceLock::new()).collect(),
        };
        if !haar {
            let vals = dec.decode_values()?;
            let side = shift.map(|s| 1usize << s);
            let c = cache.channels;
            let mut blk = vec![0f32; side.iter().product::<usize>() * c];
            for (i, chunk) in vals.chunks(c).enumerate() {
                let mut r = i;
                let i3 = r % dims[3];
                r /= dims[3];
                let i2 = r % dims[2];
                r /= dims[2];
                let i1 = r % dims[1];
                let i0 = r / dims[1];
                let o = cache.offset_in_block([i0, i1, i2, i3]);
                for (ch, &v) in chunk.iter().enumerate() {
                    blk[o + ch] = round_to(cache.ty, v);
                }
            }
            let _ = cache.blocks[0].set(blk.into_boxed_slice());
        }
        Ok(cache)
    }

    /// Blocks decoded so far, and the total.
    pub fn filled(&self) -> (usize, usize) {
        (
            self.blocks.iter().filter(|b| b.get().is_some()).count(),
            self.blocks.len(),
        )
    }

    #[inline(always)]
    fn block_of(&self, idx: [usize; 4]) -> usize {
        let b = self.blocks_per_axis;
        (((idx[0] >> self.shift[0]) * b[1] + (idx[1] >> self.shift[1])) * b[2]
            + (idx[2] >> self.shift[2]))
            * b[3]
            + (idx[3] >> self.shift[3])
    }

    #[inline(always)]
    fn offset_in_block(&self, idx: [usize; 4]) -> usize {
        let s = self.shift;
        let m = s.map(|x| (1usize << x) - 1);
        ((((idx[0] & m[0]) << s[1] | (idx[1] & m[1])) << s[2] | (idx[2] & m[2])) << s[3]
            | (idx[3] & m[3]))
            * self.channels
    }

    /// Decodes block `b` by point queries (sequential: this runs inside the
    /// renderer's parallel rows).
    fn fill(&self, b: usize) -> Box<[f32]> {
        let s = self.shift;
        let side = s.map(|x| 1usize << x);
        let bpa = self.blocks_per_axis;
        let mut r = b;
        let mut lo = [0usize; 4];
        for k in (0..4).rev() {
            lo[k] = (r % bpa[k]) << s[k];
            r /= bpa[k];
        }
        let c = self.channels;
        let mut out = vec![0f32; side.iter().product::<usize>() * c];
        let mut v = [0f32; 4];
        let hi = [0, 1, 2, 3].map(|k| (lo[k] + side[k]).min(self.dims[k]));
        for i0 in lo[0]..hi[0] {
            for i1 in lo[1]..hi[1] {
                for i2 in lo[2]..hi[2] {
                    for i3 in lo[3]..hi[3] {
                        let idx = [i0, i1, i2, i3];
                        self.dec.sample(idx, &mut v[..c]);
                        let o = self.offset_in_block(idx);
                        for ch in 0..c {
                            out[o + ch] = round_to(self.ty, v[ch]);
                        }
                    }
                }
            }
        }
        out.into_boxed_slice()
    }
}

impl RaySource for BlockCache<'_> {
    fn dims(&self) -> [usize; 4] {
        self.dims
    }
    fn channels(&self) -> usize {
        self.channels
    }
    fn geometry(&self) -> Geometry {
        self.dec.geometry()
    }
    #[inline]
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        let b = self.block_of(idx);
        let blk = self.blocks[b].get_or_init(|| self.fill(b));
        let o = self.offset_in_block(idx);
        out[..self.channels].copy_from_slice(&blk[o..o + self.channels]);
    }
}
