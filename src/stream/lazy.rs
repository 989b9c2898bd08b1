//! Chunk-lazy random access: a decoder that parses only the chunk index
//! when it opens and decodes a chunk the first time a query's chain needs
//! it, keeping decompressed chunks in a cache bounded by a byte budget.
//!
//! Opening costs time proportional to the number of chunks (lfw §4: the
//! chunk headers are read, payloads are not). A point query walks the
//! single chain of nodes whose support holds the sample (paper eqs. 21-22,
//! the same walk as [`crate::decode::Decoder`]) and touches only the chunks
//! those nodes live in. The bytes come from any [`ByteSource`]: a slice, a
//! memory map ([`crate::stream::mmap`]) or a `Read + Seek` ([`SeekSource`]).
//!
//! ## Cache
//!
//! Decompressed chunks are counted in bytes (nodes and values). When the
//! whole stream fits the budget (bounded from the chunk headers: a value
//! takes at least one raw byte), every chunk is *pinned*: decoded once,
//! never evicted, read without locks (one atomic load). Otherwise the
//! coarse levels, from the root down while they need at most an eighth of
//! the budget, are pinned. Finer chunks sit in per-chunk slots behind a `RwLock`
//! (uncontended reads are one atomic operation) and are evicted with the
//! CLOCK (second chance) policy whenever the resident total exceeds the
//! budget. A chunk larger than the whole budget is decoded, used by the
//! query that needed it, and dropped. Between queries the resident bytes
//! ([`LazyDecoder::resident_bytes`]) never exceed the budget; during queries
//! each thread may hold one more chunk.
//!
//! ## Start table
//!
//! The coarse levels are the same for every query below them, so the first
//! query walks them once for every node position of a level `L` (the finest
//! whose table fits 32 MiB and a sixteenth of the budget): per position, the
//! node of the chain at `L` and the scaling values entering it, found at
//! `idx >> L` (the child slots of the levels above are the higher bits of
//! the index, eqs. 21-22). A query then reads one table entry and walks the
//! levels `L..1` only (two of seven for a 128 x 128 x 64 x 64 field): the
//! same arithmetic in the same order as the full walk, so the values are
//! bit-identical. The table counts as pinned cache. A damaged chunk above
//! `L` disables it (queries then walk the whole chain and report the damage).
//!
//! ## Damage
//!
//! A chunk that fails its CRC or does not parse is treated as missing (its
//! nodes contribute zero, lfw §6.3): [`LazyDecoder::query`] returns the
//! error, [`RaySource::sample`] (which cannot fail) returns the salvaged
//! value, and [`LazyDecoder::damaged`] lists the chunks seen so far.

use crate::decode::{chunk_values, link_chunk, Chain, Coefs, Node, NodeStore};
use crate::error::{Error, Result};
use crate::field::{Geometry, LightField, RaySource, Samples};
use crate::stream::chunk::{ChunkHeader, CHUNK_HEADER_LEN};
use crate::stream::reader::{self, ChunkInfo, StreamIndex};
use crate::stream::{Header, Limits};
use crate::transform::Wavelet;
use rayon::prelude::*;
use std::cell::RefCell;
use std::io::{Read, Seek, SeekFrom};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock, PoisonError, RwLock};

/// Default cache budget: 256 MiB of decompressed chunks.
pub const DEFAULT_CACHE_BYTES: usize = 256 << 20;

/// Where a [`LazyDecoder`] reads stream bytes from.
pub trait ByteSource: Send + Sync {
    /// Length in bytes.
    fn len(&self) -> u64;
    /// True when the source holds no bytes.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Fills `buf` with the bytes at `offset..offset + buf.len()`.
    fn read_exact_at(&self, offset: u64, buf: &mut [u8]) -> Result<()>;
    /// The whole source as one slice, when it is in memory or mapped, so
    /// chunks are decoded without a copy.
    fn as_slice(&self) -> Option<&[u8]> {
        None
    }
}

fn slice_read(b: &[u8], offset: u64, buf: &mut [u8]) -> Result<()> {
    let end = offset.checked_add(buf.len() as u64);
    match end.and_then(|e| b.get(offset as usize..e as usize)) {
        Some(s) => {
            buf.copy_from_slice(s);
            Ok(())
        }
        None => Err(Error::Truncated {
            offset,
            needed: buf.len() as u64,
            available: (b.len() as u64).saturating_sub(offset),
        }),
    }
}

impl ByteSource for [u8] {
    fn len(&self) -> u64 {
        <[u8]>::len(self) as u64
    }
    fn read_exact_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        slice_read(self, offset, buf)
    }
    fn as_slice(&self) -> Option<&[u8]> {
        Some(self)
    }
}

impl<B: ByteSource + ?Sized> ByteSource for &B {
    fn len(&self) -> u64 {
        (**self).len()
    }
    fn read_exact_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        (**self).read_exact_at(offset, buf)
    }
    fn as_slice(&self) -> Option<&[u8]> {
        (**self).as_slice()
    }
}

impl ByteSource for Vec<u8> {
    fn len(&self) -> u64 {
        self.as_slice().len() as u64
    }
    fn read_exact_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        slice_read(self, offset, buf)
    }
    fn as_slice(&self) -> Option<&[u8]> {
        Some(self)
    }
}

/// A `Read + Seek` (a file on storage where mapping is unsafe, a network
/// file system, a decompressing reader) as a [`ByteSource`]: reads seek and
/// copy under a mutex, so concurrent queries that miss the cache serialise.
#[derive(Debug)]
pub struct SeekSource<R> {
    inner: Mutex<R>,
    len: u64,
}

impl<R: Read + Seek + Send> SeekSource<R> {
    /// Wraps `reader`; its length is found by seeking to the end.
    pub fn new(mut reader: R) -> Result<Self> {
        let len = reader.seek(SeekFrom::End(0))?;
        Ok(SeekSource {
            inner: Mutex::new(reader),
            len,
        })
    }
}

impl<R: Read + Seek + Send> ByteSource for SeekSource<R> {
    fn len(&self) -> u64 {
        self.len
    }
    fn read_exact_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        if offset.saturating_add(buf.len() as u64) > self.len {
            return Err(Error::Truncated {
                offset,
                needed: buf.len() as u64,
                available: self.len.saturating_sub(offset),
            });
        }
        let mut r = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        r.seek(SeekFrom::Start(offset))?;
        r.read_exact(buf)?;
        Ok(())
    }
}

/// Settings of a [`LazyDecoder`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LazyOptions {
    /// Bounds on sizes read from the stream.
    pub limits: Limits,
    /// Most bytes of decompressed chunks kept between queries.
    pub cache_bytes: usize,
}

impl Default for LazyOptions {
    fn default() -> Self {
        LazyOptions {
            limits: Limits::default(),
            cache_bytes: DEFAULT_CACHE_BYTES,
        }
    }
}

/// One decoded chunk: its linked nodes (values indexed from the chunk's
/// own first value) and values.
#[derive(Debug)]
pub(crate) struct Chunk {
    level: usize,
    first: u64,
    nodes: Vec<Node>,
    vals: Coefs,
    bytes: usize,
}

impl Chunk {
    /// Decodes chunk `info` from a slice that holds it at `info.offset`.
    pub(crate) fn decode(bytes: &[u8], header: &Header, info: &ChunkInfo) -> Result<Chunk> {
        let cn = reader::decode_chunk(bytes, header, info)?;
        let vals = chunk_values(&cn, header, info.header.level, info.offset)?;
        let (nodes, _) = link_chunk(&cn, &info.header, header.channels, 0);
        let nv = match &vals {
            Coefs::F32(v) => v.len(),
            Coefs::I32(v) => v.len(),
        };
        Ok(Chunk {
            level: info.header.level,
            first: info.header.first_node,
            bytes: nodes.len() * std::mem::size_of::<Node>()
                + nv * 4
                + std::mem::size_of::<Chunk>(),
            nodes,
            vals,
        })
    }
}

impl Chunk {
    /// Decodes chunk `info` from `buf`, which holds just that chunk (its
    /// header at `buf[0]`); errors name offsets in the whole stream.
    pub(crate) fn decode_alone(buf: &[u8], header: &Header, info: &ChunkInfo) -> Result<Chunk> {
        let local = ChunkInfo { offset: 0, ..*info };
        Chunk::decode(buf, header, &local).map_err(|e| match e {
            Error::Format { offset, what } => Error::Format {
                offset: offset + info.offset,
                what,
            },
            Error::Checksum { chunk, .. } => Error::Checksum {
                chunk,
                offset: info.offset,
            },
            Error::Truncated {
                needed, available, ..
            } => Error::Truncated {
                offset: info.offset,
                needed,
                available,
            },
            e => e,
        })
    }
}

/// An upper bound of a chunk's decoded size from its header alone: the
/// raw records are the masks, the significance masks, then the values, each
/// at least one byte (lfw §5.2; a chunk with fewer bytes fails to decode).
fn cost_bound(h: &ChunkHeader, channels: usize) -> u64 {
    let masks = if h.level >= 2 { 2 * h.nodes } else { 0 };
    let values = h
        .raw_len
        .saturating_sub(masks + 2 * h.nodes * channels as u64);
    h.nodes * std::mem::size_of::<Node>() as u64 + values * 4 + std::mem::size_of::<Chunk>() as u64
}

/// Which chunk holds a node: a table with the chunk of every 1024th node,
/// then a short forward scan (chunks of consecutive nodes, lfw §4.3), in
/// place of a binary search per level of every query.
#[derive(Clone, Debug, Default)]
pub(crate) struct ChunkMap {
    starts: Vec<u64>,
    /// `block[b]`: the chunk that holds node `b << BLOCK_SHIFT`.
    block: Vec<u32>,
    end: u64,
}

const BLOCK_SHIFT: u32 = 10;

impl ChunkMap {
    /// Appends the next chunk: `nodes` nodes from `first` (= the previous end).
    pub(crate) fn push(&mut self, first: u64, nodes: u64) {
        let k = self.starts.len() as u32;
        self.starts.push(first);
        self.end = first + nodes;
        while ((self.block.len() as u64) << BLOCK_SHIFT) < self.end {
            self.block.push(k);
        }
    }

    /// The chunk holding node `i`, if the map reaches it.
    #[inline]
    pub(crate) fn find(&self, i: usize) -> Option<usize> {
        let i = i as u64;
        if i >= self.end {
            return None;
        }
        let mut k = *self.block.get((i >> BLOCK_SHIFT) as usize)? as usize;
        while self.starts.get(k + 1).is_some_and(|&s| s <= i) {
            k += 1;
        }
        Some(k)
    }
}

/// Word 0 of a [`Table`] entry at or above this: the chain ended (a
/// missing node or child) at level `word - BROKEN`.
const BROKEN: u32 = u32::MAX - 255;

/// Most bytes of a start table (and at most a sixteenth of the cache budget).
const TABLE_CAP: u64 = 32 << 20;

/// The chain above level `level`, walked once for every node position of
/// that level (lfw §6.2): a point query at sample `idx` finds the node of
/// its chain at `level` and the scaling values entering it at position
/// `idx >> level` (the slots of the levels above are the higher bits of
/// `idx`), and walks only the levels below. The values are those the full
/// walk computes, by the same operations in the same order, so queries
/// through the table are bit-identical to [`crate::decode::Decoder`]'s.
struct Table {
    level: usize,
    grid: [usize; 4],
    /// Words per entry: the node's stream index (or [`BROKEN`] + level), then
    /// one value per channel (f32 or i32 bits).
    stride: usize,
    words: Vec<u32>,
}

impl Table {
    /// The finest level (at least 1, below the root) whose table fits
    /// [`TABLE_CAP`] and a sixteenth of `budget`; 0 for none.
    fn level_for(header: &Header, budget: usize) -> usize {
        let layout = header.layout();
        let cap = TABLE_CAP.min(budget as u64 / 16);
        (1..header.levels)
            .find(|&l| Self::bytes_at(&layout, header.channels, l) <= cap)
            .unwrap_or(0)
    }

    fn bytes_at(layout: &crate::tree::Layout, c: usize, l: usize) -> u64 {
        layout
            .grid_nodes(l)
            .saturating_mul(4 * (1 + c as u64))
            .saturating_add(std::mem::size_of::<Table>() as u64)
    }

    /// Bytes of the table of `level` (0 for level 0: no table).
    fn bytes(header: &Header, level: usize) -> u64 {
        if level == 0 {
            return 0;
        }
        Self::bytes_at(&header.layout(), header.channels, level)
    }

    /// The entry of the node at level `self.level` whose support holds `idx`.
    #[inline]
    fn entry(&self, idx: [usize; 4]) -> Option<&[u32]> {
        let l = self.level;
        let g = self.grid;
        let p = ((((idx[0] >> l) * g[1] + (idx[1] >> l)) * g[2] + (idx[2] >> l)) * g[3])
            + (idx[3] >> l);
        self.words.get(p * self.stride..(p + 1) * self.stride)
    }

    /// Walks every chain from the root down to `level`, a level at a time
    /// (each entry from its parent's: what the top-down walk does, in the
    /// same order). `None` when a chunk on the way is damaged (queries then
    /// take the full walk, which reports it) or a node index does not fit.
    fn build<T: Copy + Default, C: Chunks>(
        header: &Header,
        level: usize,
        store: &Store<'_, C>,
        step: impl Fn(usize, u32, &Node, &[T], &mut [T; 4]),
        to_bits: impl Fn(T) -> u32,
        from_bits: impl Fn(u32) -> T,
    ) -> Option<Table>
    where
        for<'s> Store<'s, C>: NodeStore<T>,
    {
        let layout = header.layout();
        let c = header.channels;
        let stride = 1 + c;
        let levels = header.levels;
        let mut grid = layout.grid(levels);
        let mut words = vec![0u32; stride * grid.iter().product::<usize>()];
        for l in (level + 1..=levels).rev() {
            let g = layout.grid(l - 1);
            let mut next = Vec::with_capacity(stride * g.iter().product::<usize>());
            for p0 in 0..g[0] {
                for p1 in 0..g[1] {
                    for p2 in 0..g[2] {
                        for p3 in 0..g[3] {
                            let pp = (((p0 >> 1) * grid[1] + (p1 >> 1)) * grid[2] + (p2 >> 1))
                                * grid[3]
                                + (p3 >> 1);
                            let e = words.get(pp * stride..(pp + 1) * stride)?;
                            let slot =
                                ((p0 & 1) << 3 | (p1 & 1) << 2 | (p2 & 1) << 1 | (p3 & 1)) as u32;
                            let mut s = [T::default(); 4];
                            for (x, &w) in s.iter_mut().zip(&e[1..]) {
                                *x = from_bits(w);
                            }
                            let w = if e[0] >= BROKEN {
                                e[0]
                            } else {
                                let r = store.with_node(e[0] as usize, l, |nd, vals| {
                                    let next = child(nd, slot);
                                    step(l, slot, nd, vals, &mut s);
                                    next
                                });
                                match r {
                                    None => BROKEN + l as u32,
                                    Some(None) => BROKEN + (l - 1) as u32,
                                    Some(Some(n)) => {
                                        u32::try_from(n).ok().filter(|&n| n < BROKEN)?
                                    }
                                }
                            };
                            next.push(w);
                            next.extend(s[..c].iter().map(|&x| to_bits(x)));
                        }
                    }
                }
            }
            words = next;
            grid = g;
        }
        if store.err.borrow().is_some() {
            return None;
        }
        Some(Table {
            level,
            grid,
            stride,
            words,
        })
    }
}

/// Stream index of the child of `nd` in `slot`, if it has one (lfw §5).
#[inline]
fn child(nd: &Node, slot: u32) -> Option<usize> {
    if nd.mask & (1 << slot) == 0 || nd.first_child == u32::MAX {
        return None;
    }
    Some(nd.first_child as usize + (nd.mask & ((1u16 << slot) - 1)).count_ones() as usize)
}

/// Chunk lookup shared by the lazy and the incremental decoder.
pub(crate) trait Chunks {
    /// Where the chunks are.
    fn map(&self) -> &ChunkMap;
    /// Calls `f` with chunk `k`; `None` when it cannot be had (damage noted in `err`).
    fn with_chunk<R>(
        &self,
        k: usize,
        err: &RefCell<Option<Error>>,
        f: impl FnOnce(&Chunk) -> R,
    ) -> Option<R>;
    /// Calls `f` with chunk `k` if it is at hand without waiting or decoding.
    fn peek(&self, k: usize, f: impl FnOnce(&Chunk));
}

/// A [`NodeStore`] over chunks: finds the chunk of a node by binary search.
pub(crate) struct Store<'a, C> {
    pub(crate) chunks: &'a C,
    pub(crate) err: RefCell<Option<Error>>,
}

impl<'a, C> Store<'a, C> {
    pub(crate) fn new(chunks: &'a C) -> Self {
        Store {
            chunks,
            err: RefCell::new(None),
        }
    }
}

macro_rules! store_impl {
    ($t:ty, $variant:ident) => {
        impl<C: Chunks> NodeStore<$t> for Store<'_, C> {
            #[inline]
            fn with_node<R>(
                &self,
                i: usize,
                level: usize,
                f: impl FnOnce(&Node, &[$t]) -> R,
            ) -> Option<R> {
                let k = self.chunks.map().find(i)?;
                self.chunks
                    .with_chunk(k, &self.err, |ch| {
                        if ch.level != level {
                            return None; // a hostile link to another level: treat as missing
                        }
                        let nd = ch.nodes.get(i - ch.first as usize)?;
                        let Coefs::$variant(v) = &ch.vals else {
                            return None;
                        };
                        Some(f(nd, v.get(nd.coef as usize..)?))
                    })
                    .flatten()
            }

            #[inline]
            fn prefetch(&self, i: usize, _level: usize) {
                let Some(k) = self.chunks.map().find(i) else {
                    return;
                };
                self.chunks.peek(k, |ch| {
                    if let Some(nd) = ch.nodes.get(i - ch.first as usize) {
                        std::hint::black_box(nd.coef);
                    }
                });
            }
        }
    };
}
store_impl!(f32, F32);
store_impl!(i32, I32);

/// The query engine shared by the chunk stores: range checks, one walk, colour.
pub(crate) fn query_chunks<C: Chunks>(
    chain: &Chain,
    header: &Header,
    chunks: &C,
    idx: [usize; 4],
    out: &mut [f32],
) -> Option<Error> {
    let store = Store::new(chunks);
    let idx = chain.shear.stored(idx);
    if header.mode == crate::stream::Mode::Lossless {
        let s = chain.walk(&store, idx);
        chain.finish_i32(s, out);
    } else {
        let s = chain.walk(&store, idx);
        chain.finish_f32(s, chain.view(idx), out);
    }
    store.err.into_inner()
}

pub(crate) fn check_query(header: &Header, idx: [usize; 4], out: &[f32]) -> Result<()> {
    let d = header.dims;
    if (0..4).any(|k| idx[k] >= d[k]) {
        return Err(Error::param(format!("sample {idx:?} outside dims {d:?}")));
    }
    if out.len() < header.channels {
        return Err(Error::param("output shorter than the channel count"));
    }
    Ok(())
}

pub(crate) fn check_haar(header: &Header) -> Result<()> {
    crate::stream::layers::require_single(header)?;
    if header.wavelets != [Wavelet::Haar; 2] {
        return Err(Error::param(
            "random access (point queries) needs a Haar stream",
        ));
    }
    Ok(())
}

/// The box `lo..hi` as a field of its own, by point queries in parallel
/// (one row of `d2` per task), with the geometry of those samples.
pub(crate) fn region_by_queries(
    header: &Header,
    lo: [usize; 4],
    hi: [usize; 4],
    query: impl Fn([usize; 4], &mut [f32]) + Sync,
) -> Result<LightField> {
    let d = header.dims;
    if (0..4).any(|k| lo[k] >= hi[k] || hi[k] > d[k]) {
        return Err(Error::param(format!(
            "bad region {lo:?}..{hi:?} for dims {d:?}"
        )));
    }
    let c = header.channels;
    let rd = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], hi[3] - lo[3]];
    let count = crate::field::checked_len(rd, c)? as usize;
    let mut out =
        crate::field::memory::try_vec("bytes of the decoded region (memory budget)", count, 0f32)?;
    out.par_chunks_mut(rd[3] * c)
        .enumerate()
        .for_each(|(r, o)| {
            let i2 = r % rd[2];
            let i1 = (r / rd[2]) % rd[1];
            let i0 = r / (rd[2] * rd[1]);
            for (j, oo) in o.chunks_mut(c).enumerate() {
                query([lo[0] + i0, lo[1] + i1, lo[2] + i2, lo[3] + j], oo);
            }
        });
    let lf = LightField::new(rd, c, Samples::from_f32(header.sample_type, &out))?;
    let g = header.geometry;
    let mut sub = Geometry {
        lo: [0.0; 4],
        hi: [0.0; 4],
    };
    for k in 0..4 {
        sub.lo[k] = g.coord(d, k, lo[k] as f64);
        sub.hi[k] = g.coord(d, k, (hi[k] - 1) as f64);
    }
    lf.with_geometry(sub)
}

/// The order rules of lfw §4.3 for chunks read one by one (what
/// [`reader::scan`] checks over a slice, without salvage), for sources
/// that are not one slice: a `Read + Seek`, or bytes that arrive in pieces.
#[derive(Clone, Debug)]
pub(crate) struct ChunkOrder {
    next_node: u64,
    level: usize,
    children: u64,
    count: u64,
}

impl ChunkOrder {
    pub(crate) fn new(header: &Header) -> Self {
        ChunkOrder {
            next_node: 0,
            level: header.levels,
            children: 0,
            count: 0,
        }
    }

    /// Checks the chunk header found at byte `at` and advances.
    pub(crate) fn accept(
        &mut self,
        h: &ChunkHeader,
        header: &Header,
        limits: &Limits,
        at: u64,
    ) -> Result<()> {
        h.check(header.channels, limits, at)?;
        crate::stream::layers::require_single(header)?;
        let levels = header.levels;
        let ok = h.first_node == self.next_node
            && h.level <= self.level
            && (h.level >= 1 || levels == 0)
            && (h.level == levels) == (h.first_node == 0)
            && (h.level != levels || h.nodes == 1)
            && h.children_before >= self.children
            && h.first_node + h.nodes <= header.total_nodes;
        if !ok {
            return Err(Error::format(
                at,
                "chunk out of order or beyond the announced nodes",
            ));
        }
        if self.count >= limits.max_chunks.min(header.total_chunks) {
            return Err(Error::format(at, "more chunks than the header announces"));
        }
        self.next_node = h.first_node + h.nodes;
        self.level = h.level;
        self.children = h.children_before;
        self.count += 1;
        Ok(())
    }

    /// True when every announced chunk and node has been accepted.
    pub(crate) fn complete(&self, header: &Header) -> bool {
        self.count == header.total_chunks && self.next_node == header.total_nodes
    }
}

/// The chunk index of a source that is not one slice: the header, then each
/// chunk header in turn, seeking over the payloads.
fn scan_source(src: &dyn ByteSource, limits: &Limits) -> Result<StreamIndex> {
    let len = src.len();
    let mut head = vec![0u8; len.min(limits.max_header_bytes) as usize];
    src.read_exact_at(0, &mut head)?;
    let header = Header::parse(&head, limits)?;
    let mut order = ChunkOrder::new(&header);
    let mut chunks = Vec::new();
    let mut off = header.len as u64;
    let mut hb = [0u8; CHUNK_HEADER_LEN];
    while len - off >= CHUNK_HEADER_LEN as u64 {
        if order.complete(&header) {
            break;
        }
        src.read_exact_at(off, &mut hb)?;
        let h = ChunkHeader::parse(&hb).ok_or(Error::Checksum {
            chunk: chunks.len() as u64,
            offset: off,
        })?;
        order.accept(&h, &header, limits, off)?;
        if len - off - (CHUNK_HEADER_LEN as u64) < h.payload_len {
            break;
        }
        let info = ChunkInfo {
            index: chunks.len() as u64,
            offset: off,
            header: h,
        };
        off = info.end();
        chunks.push(info);
    }
    let complete = order.complete(&header);
    let trailing = if complete { len - off } else { 0 };
    let mut magic = [0u8; 8];
    let trailing_stream = trailing >= 8
        && src.read_exact_at(off, &mut magic).is_ok()
        && magic == crate::stream::header::MAGIC;
    Ok(StreamIndex {
        complete,
        trailing,
        trailing_stream,
        bytes_used: chunks
            .last()
            .map_or(header.len as u64, |c: &ChunkInfo| c.end()),
        header,
        chunks,
        damaged_headers: Vec::new(),
    })
}

/// One cache line per slot, so threads reading neighbouring chunks do not share a line.
#[repr(align(64))]
struct Slot {
    pinned: bool,
    fixed: OnceLock<Arc<Chunk>>,
    cached: RwLock<Option<Arc<Chunk>>>,
    used: AtomicBool,
}

/// A random-access decoder over a [`ByteSource`] that decodes chunks on
/// demand into a bounded cache (module docs). `Send + Sync`: share it
/// between threads by reference. Needs a Haar stream (point queries).
pub struct LazyDecoder<B> {
    src: B,
    index: StreamIndex,
    chain: Chain,
    map: ChunkMap,
    slots: Vec<Slot>,
    budget: usize,
    /// The level of the start table (0: none) and the table, built on the first query.
    table_level: usize,
    table: OnceLock<Option<Table>>,
    resident: AtomicUsize,
    hand: Mutex<usize>,
    damaged: Mutex<Vec<u64>>,
    decodes: AtomicU64,
}

impl<B> std::fmt::Debug for LazyDecoder<B> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LazyDecoder")
            .field("header", &self.index.header)
            .field("chunks", &self.index.chunks.len())
            .field("budget", &self.budget)
            .field("resident", &self.resident.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

impl<B: ByteSource> LazyDecoder<B> {
    /// Opens a stream, or any prefix of one that holds the header, with the
    /// default limits and a [`DEFAULT_CACHE_BYTES`] cache.
    pub fn new(src: B) -> Result<Self> {
        Self::with_options(src, LazyOptions::default())
    }

    /// Opens with explicit limits and cache budget. Reads the header and
    /// every chunk header, no payload.
    pub fn with_options(src: B, opts: LazyOptions) -> Result<Self> {
        let index = match src.as_slice() {
            Some(b) => reader::scan(b, &opts.limits, false)?,
            None => scan_source(&src, &opts.limits)?,
        };
        index.check_trailing(src.len())?;
        check_haar(&index.header)?;
        // Pin the coarse levels while they need at most budget / 8 (an upper bound
        // from the chunk headers).
        let levels = index.header.levels;
        let mut cost = vec![0u64; levels + 1];
        for ch in &index.chunks {
            if let Some(c) = cost.get_mut(ch.header.level) {
                *c += cost_bound(&ch.header, index.header.channels);
            }
        }
        // When the whole stream fits the budget nothing is ever evicted: pin
        // every level, and every read is lock-free.
        let total: u64 = cost.iter().sum();
        let table_level = Table::level_for(&index.header, opts.cache_bytes);
        let table_bytes = Table::bytes(&index.header, table_level);
        let pin_budget = if total + table_bytes <= opts.cache_bytes as u64 {
            total
        } else {
            // The table (at most budget / 16) and the pinned levels share an eighth.
            (opts.cache_bytes / 8) as u64 - table_bytes
        };
        let mut pin_level = levels + 1;
        let mut pinned_cost = 0u64;
        for l in (0..=levels).rev() {
            pinned_cost += cost[l];
            if pinned_cost > pin_budget {
                break;
            }
            pin_level = l;
        }
        let mut map = ChunkMap::default();
        for c in &index.chunks {
            map.push(c.header.first_node, c.header.nodes);
        }
        let slots = index
            .chunks
            .iter()
            .map(|ch| Slot {
                pinned: ch.header.level >= pin_level,
                fixed: OnceLock::new(),
                cached: RwLock::new(None),
                used: AtomicBool::new(false),
            })
            .collect();
        Ok(LazyDecoder {
            chain: Chain::new(&index.header),
            map,
            slots,
            budget: opts.cache_bytes,
            table_level,
            table: OnceLock::new(),
            resident: AtomicUsize::new(0),
            hand: Mutex::new(0),
            damaged: Mutex::new(Vec::new()),
            decodes: AtomicU64::new(0),
            index,
            src,
        })
    }

    /// The stream header.
    pub fn header(&self) -> &Header {
        &self.index.header
    }

    /// The chunk index (what was read when opening).
    pub fn index(&self) -> &StreamIndex {
        &self.index
    }

    /// The byte source.
    pub fn source(&self) -> &B {
        &self.src
    }

    /// Decompressed bytes held in the cache now.
    pub fn resident_bytes(&self) -> usize {
        self.resident.load(Ordering::Relaxed)
    }

    /// The cache budget in bytes.
    pub fn cache_budget(&self) -> usize {
        self.budget
    }

    /// Chunks decoded so far (misses, counting re-decodes after eviction).
    pub fn chunks_decoded(&self) -> u64 {
        self.decodes.load(Ordering::Relaxed)
    }

    /// Chunks that failed to decode (CRC or format), by chunk index.
    pub fn damaged(&self) -> Vec<u64> {
        self.damaged
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Drops every cached chunk that is not pinned.
    pub fn clear_cache(&self) {
        for s in &self.slots {
            if let Some(c) = s
                .cached
                .write()
                .unwrap_or_else(PoisonError::into_inner)
                .take()
            {
                self.resident.fetch_sub(c.bytes, Ordering::Relaxed);
            }
        }
    }

    fn load(&self, k: usize) -> Result<Arc<Chunk>> {
        let info = &self.index.chunks[k];
        let header = &self.index.header;
        self.decodes.fetch_add(1, Ordering::Relaxed);
        let chunk = match self.src.as_slice() {
            Some(b) => Chunk::decode(b, header, info),
            None => {
                // lfw §4.1: the header and payload of one chunk, read at once.
                let mut buf = vec![0u8; (info.end() - info.offset) as usize];
                self.src.read_exact_at(info.offset, &mut buf)?;
                Chunk::decode_alone(&buf, header, info)
            }
        }?;
        Ok(Arc::new(chunk))
    }

    fn load_noting(&self, k: usize, err: &RefCell<Option<Error>>) -> Option<Arc<Chunk>> {
        match self.load(k) {
            Ok(c) => Some(c),
            Err(e) => {
                let mut d = self.damaged.lock().unwrap_or_else(PoisonError::into_inner);
                if !d.contains(&(k as u64)) {
                    d.push(k as u64);
                }
                err.borrow_mut().get_or_insert(e);
                None
            }
        }
    }

    fn insert(&self, k: usize, c: Arc<Chunk>) {
        let bytes = c.bytes;
        {
            let mut g = self.slots[k]
                .cached
                .write()
                .unwrap_or_else(PoisonError::into_inner);
            if g.is_some() {
                return; // another thread was first
            }
            *g = Some(c);
        }
        self.slots[k].used.store(true, Ordering::Relaxed);
        if self.resident.fetch_add(bytes, Ordering::Relaxed) + bytes > self.budget {
            self.evict();
        }
    }

    /// CLOCK sweep until the cache fits the budget (at most two turns).
    fn evict(&self) {
        let mut hand = self.hand.lock().unwrap_or_else(PoisonError::into_inner);
        let n = self.slots.len();
        let mut steps = 0;
        while self.resident.load(Ordering::Relaxed) > self.budget && steps < 2 * n {
            let k = *hand;
            *hand = (k + 1) % n;
            steps += 1;
            let s = &self.slots[k];
            if s.pinned {
                continue;
            }
            if s.used.load(Ordering::Relaxed) {
                s.used.store(false, Ordering::Relaxed);
                continue;
            }
            if let Some(c) = s
                .cached
                .write()
                .unwrap_or_else(PoisonError::into_inner)
                .take()
            {
                self.resident.fetch_sub(c.bytes, Ordering::Relaxed);
            }
        }
    }

    /// The start table, built by the first query that needs it.
    fn table(&self) -> Option<&Table> {
        if self.table_level == 0 {
            return None;
        }
        self.table
            .get_or_init(|| {
                let h = &self.index.header;
                let store = Store::new(self);
                let chain = &self.chain;
                let t = if h.mode == crate::stream::Mode::Lossless {
                    Table::build(
                        h,
                        self.table_level,
                        &store,
                        |l, slot, nd: &Node, vals: &[i32], s| {
                            chain.step_i32(
                                l,
                                slot,
                                &nd.sig,
                                |p| vals.get(p).copied().unwrap_or(0),
                                s,
                            )
                        },
                        |x| x as u32,
                        |w| w as i32,
                    )
                } else {
                    Table::build(
                        h,
                        self.table_level,
                        &store,
                        |l, slot, nd: &Node, vals: &[f32], s| {
                            chain.step_f32(
                                l,
                                slot,
                                &nd.sig,
                                |p| vals.get(p).copied().unwrap_or(0.0),
                                s,
                            )
                        },
                        f32::to_bits,
                        f32::from_bits,
                    )
                };
                if t.is_some() {
                    self.resident.fetch_add(
                        Table::bytes(h, self.table_level) as usize,
                        Ordering::Relaxed,
                    );
                }
                t
            })
            .as_ref()
    }

    /// One point query of an in-range `idx`: through the start table when
    /// there is one, else the whole chain. Returns the first damage seen.
    #[inline]
    fn run(&self, idx: [usize; 4], out: &mut [f32]) -> Option<Error> {
        // The table is of the stored field (lfw §3.5); query_chunks maps itself.
        let stored = self.chain.shear.stored(idx);
        match self.table().and_then(|t| Some((t, t.entry(stored)?))) {
            Some((t, e)) => self.query_from(t.level, e, stored, out),
            None => query_chunks(&self.chain, &self.index.header, self, idx, out),
        }
    }

    /// The walk of [`Chain::walk`] from the table
    /// entry `e` of level `level` down.
    #[inline]
    fn query_from(
        &self,
        level: usize,
        e: &[u32],
        idx: [usize; 4],
        out: &mut [f32],
    ) -> Option<Error> {
        let store = Store::new(self);
        let chain = &self.chain;
        if self.index.header.mode == crate::stream::Mode::Lossless {
            let mut s = [0i32; 4];
            for (x, &w) in s.iter_mut().zip(&e[1..]) {
                *x = w as i32;
            }
            if e[0] < BROKEN {
                s = chain.walk_from(&store, idx, level, e[0] as usize, s);
            }
            chain.finish_i32(s, out);
        } else {
            let mut s = [0f32; 4];
            for (x, &w) in s.iter_mut().zip(&e[1..]) {
                *x = f32::from_bits(w);
            }
            if e[0] >= BROKEN {
                chain.missing_below((e[0] - BROKEN) as usize, &mut s);
            } else {
                s = chain.walk_from(&store, idx, level, e[0] as usize, s);
            }
            chain.finish_f32(s, chain.view(idx), out);
        }
        store.err.into_inner()
    }

    /// The values of the `channels` channels of sample `idx`, as
    /// [`Decoder::query`](crate::decode::Decoder::query) returns them.
    /// Fails on a chunk on the chain that is damaged (the chain is then
    /// cut there, as in salvage mode, for [`RaySource::sample`]).
    pub fn query(&self, idx: [usize; 4], out: &mut [f32]) -> Result<()> {
        check_query(&self.index.header, idx, out)?;
        match self.run(idx, out) {
            None => Ok(()),
            Some(e) => Err(e),
        }
    }

    /// [`query`](Self::query) for many samples in parallel: `out` holds `channels` values per index.
    pub fn query_batch(&self, idx: &[[usize; 4]], out: &mut [f32]) -> Result<()> {
        let c = self.index.header.channels;
        if out.len() != idx.len() * c {
            return Err(Error::param("output length must be indices * channels"));
        }
        out.par_chunks_mut(c * 1024)
            .zip(idx.par_chunks(1024))
            .try_for_each(|(o, ix)| {
                ix.iter()
                    .zip(o.chunks_mut(c))
                    .try_for_each(|(&i, oo)| self.query(i, oo))
            })
    }

    /// The box `lo..hi` (half-open per axis) as a field of its own, with
    /// the geometry of those samples, by point queries in parallel.
    pub fn decode_region(&self, lo: [usize; 4], hi: [usize; 4]) -> Result<LightField> {
        let lf = region_by_queries(&self.index.header, lo, hi, |i, o| {
            let _ = self.run(i, o);
        })?;
        match self.damaged().first() {
            Some(&k) => Err(Error::Checksum {
                chunk: k,
                offset: self.index.chunks[k as usize].offset,
            }),
            None => Ok(lf),
        }
    }

    /// One view `(x1, x2)` as a `1 x 1 x N3 x N4` field.
    pub fn decode_view(&self, x1: usize, x2: usize) -> Result<LightField> {
        let d = self.index.header.dims;
        self.decode_region([x1, x2, 0, 0], [x1 + 1, x2 + 1, d[2], d[3]])
    }
}

impl<B: ByteSource> Chunks for LazyDecoder<B> {
    fn map(&self) -> &ChunkMap {
        &self.map
    }

    #[inline]
    fn with_chunk<R>(
        &self,
        k: usize,
        err: &RefCell<Option<Error>>,
        f: impl FnOnce(&Chunk) -> R,
    ) -> Option<R> {
        let slot = self.slots.get(k)?;
        if slot.pinned {
            if let Some(c) = slot.fixed.get() {
                return Some(f(c));
            }
            let c = self.load_noting(k, err)?;
            let bytes = c.bytes;
            if slot.fixed.set(c).is_ok() {
                self.resident.fetch_add(bytes, Ordering::Relaxed);
            }
            return slot.fixed.get().map(|c| f(c));
        }
        {
            let g = slot.cached.read().unwrap_or_else(PoisonError::into_inner);
            if let Some(c) = g.as_ref() {
                // Read before writing so hot chunks stay in shared cache lines.
                if !slot.used.load(Ordering::Relaxed) {
                    slot.used.store(true, Ordering::Relaxed);
                }
                return Some(f(c));
            }
        }
        let c = self.load_noting(k, err)?;
        let r = f(&c);
        self.insert(k, c);
        Some(r)
    }

    #[inline]
    fn peek(&self, k: usize, f: impl FnOnce(&Chunk)) {
        let Some(slot) = self.slots.get(k) else {
            return;
        };
        if slot.pinned {
            if let Some(c) = slot.fixed.get() {
                f(c);
            }
        } else if let Ok(g) = slot.cached.try_read() {
            if let Some(c) = g.as_ref() {
                f(c);
            }
        }
    }
}

impl<B: ByteSource> RaySource for LazyDecoder<B> {
    fn dims(&self) -> [usize; 4] {
        self.index.header.dims
    }
    fn channels(&self) -> usize {
        self.index.header.channels
    }
    fn geometry(&self) -> Geometry {
        self.index.header.geometry
    }
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        let d = self.index.header.dims;
        let i = [0, 1, 2, 3].map(|k| idx[k].min(d[k] - 1));
        let _ = self.run(i, out);
    }
}
