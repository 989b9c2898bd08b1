//! The front door for `.lfw` files: [`open`] and [`Opened`].

use crate::decode::{DecodeOptions, Decoder};
use crate::error::Result;
use crate::field::{Geometry, LightField, RaySource};
use crate::stream::header::Header;
use crate::stream::lazy::{LazyDecoder, LazyOptions};
use crate::stream::mmap::MappedFile;
use std::path::Path;
use std::sync::Arc;

/// A `.lfw` file opened by [`open`], which maps it: point queries,
/// regions, whole decodes and renders through one type, whatever the
/// stream's version and mode.
///
/// ```no_run
/// let s = lfw::open("scene.lfw")?;
/// let mut rgb = [0f32; 3];
/// s.query([4, 4, 256, 256], &mut rgb)?; // decodes one 64 x 64 px tile
/// let view = s.decode_region([4, 4, 0, 0], [5, 5, 512, 512])?;
/// # Ok::<(), lfw::Error>(())
/// ```
///
/// Which decoder serves a file is decided from its header alone:
/// - a version 2 stream (lfw §9, the default) gets a [`Decoder`] over the
///   map itself: opening parses its tables, and each code-block is paged in
///   and decoded the first time a query, region or render needs it;
/// - a single-layer Haar version 1 stream gets a [`LazyDecoder`] over the
///   map, which decodes chunks on demand under a bounded cache (lfw §6.2);
/// - any other version 1 stream (CDF axes or quality layers) is decoded
///   into a [`Decoder`]'s arena when opened.
///
/// Every door gives the same bits: a query through [`Opened`] equals
/// [`Decoder::new`] over the file's bytes (tests/open.rs). The mapping's
/// hazards (another process truncating the file) are those of
/// [`crate::stream::mmap`].
#[derive(Debug)]
pub enum Opened {
    /// Version 2 streams over the map, and version 1 streams decoded whole.
    Decoder(Decoder),
    /// Single-layer Haar version 1 streams: chunks decoded on demand.
    Chunks(LazyDecoder<MappedFile>),
}

/// Maps `path` and opens the stream in it with the default limits.
pub fn open(path: impl AsRef<Path>) -> Result<Opened> {
    open_with(path, DecodeOptions::default())
}

/// [`open`] with explicit limits; `salvage` opens damaged streams with the
/// in-memory decoder, which skips what it cannot read.
pub fn open_with(path: impl AsRef<Path>, opts: DecodeOptions) -> Result<Opened> {
    let map = MappedFile::open(path.as_ref())?;
    let h = Header::parse(map.bytes(), &opts.limits)?;
    if h.chain_readable() && !opts.salvage {
        let lazy = LazyOptions {
            limits: opts.limits,
            ..LazyOptions::default()
        };
        return Ok(Opened::Chunks(LazyDecoder::with_options(map, lazy)?));
    }
    Ok(Opened::Decoder(Decoder::from_shared(Arc::new(map), opts)?))
}

impl Opened {
    /// The stream header.
    pub fn header(&self) -> &Header {
        match self {
            Opened::Decoder(d) => d.header(),
            Opened::Chunks(d) => d.header(),
        }
    }

    /// The `channels` values of sample `idx`, clamped to the sample range,
    /// as [`Decoder::query`].
    pub fn query(&self, idx: [usize; 4], out: &mut [f32]) -> Result<()> {
        match self {
            Opened::Decoder(d) => d.query(idx, out),
            Opened::Chunks(d) => d.query(idx, out),
        }
    }

    /// [`Opened::query`] for many samples, `channels` values each.
    pub fn query_batch(&self, idx: &[[usize; 4]], out: &mut [f32]) -> Result<()> {
        match self {
            Opened::Decoder(d) => d.query_batch(idx, out),
            Opened::Chunks(d) => d.query_batch(idx, out),
        }
    }

    /// The samples of the box `lo..hi` (exclusive), as a field of its own.
    pub fn decode_region(&self, lo: [usize; 4], hi: [usize; 4]) -> Result<LightField> {
        match self {
            Opened::Decoder(d) => d.decode_region(lo, hi),
            Opened::Chunks(d) => d.decode_region(lo, hi),
        }
    }

    /// The whole field.
    pub fn decode_field(&self) -> Result<LightField> {
        match self {
            Opened::Decoder(d) => d.decode_field(),
            Opened::Chunks(d) => d.decode_region([0; 4], d.header().dims),
        }
    }

    fn source(&self) -> &dyn RaySource {
        match self {
            Opened::Decoder(d) => d,
            Opened::Chunks(d) => d,
        }
    }
}

impl RaySource for Opened {
    fn dims(&self) -> [usize; 4] {
        self.source().dims()
    }
    fn channels(&self) -> usize {
        self.source().channels()
    }
    fn geometry(&self) -> Geometry {
        self.source().geometry()
    }
    fn sample(&self, idx: [usize; 4], out: &mut [f32]) {
        self.source().sample(idx, out)
    }
    fn as_light_field(&self) -> Option<&LightField> {
        self.source().as_light_field()
    }
    fn wants_footprint(&self) -> bool {
        self.source().wants_footprint()
    }
    fn windowed(&self, lo: [usize; 4], hi: [usize; 4]) -> Option<Box<dyn RaySource + '_>> {
        self.source().windowed(lo, hi)
    }
}
